"""Smagorinsky against mixing-length SPS on the same flume (the paper's Figs. 8-10).

Runs H50s2ks10 at the chosen dp in the periodic flume with the mixing-length model and with
the Smagorinsky model at C_s = 0.1, 0.12 and 0.2 (same u_g, same everything else), and
writes benchmarks/results/turbulence_models.{md,png,csv}: per model the MRE of u(y) by zone,
the depth-mean velocity, the surface and near-bed velocities, and the mean ratio of the
total shear stress to u*^2 (1 - xi) over 0.2 < xi < 0.8.

    python benchmarks/turbulence_models.py [--dp 0.004] [--end-time 8] [--spinup 6]
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

from sphflume import case as case_mod
from sphflume import theory
from sphflume.runner import run_case

RESULTS = Path(__file__).parent / "results"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dp", type=float, default=0.004)
    ap.add_argument("--end-time", type=float, default=8.0)
    ap.add_argument("--spinup", type=float, default=6.0)
    ap.add_argument("--ghost-velocity", type=float, default=-0.025)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    H, s, ks = 0.05, 0.002, 0.01
    models = [("mixing_length", None), ("smagorinsky", 0.1), ("smagorinsky", 0.12),
              ("smagorinsky", 0.2)]
    rows, runs = [], []
    for model, cs in models:
        label = model if cs is None else f"{model} Cs={cs}"
        ov = [f"numerics.dp={args.dp}", f"run.end_time={args.end_time}",
              f"run.spinup={args.spinup}", "output.frames=false",
              f"flume.ghost_velocity={args.ghost_velocity}", f"turbulence.model={model}",
              "numerics.cfl=0.2"]  # the committed results were measured at CFL 0.2, the flume's default until cfl_grid.md
        if cs is not None:
            ov.append(f"turbulence.cs={cs}")
        case = case_mod.load("H50s2ks10", ov)
        t0 = time.perf_counter()
        res = run_case(case, None, quiet=True, write=False)
        wall = time.perf_counter() - t0
        p = res.profiles
        xi = p["y"] / H
        band = (xi > 0.2) & (xi < 0.8)
        us2 = theory.friction_velocity(H, s) ** 2
        ratio = float(np.mean(p["tau_total"][band] / (us2 * (1 - xi[band]))))
        sps_ratio = float(np.mean(p["tau_sps"][band] / (us2 * (1 - xi[band]))))
        top = xi > 0.9
        low = (xi > 0.1) & (xi < 0.3)
        rows.append({
            "model": label, "mre_inner": res.errors["inner"], "mre_main": res.errors["main"],
            "mre_surface": res.errors["surface"], "U": res.depth_mean_u,
            "u_surface": float(np.nanmean(p["u"][top])), "u_0.2H": float(np.nanmean(p["u"][low])),
            "tau_total_ratio": ratio, "tau_sps_ratio": sps_ratio, "wall_s": wall,
            "steps": res.steps, "particles": res.particles,
        })
        runs.append((label, p))
        print(rows[-1], flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "turbulence_models.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    U_th = theory.depth_mean_velocity(H, s, ks)
    lines = [
        f"# Smagorinsky against mixing-length SPS: H50s2ks10, dp = {args.dp * 1e3:g} mm, periodic 4 H",
        "",
        f"u_g = {args.ghost_velocity} m/s for all runs, {args.end_time:g} s simulated, averaged over "
        f"{args.spinup:g}-{args.end_time:g} s. Log law: U = {U_th:.4f} m/s, "
        f"u(H) = {float(theory.log_law(H, H, s, ks)):.4f} m/s, u(0.2H) = "
        f"{float(theory.log_law(0.2 * H, H, s, ks)):.4f} m/s. tau ratio = mean over "
        "0.2 < y/H < 0.8 of the shear stress over u*^2 (1 - y/H).",
        "",
        "| model | MRE inner | MRE main | MRE surface | U [m/s] | u(y>0.9H) | u(0.1-0.3H) | "
        "total tau ratio | SPS tau ratio | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['mre_inner'] * 100:.2f} % | {r['mre_main'] * 100:.2f} % | "
            f"{r['mre_surface'] * 100:.2f} % | {r['U']:.4f} | {r['u_surface']:.4f} | "
            f"{r['u_0.2H']:.4f} | {r['tau_total_ratio']:.3f} | {r['tau_sps_ratio']:.3f} | "
            f"{r['wall_s']:.0f} |")
    (args.out / "turbulence_models.md").write_text("\n".join(lines) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), sharey=True)
    y = runs[0][1]["y"]
    axes[0].plot(theory.log_law(np.maximum(y, 1e-4), H, s, ks), y / H, "k-", label="log law")
    axes[1].plot(1 - y / H, y / H, "k-", label="u*²(1-ξ)")
    us2 = theory.friction_velocity(H, s) ** 2
    for label, p in runs:
        axes[0].plot(p["u"], p["y"] / H, "o-", ms=3, label=label)
        axes[1].plot(p["tau_total"] / us2, p["y"] / H, "o-", ms=3, label=label)
    axes[0].set_xlabel("u [m/s]")
    axes[0].set_ylabel("y / H")
    axes[1].set_xlabel("total shear stress / (ρ u*²)")
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "turbulence_models.png", dpi=110)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
