"""Running a flume case: build, advance, probe, write, report."""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sphflume import __version__, case as case_mod, probes, theory
from sphflume.flume import build_flume
from sphflume.scenes import Scene
from sphflume.simulation import Simulation, config_dict

#: The embedded default case of ``sphflume run`` with no argument: the paper's validation
#: condition H50s2ks10 at dp = 4 mm in a periodic flume 4 H long, 3 s simulated (about a
#: minute on 2 cores), profiles averaged over the last second.
DEFAULT_CASE_OVERRIDES = [
    "case.name='H50s2ks10(4)-quick'",
    "run.end_time=3.0",
    "run.spinup=2.0",
    "run.output_interval=1.0",
]


def scene_from_case(case: dict[str, dict[str, Any]]) -> Scene:
    f, n, fl, t = case["flow"], case["numerics"], case["flume"], case["turbulence"]
    engine = {
        "kernel": n["kernel"], "integrator": n["integrator"], "cfl": n["cfl"],
        "diffusion": n["diffusion"], "delta": n["delta"], "pressure_form": n["pressure_form"],
        "wall_pressure": n["wall_pressure"], "no_slip": n["no_slip"],
        "turbulence": t["model"], "cs": t["cs"], "ci": t["ci"], "coles_pi": t["coles_pi"],
        "wall_force": True,
    }
    return build_flume(
        f["H"], f["s"], f["ks"], n["dp"], mode=fl["mode"], length_H=fl["length_H"],
        wall_layers=fl["wall_layers"], ghost_velocity=fl["ghost_velocity"],
        initial=fl["initial"],
        buffer_velocity=None if fl["buffer_velocity"] == "auto" else fl["buffer_velocity"],
        buffer_width_dp=fl["buffer_width_dp"], h_over_dp=n["h_over_dp"],
        c0=None if n["c0"] == "auto" else n["c0"], offset=t["offset"], g=f["g"], nu=f["nu"],
        **engine,
    )


def x_window(case: dict[str, dict[str, Any]]) -> tuple[float, float]:
    H, fl, xw = case["flow"]["H"], case["flume"], case["run"]["x_window_H"]
    if xw != "auto":
        return (xw[0] * H, xw[1] * H)
    if fl["mode"] == "periodic":
        return (0.0, fl["length_H"] * H)
    # buffers: the developed test section around x = 40 H (paper §3.1), clipped to the flume
    L = fl["length_H"]
    lo, hi = (35.0, 45.0) if L >= 50 else (0.6 * L, 0.8 * L)
    return (lo * H, hi * H)


def gauge_positions(case: dict[str, dict[str, Any]]) -> list[float]:
    H, L, g = case["flow"]["H"], case["flume"]["length_H"], case["run"]["gauges_H"]
    if g != "auto":
        return [x * H for x in g]
    if case["flume"]["mode"] == "buffers" and L >= 50:
        # WG1-WG4 of the paper's Table 1 sit at 50-80 H on the 100 H layout; on the 50 H
        # flume the equivalent positions are 25, 30, 35 and 40 H (half-way and beyond).
        return [x * H for x in (25.0, 30.0, 35.0, 40.0)]
    return [x * L * H for x in (0.2, 0.4, 0.6, 0.8)]


@dataclass
class RunResult:
    case: dict[str, dict[str, Any]]
    profiles: dict[str, np.ndarray]
    errors: dict[str, float]
    gauges_mean: np.ndarray
    gauge_x: list[float]
    depth_mean_u: float
    wall_seconds: float
    steps: int
    particles: int
    fluid: int
    path: Path | None
    extra: dict[str, Any] = field(default_factory=dict)


