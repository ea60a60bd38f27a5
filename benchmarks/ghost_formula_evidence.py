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
runs/ghost_formula_evidence/ and reused: a held-out formula file and its run folder are
named by the condition and a digest of the rows it was fitted on, so that a run after the
tables change fits and runs afresh instead of reusing a formula of the old table.

    python benchmarks/ghost_formula_evidence.py [--table TABLE.csv [TABLE.csv ...]]
        [--cases "H50s2ks10(4)" "H50s1ks005(4)" ...] [--jobs 2] [--cfl 0.4]
        [--set KEY=VALUE ...] [--reference TABLE.csv] [--calibrated TABLE.csv] [--name NAME]

Several tables are merged (a case in two keeps the row of the first). The runs take one
thread each; ``--jobs`` runs that many at once (one per core), each task the held-out fit
and its run. ``--set`` adds case overrides to the formula's runs (for the eddy form's
formula: ``turbulence.sps_form=eddy_laplacian``). The criterion compares with the row of
the fitted table (the calibrated run, or for a table of wall-function runs, that run);
``--reference`` names another table for it, and ``--calibrated`` adds the rows of a
calibrated table as further columns. ``--name`` is the stem of the result files (default
ghost_formula_evidence).

    python benchmarks/ghost_formula_evidence.py --record python/sphflume/data/ghost_velocity_formula.json \
        [--table ...]

runs nothing: it writes the held-out RMS of u_g/u* (formula against calibration) of the
committed ghost_formula_evidence.csv, per regime and over all, into the formula file, whose
expected error (``ghost_formula.explain``) is then the larger of it and the LOCO RMS.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from sphflume import case as case_mod
from sphflume import ghost_formula, sweep, theory
from sphflume.flume_calibration import run_or_reuse

HERE = Path(__file__).parent
RESULTS = HERE / "results"


def merged_rows(tables: list[str]) -> list[dict[str, Any]]:
    """The finished rows of the tables, each case once (sweep.read_tables)."""
    return [r for r in sweep.read_tables(tables) if r["status"] == "done"]


def record(path: str, rows: list[dict[str, Any]], name: str = "ghost_formula_evidence") -> None:
    """The held-out RMS of u_g/u* of results/NAME.csv (several stems: comma-separated), per
    regime and over all, into the formula file at ``path`` (``held_out`` beside each fit's
    ``chosen``)."""
    u_star = {r["name"].split("-")[0]: r["u_star"] for r in rows}
    ev = []
    for stem in name.split(","):
        with open(RESULTS / f"{stem}.csv", newline="") as f:
            ev += list(csv.DictReader(f))
    dev: dict[str, list[float]] = {}
    for r in ev:
        d = (float(r["u_g_formula"]) - float(r["u_g_calibrated"])) / u_star[r["case"]]
        dev.setdefault(r["regime"], []).append(d)
        dev.setdefault("all", []).append(d)
    data = ghost_formula.load_data(path)
    fits = {**data["regimes"], "all": data["all"]}
    for reg, ds in dev.items():
        if reg in fits:
            fits[reg]["held_out"] = {
                "rmse": math.sqrt(sum(d * d for d in ds) / len(ds)), "n": len(ds),
                "source": " + ".join(f"benchmarks/results/{s}.csv" for s in name.split(","))}
            print(f"{reg}: held-out RMS of u_g/u* {fits[reg]['held_out']['rmse']:.3f} "
                  f"({len(ds)} held-out cases); LOCO {fits[reg]['chosen']['loco_rmse']:.3f}")
    ghost_formula.write_data(data, path)


