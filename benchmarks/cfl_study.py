"""A larger CFL number for the flume: stability and profile error from 0.2 to 0.4.

The time step is dt = CFL min(h / c_max, ...) (physics.md §9; numerics.cfl, default 0.2), so
the cost of a run falls as 1 / CFL. This runs H50s2ks10 in the periodic flume on the paper's
8 s protocol at the calibrated u_g of each dp (the same settings as sps_update.py, whose
runs at CFL 0.2 are reused) and reports, per CFL, whether the run stays stable (the run's own
density and time-step checks stop it otherwise) and its MRE by zone against the noise floor
of runs whose CFL differs by 1e-4 (benchmarks/results/sps_update.md). Writes
benchmarks/results/cfl_study.{md,csv}.

    python benchmarks/cfl_study.py [--runs DIR] [--dp 0.004] [--cfl 0.2 0.25 0.3 0.35 0.4]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from sps_update import GHOST, RESULTS, run_row

from sphflume import case as case_mod
from sphflume.runner import RunFailed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, default=Path("runs/sps_update"))
    ap.add_argument("--dp", type=float, nargs="+", default=[0.004])
    ap.add_argument("--cfl", type=float, nargs="+", default=[0.2, 0.25, 0.3, 0.35, 0.4])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    rows = []
    for dp in args.dp:
        if dp not in GHOST:
            ap.error(f"dp = {dp}: no calibrated u_g known (one of {sorted(GHOST)})")
        for cfl in args.cfl:
            case = case_mod.load(f"H50s2ks10({dp * 1000:g})", [
                f"flume.ghost_velocity={GHOST[dp]}", "turbulence.stress_update='lagged'",
                f"numerics.cfl={cfl:g}", f"run.threads={args.threads}"])
            # The CFL 0.2 run is sps_update.py's "dp4-lagged".
            name = f"dp{dp * 1000:g}-lagged" + ("" if cfl == 0.2 else f"-cfl{cfl:g}")
            row = {"dp_mm": dp * 1000, "cfl": cfl}
            try:
                row.update(run_row(case, args.runs / name), stable=True, stop="")
            except RunFailed as err:
                row.update(stable=False, stop=str(err).splitlines()[0])
            rows.append(row)
            print(row, flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(args.out / "cfl_study.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, restval="")
        w.writeheader()
        w.writerows(rows)
    (args.out / "cfl_study.md").write_text(_markdown(rows))


def _markdown(rows: list[dict]) -> str:
    out = ["# CFL number: stability, profile error and cost", "",
           "H50s2ks10, periodic 4 H flume, 8 s, averages over 6-8 s, u_g calibrated per dp, "
           "SPS stress lagged, one thread per run. The noise floor of a 2 s average is about "
           "+-0.3 points of MRE main and near-surface at dp = 4 mm (runs whose CFL differs by "
           "1e-4, `sps_update.md`). The cost is the step count (it falls as 1 / CFL); the wall "
           "times were taken beside other jobs on the 2-core machine and only say that. "
           "`python benchmarks/cfl_study.py`.", "",
           "| dp [mm] | CFL | stable | MRE inner [%] | MRE main [%] | MRE near-surface [%] | "
           "depth mean [%] | max gauge error [%] | steps | wall [s] |",
           "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if not r["stable"]:
            out.append(f"| {r['dp_mm']:g} | {r['cfl']:g} | no: {r['stop']} | | | | | | | |")
            continue
        out.append(f"| {r['dp_mm']:g} | {r['cfl']:g} | yes | {r['mre_inner_pct']:.1f} | "
                   f"{r['mre_main_pct']:.2f} | {r['mre_surface_pct']:.2f} | "
                   f"{r['depth_mean_error_pct']:+.2f} | {r['max_gauge_error_pct']:.3f} | "
                   f"{r['steps']} | {r['wall_seconds']:.0f} |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
