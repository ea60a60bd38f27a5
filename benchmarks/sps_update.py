"""The SPS stress from the current strain rate against the lagged one (turbulence.stress_update).

The lagged stress drops one pair pass per force evaluation (README, step cost): each force
pass sums the velocity gradient and hands the next evaluation its tau, half a time step old
when used. This runs H50s2ks10 in the periodic flume on the paper's 8 s protocol with both
updates at the calibrated u_g of each dp, and repeats each with the CFL number moved by
1e-4 to 3e-4: the flow is chaotic, so that spread is the noise floor a difference between
the updates has to be read against. Runs are resumable (a finished run is read back).
Writes benchmarks/results/sps_update.{md,csv}.

    python benchmarks/sps_update.py [--runs DIR] [--dp 0.004 0.002] [--perturbations 3]
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

from sphflume import case as case_mod
from sphflume import theory
from sphflume.case import Case
from sphflume.flume_calibration import run_or_reuse

RESULTS = Path(__file__).parent / "results"
# The calibrated u_g of H50s2ks10 in the periodic flume (README, reproduction).
GHOST = {0.004: -0.020, 0.003: 0.006, 0.002: 0.032}
CFL = 0.2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, default=Path("runs/sps_update"))
    ap.add_argument("--dp", type=float, nargs="+", default=[0.004, 0.002])
    ap.add_argument("--perturbations", type=int, nargs="+", default=[3, 1],
                    help="CFL perturbations per dp (one number, or one per dp)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    perts = args.perturbations * len(args.dp) if len(args.perturbations) == 1 else args.perturbations
    if len(perts) != len(args.dp):
        ap.error("--perturbations takes one number or one per --dp")
    rows = []
    for dp, npert in zip(args.dp, perts):
        if dp not in GHOST:
            ap.error(f"dp = {dp}: no calibrated u_g known (one of {sorted(GHOST)})")
        for mode in ("current", "lagged"):
            for k in range(npert + 1):
                cfl = round(CFL + 1e-4 * k, 4)
                case = case_mod.load(f"H50s2ks10({dp * 1000:g})", [
                    f"flume.ghost_velocity={GHOST[dp]}", f"turbulence.stress_update='{mode}'",
                    f"numerics.cfl={cfl}", f"run.threads={args.threads}"])
                name = f"dp{dp * 1000:g}-{mode}" + (f"-{cfl}" if k else "")
                rows.append({"dp_mm": dp * 1000, "stress_update": mode, "cfl": cfl,
                             **run_row(case, args.runs / name)})
                print(f"{name:24s} MRE main {rows[-1]['mre_main_pct']:.2f} % "
                      f"surface {rows[-1]['mre_surface_pct']:.2f} %", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "sps_update.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (args.out / "sps_update.md").write_text(_markdown(rows))


def run_row(case: Case, folder: Path) -> dict:
    """Run (or read back) one case; its profile errors [%], steps and wall time."""
    res = run_or_reuse(case, folder)
    f = case.flow
    u_log = theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu)
    return {"mre_inner_pct": 100 * res.errors["inner"], "mre_main_pct": 100 * res.errors["main"],
            "mre_surface_pct": 100 * res.errors["surface"],
            "depth_mean_error_pct": 100 * (res.depth_mean_u / u_log - 1),
            "max_gauge_error_pct": 100 * float(max(abs(d / f.H - 1) for d in res.gauges_mean)),
            "steps": res.steps, "wall_seconds": res.wall_seconds}


def _markdown(rows: list[dict]) -> str:
    keys = [("mre_inner_pct", "MRE inner"), ("mre_main_pct", "MRE main"),
            ("mre_surface_pct", "MRE near-surface"), ("depth_mean_error_pct", "depth mean")]
    out = ["# SPS stress: current against lagged (turbulence.stress_update)", "",
           "H50s2ks10, periodic 4 H flume, 8 s, averages over 6-8 s, u_g calibrated per dp "
           "(-0.020 m/s at dp = 4 mm, +0.032 at 2 mm). Each setting also runs with the CFL "
           "number moved by 1e-4 per run: the spread of those runs is the noise floor of a "
           "2 s average in this chaotic flow. One thread per run, two runs at a time on the 2-core "
           "machine (wall: the whole run, probes and output included). "
           "`python benchmarks/sps_update.py`.", "",
           "## Every run", "",
           "| dp [mm] | stress update | CFL | " + " | ".join(f"{t} [%]" for _, t in keys)
           + " | steps | wall [s] |",
           "|---:|---|---:|" + "---:|" * len(keys) + "---:|---:|"]
    for r in rows:
        out.append(f"| {r['dp_mm']:g} | {r['stress_update']} | {r['cfl']:.4f} | "
                   + " | ".join(f"{r[k]:+.2f}" if k == "depth_mean_error_pct" else f"{r[k]:.2f}"
                                for k, _ in keys) + f" | {r['steps']} | {r['wall_seconds']:.0f} |")
    out += ["", "## Means over the perturbed runs (min - max)", "",
            "| dp [mm] | stress update | runs | " + " | ".join(f"{t} [%]" for _, t in keys) + " |",
            "|---:|---|---:|" + "---|" * len(keys)]
    for dp in sorted({r["dp_mm"] for r in rows}, reverse=True):
        for mode in ("current", "lagged"):
            g = [r for r in rows if r["dp_mm"] == dp and r["stress_update"] == mode]
            cells = []
            for k, _ in keys:
                v = [r[k] for r in g]
                cells.append(f"{statistics.fmean(v):.2f} ({min(v):.2f} - {max(v):.2f})")
            out.append(f"| {dp:g} | {mode} | {len(g)} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