def _held_out(name: str, train: list[dict[str, Any]], source: str, formula_path: str,
              folder: str, cfl: float, extra: list[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """One task: the search rerun on ``train`` (the table without the held-out condition),
    its estimate for ``name``, and one run at it. A formula file already written is reused
    (the row's train_cases are that file's)."""
    p = case_mod.parse_name(name)
    if not Path(formula_path).is_file():
        ghost_formula.write_data(ghost_formula.fit_table(train, source=source), formula_path)
    e = ghost_formula.explain(p["H"], p["s"], p["ks"], p["dp"], path=formula_path)
    e["train_cases"] = ghost_formula.load_data(formula_path)["source"]["rows"]
    case = case_mod.load(name, [f"flume.ghost_velocity={e['u_g']!r}", "run.threads=1",
                                "output.frames=false", f"numerics.cfl={cfl!r}", *extra])
    res = run_or_reuse(case, Path(folder), quiet=True)
    return e, {"main": res.errors["main"], "surface": res.errors["surface"],
               "inner": res.errors["inner"], "wall_seconds": res.wall_seconds}


def _digest(train: list[dict[str, Any]]) -> str:
    """A short digest of the rows a held-out formula is fitted on (their order kept)."""
    text = json.dumps(train, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:10]


def _typed(r: dict[str, str]) -> dict[str, Any]:
    """A stored row with its numbers and flags as numbers and flags (rows written before the
    cfl column ran at 0.2)."""
    out: dict[str, Any] = dict(r)
    for k in ("train_cases",):
        out[k] = int(r[k])
    for k in ("u_g_formula", "expected_error", "u_g_calibrated", "u_g_paper_eqs",
              "mre_main_formula", "mre_surface_formula", "mre_main_calibrated",
              "mre_surface_calibrated", "wall_seconds"):
        out[k] = float(r[k])
    for k in ("u_g_calibrated_table", "mre_main_calibrated_table", "mre_surface_calibrated_table"):
        if k in r:
            out[k] = float(r[k])
    out["within_1_point"] = r["within_1_point"] == "True"
    out["cfl"] = float(r.get("cfl") or 0.2)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", nargs="+", default=[str(RESULTS / "case_grid_seed.csv")])
    ap.add_argument("--cases", nargs="+", default=["H50s2ks10(4)", "H50s1ks005(4)",
                                                   "H80s1ks10(4)"])
    ap.add_argument("--runs", default="runs/ghost_formula_evidence")
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (one thread each)")
    # The first 12 committed cases ran at 0.2 (the flume's default then); the calibrated
    # grid gives the same MRE at 0.4 within the noise (benchmarks/results/cfl_grid.md).
    ap.add_argument("--cfl", type=float, default=0.2, help="CFL number of the formula's runs")
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="KEY=VALUE", help="case override of the formula's runs (repeatable)")
    ap.add_argument("--reference", metavar="TABLE.csv",
                    help="the rows the criterion compares with (default: the fitted table's)")
    ap.add_argument("--calibrated", metavar="TABLE.csv",
                    help="a calibrated table whose MRE and u_g are added as columns")
    ap.add_argument("--name", default="ghost_formula_evidence",
                    help="stem of the result files under benchmarks/results/ (with --record, "
                         "several comma-separated)")
    ap.add_argument("--record", metavar="FORMULA.json",
                    help="write the held-out errors of the committed evidence into this formula "
                         "file and exit")
    args = ap.parse_args()
    rows = merged_rows(args.table)
    if args.record:
        record(args.record, rows, args.name)
        return
    table_names = " + ".join(Path(t).name for t in args.table)
    ref_rows = merged_rows([args.reference]) if args.reference else rows
    ref_name = Path(args.reference).name if args.reference else table_names
    cal_rows = merged_rows([args.calibrated]) if args.calibrated else []
    # The runs of different overrides are different cases: each set gets its own folders.
    tag = "".join(f"-{o.split('=')[0].split('.')[-1]}={o.split('=', 1)[1].strip(chr(39))}"
                  for o in args.overrides)
    prepared = []
    for name in args.cases:
        p = case_mod.parse_name(name)
        cal = next((r for r in ref_rows if r["name"].split("-")[0] == name), None)
        if cal is None:
            raise SystemExit(f"{name}: no finished row in {ref_name}")
        cond = (p["H"], p["s"], p["ks"])
        train = [r for r in rows if (r["H"], r["s"], r["ks"]) != cond]
        digest = _digest(train)
        path = Path(args.runs) / f"formula-without-{name}{tag}-{digest}.json"
        prepared.append((name, p, cal, train, path, digest))
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [pool.submit(_held_out, name, train, f"{table_names} without {name}",
                               str(path),
                               str(Path(args.runs) / f"{name}-cfl{args.cfl:g}{tag}-{digest}"),
                               args.cfl, args.overrides)
                   for name, _p, _c, train, path, digest in prepared]
        results = [f.result() for f in futures]
    out = []
    for (name, p, cal, _train, _path, _key), (e, res) in zip(prepared, results):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", theory.UnverifiedFormulaWarning)
            paper = theory.epr_ghost_velocity(p["H"], p["s"], p["ks"], p["dp"])
        d_main = res["main"] - cal["mre_main"]
        d_surf = res["surface"] - cal["mre_surface"]
        out.append({
            "case": name, "regime": cal["regime"], "fit": e["fit"], "train_cases": e["train_cases"],
            "formula": e["formula"], "u_g_formula": e["u_g"],
            "expected_error": e["expected_error"], "u_g_calibrated": cal["u_g"],
            "u_g_paper_eqs": paper, "mre_main_formula": res["main"],
            "mre_surface_formula": res["surface"], "mre_main_calibrated": cal["mre_main"],
            "mre_surface_calibrated": cal["mre_surface"],
            "within_1_point": abs(d_main) <= 0.01 and abs(d_surf) <= 0.01,
            "outside_fitted_inputs": " ".join(e["outside"]),
            "wall_seconds": res["wall_seconds"], "cfl": args.cfl,
        })
        if args.calibrated:
            c = next((r for r in cal_rows if r["name"].split("-")[0] == name), None)
            out[-1].update({
                "u_g_calibrated_table": c["u_g"] if c else math.nan,
                "mre_main_calibrated_table": c["mre_main"] if c else math.nan,
                "mre_surface_calibrated_table": c["mre_surface"] if c else math.nan})
    RESULTS.mkdir(exist_ok=True)
    # The committed rows of the cases not run now stay (a case run again replaces its row).
    path = RESULTS / f"{args.name}.csv"
    kept: list[dict[str, Any]] = []
    if path.is_file():
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                if r["case"] not in {o["case"] for o in out}:
                    kept.append(_typed(r))
    out = kept + out
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(out[-1]))
        w.writeheader()
        w.writerows(out)
    both = "mre_main_calibrated_table" in out[-1]
    ref_word = "reference" if args.reference or both else "calibrated"
    lines = [
        "| held-out case | regime (fit used, training cases) | u_g formula [m/s] (expected error) "
        f"| u_g {ref_word} | u_g paper eqs. 17-19 | MRE main formula / {ref_word} | MRE surface "
        f"formula / {ref_word} | within 1 point |"
        + (" u_g calibrated | MRE main / surface calibrated |" if both else "")
        + " inputs outside the fitted range | CFL |",
        "|---|---|---|---|---|---|---|---|" + ("---|---|" if both else "") + "---|---|",
    ]
    for r in out:
        extra = ""
        if both:
            extra = (f" {r['u_g_calibrated_table']:+.4f} | "
                     f"{r['mre_main_calibrated_table'] * 100:.2f} / "
                     f"{r['mre_surface_calibrated_table'] * 100:.2f} % |")
        lines.append(
            f"| {r['case']} | {r['regime']} ({r['fit']}, {r['train_cases']}) | "
            f"{r['u_g_formula']:+.4f} (+-{r['expected_error']:.4f}) | {r['u_g_calibrated']:+.4f} | "
            f"{r['u_g_paper_eqs']:+.3g} | {r['mre_main_formula'] * 100:.2f} / "
            f"{r['mre_main_calibrated'] * 100:.2f} % | {r['mre_surface_formula'] * 100:.2f} / "
            f"{r['mre_surface_calibrated'] * 100:.2f} % | {'yes' if r['within_1_point'] else 'no'} |"
            f"{extra} {r['outside_fitted_inputs'] or '-'} | {r['cfl']:g} |")
    n_ok = sum(r["within_1_point"] for r in out)
    lines += ["", f"{n_ok} of {len(out)} held-out cases within 1 point in both zones."]
    text = "\n".join(lines) + "\n"
    (RESULTS / f"{args.name}.md").write_text(
        "# Held-out conditions: one run at the formula's u_g against the reference run\n\n"
        f"Fitted tables: {table_names}; reference rows: {ref_name}; runs' overrides: "
        f"{' '.join(args.overrides) or 'none'}; periodic 4 H, 8 s, averaged over 6-8 s, one "
        "thread. The reference runs ran at CFL 0.2; each formula run at the CFL of its row (the "
        "calibrated grid gives the same MRE at 0.4 within the noise, cfl_grid.md).\n\n" + text)
    print(text)
    for r in out:
        if not math.isfinite(r["u_g_formula"]):
            print(f"{r['case']}: no estimate")


if __name__ == "__main__":
    main()
