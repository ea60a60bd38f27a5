"""Reproduce the paper's validation runs with u_g (and U_buf) calibrated by sphflume.

Rows:

* H50s2ks10 at dp = 4, 3, 2 mm in the periodic 4 H flume;
* conditions I-IV of the paper's §3.3 at dp = 4 mm, periodic;
* H50s2ks10 at dp = 4 mm in the paper's buffered 50 H flume, with the u_g of the periodic
  dp = 4 mm row and U_buf adjusted from the gauges (starting from the log-law depth mean,
  0.3128 m/s against the paper's 0.312);
* the same at dp = 2 mm, the paper's own resolution, with the bed held 1 H past the inflow
  buffer and the u_g of the periodic dp = 2 mm row.

Each periodic row is ``sphflume calibrate --method secant``: the root of the signed outer-flow
error over fixed-u_g runs of the paper's protocol (log-law start, 8 s, averaged over 6-8 s),
at most ``--max-runs`` runs, from the row's first guess and, as the second point, the u_g the
single-run controller reached on the same case (``HINTS``; measured in this repository's
controller runs, 12 s with control over 5-9 s) or the default step. The reported profile is
that of the evaluated run nearest the estimate, so it comes from a run at a fixed u_g.
``--method controller`` runs the single-run controller instead. The table gives the
calibrated u_g beside the paper's -0.025 m/s, the gauge depths, the MRE of u(y) by zone,
the shear-stress and mixing-length profiles against theory (median ratios over
0.2 < y/H < 0.8), the wall time and the particle count. Writes
benchmarks/results/reproduce_paper.{md,csv} and the ``sphflume plot`` figures of every run
under benchmarks/results/reproduce/. Finished rows are stored as ``<runs>/<label>/row.json``
and reused, so an interrupted reproduction continues where it stopped.

    python benchmarks/reproduce_paper.py [--only LABEL ...] [--end-time 12] [--spinup 10]
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path

import numpy as np

from sphflume import case as case_mod
from sphflume import theory
from sphflume.flume_calibration import (
    K_OUTER,
    calibrate_buffer_velocity,
    calibrate_controller,
    calibrate_runs,
    lag_time,
    memory_bias,
    outer_error,
)
from sphflume.output import list_checkpoints
from sphflume.plots import plot_run
from sphflume.probes import gauge_tilt, outer_relative_error

RESULTS = Path(__file__).parent / "results"
PAPER_UG = -0.025
#: Settings of every row: the committed rows were measured at CFL 0.2, the flume's default
#: until benchmarks/results/cfl_grid.md (the dp = 2 mm plug row at 0.4 is in cfl_study.md).
PINNED = ["numerics.cfl=0.2"]
RUNS = [
    ("H50s2ks10(4) periodic", "H50s2ks10(4)", []),
    ("H50s2ks10(3) periodic", "H50s2ks10(3)", []),
    ("H50s2ks10(2) periodic", "H50s2ks10(2)", []),
    # Condition I is hydraulically smooth (ks = 0.05 mm): start from u_g = 0.5 U (physics.md
    # §8); III is transitional: start from 0.
    ("I: H50s1ks005(4)", "H50s1ks005(4)", [
        f"flume.ghost_velocity={0.5 * theory.depth_mean_velocity(0.05, 0.001, 5e-5):.4f}"]),
    ("II: H80s1ks10(4)", "H80s1ks10(4)", []),
    ("III: H80s2ks2(4)", "H80s2ks2(4)", ["flume.ghost_velocity=0.0"]),
    ("IV: H100s1ks10(4)", "H100s1ks10(4)", []),
    ("H50s2ks10(4) buffers 50H", "H50s2ks10(4)", ["flume.mode=buffers", "flume.length_H=50"]),
    # The paper's own flume at its own dp: the plug runs the 8 s with the bed held at the
    # buffers' hydrostatic state 1 H past the inflow buffer (boundaries/buffers.hpp).
    ("H50s2ks10(2) buffers 50H, bed held 1 H", "H50s2ks10(2)",
     ["flume.mode=buffers", "flume.length_H=50", "flume.buffer_bed_hold_H=1"]),
    # The same flume with nothing calibrated: the wall function's bed, the buffers carrying
    # the periodic wall-function run's discharge U_buf H, the water topped up so that the
    # gauges read H (sphflume.level), 24 s averaged over 20-24 s. Nothing to calibrate, so
    # this script does not run them: their rows are built from one finished run each
    # (--row-from-runs LABEL RUN_H5), run with these settings (FROM_RUNS).
    ("H50s2ks10(3) buffers 50H, wall function, discharge, level", "H50s2ks10(3)",
     ["flume.mode=buffers", "flume.length_H=50", "flume.buffer_bed_hold_H=1",
      "flume.bed=wall_function", "flume.buffer_velocity=0.3187", "flume.ghost_velocity=0.08",
      "flume.buffer_control=discharge", "flume.level_window=[12,18]", "run.end_time=24",
      "run.spinup=20", "run.stations_H=[10,20,30,40]"]),
    ("H50s2ks10(2) buffers 50H, wall function, discharge, level", "H50s2ks10(2)",
     ["flume.mode=buffers", "flume.length_H=50", "flume.buffer_bed_hold_H=1",
      "flume.bed=wall_function", "flume.buffer_velocity=0.3176", "flume.ghost_velocity=0.09",
      "flume.buffer_control=discharge", "flume.level_window=[12,18]", "run.end_time=24",
      "run.spinup=20", "run.stations_H=[10,20,30,40]"]),
    # The wall function with the stress form of the SPS term (turbulence.sps_form = stress;
    # auto picks the eddy-Laplacian form for the wall function); U_buf is the periodic
    # stress-form wall-function run's depth mean (benchmarks/results/wall_function.md).
    ("H50s2ks10(2) buffers 50H, wall function, stress SPS, discharge, level", "H50s2ks10(2)",
     ["flume.mode=buffers", "flume.length_H=50", "flume.buffer_bed_hold_H=1",
      "flume.bed=wall_function", "turbulence.sps_form=stress", "flume.buffer_velocity=0.3201",
      "flume.ghost_velocity=0.03", "flume.buffer_control=discharge",
      "flume.level_window=[12,18]", "run.end_time=24", "run.spinup=20",
      "run.stations_H=[10,20,30,40]"]),
    # The calibrated ghost bed (u_g of the periodic dp = 2 mm secant) with the same two
    # controls; U_buf is the periodic ghost-bed run's depth mean. One run, built likewise.
    ("H50s2ks10(2) buffers 50H, ghost calibrated, discharge, level", "H50s2ks10(2)",
     ["flume.mode=buffers", "flume.length_H=50", "flume.buffer_bed_hold_H=1",
      "flume.buffer_velocity=0.3195", "flume.ghost_velocity=0.032",
      "flume.buffer_control=discharge", "flume.level_window=[12,18]", "run.end_time=24",
      "run.spinup=20", "run.stations_H=[10,20,30,40]"]),
    # The wall function with a developed inflow: the buffers force the periodic
    # wall-function run's averaged profile (flume.buffer_profile = measured) in place of the
    # paper's plug; the case file holds the shape and the same two controls.
    ("H50s2ks10(2) buffers 50H, wall function, periodic profile, discharge, level",
     str(Path(__file__).parent.parent / "cases" / "H50s2ks10(2)-buffers-wall-function-developed.toml"),
     ["flume.buffer_control=discharge"]),
]
#: Rows built only from finished runs (``sphflume run SOURCE --set ...`` with their settings,
#: then --row-from-runs): the script keeps their stored or committed row and runs nothing.
FROM_RUNS = {label for label, _, ov in RUNS if "flume.buffer_control=discharge" in ov}


#: Second secant points: the u_g the single-run controller (12 s, control 5-9 s, gain 0.4)
#: reached on these cases before the secant runs were introduced (it had not converged on
#: condition I, outer error still +9.0 %). dp = 3 mm: midway between the calibrated dp = 4
#: and 2 mm values; its earlier controller value (+0.111) came from the flume whose
#: periodic seam had a bed bump (``sphflume.flume``, :func:`lattice_length`).
HINTS = {"H50s2ks10(4) periodic": -0.0201, "H50s2ks10(3) periodic": 0.006,
         "I: H50s1ks005(4)": 0.1548}


def _safe(label: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in label)


def _band_ratio(p: dict, key: str, ref: str, H: float) -> float:
    xi = p["y"] / H
    band = (xi > 0.2) & (xi < 0.8) & np.isfinite(p[key]) & (np.abs(p[ref]) > 0)
    # median: the mixing length sqrt(tau)/|du/dy| has outliers where du/dy crosses zero
    return float(np.median(p[key][band] / p[ref][band])) if band.any() else float("nan")


def run_row(label: str, source: str, ov: list[str], args: argparse.Namespace,
            rows_done: dict[str, dict]) -> dict:
    folder = args.runs / _safe(label)
    stored = folder / "row.json"
    if stored.exists() and not args.fresh:
        row = json.loads(stored.read_text())
        if row.get("end_time") == args.end_time:
            return row
    settings = [*ov, f"run.end_time={args.end_time}", f"run.spinup={args.spinup}",
                "run.output_interval=4.0", f"run.threads={args.threads}", *PINNED]
    case = case_mod.load(source, settings)
    f = case.flow
    U_log = theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu)
    u_buf = None
    if case.flume.mode == "buffers":
        twin = f"{source} periodic"
        ref = rows_done.get(twin)
        if ref is None:
            raise SystemExit(f"the buffered row needs the row '{twin}' first")
        case = case.replace(flume={"ghost_velocity": ref["u_g"]})
        # One run of an hour or more: a killed one continues from its checkpoints.
        cal, res = calibrate_buffer_velocity(case, folder, quiet=True, overwrite=True,
                                             resume=not args.fresh)
        u_g, u_buf = ref["u_g"], cal.value
        wall = cal.cost_seconds
    elif args.method == "controller":
        cal, res = calibrate_controller(case, folder, quiet=True,
                                        start_time=0.5 * args.spinup, overwrite=True)
        u_g, wall = cal.value, cal.cost_seconds
    else:
        cal, res = calibrate_runs(case, folder, method="secant", x1=HINTS.get(label),
                                  maxiter=args.max_runs, quiet=False, overwrite=True)
        u_g, wall = res.case.flume.ghost_velocity, cal.cost_seconds
    u_star = theory.friction_velocity(f.H, f.s, g=f.g)
    p = res.profiles
    row = {
        "run": label, "particles": res.particles, "steps": res.steps,
        "wall_s": round(wall, 1), "u_g": round(u_g, 5),
        "u_g_over_u_star": round(u_g / u_star, 3),
        "U_buf": None if u_buf is None else round(u_buf, 5),
        "U_sim": round(res.depth_mean_u, 4), "U_log": round(U_log, 4),
        "outer_error": round(outer_error(res), 4),
        "mre_inner": round(res.errors["inner"], 4), "mre_main": round(res.errors["main"], 4),
        "mre_surface": round(res.errors["surface"], 4),
        "tau_ratio": round(_band_ratio(p, "tau_total", "tau_theory", f.H), 3),
        "tau_balance_ratio": round(_band_ratio(p, "tau_balance", "tau_theory", f.H), 3),
        "lm_ratio": round(_band_ratio(p, "mixing_length", "mixing_length_theory", f.H), 3),
        "gauges_mm": " ".join(f"{d * 1e3:.2f}" for d in res.gauges_mean),
        "gauge_max_error": round(float(np.max(np.abs(np.asarray(res.gauges_mean) / f.H - 1))), 5),
        "gauge_tilt": round(gauge_tilt(res.gauge_x, res.gauges_mean, f.H), 5),
        "running_mean_rsd": round(float(res.extra.get("running_mean_rsd", float("nan"))), 5),
        "memory_bias": round(float(cal.info.get("memory_bias", float("nan"))), 4),
        "method": cal.method, "runs": len(cal.evaluations) if cal.method != "controller" else 1,
        "estimate": round(u_g, 5) if u_buf is not None else round(cal.value, 5),
        "end_time": args.end_time,
    }
    if res.extra.get("stations"):
        row["stations"] = stations_text(res.extra["stations"])
    folder.mkdir(parents=True, exist_ok=True)
    stored.write_text(json.dumps(row, indent=1))
    figs = RESULTS / "reproduce"
    figs.mkdir(parents=True, exist_ok=True)
    for png in plot_run(res.path, figs):
        shutil.move(png, figs / f"{_safe(label)}-{png.name}")
    return row


def row_from_runs(label: str, source: str, paths: list[Path], args: argparse.Namespace) -> dict:
    """A row from finished fixed-u_g runs of the same case (run.h5 files), for a resolution
    whose secant is too expensive for one session: the secant estimate through the two runs
    nearest the root and the profile of the run with the smallest |signed outer error|."""
    import h5py

    case = case_mod.load(source)
    f = case.flow
    H, s_, ks = f.H, f.s, f.ks
    runs = []
    for path in paths:
        with h5py.File(path, "r") as h:
            prof = {k: h["profiles"][k][()] for k in h["profiles"]}
            res = dict(h["results"].attrs)
        runs.append((float(res["ghost_velocity"]),
                     outer_relative_error(prof["y"], prof["u"], H, s_, ks, g=f.g, nu=f.nu),
                     prof, res))
    runs_by_path = dict(zip(paths, runs))
    best_path = paths[min(range(len(runs)), key=lambda i: abs(runs[i][1]))]
    runs.sort(key=lambda r: abs(r[1]))
    single = len(runs) == 1  # one run of the wall function's bed: nothing to calibrate
    (u1, f1, prof, res) = runs[0]
    if single:
        estimate = u1
    else:
        u2, f2 = runs[1][0], runs[1][1]
        estimate = u1 - f1 * (u1 - u2) / (f1 - f2)
    u_star = theory.friction_velocity(H, s_)
    gauges = np.asarray(res["gauge_depth"], dtype=float)
    row = {
        "run": label, "particles": int(res["particles"]), "steps": int(res["steps"]),
        # The last file listed times the row (a run paused mid-way would inflate a sum).
        "wall_s": round(len(runs) * float(runs_by_path[paths[-1]][3]["wall_seconds"]), 1),
        "u_g": round(u1, 5), "u_g_over_u_star": round(u1 / u_star, 3),
        "U_buf": round(float(res["buffer_velocity"]), 5) if "buffer_velocity" in res else None,
        "U_sim": round(float(res["depth_mean_u"]), 4),
        "U_log": round(theory.depth_mean_velocity(H, s_, ks), 4), "outer_error": round(f1, 4),
        "mre_inner": round(float(res["mre_inner"]), 4), "mre_main": round(float(res["mre_main"]), 4),
        "mre_surface": round(float(res["mre_surface"]), 4),
        "tau_ratio": round(_band_ratio(prof, "tau_total", "tau_theory", H), 3),
        "tau_balance_ratio": round(_band_ratio(prof, "tau_balance", "tau_theory", H), 3),
        "lm_ratio": round(_band_ratio(prof, "mixing_length", "mixing_length_theory", H), 3),
        "gauges_mm": " ".join(f"{d * 1e3:.2f}" for d in gauges),
        "gauge_max_error": round(float(np.max(np.abs(gauges / H - 1))), 5),
        "gauge_tilt": round(gauge_tilt(res["gauge_x"], gauges, H), 5),
        "running_mean_rsd": round(float(res["running_mean_rsd"]), 5),
        "memory_bias": float("nan"), "method": "secant, by hand", "runs": len(runs),
        "estimate": round(estimate, 5), "end_time": args.end_time,
        "runs_outer_error": " ".join(f"{u:+.4f}:{fo * 100:+.2f}%" for u, fo, _, _ in
                                     sorted(runs, key=lambda r: r[0])),
    }
    if single:
        # u_g: the wall function's nodes' mean at the end (or the ghost bed's fixed u_g); the
        # run's own end time and window.
        with h5py.File(best_path, "r") as h:
            bed = case_mod.loads(h.attrs["case_toml"], str(best_path.parent)).flume.bed
            if "stations" in h:
                row["stations"] = stations_text(read_stations(h))
        what = "wall function" if bed == "wall_function" else "u_g of the periodic secant"
        row.update(method=f"{what}, {round(float(res['end_time']), 3):g} s",
                   runs_outer_error="", end_time=round(float(res["end_time"]), 3))
    folder = args.runs / _safe(label)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "row.json").write_text(json.dumps(row, indent=1))
    figs = RESULTS / "reproduce"
    figs.mkdir(parents=True, exist_ok=True)
    for png in plot_run(best_path, figs):
        shutil.move(png, figs / f"{_safe(label)}-{png.name}")
    return row


def stations_text(stations: dict[float, dict]) -> str:
    """How the flow develops along the flume: per station, MRE main / near-surface and the
    depth-mean velocity (count-weighted over the station's rows)."""
    def depth_mean(sp: dict) -> float:
        ok = np.isfinite(sp["u"]) & (sp["count"] > 0)
        return float(np.average(sp["u"][ok], weights=sp["count"][ok]))

    return "; ".join(
        f"{x:g} H: {sp['errors']['main'] * 100:.2f} / {sp['errors']['surface'] * 100:.2f} %, "
        f"U {depth_mean(sp):.4f}" for x, sp in sorted(stations.items()))


def fill_stations(row: dict, source: str, args: argparse.Namespace) -> dict:
    """The stations of a stored row from its run file (rows stored by a version of this
    script that did not report them)."""
    if row.get("stations"):
        return row
    import h5py

    for path in sorted((args.runs / _safe(row["run"])).rglob("run.h5")):
        with h5py.File(path, "r") as f:
            if "stations" not in f:
                continue
            st = read_stations(f)
        row["stations"] = stations_text(st)
        break
    return row


def read_stations(f) -> dict[float, dict]:
    """The profile stations of an open run file: per centre in H, its arrays and MRE."""
    st = {}
    for g in f["stations"].values():
        sp = {k: g[k][()] for k in g}
        sp["errors"] = {k: float(g.attrs[f"mre_{k}"]) for k in ("main", "surface")}
        st[float(g.attrs["x_H"])] = sp
    return st


def refresh_ratios(row: dict, source: str, args: argparse.Namespace) -> dict:
    """Recompute the stress and mixing-length ratios of a stored row from its reported run's
    profiles (rows stored before the ratios became medians)."""
    import h5py

    H = case_mod.load(source).flow.H
    for path in sorted((args.runs / _safe(row["run"])).rglob("run.h5")):
        with h5py.File(path, "r") as f:
            if "results" not in f or "profiles" not in f:
                continue
            if abs(float(f["results"].attrs["ghost_velocity"]) - row["u_g"]) > 5e-6:
                continue
            if "buffer_velocity" in f["results"].attrs and row.get("U_buf") is None:
                continue
            prof = {k: f["profiles"][k][()] for k in f["profiles"]}
        row["tau_ratio"] = round(_band_ratio(prof, "tau_total", "tau_theory", H), 3)
        row["tau_balance_ratio"] = round(_band_ratio(prof, "tau_balance", "tau_theory", H), 3)
        row["lm_ratio"] = round(_band_ratio(prof, "mixing_length", "mixing_length_theory", H), 3)
        break
    return row


def fill_memory_bias(row: dict, source: str, ov: list[str], args: argparse.Namespace) -> dict:
    """The spin-up memory of a periodic row from its last checkpoint's controller history
    (rows stored before the column existed)."""
    if "memory_bias" in row or "buffers" in row["run"] or row.get("method") != "controller":
        return row
    import h5py

    cps = list_checkpoints(args.runs / _safe(row["run"]))
    if not cps:
        return row
    case = case_mod.load(source, [*ov, f"run.end_time={args.end_time}", f"run.spinup={args.spinup}",
                                  *PINNED])
    with h5py.File(cps[-1], "r") as f:
        if "controller" not in f:
            return row
        hist = [tuple(h) for h in f["controller/history"][()]]
    f_ = case.flow
    U = theory.depth_mean_velocity(f_.H, f_.s, f_.ks, g=f_.g, nu=f_.nu)
    row["memory_bias"] = round(memory_bias(hist, case.flume.ghost_velocity, hist[-1][2],
                                           0.5 * (args.spinup + args.end_time), lag_time(case),
                                           K_OUTER / U), 4)
    return row


def _committed_rows() -> dict[str, dict]:
    """The rows of the committed reproduce_paper.csv, typed as run_row writes them, so that
    a row run on another machine (its run folder not here) stays in the table."""
    path = RESULTS / "reproduce_paper.csv"
    if not path.exists():
        return {}
    text_keys = {"run", "gauges_mm", "method", "runs_outer_error", "stations"}
    out: dict[str, dict] = {}
    with open(path, newline="") as fh:
        for rec in csv.DictReader(fh):
            row: dict = {}
            for k, v in rec.items():
                if k in text_keys:
                    row[k] = v
                elif v == "":
                    row[k] = None
                elif k in ("particles", "steps", "runs"):
                    row[k] = int(float(v))
                else:
                    row[k] = float(v)
            out[row["run"]] = row
    return out


def write_md(rows: list[dict], args: argparse.Namespace) -> str:
    lines = [
        "# Reproducing the paper's validation runs (u_g and U_buf calibrated)", "",
        f"{args.end_time:g} s simulated, profiles averaged over {args.spinup:g}-{args.end_time:g} s. "
        "Periodic rows: u_g by the secant over fixed-u_g runs (runs: how many; the profile is the "
        "evaluated run nearest the estimate) or by the single-run controller. Buffered rows: the "
        "u_g of the periodic row at the same dp, U_buf set by the gauge controller (frozen 1 s "
        "before the averaging window). Wall-function rows: nothing calibrated, one run of the "
        "wall function's bed (u_g: its nodes' mean at the end) with the buffers carrying the "
        "periodic wall-function run's discharge and the water topped up so that the gauges "
        "read H (sphflume.level), run to the time in the method column and averaged over its "
        "last 4 s. u_g is that of the reported run, the estimate the "
        "method's final value; 'secant, by hand': the secant's runs launched one by one, "
        "listed below the table. wall: all runs of the row. Paper: u_g = -0.025 m/s "
        "(u_g/u* = -0.798) and U_buf = 0.312 m/s for H50s2ks10, gauges within 0.08 %, MRE < 2 % "
        "in the main and near-surface zones, 8.8 h of CPU for 8 s at dp = 2 mm (31275 + 3753 "
        "particles, 50 H with buffers). tau, l_m: median ratio to theory over 0.2 < y/H < 0.8 "
        "(tau: transmitted stress; tau+unsteady: with the measured du/dt term). Outer error: "
        "signed mean of (u - u_log)/u_log over y >= 0.2 H, the controller's objective; "
        "memory: the part of it a fresh run at the frozen u_g would not have "
        "(flume_calibration.memory_bias).", "",
        "| run | method (runs) | particles | steps | wall [s] | u_g [m/s] | u_g/u* | estimate [m/s] | U_buf [m/s] | "
        "U sim / log law [m/s] | outer error (memory) | MRE inner | MRE main | MRE surface | "
        "tau | tau+unsteady | l_m | gauges [mm] | max gauge error |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ub = "-" if r["U_buf"] is None else f"{r['U_buf']:.4f}"
        # (rows stored before the fix carried U_buf as the buffered row's estimate)
        est = r["u_g"] if r.get("method") == "buffer_controller" else r.get("estimate", r["u_g"])
        m = r.get("memory_bias", float("nan"))
        mem = "-" if not np.isfinite(m) else f"{m * 100:+.1f} %"
        lines.append(
            f"| {r['run']} | {r.get('method', 'controller')} ({r.get('runs', 1)}) | {r['particles']} | "
            f"{r['steps']} | {r['wall_s']:.0f} | {r['u_g']:+.4f} | "
            f"{r['u_g_over_u_star']:+.3f} | {est:+.4f} | {ub} | {r['U_sim']:.4f} / {r['U_log']:.4f} | "
            f"{r['outer_error'] * 100:+.1f} % ({mem}) | {r['mre_inner'] * 100:.1f} % | {r['mre_main'] * 100:.2f} % | "
            f"{r['mre_surface'] * 100:.2f} % | {r['tau_ratio']:.2f} | {r['tau_balance_ratio']:.2f} | "
            f"{r['lm_ratio']:.2f} | {r['gauges_mm']} | {r['gauge_max_error'] * 100:.2f} % |")
    notes = [f"- {r['run']}: runs (u_g [m/s]: signed outer error) {r['runs_outer_error']}"
             for r in rows if r.get("runs_outer_error")]
    notes += [f"- {r['run']}: along the flume (station: MRE main / near-surface over its 5 H "
              f"window, depth-mean U [m/s]) {r['stations']}" for r in rows if r.get("stations")]
    if notes:
        lines += ["", *notes]
    text = "\n".join(lines) + "\n"
    (RESULTS / "reproduce_paper.md").write_text(text)
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="labels (prefix match) to run")
    ap.add_argument("--end-time", type=float, default=8.0)
    ap.add_argument("--spinup", type=float, default=6.0)
    ap.add_argument("--method", choices=["secant", "controller"], default="secant")
    ap.add_argument("--max-runs", type=int, default=4, help="run budget per row (secant)")
    ap.add_argument("--threads", type=int, default=0, help="OpenMP threads per run (0 = all)")
    ap.add_argument("--runs", type=Path, default=Path("runs/reproduce"))
    ap.add_argument("--fresh", action="store_true", help="ignore rows stored by earlier runs")
    ap.add_argument("--row-from-runs", nargs="+", metavar=("LABEL", "RUN_H5"),
                    help="build LABEL's row from finished fixed-u_g runs (secant estimate), "
                         "or from one run that calibrates nothing (the wall-function rows)")
    args = ap.parse_args()
    if args.row_from_runs:
        label, *paths = args.row_from_runs
        source = next(src for lab, src, _ in RUNS if lab == label)
        print(row_from_runs(label, source, [Path(p) for p in paths], args))
        args.only = ["-"]  # rebuild the table from the stored rows only
    rows: dict[str, dict] = {}
    committed = _committed_rows()
    for label, source, ov in RUNS:
        if label in FROM_RUNS or (args.only and not any(label.startswith(o) for o in args.only)):
            stored = args.runs / _safe(label) / "row.json"
            if stored.exists():  # keep finished rows in the table
                rows[label] = fill_stations(refresh_ratios(
                    fill_memory_bias(json.loads(stored.read_text()), source, ov, args), source,
                    args), source, args)
            elif label in committed:  # run elsewhere: the committed table's row
                rows[label] = committed[label]
            continue
        rows[label] = fill_stations(
            fill_memory_bias(run_row(label, source, ov, args, rows), source, ov, args),
            source, args)
        print(rows[label], flush=True)
        ordered = [rows[l] for l, _, _ in RUNS if l in rows]
        write_csv(ordered)
        write_md(ordered, args)
    ordered = [rows[l] for l, _, _ in RUNS if l in rows]
    write_csv(ordered)  # rows built from finished runs (--row-from-runs) too
    print(write_md(ordered, args))


def write_csv(rows: list[dict]) -> None:
    with open(RESULTS / "reproduce_paper.csv", "w", newline="") as fh:
        keys = list(dict.fromkeys(k for r in rows for k in r))
        w = csv.DictWriter(fh, fieldnames=keys, restval="")
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
