"""A larger CFL number for the flume: stability and profile error from 0.2 to 0.4.

The time step is dt = CFL min(h / c_max, ...) (physics.md §9; numerics.cfl, default 0.2), so
the cost of a run falls as 1 / CFL. This runs H50s2ks10 in the periodic flume on the paper's
8 s protocol at the calibrated u_g of each dp (the same settings as sps_update.py, whose
runs at CFL 0.2 are reused) and reports, per CFL, whether the run stays stable (the run's own
density and time-step checks stop it otherwise) and its MRE by zone against the noise floor
of runs whose CFL differs by 1e-4 (benchmarks/results/sps_update.md). Writes
benchmarks/results/cfl_study.{md,csv}.

    python benchmarks/cfl_study.py [--runs DIR] [--dp 0.004 --cfl 0.2 0.25 0.3 0.35 0.4]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from sps_update import CFL, GHOST, RESULTS, run_row

from sphflume import case as case_mod
from sphflume.runner import RunFailed

#: dp [m] -> CFL numbers run.
STUDY = {0.004: [0.2, 0.25, 0.3, 0.35, 0.4], 0.002: [0.2, 0.3, 0.4]}
#: The paper's 50 H buffered flume at dp = 2 mm with the plug and the bed held 1 H, at the
#: u_g of the periodic row and the U_buf its gauge calibration found at CFL 0.2
#: (reproduce_paper.md), held fixed here.
BUFFERED = ["flume.mode=buffers", "flume.length_H=50", "flume.buffer_bed_hold_H=1",
            "flume.buffer_velocity=0.3111"]
BUFFERED_CFL = [0.4]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, default=Path("runs/sps_update"))
    ap.add_argument("--dp", type=float, nargs="+", default=None,
                    help="default: the study below (dp = 4 mm at 0.2-0.4, 2 mm at 0.2, 0.3, 0.4)")
    ap.add_argument("--cfl", type=float, nargs="+", default=None,
                    help="with --dp: the CFL numbers at each of them")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--buffered", action="store_true",
                    help="also the 50 H buffered flume at dp = 2 mm (BUFFERED_CFL)")
    ap.add_argument("--buffered-threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    if args.dp is None:
        study = STUDY
    else:
        study = {dp: args.cfl or [CFL] for dp in args.dp}
    rows = []
    for dp, cfls in study.items():
        if dp not in GHOST:
            ap.error(f"dp = {dp}: no calibrated u_g known (one of {sorted(GHOST)})")
        for cfl in cfls:
            case = case_mod.load(f"H50s2ks10({dp * 1000:g})", [
                f"flume.ghost_velocity={GHOST[dp]}", "turbulence.stress_update='lagged'",
                f"numerics.cfl={cfl:g}", f"run.threads={args.threads}"])
            # The CFL 0.2 run is sps_update.py's "dp4-lagged".
            name = f"dp{dp * 1000:g}-lagged" + ("" if cfl == 0.2 else f"-cfl{cfl:g}")
            rows.append(_row(case, args.runs / name, dp, cfl, "periodic 4 H"))
    if args.buffered:
        for cfl in BUFFERED_CFL:
            case = case_mod.load("H50s2ks10(2)", [
                f"flume.ghost_velocity={GHOST[0.002]}", "turbulence.stress_update='lagged'",
                f"numerics.cfl={cfl:g}", f"run.threads={args.buffered_threads}", *BUFFERED])
            rows.append(_row(case, args.runs / f"dp2-buffers-plug-hold1-cfl{cfl:g}", 0.002, cfl,
                             "buffers 50 H, plug, bed held 1 H"))
    args.out.mkdir(parents=True, exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(args.out / "cfl_study.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, restval="")
        w.writeheader()
        w.writerows(rows)
    (args.out / "cfl_study.md").write_text(_markdown(rows))


def _row(case: case_mod.Case, folder: Path, dp: float, cfl: float, flume: str) -> dict:
    row: dict = {"flume": flume, "dp_mm": dp * 1000, "cfl": cfl}
    try:
        row.update(run_row(case, folder), stable=True, stop="")
    except RunFailed as err:
        row.update(stable=False, stop=str(err).splitlines()[0])
    print(row, flush=True)
    return row


def _markdown(rows: list[dict]) -> str:
    out = ["# CFL number: stability, profile error and cost", "",
           "H50s2ks10, periodic 4 H flume, 8 s, averages over 6-8 s, u_g calibrated per dp, "
           "SPS stress lagged, one thread per run. The noise floor of a 2 s average is about "
           "+-0.3 points of MRE main and near-surface at dp = 4 mm (runs whose CFL differs by "
           "1e-4, `sps_update.md`). The cost is the step count (it falls as 1 / CFL); the wall "
           "times were taken beside other jobs on the 2-core machine and only say that. "
           "The buffered row holds U_buf at the 0.3111 m/s its gauge calibration found at CFL 0.2 "
           "(reproduce_paper.md: MRE main / near-surface 1.02 / 1.61 %, 97,319 steps); it runs "
           "on 2 threads. `python benchmarks/cfl_study.py [--buffered]`.", "",
           "| flume | dp [mm] | CFL | stable | MRE inner [%] | MRE main [%] | "
           "MRE near-surface [%] | depth mean [%] | max gauge error [%] | steps | wall [s] |",
           "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if not r["stable"]:
            out.append(f"| {r['flume']} | {r['dp_mm']:g} | {r['cfl']:g} | no: {r['stop']} "
                       "| | | | | | | |")
            continue
        out.append(f"| {r['flume']} | {r['dp_mm']:g} | {r['cfl']:g} | yes | "
                   f"{r['mre_inner_pct']:.1f} | "
                   f"{r['mre_main_pct']:.2f} | {r['mre_surface_pct']:.2f} | "
                   f"{r['depth_mean_error_pct']:+.2f} | {r['max_gauge_error_pct']:.3f} | "
                   f"{r['steps']} | {r['wall_seconds']:.0f} |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
