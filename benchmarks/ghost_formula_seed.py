"""The results table of the calibrations already made, in the sweep's format, and the
ghost-velocity formula fitted on it: the formula shipped until a sweep of the paper's grid
replaces it.

Reads benchmarks/results/reproduce_paper.csv (the periodic rows: H50s2ks10 at dp = 4, 3,
2 mm and conditions I-IV at dp = 4 mm, each calibrated by the secant over runs of the
paper's 8 s protocol), writes benchmarks/results/case_grid_seed.csv, then fits it as
`sphflume fit-ghost-velocity` does and writes python/sphflume/data/ghost_velocity_formula.json;
the sweep's figures of that table go to benchmarks/results/case_grid_seed/.

    python benchmarks/ghost_formula_seed.py
"""

from __future__ import annotations

import csv
from pathlib import Path

from sphflume import case as case_mod
from sphflume import ghost_formula, sweep

HERE = Path(__file__).parent
RESULTS = HERE / "results"


def seed_rows() -> list[dict]:
    rows = []
    with open(RESULTS / "reproduce_paper.csv", newline="") as f:
        for r in csv.DictReader(f):
            if "periodic" not in r["run"] and ":" not in r["run"]:
                continue  # the buffered row: its u_g is the periodic one
            name = r["run"].split(":")[-1].split()[0].strip()
            p = case_mod.parse_name(name)
            spec = sweep.CaseSpec(name=name, mode="calibrate", protocol="paper",
                                  end_time=8.0, spinup=6.0, overrides=[],
                                  inputs={"H": p["H"], "s": p["s"], "ks": p["ks"],
                                          "dp": p["dp"], "g": 9.81, "nu": 1e-6})
            row = sweep.base_row(spec)
            u_g = float(r["u_g"])
            row.update({
                "status": "done", "u_g": u_g, "u_g_over_u_star": u_g / row["u_star"],
                "mre_inner": float(r["mre_inner"]), "mre_main": float(r["mre_main"]),
                "mre_surface": float(r["mre_surface"]),
                "depth_mean_u": float(r["U_sim"]),
                "depth_mean_error": float(r["U_sim"]) / row["U_log"] - 1,
                "gauges_mm": r["gauges_mm"], "runs": r["runs"], "particles": r["particles"],
                "steps": r["steps"], "wall_seconds": float(r["wall_s"]),
                "run_file": f"runs/reproduce/{r['run']}",
                "error": "" if r["method"] == "secant" else r["method"],
            })
            rows.append(row)
    return rows


def main() -> None:
    rows = seed_rows()
    table = sweep.write_table(rows, RESULTS / "case_grid_seed.csv")
    print(f"wrote {table} ({len(rows)} rows)")
    for fig in sweep.plot_table(rows, RESULTS / "case_grid_seed"):
        print(f"wrote {fig}")
    data = ghost_formula.fit_table(rows, source=table.name)
    print("\n".join(ghost_formula.report_lines(data)))
    here = HERE.parent / "python" / "sphflume" / "data" / ghost_formula.DATA_FILE
    print(f"wrote {ghost_formula.write_data(data, here)}")


if __name__ == "__main__":
    main()
