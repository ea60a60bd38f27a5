"""Evidence for the fitted ghost-velocity formula: for a condition held out of the fit, one
run at the formula's u_g against the calibrated run of the same case.

For each case given, the formula is refitted (as ``sphflume fit-ghost-velocity``) on the
table's rows of the other hydraulic conditions (every dp of the held-out condition is left
out), its u_g for the case is run once at the case's protocol (periodic 4 H flume, 8 s,
averaged over 6-8 s, one thread), and the MRE by zone is compared with the calibrated row
of the table. The criterion (issue: the formula's single run within 1 percentage point of
the calibrated run in the main and near-surface zones) is checked per case. The paper's
printed formulas (eqs. 17-19) are evaluated on the same cases. Writes
benchmarks/results/ghost_formula_evidence.{md,csv}; runs are kept under
runs/ghost_formula_evidence/ and reused.

    python benchmarks/ghost_formula_evidence.py [--table benchmarks/results/case_grid_seed.csv]
        [--cases "H50s2ks10(4)" "H50s1ks005(4)" ...]
"""

from __future__ import annotations

import argparse
import csv
import math
import warnings
from pathlib import Path

from sphflume import case as case_mod
from sphflume import ghost_formula, sweep, theory
from sphflume.flume_calibration import run_or_reuse

HERE = Path(__file__).parent
RESULTS = HERE / "results"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", default=str(RESULTS / "case_grid_seed.csv"))
    ap.add_argument("--cases", nargs="+", default=["H50s2ks10(4)", "H50s1ks005(4)",
                                                   "H80s1ks10(4)"])
    ap.add_argument("--runs", default="runs/ghost_formula_evidence")
    args = ap.parse_args()
    rows = [r for r in sweep.read_table(args.table) if r["status"] == "done"]
    out = []
    for name in args.cases:
        p = case_mod.parse_name(name)
        cal = next(r for r in rows if r["name"].split("-")[0] == name)
        cond = (p["H"], p["s"], p["ks"])
        train = [r for r in rows if (r["H"], r["s"], r["ks"]) != cond]
        data = ghost_formula.fit_table(train, source=f"{Path(args.table).name} without {name}")
        path = Path(args.runs) / f"formula-without-{name}.json"
        ghost_formula.write_data(data, path)
        e = ghost_formula.explain(p["H"], p["s"], p["ks"], p["dp"], path=path)
        case = case_mod.load(name, [f"flume.ghost_velocity={e['u_g']!r}", "run.threads=1",
                                    "output.frames=false"])
        res = run_or_reuse(case, Path(args.runs) / name, quiet=False)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", theory.UnverifiedFormulaWarning)
            paper = theory.epr_ghost_velocity(p["H"], p["s"], p["ks"], p["dp"])
        d_main = res.errors["main"] - cal["mre_main"]
        d_surf = res.errors["surface"] - cal["mre_surface"]
        out.append({
            "case": name, "regime": cal["regime"], "fit": e["fit"], "train_cases": len(train),
            "formula": e["formula"], "u_g_formula": e["u_g"],
            "expected_error": e["expected_error"], "u_g_calibrated": cal["u_g"],
            "u_g_paper_eqs": paper, "mre_main_formula": res.errors["main"],
            "mre_surface_formula": res.errors["surface"], "mre_main_calibrated": cal["mre_main"],
            "mre_surface_calibrated": cal["mre_surface"],
            "within_1_point": abs(d_main) <= 0.01 and abs(d_surf) <= 0.01,
            "outside_fitted_inputs": " ".join(e["outside"]),
            "wall_seconds": res.wall_seconds,
        })
    RESULTS.mkdir(exist_ok=True)
    with open(RESULTS / "ghost_formula_evidence.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(out[0]))
        w.writeheader()
        w.writerows(out)
    lines = [
        "| held-out case | regime (fit used, training cases) | u_g formula [m/s] (expected error) "
        "| u_g calibrated | u_g paper eqs. 17-19 | MRE main formula / calibrated | MRE surface "
        "formula / calibrated | within 1 point | inputs outside the fitted range |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in out:
        lines.append(
            f"| {r['case']} | {r['regime']} ({r['fit']}, {r['train_cases']}) | "
            f"{r['u_g_formula']:+.4f} (+-{r['expected_error']:.4f}) | {r['u_g_calibrated']:+.4f} | "
            f"{r['u_g_paper_eqs']:+.3g} | {r['mre_main_formula'] * 100:.2f} / "
            f"{r['mre_main_calibrated'] * 100:.2f} % | {r['mre_surface_formula'] * 100:.2f} / "
            f"{r['mre_surface_calibrated'] * 100:.2f} % | {'yes' if r['within_1_point'] else 'no'} | "
            f"{r['outside_fitted_inputs'] or '-'} |")
    text = "\n".join(lines) + "\n"
    (RESULTS / "ghost_formula_evidence.md").write_text(
        "# Held-out conditions: one run at the formula's u_g against the calibrated run\n\n"
        f"Table: {args.table}; periodic 4 H, 8 s, averaged over 6-8 s, one thread.\n\n" + text)
    print(text)
    for r in out:
        if not math.isfinite(r["u_g_formula"]):
            print(f"{r['case']}: no estimate")


if __name__ == "__main__":
    main()
