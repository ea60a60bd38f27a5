"""Evidence for the wall function's bed (flume.bed = "wall_function"): H50s2ks10 at dp = 4, 3
and 2 mm in the periodic 4 H flume on the paper's protocol (log-law start, 8 s, averaged over
6-8 s, one thread), with no calibration, against the ghost-velocity bed at its calibrated u_g.

Rows per dp:
* ``ghost, calibrated``: the paper's bed at the u_g the over-runs calibration found for this
  dp (README, Reproducing the paper: -0.0201, +0.006, +0.032 m/s);
* ``wall function``: ghost form, band 0.2-0.8 H, no offset, the SPS stress form
  (turbulence.sps_form = "stress", the default before "auto");
* ``wall function, near-bed band``: the band one dp wide around 0.2 H instead;
* ``wall function, force form``: the stress as a force, the bed's shear terms off;
* ``wall function, eddy-Laplacian SPS``: the ``wall function`` row with the SPS momentum
  term in the laminar operator's compact form (turbulence.sps_form = "eddy_laplacian", viscosity.hpp):
  the wall function's defaults now (sps_form = "auto").

Writes benchmarks/results/wall_function.{md,csv}; runs are kept under runs/wall_function/ and
reused when complete (the same case).

    python benchmarks/wall_function_evidence.py [--dp 4 3 2] [--runs runs/wall_function]
        [--only LABEL ...]

With --only, the other rows are taken from the committed wall_function.csv (their runs need
not be on this machine).
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import h5py
import numpy as np

from sphflume import case as case_mod
from sphflume import theory
from sphflume.flume_calibration import run_or_reuse

HERE = Path(__file__).parent
RESULTS = HERE / "results"
CALIBRATED_UG = {4: -0.0201, 3: 0.006, 2: 0.032}  # m/s, README "Reproducing the paper"
# numerics.cfl: the committed results were measured at CFL 0.2, the flume's default until cfl_grid.md
COMMON = ["run.threads=1", "output.frames=false", "numerics.cfl=0.2"]


def variants(dp: int) -> list[tuple[str, list[str]]]:
    band = f"{dp * 1e-3 / 0.05:.4g}"  # one dp, in H
    wf = "flume.bed=wall_function"
    stress = "turbulence.sps_form=stress"
    return [
        ("ghost, calibrated", [f"flume.ghost_velocity={CALIBRATED_UG[dp]}"]),
        ("wall function", [wf, stress]),
        ("wall function, near-bed band", [wf, stress, "flume.wall_function_height=0.2",
                                          f"flume.wall_function_band={band}"]),
        ("wall function, force form", [wf, stress, "flume.wall_function_form=force"]),
        ("wall function, eddy-Laplacian SPS", [wf, "turbulence.sps_form=eddy_laplacian"]),
    ]


def measure(path: Path) -> dict[str, float]:
    H, s = 0.05, 0.002
    u_star = theory.friction_velocity(H, s)
    with h5py.File(path, "r") as f:
        r = f["results"].attrs
        prof = f["profiles"]
        u, ut = prof["u"][()], prof["u_theory"][()]
        return {
            "mre_inner": float(r["mre_inner"]), "mre_main": float(r["mre_main"]),
            "mre_surface": float(r["mre_surface"]),
            "depth_mean_error": float(r["depth_mean_u"] / r["depth_mean_u_theory"] - 1),
            "u_tau_over_u_star": float(r.get("bed_friction_velocity", math.nan)) / u_star,
            "u_g_end": float(r["ghost_velocity"]),
            "first_row": float(u[0] / ut[0]), "top_row": float(u[-2] / ut[-2] - 1),
            "max_gauge_error": float(np.max(np.abs(r["gauge_depth"] / H - 1))),
            "wall_seconds": float(r["wall_seconds"]),
        }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dp", nargs="+", type=int, default=[4, 3, 2])
    ap.add_argument("--runs", default="runs/wall_function")
    ap.add_argument("--only", nargs="+", default=None, metavar="LABEL",
                    help="run only these rows; keep the others from the committed CSV")
    args = ap.parse_args()
    committed: dict[tuple[str, str], dict] = {}
    if args.only and (RESULTS / "wall_function.csv").exists():
        with open(RESULTS / "wall_function.csv", newline="") as f:
            for r in csv.DictReader(f):
                committed[(r["case"], r["bed"])] = {
                    k: (v if k in ("case", "bed") else float(v)) for k, v in r.items()}
    rows = []
    # With --only, every dp of the committed table keeps its rows, run or not.
    kept = {int(c[len("H50s2ks10("):-1]) for c, _ in committed}
    for dp in sorted(set(args.dp) | kept, reverse=True):
        for label, sets in variants(dp):
            name = f"H50s2ks10({dp})"
            if dp not in args.dp or (args.only and label not in args.only):
                if (name, label) in committed:
                    rows.append(committed[(name, label)])
                continue
            case = case_mod.load(name, [*COMMON, *sets])
            folder = Path(args.runs) / f"{name}-{label.replace(', ', '-').replace(' ', '_')}"
            res = run_or_reuse(case, folder, overwrite=True)
            assert res.path is not None
            rows.append({"case": name, "bed": label, **measure(res.path)})
            print(f"{name} {label}: main {rows[-1]['mre_main']:.2%}, "
                  f"near-surface {rows[-1]['mre_surface']:.2%}", flush=True)
    RESULTS.mkdir(exist_ok=True)
    with open(RESULTS / "wall_function.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [
        "# The wall function's bed on H50s2ks10 (periodic 4 H, 8 s, averaged over 6-8 s)",
        "",
        "Written by `python benchmarks/wall_function_evidence.py`. MRE against the log law by",
        "zone; depth mean against the log law's; u_tau/u*: the wall function's mean over its",
        "nodes and the averaging window (1 in steady uniform flow); u_g: the bed's mean at the",
        "end; first row: u/u_log of the lowest bin (y = dy/2); top: the bin below the surface.",
        "Wall times were taken while other runs shared the two cores: they are not comparable",
        "between rows (the step cost is in bench_step.md).",
        "",
        "| case | bed | MRE inner | MRE main | MRE near-surface | depth mean | u_tau/u* "
        "| u_g end [m/s] | first row | top | max gauge error | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['bed']} | {r['mre_inner']:.1%} | {r['mre_main']:.2%} | "
            f"{r['mre_surface']:.2%} | {r['depth_mean_error']:+.2%} | "
            + ("-" if math.isnan(r["u_tau_over_u_star"]) else f"{r['u_tau_over_u_star']:.3f}")
            + f" | {r['u_g_end']:+.4f} | {r['first_row']:.2f} | {r['top_row']:+.1%} | "
            f"{r['max_gauge_error']:.2%} | {r['wall_seconds']:.0f} |")
    (RESULTS / "wall_function.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {RESULTS / 'wall_function.md'}")


if __name__ == "__main__":
    main()
