"""Reproduce the paper's validation runs with u_g calibrated by sphflume.

For H50s2ks10 at dp = 4, 3, 2 mm (periodic, 4 H), conditions I-IV of the paper's §3.3 at
dp = 4 mm (periodic), and H50s2ks10 at dp = 4 mm in the paper's buffered 50 H flume
(U_buf = log-law depth mean, 0.3128 m/s against the paper's 0.312), each run calibrates u_g
with the controller during spin-up (frozen 1 s before the averaging window) and reports the
calibrated u_g beside the paper's -0.025 m/s, the gauge depths, the MRE of u(y) by zone, the
wall time and the particle count. Writes benchmarks/results/reproduce_paper.md (+ .csv) and
the `sphflume plot` figures of every run under benchmarks/results/reproduce/.

    python benchmarks/reproduce_paper.py [--only LABEL ...] [--end-time 8] [--spinup 6]
"""

from __future__ import annotations

import argparse
import csv
import shutil
from pathlib import Path

from sphflume import case as case_mod, theory
from sphflume.flume_calibration import calibrate_controller
from sphflume.plots import plot_run

RESULTS = Path(__file__).parent / "results"
RUNS = [
    ("H50s2ks10(4) periodic", "H50s2ks10(4)", []),
    ("H50s2ks10(3) periodic", "H50s2ks10(3)", []),
    ("H50s2ks10(2) periodic", "H50s2ks10(2)", []),
    ("I: H50s1ks005(4)", "H50s1ks005(4)", [
        f"flume.ghost_velocity={0.5 * theory.depth_mean_velocity(0.05, 0.001, 5e-5):.4f}"]),
    ("II: H80s1ks10(4)", "H80s1ks10(4)", []),
    ("III: H80s2ks2(4)", "H80s2ks2(4)", ["flume.ghost_velocity=0.0"]),
    ("IV: H100s1ks10(4)", "H100s1ks10(4)", []),
    ("H50s2ks10(4) buffers 50H", "H50s2ks10(4)", ["flume.mode=buffers", "flume.length_H=50"]),
]


def write_md(rows: list[dict], args: argparse.Namespace) -> str:
    lines = [
        "# Reproducing the paper's validation runs (u_g calibrated in spin-up)", "",
        f"{args.end_time:g} s simulated, profiles averaged over {args.spinup:g}-{args.end_time:g} s, "
        "u_g set by the controller (frozen 1 s before averaging). Paper: u_g = -0.025 m/s "
        "(u_g/u* = -0.798) and U_buf = 0.312 m/s for H50s2ks10, gauges within 0.08 %, MRE < 2 % "
        "in the main and near-surface zones, 8.8 h of CPU for 8 s at dp = 2 mm (31275 + 3753 "
        "particles, 50 H with buffers).", "",
        "| run | particles | steps | wall [s] | u_g [m/s] | u_g/u* | U sim / log law [m/s] | "
        "MRE inner | MRE main | MRE surface | gauges [mm] | max gauge error |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['run']} | {r['particles']} | {r['steps']} | {r['wall_s']:.0f} | {r['u_g']:+.4f} | "
            f"{r['u_g_over_u_star']:+.3f} | {r['U_sim']:.4f} / {r['U_log']:.4f} | "
            f"{r['mre_inner'] * 100:.1f} % | {r['mre_main'] * 100:.2f} % | "
            f"{r['mre_surface'] * 100:.2f} % | {r['gauges_mm']} | {r['gauge_max_error'] * 100:.2f} % |")
    (RESULTS / "reproduce_paper.md").write_text("\n".join(lines) + "\n")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="labels (prefix match) to run")
    ap.add_argument("--end-time", type=float, default=8.0)
    ap.add_argument("--spinup", type=float, default=6.0)
    ap.add_argument("--runs", type=Path, default=Path("runs/reproduce"))
    args = ap.parse_args()
    rows = []
    figs = RESULTS / "reproduce"
    figs.mkdir(parents=True, exist_ok=True)
    csv_path = RESULTS / "reproduce_paper.csv"
    for label, source, ov in RUNS:
        if args.only and not any(label.startswith(o) for o in args.only):
            continue
        case = case_mod.load(source, [*ov, f"run.end_time={args.end_time}",
                                      f"run.spinup={args.spinup}", "run.output_interval=4.0"])
        f = case["flow"]
        safe = "".join(c if c.isalnum() else "_" for c in label)
        cal, res = calibrate_controller(case, args.runs / safe, quiet=True)
        u_star = theory.friction_velocity(f["H"], f["s"])
        U_log = theory.depth_mean_velocity(f["H"], f["s"], f["ks"])
        row = {
            "run": label, "particles": res.particles, "steps": res.steps,
            "wall_s": round(res.wall_seconds, 1), "u_g": round(cal.value, 5),
            "u_g_over_u_star": round(cal.value / u_star, 3),
            "U_sim": round(res.depth_mean_u, 4), "U_log": round(U_log, 4),
            "mre_inner": round(res.errors["inner"], 4), "mre_main": round(res.errors["main"], 4),
            "mre_surface": round(res.errors["surface"], 4),
            "gauges_mm": " ".join(f"{d * 1e3:.2f}" for d in res.gauges_mean),
            "gauge_max_error": round(float(max(abs(d / f["H"] - 1) for d in res.gauges_mean)), 5),
            "running_mean_rsd": round(float(res.extra.get("running_mean_rsd", float("nan"))), 5),
        }
        rows.append(row)
        print(row, flush=True)
        for p in plot_run(res.path, figs):
            shutil.move(p, figs / f"{safe}-{p.name}")
        with open(csv_path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        write_md(rows, args)
    print(write_md(rows, args))


if __name__ == "__main__":
    main()
