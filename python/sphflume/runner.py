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

from sphflume import __version__, case as case_mod, diagnostics, probes, theory
from sphflume.flume import build_flume, lattice_length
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
    case = case_mod.with_resolved_ghost_velocity(case)  # "auto": the fitted formula
    f, n, fl, t = case["flow"], case["numerics"], case["flume"], case["turbulence"]
    engine = {
        "kernel": n["kernel"], "integrator": n["integrator"], "cfl": n["cfl"],
        "diffusion": n["diffusion"], "delta": n["delta"], "pressure_form": n["pressure_form"],
        "wall_pressure": n["wall_pressure"], "no_slip": n["no_slip"],
        "viscosity": n["viscosity"], "alpha": n["alpha"],
        "wall_average_time": n["wall_average_time"],
        "turbulence": t["model"], "cs": t["cs"], "ci": t["ci"], "coles_pi": t["coles_pi"],
        "wall_force": True,
    }
    return build_flume(
        f["H"], f["s"], f["ks"], n["dp"], mode=fl["mode"], length_H=fl["length_H"],
        wall_layers=fl["wall_layers"], ghost_velocity=fl["ghost_velocity"],
        initial=fl["initial"],
        buffer_velocity=None if fl["buffer_velocity"] == "auto" else fl["buffer_velocity"],
        buffer_width_dp=fl["buffer_width_dp"], buffer_profile=fl["buffer_profile"],
        h_over_dp=n["h_over_dp"],
        c0=None if n["c0"] == "auto" else n["c0"], offset=t["offset"], g=f["g"], nu=f["nu"],
        **engine,
    )


def x_window(case: dict[str, dict[str, Any]]) -> tuple[float, float]:
    H, fl, xw = case["flow"]["H"], case["flume"], case["run"]["x_window_H"]
    if xw != "auto":
        return (xw[0] * H, xw[1] * H)
    if fl["mode"] == "periodic":
        return (0.0, lattice_length(fl["length_H"] * H, case["numerics"]["dp"]))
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
            eta = max(0.0, wall / t * (self.end - t)) if t > 0 else float("nan")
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
    built = scene.meta["length"]
    if abs(built - case["flume"]["length_H"] * case["flow"]["H"]) > 1e-9 * built:
        lines[0] += (f" (built {built * 1e3:g} mm = {built / case['flow']['H']:.4g} H: a whole "
                     f"number of dp columns, {round(built / case['numerics']['dp'])})")
    lines += ["  " + s for s in d.lines()]
    lines.append(f"  particles: {scene.n_fluid} fluid + {scene.n_wall} bed = {scene.n_fluid + scene.n_wall}")
    if case["flume"]["ghost_velocity"] == "auto":
        u_g, err = case_mod.ghost_velocity_estimate(case)
        lines.append(f"  ghost velocity u_g = auto: {u_g:+.4f} m/s +- {err:.4f} from the fitted "
                     f"formula (u_g/u* = {u_g / d.u_star:.3f})")
    else:
        lines.append(f"  ghost velocity u_g = {case['flume']['ghost_velocity']} m/s "
                     f"(u_g/u* = {case['flume']['ghost_velocity'] / d.u_star:.3f})")
    if case["flume"]["mode"] == "buffers":
        ub = scene.meta["buffer_velocity"] if sim is None else sim.buffer_velocity
        shape = ("uniform" if case["flume"]["buffer_profile"] == "uniform"
                 else "log-law shape, depth mean U_buf")
        lines.append(f"  buffer velocity U_buf = {ub:.4f} m/s ({shape})")
    if sim is not None:
        lines.append(f"  pair loop: {sim.combination}")
        lines.append(f"  stages: {', '.join(sim.stages)}")
    for w in case_mod.warnings_for(case):
        lines.append(f"  warning: {w}")
    return lines


class RunFailed(RuntimeError):
    """A diagnostic check failed; the message says what, where and when."""


class RunInterrupted(RuntimeError):
    """SIGINT or SIGTERM: the current step was finished and a checkpoint written."""


CHECKPOINT_KEEP = 2
#: Lower edge (y/H) of the outer zone that the wall function is meant to reproduce.
OUTER_XI = 0.2


def _checkpoint_dir(folder: Path) -> Path:
    return folder / "checkpoints"


