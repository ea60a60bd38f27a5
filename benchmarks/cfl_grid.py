"""CFL 0.4 over the calibrated case grid: is the larger time step as accurate on every condition?

benchmarks/cfl_study.py measured CFL 0.2-0.4 on the validation case only. This runs every
finished condition of the calibrated grid (benchmarks/results/case_grid.csv: the paper's 24
subcritical conditions at dp = 4 mm, periodic 4 H, 8 s, averaged over 6-8 s) once at each
CFL number given, at the calibrated u_g of its row, and compares the MRE by zone and the
depth-mean error with the calibrated run (CFL 0.2). A second CFL number a hair away
(default 0.4001) is the noise floor: two runs that differ only by the chaotic growth of a
1e-4 change of the step, so a difference between CFL 0.2 and 0.4 smaller than the spread
between 0.4 and 0.4001 is not a measured effect. Writes benchmarks/results/cfl_grid.{md,csv};
the runs go to ``--runs`` and are reused.

    python benchmarks/cfl_grid.py [--cfl 0.4 0.4001] [--jobs 2] [--runs DIR]

Each run takes one thread; ``--jobs`` runs that many at once (one per core).
"""

from __future__ import annotations

import argparse
import csv
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from sphflume import case as case_mod
from sphflume import sweep, theory
from sphflume.flume_calibration import run_or_reuse

HERE = Path(__file__).parent
RESULTS = HERE / "results"
ZONES = [("mre_inner", "inner"), ("mre_main", "main"), ("mre_surface", "surface")]


def _run(name: str, u_g: float, cfl: float, folder: str) -> dict[str, Any]:
    case = case_mod.load(name, [f"flume.ghost_velocity={u_g!r}", f"numerics.cfl={cfl!r}",
                                "run.threads=1", "output.frames=false"])
    try:
        res = run_or_reuse(case, Path(folder), quiet=True)
    except Exception as exc:  # a failed run is a result of this study, not its end
        return {"status": "failed", "error": str(exc).splitlines()[0][:200]}
    f = case.flow
    u_log = theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu)
    return {"status": "done", "error": "",
            "mre_inner": res.errors["inner"], "mre_main": res.errors["main"],
            "mre_surface": res.errors["surface"],
            "depth_mean_error": res.depth_mean_u / u_log - 1,
            "steps": res.steps, "wall_seconds": res.wall_seconds}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", default=str(RESULTS / "case_grid.csv"))
    ap.add_argument("--cfl", type=float, nargs="+", default=[0.4, 0.4001])
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (one thread each)")
    ap.add_argument("--runs", default="runs/cfl_grid")
    ap.add_argument("--cases", nargs="*", default=None, help="default: every finished row")
    args = ap.parse_args()
    rows = [r for r in sweep.read_table(args.table) if r["status"] == "done"]
    if args.cases:
        rows = [r for r in rows if r["name"].split("-")[0] in args.cases]
    # the costliest first, so that two workers finish together
    rows.sort(key=lambda r: -float(r["wall_seconds"]) / float(r["runs"] or 1))
    jobs = [(r, cfl) for cfl in args.cfl for r in rows]
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [pool.submit(_run, r["name"].split("-")[0], float(r["u_g"]), cfl,
                               str(Path(args.runs) / f"cfl{cfl:g}" / r["name"].split("-")[0]))
                   for r, cfl in jobs]
        results = [f.result() for f in futures]
    out: list[dict[str, Any]] = []
    for (r, cfl), res in zip(jobs, results):
        row: dict[str, Any] = {"case": r["name"].split("-")[0], "regime": r["regime"],
                               "u_g": float(r["u_g"]), "cfl": cfl, **res}
        for key, _z in ZONES:
            row[f"{key}_cfl0.2"] = float(r[key])
        row["depth_mean_error_cfl0.2"] = float(r["depth_mean_error"])
        row["steps_cfl0.2"] = int(r["steps"])
        out.append(row)
    RESULTS.mkdir(exist_ok=True)
    keys: list[str] = []
    for row in out:
        keys += [k for k in row if k not in keys]
    with open(RESULTS / "cfl_grid.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(out)
    print(markdown(out, args.cfl, Path(args.table).name))
    (RESULTS / "cfl_grid.md").write_text(markdown(out, args.cfl, Path(args.table).name))


def markdown(out: list[dict[str, Any]], cfls: list[float], table: str) -> str:
    by = {(r["case"], r["cfl"]): r for r in out}
    cases = list(dict.fromkeys(r["case"] for r in out))
    lines = [
        "# CFL 0.4 over the calibrated case grid",
        "",
        f"Every finished condition of `{table}` (periodic 4 H, dp = 4 mm, 8 s, averaged over "
        "6-8 s, one thread) run again at its calibrated u_g with `numerics.cfl` = "
        + ", ".join(f"{c:g}" for c in cfls) + " and the default SPS stress update (lagged; the "
        "grid's runs at CFL 0.2 used the current one). MRE [%] by zone, depth-mean velocity "
        "against the log law's [%]. `python benchmarks/cfl_grid.py --jobs 2`.",
        "",
        "| case | regime | CFL 0.2 inner / main / surface / depth mean | "
        + " | ".join(f"CFL {c:g}" for c in cfls) + " |",
        "|---|---|---|" + "---|" * len(cfls),
    ]

    def cell(r: dict[str, Any], sfx: str = "") -> str:
        if r.get("status", "done") != "done" and not sfx:
            return f"failed: {r['error']}"
        vals = [r[f"{k}{sfx}"] * 100 for k, _ in ZONES] + [r[f"depth_mean_error{sfx}"] * 100]
        return " / ".join(f"{v:.2f}" for v in vals[:3]) + f" / {vals[3]:+.2f}"

    for c in cases:
        first = by[(c, cfls[0])]
        lines.append(f"| {c} | {first['regime']} | {cell(first, '_cfl0.2')} | "
                     + " | ".join(cell(by[(c, x)]) for x in cfls) + " |")
    lines += ["", "Medians over the conditions that ran (percentage points):", "",
              "| measure | CFL 0.2 | " + " | ".join(f"CFL {c:g}" for c in cfls)
              + " | median abs(0.4 - 0.2) | median abs(0.4 - 0.4001), the noise |",
              "|---|---|" + "---|" * len(cfls) + "---|---|"]
    done = [c for c in cases if all(by[(c, x)]["status"] == "done" for x in cfls)]
    measures = [(k, z) for k, z in ZONES] + [("depth_mean_error", "depth mean")]
    for key, label in measures:
        ref = [by[(c, cfls[0])][f"{key}_cfl0.2"] * 100 for c in done]
        per = [[by[(c, x)][key] * 100 for c in done] for x in cfls]
        d02 = [abs(a - b) for a, b in zip(per[0], ref)]
        noise = ([abs(a - b) for a, b in zip(per[0], per[1])] if len(cfls) > 1 else [])
        lines.append(f"| {label} | {statistics.median(ref):.2f} | "
                     + " | ".join(f"{statistics.median(p):.2f}" for p in per)
                     + f" | {statistics.median(d02):.2f} | "
                     + (f"{statistics.median(noise):.2f}" if noise else "-") + " |")
    n_fail = sum(r["status"] != "done" for r in out)
    steps = [by[(c, cfls[0])]["steps"] / by[(c, cfls[0])]["steps_cfl0.2"] for c in done]
    lines += ["", f"Runs: {len(out)}, failed: {n_fail}. Steps at CFL {cfls[0]:g} against 0.2: "
              f"median {statistics.median(steps):.3f}." if steps else ""]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
