"""What accuracy costs in time: the validation case H50s2ks10 over a ladder of resolutions.

For each mode (periodic, buffers) and dp, one run at the paper's settings: u_g = -0.025 m/s,
U_buf = the log-law depth mean (0.3128 m/s against the paper's 0.312), 8 s simulated and
averaged over 6-8 s. The ghost velocity is held fixed so that the ladder measures what
resolution alone buys; the cost of calibrating u_g is reported by reproduce_paper.py
(``--calibrate`` here instead calibrates each rung with the controller). Writes
benchmarks/results/accuracy_cost{,_quick}.{csv,md,png}: dp, particles, steps, wall time,
MRE of u(y) per zone, error of the depth-mean velocity, calibrated u_g; and states which mode
and resolution reach the paper's accuracy (MRE < 2 % in the main and near-surface zones) at
the least cost.

    python benchmarks/accuracy_cost.py                 # dp = 5, 4, 3, 2 mm, both modes, 8 s
    python benchmarks/accuracy_cost.py --modes periodic --dps 5 4 3 2
    python benchmarks/accuracy_cost.py --quick         # a few minutes: dp = 5, 4, periodic, 1 s

Each finished rung is stored as ``<out>/<mode>-dp<dp>/row.json`` and reused when the script is
run again, and every run writes checkpoints, so a ladder that dies resumes where it stopped
(``--fresh`` ignores stored rungs).
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

from sphflume import case as case_mod
from sphflume import theory
from sphflume.flume_calibration import calibrate_buffered, calibrate_controller
from sphflume.output import list_checkpoints
from sphflume.runner import run_case

RESULTS = Path(__file__).parent / "results"
H, S, KS = 0.05, 0.002, 0.01


def rung_name(mode: str, buffer_profile: str = "uniform") -> str:
    """The rung's folder stem and its name in --cost-only / --skip, e.g. buffers-loglaw."""
    return mode if buffer_profile == "uniform" else f"{mode}-{buffer_profile.replace('_', '')}"


def run_one(mode: str, dp_mm: float, end_time: float, spinup: float, out: Path, *,
            calibrate: bool = False, threads: int = 0, fresh: bool = False,
            cost_only: float | None = None, buffer_profile: str = "uniform") -> dict:
    """One rung. With ``cost_only`` (seconds) the rung runs only that long and its wall time
    and step count are projected linearly to ``end_time`` (the time step of a developed flume
    is steady); its errors are NaN."""
    folder = out / (f"{rung_name(mode, buffer_profile)}-dp{dp_mm:g}" + ("-cal" if calibrate else "")
                    + ("-cost" if cost_only is not None else ""))
    stored = folder / "row.json"
    if stored.exists() and not fresh:
        row = json.loads(stored.read_text())
        if row.get("end_time") == end_time and row.get("calibrated") == calibrate:
            return row
    t_run = end_time if cost_only is None else cost_only
    ov = [f"numerics.dp={dp_mm / 1000}", f"flume.mode={mode}", f"run.end_time={t_run}",
          f"run.spinup={spinup if cost_only is None else 0.8 * cost_only}", "output.frames=false",
          "run.sample_interval=0.02", f"run.threads={threads}",
          "flume.ghost_velocity=-0.025",  # the paper's (the case default is the fitted formula)
          "numerics.cfl=0.2"]  # the committed results were measured at CFL 0.2, the flume's default until cfl_grid.md
    if mode == "buffers":
        ov += ["flume.length_H=50", f"flume.buffer_profile={buffer_profile}"]
    case = case_mod.load("H50s2ks10", ov)
    t0 = time.perf_counter()
    resumed = False
    if calibrate and mode == "buffers":
        cal, _, _, res = calibrate_buffered(case, folder, quiet=True, overwrite=True)
        u_g = cal.value
    elif calibrate:
        cal, res = calibrate_controller(case, folder, quiet=True, overwrite=True)
        u_g = cal.value
    else:
        # Resume an interrupted rung only if its checkpoint holds this very case; the thread
        # count may differ (it continues on the threads asked for now).
        cps = [] if fresh else list_checkpoints(folder)
        if cps:
            import h5py

            with h5py.File(cps[-1], "r") as f:
                stored_case = case_mod.loads(f.attrs["case_toml"], str(cps[-1]))

            def physics(c: case_mod.Case) -> case_mod.Case:
                return c.replace(run={"threads": 0})

            resumed = physics(stored_case) == physics(case)
        res = run_case(case, folder, quiet=True, resume=resumed, threads=threads,
                       overwrite=not resumed)
        u_g = case.flume.ghost_velocity
    wall = time.perf_counter() - t0
    U_th = theory.depth_mean_velocity(H, S, KS)
    scale = 1.0 if cost_only is None else end_time / cost_only
    nan = float("nan")
    row = {
        "mode": mode, "dp_mm": dp_mm, "particles": res.particles,
        **({"buffer_profile": buffer_profile} if mode == "buffers" else {}),
        "steps": int(round(res.steps * scale)), "wall_s": round(wall * scale, 1),
        "mre_inner": res.errors["inner"] if cost_only is None else nan,
        "mre_main": res.errors["main"] if cost_only is None else nan,
        "mre_surface": res.errors["surface"] if cost_only is None else nan,
        "depth_mean_error": res.depth_mean_u / U_th - 1 if cost_only is None else nan,
        "u_g": u_g, "u_g_over_u_star": u_g / theory.friction_velocity(H, S),
        "gauge_max_error": (float(np.max(np.abs(np.asarray(res.gauges_mean) / H - 1)))
                            if cost_only is None else nan),
        "end_time": end_time, "calibrated": calibrate,
        "threads": threads, "projected_from_s": cost_only,
        # wall_s of a resumed rung counts only the part after the resume
        "resumed": resumed,
        **({"threads_before_resume": stored_case.run.threads} if resumed else {}),
    }
    stored.write_text(json.dumps(row, indent=1))
    return row