def list_checkpoints(folder: Path) -> list[Path]:
    """Complete checkpoints of a run folder, oldest first."""
    import h5py

    out = []
    for p in sorted(_checkpoint_dir(folder).glob("ckpt-*.h5")):
        try:
            with h5py.File(p, "r") as f:
                if f.attrs.get("complete", 0) == 1:
                    out.append(p)
        except OSError:
            continue  # a file cut by a crash is skipped
    return out


@dataclass
class _Loop:
    """Everything of a run besides the engine state that a checkpoint must hold."""

    next_sample: float = 0.0
    next_frame: float = 0.0
    next_checkpoint: float = 0.0
    gauge_rows: list[np.ndarray] = field(default_factory=list)
    umean_series: list[float] = field(default_factory=list)
    sample_times: list[float] = field(default_factory=list)


def _write_checkpoint(folder: Path, case_toml: str, sim: Simulation, acc: probes.ProfileAccumulator,
                      loop: _Loop, controller: Any = None, buffer_controller: Any = None) -> Path:
    import h5py

    d = _checkpoint_dir(folder)
    d.mkdir(parents=True, exist_ok=True)
    final = d / f"ckpt-{sim.step_count:010d}.h5"
    tmp = d / (final.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs["case_toml"] = case_toml
        f.attrs["sphflume_version"] = __version__
        st = sim.get_state()
        g = f.create_group("state")
        for k, v in st.items():
            if isinstance(v, np.ndarray):
                g.create_dataset(k, data=v)
            else:
                g.attrs[k] = v
        a = f.create_group("accumulator")
        for k, v in acc.state().items():
            a.create_dataset(k, data=np.asarray(v))
        lp = f.create_group("loop")
        for k in ("next_sample", "next_frame", "next_checkpoint"):
            lp.attrs[k] = getattr(loop, k)
        lp.create_dataset("gauge_rows", data=np.asarray(loop.gauge_rows, dtype=float).reshape(len(loop.gauge_rows), -1))
        lp.create_dataset("umean_series", data=np.asarray(loop.umean_series, dtype=float))
        lp.create_dataset("sample_times", data=np.asarray(loop.sample_times, dtype=float))
        for name, ctl in (("controller", controller), ("buffer_controller", buffer_controller)):
            if ctl is not None:
                c = f.create_group(name)
                for k, v in ctl.state().items():
                    c.create_dataset(k, data=np.asarray(v))
        f.attrs["time"] = sim.time
        f.attrs["step"] = sim.step_count
        f.attrs["complete"] = 1
    os.replace(tmp, final)
    for old in list_checkpoints(folder)[:-CHECKPOINT_KEEP]:
        old.unlink(missing_ok=True)
    return final


def _read_checkpoint(path: Path) -> dict[str, Any]:
    import h5py

    with h5py.File(path, "r") as f:
        state: dict[str, Any] = {k: f["state"][k][()] for k in f["state"]}
        state.update({k: f["state"].attrs[k] for k in f["state"].attrs})
        acc = {k: f["accumulator"][k][()] for k in f["accumulator"]}
        lp = f["loop"]
        loop = _Loop(float(lp.attrs["next_sample"]), float(lp.attrs["next_frame"]),
                     float(lp.attrs["next_checkpoint"]),
                     [row for row in lp["gauge_rows"][()]],
                     [float(x) for x in lp["umean_series"][()]],
                     [float(x) for x in lp["sample_times"][()]])
        ctrl = {k: f["controller"][k][()] for k in f["controller"]} if "controller" in f else None
        bctrl = ({k: f["buffer_controller"][k][()] for k in f["buffer_controller"]}
                 if "buffer_controller" in f else None)
        text = f.attrs["case_toml"]
    return {"state": state, "accumulator": acc, "loop": loop, "controller": ctrl,
            "buffer_controller": bctrl,
            "case_toml": text.decode() if isinstance(text, bytes) else text}


def run_case(case: dict[str, dict[str, Any]], out_dir: str | Path | None = None, *,
             quiet: bool = False, write: bool = True, resume: bool = False,
             controller: Any = None, buffer_controller: Any = None,
             max_steps: int | None = None, threads: int | None = None) -> RunResult:
    """Run a resolved case; returns the averaged profiles and their errors.

    With ``resume`` the run continues from the newest complete checkpoint in ``out_dir``
    (the case stored there wins, except for ``threads``: given, it replaces run.threads,
    so that a run can continue on more cores; the physics is the same, the last bits of
    the result are not). ``controller`` (a GhostVelocityController) adjusts u_g
    during spin-up; ``buffer_controller`` adjusts U_buf from the gauge tilt (buffers mode).
    Their states are checkpointed; pass controllers again to continue them on resume.
    ``max_steps`` stops after that many steps as if interrupted (tests).
    Raises RunFailed when a diagnostic check fails and RunInterrupted on SIGINT/SIGTERM,
    in both cases after writing what is needed to inspect or resume.
    """
    import signal

    from sphflume.output import RunWriter

    folder: Path | None = None
    ckpt = None
    if write or resume:
        folder = Path(out_dir or case["output"]["folder"] or Path("runs") / _safe(case["case"]["name"]))
    if resume:
        assert folder is not None
        cps = list_checkpoints(folder)
        if not cps:
            raise ValueError(f"no complete checkpoint in {str(folder / 'checkpoints')!r} to resume from")
        ckpt = _read_checkpoint(cps[-1])
        case = case_mod.loads(ckpt["case_toml"], str(cps[-1]))
    if threads is not None:
        if threads < 0:
            raise ValueError(f"threads = {threads}: must be >= 0 (0 = all cores)")
        case = {**case, "run": {**case["run"], "threads": int(threads)}}
    case_toml = case_mod.dumps(case)
    scene = scene_from_case(case)
    r = case["run"]
    threads = r["threads"] or None
    sim = Simulation.from_scene(scene, threads=threads)
    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    dp = case["numerics"]["dp"]
    xw = x_window(case)
    gx = gauge_positions(case)
    # Bins one lattice row high (dy = H/round(H/dp), about dp), aligned with the rows, so that
    # every bin holds one layer of particles and the profile does not alias.
    dy = scene.meta["derived"].dy
    acc = probes.ProfileAccumulator(np.arange(0.0, H + 0.5 * dy, dy), x_window=xw)
    period = scene.meta["length"] if case["flume"]["mode"] == "periodic" else None
    h = scene.params["h"]
    loop = _Loop()
    if ckpt is not None:
        sim.set_state(ckpt["state"])
        acc.load_state(ckpt["accumulator"])
        loop = ckpt["loop"]
        if controller is not None and ckpt["controller"] is not None:
            controller.load_state(ckpt["controller"])
        if buffer_controller is not None and ckpt["buffer_controller"] is not None:
            buffer_controller.load_state(ckpt["buffer_controller"])
    if not quiet:
        print("\n".join(describe(case, scene, sim)), flush=True)
        if ckpt is not None:
            print(f"resuming at t = {sim.time:.4f} s, step {sim.step_count}", flush=True)
            for name, ctl in (("controller", controller), ("buffer_controller", buffer_controller)):
                if ckpt[name] is not None and ctl is None:
                    print(f"warning: the checkpoint holds a {name.replace('_', ' ')} state that "
                          "this resume does not continue; its value stays as it was at the "
                          "checkpoint", flush=True)
    limits = diagnostics.Limits(
        rho0=1000.0, density_band=r["density_band"], bed_y=0.0, bed_tolerance=0.5 * dp,
        x_range=(-2 * h, scene.meta["length"] + 2 * h), y_max=3 * H, dt_collapse=r["dt_collapse"])

    writer = None
    path = None
    if write:
        assert folder is not None
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ValueError(f"output folder {str(folder)!r} cannot be created: {err}") from None
        if not os.access(folder, os.W_OK):
            raise ValueError(f"output folder {str(folder)!r} is not writable")
        path = folder / "run.h5"
        if ckpt is not None and path.exists():
            writer = RunWriter(path, case_toml=case_toml, params=config_dict(sim.config),
                               version=__version__, mode="a")
            writer.truncate(len(loop.sample_times), sim.time)
        else:
            writer = RunWriter(path, case_toml=case_toml, params=config_dict(sim.config),
                               version=__version__)
    stop = {"signal": None}

    def on_signal(signum: int, _frame: Any) -> None:
        stop["signal"] = signum

    old_handlers = {}
    import threading

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            old_handlers[sig] = signal.signal(sig, on_signal)
    progress = _Progress(r["end_time"], quiet)
    t_wall = time.perf_counter()
    last_ckpt_wall = t_wall
    steps_at_start = sim.step_count
    try:
        while True:
            if sim.time >= loop.next_frame - 1e-12:
                if writer is not None and case["output"]["frames"]:
                    writer.write_frame(sim.time, sim.step_count, _frame(sim))
                loop.next_frame += r["output_interval"]
            if sim.time >= loop.next_sample - 1e-12:
                snap = probes.snapshot(sim)
                elev = probes.free_surface_elevation(snap["position"], snap["mass"], gx, h,
                                                     1000.0, period=period)
                sel = (snap["position"][:, 0] >= xw[0]) & (snap["position"][:, 0] < xw[1])
                umean = float(np.mean(snap["velocity"][sel, 0])) if sel.any() else math.nan
                loop.gauge_rows.append(elev)
                loop.umean_series.append(umean)
                loop.sample_times.append(sim.time)
                if controller is not None:
                    measure = getattr(controller, "measure", "depth_mean")
                    outer = sel & (snap["position"][:, 1] >= OUTER_XI * H)
                    if measure == "outer_relative" and outer.any():
                        # mean of (u - u_log(y)) / u_log(y) over the outer-flow particles
                        yo = np.minimum(snap["position"][outer, 1], H)
                        u_log = theory.log_law(yo, H, s, ks)
                        measured = float(np.mean(snap["velocity"][outer, 0] / u_log - 1))
                    elif measure == "outer_mean" and outer.any():
                        measured = float(np.mean(snap["velocity"][outer, 0]))
                    elif measure == "depth_mean":
                        measured = umean
                    else:
                        measured = math.nan
                    u_g = controller.update(sim.time, measured)
                    wv = sim.field("wall_velocity")
                    wv[~sim.is_fluid, 0] = u_g
                if buffer_controller is not None:
                    # Surface tilt across the gauges, (h_last - h_first)/H from a least-squares
                    # line. The flow piles up downstream (tilt > 0) when U_buf is below the
                    # normal velocity at depth H (measured on H50s2ks10(5), 50 H). The
                    # controller lowers its value when the measured quantity is above target,
                    # so it is fed -tilt: a positive tilt raises U_buf.
                    tilt = probes.gauge_tilt(gx, elev, H)
                    sim.set_buffer_velocity(buffer_controller.update(sim.time, -tilt))
                if sim.time >= r["spinup"]:
                    acc.add(snap["position"], snap["velocity"], snap.get("tau_sps_xy"), sim.time)
                    acc.add_flux(sim.shear_stress_flux(acc.y_edges, xw))
                if writer is not None:
                    writer.append_probes(sim.time, {"gauges": elev, "depth_mean_u": umean})
                loop.next_sample += r["sample_interval"]
            if folder is not None and write and (
                sim.time >= loop.next_checkpoint - 1e-12
                or time.perf_counter() - last_ckpt_wall >= r["checkpoint_wall_seconds"]
            ):
                if sim.time >= loop.next_checkpoint - 1e-12:
                    loop.next_checkpoint += r["checkpoint_interval"]
                _write_checkpoint(folder, case_toml, sim, acc, loop, controller, buffer_controller)
                last_ckpt_wall = time.perf_counter()
            if sim.time >= r["end_time"] - 1e-12:
                break
            if stop["signal"] is not None or (
                max_steps is not None and sim.step_count - steps_at_start >= max_steps
            ):
                if folder is not None and write:
                    _write_checkpoint(folder, case_toml, sim, acc, loop, controller, buffer_controller)
                raise RunInterrupted(
                    f"stopped at t = {sim.time:.6g} s, step {sim.step_count}"
                    + (f" by signal {stop['signal']}" if stop["signal"] is not None else "")
                    + "; a checkpoint was written, continue with `sphflume run --resume "
                    + f"{folder}`")
            target = min(loop.next_sample, loop.next_frame, r["end_time"])
            chunk = r["check_every"]
            if max_steps is not None:
                chunk = min(chunk, max_steps - (sim.step_count - steps_at_start))
            if target <= sim.time:  # every event time lies ahead once handled above
                raise RuntimeError(f"internal: no progress at t = {sim.time} (target {target})")
            try:
                sim.advance(target, max_steps=chunk)
            except RuntimeError as err:  # the engine refuses a diverged state
                raise RunFailed(f"run stopped at step {sim.step_count}, t = {sim.time:.6g} s: {err}") from None
            failure = diagnostics.check(sim, limits)
            if failure is not None:
                if writer is not None:
                    writer.write_frame(sim.time, sim.step_count, _frame(sim))
                raise RunFailed(failure.message() + (f"; last frame written to {path}" if path else ""))
            progress.update(sim.time, sim.step_count)
    finally:
        progress.close()
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)
        if writer is not None and (stop["signal"] is not None or sim.time < r["end_time"] - 1e-12):
            writer.close()
    wall = time.perf_counter() - t_wall
    prof = acc.profiles(nu=case["flow"]["nu"])
    offset = case["turbulence"]["offset"]
    y = prof["y"]
    prof["u_theory"] = theory.log_law(np.maximum(y, 1e-9), H, s, ks)
    prof["tau_theory"] = theory.total_shear_stress(y, H, s)
    prof["mixing_length_theory"] = theory.mixing_length(
        y + (theory.OFFSET_FRACTION * ks if offset else 0.0), H, case["turbulence"]["coles_pi"])
    errors = probes.profile_errors(y, prof["u"], H, s, ks)
    times = np.asarray(loop.sample_times)
    spin = times >= r["spinup"]
    gauges = np.asarray(loop.gauge_rows, dtype=float).reshape(len(times), -1)
    gmean = np.nanmean(gauges[spin], axis=0) if spin.any() else np.nanmean(gauges, axis=0)
    useries = np.asarray(loop.umean_series)
    u_avg = float(np.nanmean(useries[spin])) if spin.any() else math.nan
    # Convergence of the running mean over the averaging window (paper Fig. 6b): relative
    # standard deviation of the running mean over its last 1.75 s (or the whole window).
    rsd = math.nan
    if spin.sum() >= 3:
        w = max(2, min(int(spin.sum()), int(round(1.75 / r["sample_interval"]))))
        rsd = float(probes.running_mean_rsd(useries[spin], w)[-1])
    result = RunResult(case, prof, errors, gmean, gx, u_avg, wall, sim.step_count, sim.size,
                       int(sim.is_fluid.sum()), path, extra={"running_mean_rsd": rsd, "sim": sim})
    if writer is not None:
        writer.write_arrays("profiles", prof)
        writer.set_attrs("results", {
            "mre_inner": errors["inner"], "mre_main": errors["main"],
            "mre_surface": errors["surface"], "depth_mean_u": u_avg,
            "depth_mean_u_theory": theory.depth_mean_velocity(H, s, ks),
            "gauge_x": np.asarray(gx), "gauge_depth": gmean, "wall_seconds": wall,
            "steps": sim.step_count, "particles": sim.size, "end_time": sim.time,
            "ghost_velocity": float(sim.field("wall_velocity")[~sim.is_fluid, 0].mean()),
            "running_mean_rsd": rsd,
            **({"buffer_velocity": sim.buffer_velocity} if sim.buffer_velocity is not None else {}),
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


def _exit_code(run: Any) -> int:
    from sphflume.cli import EXIT_FAILED, EXIT_STOPPED

    try:
        run()
    except RunFailed as err:
        print(f"sphflume: {err}", file=sys.stderr)
        return EXIT_FAILED
    except RunInterrupted as err:
        print(f"sphflume: {err}", file=sys.stderr)
        return EXIT_STOPPED
    return 0


def run_command(args: Any) -> int:
    overrides = list(args.set)
    source = args.case
    if args.resume:
        if source is not None or overrides:
            raise ValueError("--resume continues a run with its own case; give no case or --set")
        return _exit_code(lambda: run_case(case_mod.load(None, DEFAULT_CASE_OVERRIDES),
                                           args.resume, quiet=args.quiet, resume=True))
    if source is None:
        overrides = DEFAULT_CASE_OVERRIDES + overrides
    if args.time is not None:
        overrides.append(f"run.end_time={args.time}")
    if args.threads is not None:
        overrides.append(f"run.threads={args.threads}")
    case = case_mod.load(source, overrides)
    return _exit_code(lambda: run_case(case, args.out, quiet=args.quiet))
