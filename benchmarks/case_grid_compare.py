"""The wall-function bed against the calibrated constant u_g over the paper's case grid.

Joins two results tables of ``sphflume sweep`` by case condition (H, s, ks, dp): one run
per condition with ``flume.bed = wall_function`` (no calibration) and the calibration of a
constant u_g by the secant over runs (the paper's model). Writes, for every condition both
tables have, the MRE by zone (inner zone included), the depth-mean velocity error and the
u_g of each bed, a summary by regime (medians), and a figure of the MRE by zone side by
side. Rows whose calibration did not converge are listed and kept out of the summary.

    python benchmarks/case_grid_compare.py \
        [--wall-function benchmarks/results/case_grid_wall_function.csv] \
        [--calibrated benchmarks/results/case_grid.csv] [--out benchmarks/results/case_grid_compare] \
        [--label "wall function"]

Writes OUT.md, OUT.csv and OUT.png.
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path
from typing import Any

from sphflume import sweep

HERE = Path(__file__).parent
RESULTS = HERE / "results"
ZONES = ("inner", "main", "surface")


def condition(r: dict[str, Any]) -> tuple[float, float, float, float]:
    return (float(r["H"]), float(r["s"]), float(r["ks"]), float(r["dp"]))


def join(wf_rows: list[dict[str, Any]], cal_rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per condition present in both tables with a finished wall-function run and
    a calibration that finished (converged or not)."""
    cal = {condition(r): r for r in cal_rows if r["status"] in ("done", "not_converged")}
    out = []
    for w in wf_rows:
        c = cal.get(condition(w))
        if w["status"] != "done" or c is None:
            continue
        row: dict[str, Any] = {"case": w["name"].split("-")[0], "regime": w["regime"],
                               "Re_star": float(w["Re_star"]), "Fr": float(w["Fr"]),
                               "calibration": c["status"]}
        for z in ZONES:
            row[f"mre_{z}_wf"] = float(w[f"mre_{z}"])
            row[f"mre_{z}_cal"] = float(c[f"mre_{z}"])
        row["depth_mean_error_wf"] = float(w["depth_mean_error"])
        row["depth_mean_error_cal"] = float(c["depth_mean_error"])
        row["u_g_wf"] = float(w["u_g"])
        row["u_g_cal"] = float(c["u_g"])
        row["runs_cal"] = int(c["runs"])
        out.append(row)
    return out


def summary(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| regime | conditions | MRE inner wf / cal | MRE main wf / cal | MRE surface wf / cal "
             "| abs. depth-mean error wf / cal | main and surface <= 2 %: wf / cal |",
             "|---|---|---|---|---|---|---|"]
    groups = {reg: [r for r in rows if r["regime"] == reg and r["calibration"] == "done"]
              for reg in ("smooth", "transitional", "rough")}
    groups["all"] = [r for r in rows if r["calibration"] == "done"]
    for reg, sel in groups.items():
        if not sel:
            continue

        def med(key: str, rows: list[dict[str, Any]] = sel) -> float:
            return statistics.median(abs(r[key]) for r in rows) * 100

        ok_wf = sum(r["mre_main_wf"] <= 0.02 and r["mre_surface_wf"] <= 0.02 for r in sel)
        ok_cal = sum(r["mre_main_cal"] <= 0.02 and r["mre_surface_cal"] <= 0.02 for r in sel)
        cells = " | ".join(f"{med(f'mre_{z}_wf'):.1f} / {med(f'mre_{z}_cal'):.1f} %" for z in ZONES)
        lines.append(f"| {reg} | {len(sel)} | {cells} | {med('depth_mean_error_wf'):.1f} / "
                     f"{med('depth_mean_error_cal'):.1f} % | {ok_wf} / {ok_cal} |")
    return lines


def table(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| case | regime | calibration (runs) | MRE inner wf / cal | MRE main wf / cal "
             "| MRE surface wf / cal | depth-mean error wf / cal | u_g wf (end mean) / cal [m/s] |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cells = " | ".join(f"{r[f'mre_{z}_wf'] * 100:.1f} / {r[f'mre_{z}_cal'] * 100:.1f} %"
                           for z in ZONES)
        lines.append(f"| {r['case']} | {r['regime']} | {r['calibration']} ({r['runs_cal']}) | "
                     f"{cells} | {r['depth_mean_error_wf'] * 100:+.1f} / "
                     f"{r['depth_mean_error_cal'] * 100:+.1f} % | {r['u_g_wf']:+.4f} / "
                     f"{r['u_g_cal']:+.4f} |")
    return lines


def figure(rows: list[dict[str, Any]], path: Path, label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(3, 1, figsize=(max(8.0, 0.32 * len(rows) + 2), 8), sharex=True)
    x = np.arange(len(rows))
    for ax, z in zip(axes, ZONES):
        ax.bar(x - 0.2, [r[f"mre_{z}_cal"] * 100 for r in rows], 0.4, label="calibrated u_g")
        ax.bar(x + 0.2, [r[f"mre_{z}_wf"] * 100 for r in rows], 0.4, label=label)
        ax.set_ylabel(f"MRE {z} [%]")
        ax.set_yscale("log")
        ax.axhline(2.0, color="k", lw=0.6, ls="--")
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xticks(x)
    axes[-1].set_xticklabels([r["case"] for r in rows], rotation=90, fontsize=7)
    fig.suptitle(f"MRE by zone: {label} (no calibration) against the calibrated "
                 "constant u_g (dashed: 2 %)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wall-function", default=str(RESULTS / "case_grid_wall_function.csv"))
    ap.add_argument("--calibrated", default=str(RESULTS / "case_grid.csv"))
    ap.add_argument("--out", default=str(RESULTS / "case_grid_compare"))
    ap.add_argument("--label", default="wall function",
                    help="what the wall-function table ran, for the title and the figure")
    args = ap.parse_args()
    rows = join(sweep.read_table(args.wall_function), sweep.read_table(args.calibrated))
    if not rows:
        raise SystemExit("no condition is in both tables")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    skipped = [r["case"] for r in rows if r["calibration"] != "done"]
    text = [f"# {args.label[0].upper() + args.label[1:]} against the calibrated constant u_g, "
            "by zone", "",
            f"Tables: {Path(args.wall_function).name} (one run per condition, no calibration) "
            f"and {Path(args.calibrated).name} (secant over runs). Periodic 4 H, the paper's 8 s protocol. "
            f"wf: {args.label}; cal: calibrated.", "",
            "Medians of the conditions whose calibration converged:", "", *summary(rows), ""]
    if skipped:
        text += [f"Not converged, kept out of the medians: {', '.join(skipped)}.", ""]
    text += ["Every condition:", "", *table(rows), ""]
    out.with_suffix(".md").write_text("\n".join(text))
    figure(rows, out.with_suffix(".png"), args.label)
    print("\n".join(text))


if __name__ == "__main__":
    main()