def label(r: dict) -> str:
    """The mode as the table and the figure name it: the buffer profile is named when it is
    not the paper's uniform plug."""
    prof = r.get("buffer_profile", "uniform")
    return r["mode"] if prof == "uniform" else f"{r['mode']}, {prof.replace('_', '-')}"


def write(rows: list[dict], stem: str, note: str, notes: list[str] | None = None) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)), restval="")
        w.writeheader()
        w.writerows(rows)
    ok = [r for r in rows if r["mre_main"] < 0.02 and r["mre_surface"] < 0.02]
    # the plot's x axis: comparable (projected) costs
    best = min(ok, key=lambda r: r["wall_s"]) if ok else None
    how = ("u_g calibrated per rung in spin-up" if rows[0].get("calibrated")
           else f"u_g fixed at the paper's {rows[0]['u_g']:+.3f} m/s")
    lines = [f"# Accuracy against cost: H50s2ks10, {how} ({note})", "",
             "| mode | dp [mm] | particles | steps | wall [s] | MRE inner | MRE main | "
             "MRE surface | depth-mean error | u_g [m/s] | u_g/u* | max gauge error |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        wall = (f"{r['wall_s']:.0f}" if not r.get("projected_from_s")
                else f"~{r['wall_s']:.0f}")
        if r.get("wall_shared_s"):
            wall += f" ({r['wall_shared_s']:.0f})"
        def pct(v: float, sign: str = "") -> str:
            return "-" if not np.isfinite(v) else f"{v * 100:{sign}.2f} %"

        lines.append(
            f"| {label(r)} | {r['dp_mm']:g} | {r['particles']} | {r['steps']} | {wall} | "
            f"{pct(r['mre_inner'])} | {pct(r['mre_main'])} | {pct(r['mre_surface'])} | "
            f"{pct(r['depth_mean_error'], '+')} | {r['u_g']:+.4f} | {r['u_g_over_u_star']:+.3f} | "
            f"{pct(r['gauge_max_error'])} |")
    lines.append("")
    if any(r.get("projected_from_s") for r in rows):
        t = next(r["projected_from_s"] for r in rows if r.get("projected_from_s"))
        lines.append(f"~: wall time of the full {rows[0]['end_time']:g} s projected from a "
                     f"{t:g} s run of the same case, the runs timed one at a time (the time "
                     "step is steady, so steps and cost scale with the simulated time); in "
                     "parentheses the wall time the full run took on the shared machine. "
                     "Rungs without errors were timed only.")
        lines.append("")
    if best:
        lines.append(f"Cheapest run reaching the paper's accuracy (MRE < 2 % in the main and "
                     f"near-surface zones): **{label(best)} at dp = {best['dp_mm']:g} mm**, "
                     f"{best['wall_s']:.0f} s wall for {best['end_time']:g} s simulated.")
    else:
        lines.append("No run reached the paper's accuracy (MRE < 2 % in main and near-surface).")
    for extra in notes or []:
        lines += ["", extra]
    (RESULTS / f"{stem}.md").write_text("\n".join(lines) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for zone, marker in (("inner", "v"), ("main", "o"), ("surface", "^")):
        for mode, ls in (("periodic", "-"), ("buffers", "--"), ("buffers, log-law", ":")):
            rr = sorted([r for r in rows if label(r) == mode and np.isfinite(r["mre_main"])],
                        key=lambda r: r["wall_s"])
            if rr:
                ax.plot([r["wall_s"] for r in rr], [max(r[f"mre_{zone}"], 1e-4) * 100 for r in rr],
                        ls, marker=marker, label=f"{zone}, {mode}")
                for r in rr:
                    ax.annotate(f"{r['dp_mm']:g}", (r["wall_s"], max(r[f"mre_{zone}"], 1e-4) * 100),
                                fontsize=7)
    ax.axhline(2.0, color="k", ls=":", lw=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("MRE of u(y) [%]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(RESULTS / f"{stem}.png", dpi=110)
    print("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="dp = 5, 4 mm periodic, 1 s simulated")
    ap.add_argument("--modes", nargs="+", default=["periodic", "buffers"])
    ap.add_argument("--dps", nargs="+", type=float, default=[5, 4, 3, 2], help="dp ladder [mm]")
    ap.add_argument("--end-time", type=float, default=8.0)
    ap.add_argument("--spinup", type=float, default=6.0)
    ap.add_argument("--out", type=Path, default=Path("runs/accuracy_cost"))
    ap.add_argument("--calibrate", action="store_true",
                    help="calibrate u_g per rung with the controller instead of the paper's value")
    ap.add_argument("--threads", type=int, default=0, help="OpenMP threads per run (0 = all)")
    ap.add_argument("--fresh", action="store_true", help="ignore rungs stored by earlier runs")
    ap.add_argument("--stem", default=None, help="output file stem (default accuracy_cost)")
    ap.add_argument("--cost-only", nargs="*", default=[], metavar="MODE:DP",
                    help="rungs run for --cost-only-time seconds only, wall time projected")
    ap.add_argument("--cost-only-time", type=float, default=0.5)
    ap.add_argument("--cost-runs", action="store_true",
                    help="also time every rung by a --cost-only-time run, one at a time, and "
                         "report that projected wall time: comparable costs even when the full "
                         "runs shared the machine")
    ap.add_argument("--note", action="append", default=[], metavar="TEXT",
                    help="a paragraph appended to the markdown table (e.g. why a rung was "
                         "timed only); repeatable")
    ap.add_argument("--skip", nargs="*", default=[], metavar="MODE:DP",
                    help="rungs left out of the ladder, e.g. buffers-loglaw:5")
    ap.add_argument("--buffer-profiles", nargs="+", default=["uniform"],
                    choices=["uniform", "log_law"],
                    help="flume.buffer_profile of the buffered rungs; each one given is a row "
                         "(default: the paper's uniform plug)")
    args = ap.parse_args()
    if args.quick:
        args.modes, args.dps, args.end_time, args.spinup = ["periodic"], [5, 4], 1.0, 0.6
    rows = []
    for mode in args.modes:
        for prof in (args.buffer_profiles if mode == "buffers" else ["uniform"]):
            for dp in args.dps:
                name = rung_name(mode, prof)
                short = f"{name}:{dp:g}" in args.cost_only
                if f"{name}:{dp:g}" in args.skip:
                    continue
                rows.append(run_one(mode, dp, args.end_time, args.spinup, args.out,
                                    calibrate=args.calibrate, threads=args.threads, fresh=args.fresh,
                                    cost_only=args.cost_only_time if short else None,
                                    buffer_profile=prof))
                if args.cost_runs and not short:
                    c = run_one(mode, dp, args.end_time, args.spinup, args.out,
                                calibrate=False, threads=args.threads, fresh=args.fresh,
                                cost_only=args.cost_only_time, buffer_profile=prof)
                    rows[-1]["wall_shared_s"] = rows[-1]["wall_s"]
                    rows[-1]["wall_s"] = c["wall_s"]
                    rows[-1]["projected_from_s"] = c["projected_from_s"]
                print(rows[-1], flush=True)
    stem = args.stem or ("accuracy_cost_quick" if args.quick else "accuracy_cost")
    write(rows, stem, f"{args.end_time:g} s simulated, averaged from {args.spinup:g} s, "
          f"{args.threads or 'all'} thread(s) per run", args.note)


if __name__ == "__main__":
    main()