class _Progress:
    """tqdm bar on a terminal, plain log lines in batch."""

    def __init__(self, end: float, quiet: bool) -> None:
        self.end, self.quiet = end, quiet
        self.tty = sys.stderr.isatty() and not quiet
        self.bar = None
        self.t0 = time.perf_counter()
        self.last_log = -1.0
        if self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=end, unit="s", desc="simulated", bar_format=(
                "{desc} {n:.3f}/{total:.3f} s |{bar}| {elapsed}<{remaining} {postfix}"))

    def update(self, t: float, steps: int) -> None:
        wall = time.perf_counter() - self.t0
        rate = steps / wall if wall > 0 else 0.0
        if self.bar is not None:
            self.bar.n = min(t, self.end)
            self.bar.set_postfix_str(f"{rate:.0f} steps/s")
        elif not self.quiet and (wall - self.last_log >= 30 or t >= self.end):
            self.last_log = wall
            eta = wall / t * (self.end - t) if t > 0 else float("nan")
            print(f"t = {t:.3f}/{self.end:g} s, {steps} steps, {rate:.0f} steps/s, "
                  f"wall {wall:.0f} s, ETA {eta:.0f} s", flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def describe(case: dict[str, dict[str, Any]], scene: Scene, sim: Simulation | None = None) -> list[str]:
    d = scene.meta["derived"]
    lines = [f"case {case['case']['name']}: H = {case['flow']['H']} m, s = {case['flow']['s']}, "
             f"ks = {case['flow']['ks']} m, dp = {case['numerics']['dp']} m, "
             f"{case['flume']['mode']} flume {case['flume']['length_H']:g} H long"]
    lines += ["  " + s for s in d.lines()]
    lines.append(f"  particles: {scene.n_fluid} fluid + {scene.n_wall} bed = {scene.n_fluid + scene.n_wall}")
    lines.append(f"  ghost velocity u_g = {case['flume']['ghost_velocity']} m/s "
                 f"(u_g/u* = {case['flume']['ghost_velocity'] / d.u_star:.3f})")
    if case["flume"]["mode"] == "buffers":
        lines.append(f"  buffer velocity U_buf = {scene.meta['buffer_velocity']:.4f} m/s")
    if sim is not None:
        lines.append(f"  pair loop: {sim.combination}")
        lines.append(f"  stages: {', '.join(sim.stages)}")
    for w in case_mod.warnings_for(case):
        lines.append(f"  warning: {w}")
    return lines


def run_case(case: dict[str, dict[str, Any]], out_dir: str | Path | None = None, *,
             quiet: bool = False, write: bool = True) -> RunResult:
    """Run a resolved case; returns the averaged profiles and their errors."""
    from sphflume.output import RunWriter

    scene = scene_from_case(case)
    r = case["run"]
    threads = r["threads"] or None
    sim = Simulation.from_scene(scene, threads=threads)
    if not quiet:
        print("\n".join(describe(case, scene, sim)), flush=True)
    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    dp = case["numerics"]["dp"]
    xw = x_window(case)
    gx = gauge_positions(case)
    edges = np.arange(0.0, H + dp, dp)
    acc = probes.ProfileAccumulator(edges, x_window=xw)
    period = scene.meta["length"] if case["flume"]["mode"] == "periodic" else None
    h = scene.params["h"]

    writer = None
    path = None
    if write:
        folder = Path(out_dir or case["output"]["folder"] or Path("runs") / _safe(case["case"]["name"]))
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ValueError(f"output folder {str(folder)!r} cannot be created: {err}") from None
        if not os.access(folder, os.W_OK):
            raise ValueError(f"output folder {str(folder)!r} is not writable")
        path = folder / "run.h5"
        writer = RunWriter(path, case_toml=case_mod.dumps(case),
                           params=config_dict(sim.config), version=__version__)
    progress = _Progress(r["end_time"], quiet)
    gauge_rows: list[np.ndarray] = []
    umean_series: list[float] = []
    t_wall = time.perf_counter()
    next_sample = 0.0
    next_frame = 0.0
    try:
        while True:
            if sim.time >= next_frame - 1e-12 and writer is not None and case["output"]["frames"]:
                writer.write_frame(sim.time, sim.step_count, _frame(sim))
                next_frame += r["output_interval"]
            if sim.time >= next_sample - 1e-12:
                snap = probes.snapshot(sim)
                elev = probes.free_surface_elevation(snap["position"], snap["mass"], gx, h,
                                                     1000.0, period=period)
                sel = (snap["position"][:, 0] >= xw[0]) & (snap["position"][:, 0] < xw[1])
                umean = float(np.mean(snap["velocity"][sel, 0])) if sel.any() else math.nan
                gauge_rows.append(elev)
                umean_series.append(umean)
                if sim.time >= r["spinup"]:
                    acc.add(snap["position"], snap["velocity"], snap.get("tau_sps_xy"), sim.time)
                if writer is not None:
                    writer.append_probes(sim.time, {"gauges": elev, "depth_mean_u": umean})
                next_sample += r["sample_interval"]
            if sim.time >= r["end_time"] - 1e-12:
                break
            sim.advance(min(next_sample, next_frame, r["end_time"]))
            progress.update(sim.time, sim.step_count)
    finally:
        progress.close()
    wall = time.perf_counter() - t_wall
    prof = acc.profiles(nu=case["flow"]["nu"])
    offset = case["turbulence"]["offset"]
    y = prof["y"]
    prof["u_theory"] = theory.log_law(np.maximum(y, 1e-9), H, s, ks)
    prof["tau_theory"] = theory.total_shear_stress(y, H, s)
    prof["mixing_length_theory"] = theory.mixing_length(
        y + (theory.OFFSET_FRACTION * ks if offset else 0.0), H, case["turbulence"]["coles_pi"])
    errors = probes.profile_errors(y, prof["u"], H, s, ks)
    gauges = np.asarray(gauge_rows)
    spin = np.asarray([t >= r["spinup"] for t in np.arange(len(gauge_rows)) * r["sample_interval"]])
    gmean = np.nanmean(gauges[spin], axis=0) if spin.any() else np.nanmean(gauges, axis=0)
    useries = np.asarray(umean_series)
    u_avg = float(np.nanmean(useries[spin])) if spin.any() else math.nan
    result = RunResult(case, prof, errors, gmean, gx, u_avg, wall, sim.step_count, sim.size,
                       int(sim.is_fluid.sum()), path)
    if writer is not None:
        writer.write_arrays("profiles", prof)
        writer.set_attrs("results", {
            "mre_inner": errors["inner"], "mre_main": errors["main"],
            "mre_surface": errors["surface"], "depth_mean_u": u_avg,
            "depth_mean_u_theory": theory.depth_mean_velocity(H, s, ks),
            "gauge_x": np.asarray(gx), "gauge_depth": gmean, "wall_seconds": wall,
            "steps": sim.step_count, "particles": sim.size, "end_time": sim.time,
            "ghost_velocity": case["flume"]["ghost_velocity"],
        })
        writer.close()
    if not quiet:
        print("\n".join(summary_lines(result)), flush=True)
    return result


def summary_lines(res: RunResult) -> list[str]:
    H = res.case["flow"]["H"]
    e = res.errors
    lines = [
        f"done: {res.steps} steps, {res.particles} particles, wall time {res.wall_seconds:.1f} s",
        f"profile MRE against the log law: inner {e['inner'] * 100:.2f} %, "
        f"main {e['main'] * 100:.2f} %, near-surface {e['surface'] * 100:.2f} %",
        f"depth-mean velocity {res.depth_mean_u:.4f} m/s "
        f"(log law {theory.depth_mean_velocity(H, res.case['flow']['s'], res.case['flow']['ks']):.4f})",
        "gauge depths: " + ", ".join(
            f"x = {x / H:.1f} H: {d * 1e3:.2f} mm ({(d / H - 1) * 100:+.2f} %)"
            for x, d in zip(res.gauge_x, res.gauges_mean)),
    ]
    if res.path is not None:
        lines.append(f"output: {res.path}")
    return lines


def _frame(sim: Simulation) -> dict[str, np.ndarray]:
    from sphflume.output.hdf5 import FRAME_FIELDS

    return {k: sim.field(k).copy() for k in FRAME_FIELDS}


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.()" else "_" for c in name)


def run_command(args: Any) -> int:
    overrides = list(args.set)
    source = args.case
    if source is None:
        overrides = DEFAULT_CASE_OVERRIDES + overrides
    if args.time is not None:
        overrides.append(f"run.end_time={args.time}")
    if args.threads is not None:
        overrides.append(f"run.threads={args.threads}")
    case = case_mod.load(source, overrides)
    run_case(case, args.out, quiet=args.quiet)
    return 0
