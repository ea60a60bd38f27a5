"""Dam break against Martin & Moyce (1952): surge front Z/a against T = t sqrt(2 g / a).

Runs :func:`sphflume.dambreak.dam_break` (column a x 2a, tank 4a, defaults: DBC, Fourtakas
diffusion, alpha = 0.02, c0 = 10 sqrt(2 g H)) at the resolution a/dp = ``--n`` (default 40, the
slow test's) and, for the convergence study, at the resolutions ``--also`` (default 20 and 80),
and writes into benchmarks/results/:

* dambreak_martin_moyce.csv: for a/dp = --n: T, simulated Z/a, the experiment linearly
  interpolated at T + shift (a = 2.25 in series and Lethe's transcription) and at T, and the
  fluid density range;
* dambreak_martin_moyce.png: front against the experiment, and the density range;
* dambreak_martin_moyce.md: RMS and largest relative difference over the compared range,
  with and without the gate-opening shift, for every resolution run.

Usage: python benchmarks/dambreak_martin_moyce.py [--n 40] [--also 20 80] [--a 0.1] [--threads N]
(about 10 min on 2 busy cores with the defaults, 2 min with --also 20).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
from pathlib import Path

import numpy as np

from sphflume.dambreak import (
    GATE_SHIFT_T,
    compare_with_martin_moyce,
    dam_break,
    load_martin_moyce,
    run_dam_break,
)

RESULTS = Path(__file__).resolve().parent / "results"
T_END = 3.4
RANGES = {"0.5 <= T <= 2.5": (0.5, 2.5), "0.5 <= T <= 2.9": (0.5, 2.9)}


def interp_exp(T: np.ndarray, series: str, shift: float) -> np.ndarray:
    """The experiment at T + shift, linear in T; NaN outside the digitised range."""
    Te, Ze = load_martin_moyce(series)
    x = np.asarray(T) + shift
    return np.where((x >= Te[0]) & (x <= Te[-1]), np.interp(x, Te, Ze), np.nan)


def dense_metrics(T: np.ndarray, Z: np.ndarray, series: str, shift: float,
                  rng: tuple[float, float]) -> tuple[float, float]:
    """RMS and max of (Z_sim - Z_exp)/Z_exp on every sample with the experiment interpolated."""
    ze = interp_exp(T, series, shift)
    sel = (rng[0] <= T) & (rng[1] >= T) & np.isfinite(ze)
    rel = (Z[sel] - ze[sel]) / ze[sel]
    return float(np.sqrt(np.mean(rel**2))), float(np.abs(rel).max())


def best_shift(T: np.ndarray, Z: np.ndarray, series: str, rng: tuple[float, float]) -> float:
    """The shift minimising the RMS difference at the experimental points (0.005 grid)."""
    shifts = np.arange(-0.1, 0.4001, 0.005)
    rms = [compare_with_martin_moyce(T, Z, shift=s, T_range=rng, series=series)["rms"]
           for s in shifts]
    return float(shifts[int(np.nanargmin(rms))])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40,
                    help="particles across the column width a of the run written out")
    ap.add_argument("--also", type=int, nargs="*", default=[20, 80],
                    help="further resolutions a/dp for the convergence tables and the plot")
    ap.add_argument("--a", type=float, default=0.1, help="column width a [m]")
    ap.add_argument("--threads", type=int, default=1,
                    help="engine threads (default 1: on a busy 2-core machine 2 threads ran "
                    "the a/dp = 40 case 3.6x slower than 1)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    a = args.a
    runs = []
    for n in sorted({args.n, *args.also}):
        scene = dam_break(column_width=a, column_height=2 * a, dp=a / n)
        r = run_dam_break(scene, T_END, dT=0.01, threads=args.threads)
        r["scene"], r["n_across"] = scene, n
        print(f"a/dp = {n}: {scene.n_fluid} fluid + {scene.n_wall} wall, {r['steps']} steps, "
              f"{r['wall_time']:.1f} s")
        runs.append(r)
    fine = next(r for r in runs if r["n_across"] == args.n)
    scene, T, Z = fine["scene"], fine["T"], fine["Z_over_a"]
    meta = scene.meta

    # ---- CSV ----
    cols = {
        "T": T, "Z_over_a_sim": Z,
        "Z_over_a_exp_a2p25in_at_T_plus_shift": interp_exp(T, "a2p25in", GATE_SHIFT_T),
        "Z_over_a_exp_lethe_at_T_plus_shift": interp_exp(T, "lethe", GATE_SHIFT_T),
        "Z_over_a_exp_a2p25in_at_T": interp_exp(T, "a2p25in", 0.0),
        "rho_min": fine["rho_min"], "rho_max": fine["rho_max"],
    }
    header = (
        f"# sphflume dam break vs Martin & Moyce (1952), n^2 = 2; a = {a} m, a/dp = "
        f"{fine['n_across']}, tank {meta['tank_length'] / a:g} a, c0 = {meta['c0']:.3f} m/s\n"
        f"# T = t sqrt(2 g / a); Z = front from the back wall (largest x of fluid particles "
        f"with >= 3 fluid neighbours within 2h)\n"
        f"# experiment linearly interpolated between digitised points at T + {GATE_SHIFT_T} "
        f"(gate-opening shift) and at T (no shift); NaN outside the data\n"
        + ",".join(cols) + "\n")
    with open(args.out / "dambreak_martin_moyce.csv", "w", encoding="utf-8") as fh:
        fh.write(header)
        np.savetxt(fh, np.column_stack(list(cols.values())), delimiter=",", fmt="%.6g")

    # ---- PNG ----
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, axr) = plt.subplots(1, 2, figsize=(11, 4.5))
    marks = {"a2p25in": ("o", "MM 1952, a = 2.25 in"), "a1p125in": ("s", "MM 1952, a = 1.125 in"),
             "lethe": ("^", "MM 1952 (Lethe transcription)")}
    for s, (mk, lab) in marks.items():
        Te, Ze = load_martin_moyce(s)
        ax.plot(Te, Ze, mk, mfc="none", color="k", label=lab)
    colours = {r["n_across"]: f"C{i}" for i, r in enumerate(runs)}
    for r in runs:
        ls = "-" if r is fine else ":"
        ax.plot(r["T"] + GATE_SHIFT_T, r["Z_over_a"], ls, color=colours[r["n_across"]],
                label=f"SPH a/dp = {r['n_across']}, T + {GATE_SHIFT_T}")
    ax.plot(T, Z, "--", color="grey", label=f"SPH a/dp = {fine['n_across']}, no shift")
    ax.axhline(meta["tank_length"] / a, color="k", lw=0.5)
    ax.axvspan(0.5 + GATE_SHIFT_T, 2.5 + GATE_SHIFT_T, color="0.93", zorder=0)
    ax.set(xlim=(0, 4), ylim=(0.8, 4.4), xlabel="T = t sqrt(2g/a) (experiment's clock)",
           ylabel="Z/a", title="Surge front (shaded: compared range, shifted)")
    ax.legend(fontsize=7, loc="upper left")
    for r in runs:
        col = colours[r["n_across"]]
        axr.plot(r["T"], r["rho_max"] / 1000 - 1, color=col, lw=0.9,
                 label=f"max and min, a/dp = {r['n_across']}")
        axr.plot(r["T"], r["rho_min"] / 1000 - 1, color=col, lw=0.9)
    acoustic = 2 * math.sqrt(meta["g"] * meta["column_height"]) / meta["c0"]
    for y, lab in ((0.03, "+-3 %"), (acoustic, "+-2 sqrt(gH)/c0")):
        axr.axhline(y, color="k", ls="--", lw=0.7)
        axr.axhline(-y, color="k", ls="--", lw=0.7)
        axr.text(0.05, y, lab, fontsize=7, va="bottom")
    axr.set(xlabel="T (simulation)", ylabel="rho/rho0 - 1 (fluid)", title="Fluid density range")
    axr.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(args.out / "dambreak_martin_moyce.png", dpi=120)

    # ---- Markdown ----
    L = []
    L.append("# Dam break vs Martin & Moyce (1952)\n")
    L.append(f"Generated by `benchmarks/dambreak_martin_moyce.py` on {platform.node()} "
             f"({os.cpu_count()} cores, threads = {args.threads or 'engine default'}).\n")
    L.append(f"Column a = {a} m x 2a (n² = 2), tank {meta['tank_length'] / a:g} a, walls "
             f"{meta['wall_height'] / a:g} a high; c0 = 10 sqrt(2 g H) = {meta['c0']:.2f} m/s; "
             f"h = 1.5 dp; DBC walls, Fourtakas diffusion (delta = 0.1), artificial viscosity "
             f"alpha = 0.02, symplectic, CFL 0.2. Front: largest x of fluid particles with >= 3 "
             f"fluid neighbours within 2h, from the back wall; sampled every dT = 0.01.\n")
    L.append(f"**Time shift.** The experiment's clock includes the gate opening; the simulation "
             f"at T is compared with the experiment at T + {GATE_SHIFT_T} (the usual shift, "
             f"e.g. Lethe's). Metrics without the shift are given too. Relative difference = "
             f"(Z_sim - Z_exp)/Z_exp.\n")
    L.append("| a/dp | fluid | wall | steps | wall time [s] | first at far wall, T |")
    L.append("|---|---|---|---|---|---|")
    for r in runs:
        sc = r["scene"]
        hit = np.flatnonzero(r["Z_over_a"] * a >= sc.meta["tank_length"] - sc.meta["h"])
        th = f"{r['T'][hit[0]]:.2f}" if hit.size else "never"
        L.append(f"| {r['n_across']} | {sc.n_fluid} | {sc.n_wall} | {r['steps']} | "
                 f"{r['wall_time']:.1f} | {th} |")
    L.append("")
    L.append("At the experimental points (no interpolation of the sparse data; the simulation is "
             "interpolated between its samples). T range is in simulation time.\n")
    L.append("| a/dp | series | shift | range | points | RMS | max | best-fit shift |")
    L.append("|---|---|---|---|---|---|---|---|")
    for r in runs:
        for series in ("a2p25in", "lethe"):
            for rname, rng in RANGES.items():
                bs = best_shift(r["T"], r["Z_over_a"], series, rng)
                for sh in (GATE_SHIFT_T, 0.0):
                    c = compare_with_martin_moyce(r["T"], r["Z_over_a"], shift=sh, T_range=rng,
                                                  series=series)
                    L.append(f"| {r['n_across']} | {series} | {sh} | {rname} | {c['rel'].size} | "
                             f"{c['rms']:.1%} | {c['max']:.1%} | {bs:.3f} |")
    L.append("")
    L.append("Against the a = 2.25 in series linearly interpolated at every sample "
             "(the CSV's columns):\n")
    L.append("| a/dp | shift | range | RMS | max |")
    L.append("|---|---|---|---|---|")
    for r in runs:
        for rname, rng in RANGES.items():
            for sh in (GATE_SHIFT_T, 0.0):
                rms, mx = dense_metrics(r["T"], r["Z_over_a"], "a2p25in", sh, rng)
                L.append(f"| {r['n_across']} | {sh} | {rname} | {rms:.1%} | {mx:.1%} |")
    L.append("")
    L.append(f"Point-by-point at a/dp = {args.n} (a = 2.25 in series, shift "
             f"{GATE_SHIFT_T}, 0.5 <= T <= 2.9):\n")
    c = compare_with_martin_moyce(T, Z, shift=GATE_SHIFT_T, T_range=(0.5, 2.9))
    L.append("| T sim | T exp | Z/a exp | Z/a sim | rel |")
    L.append("|---|---|---|---|---|")
    for row in zip(c["T_sim"], c["T_exp"], c["Z_exp"], c["Z_sim"], c["rel"]):
        L.append("| {:.3f} | {:.3f} | {:.3f} | {:.3f} | {:+.1%} |".format(*row))
    L.append("")
    L.append("Fluid density range, |rho/rho0 - 1| (sampled every dT = 0.01):\n")
    L.append("| a/dp | before the impact | whole run | min, max [kg/m³] |")
    L.append("|---|---|---|---|")
    for r in runs:
        sc = r["scene"]
        hit = np.flatnonzero(r["Z_over_a"] * a >= sc.meta["tank_length"] - sc.meta["h"])
        k = hit[0] if hit.size else len(r["T"])
        pre = max(1000 - r["rho_min"][:k].min(), r["rho_max"][:k].max() - 1000) / 1000
        tot = max(1000 - r["rho_min"].min(), r["rho_max"].max() - 1000) / 1000
        L.append(f"| {r['n_across']} | {pre:.2%} | {tot:.2%} | "
                 f"{r['rho_min'].min():.1f}, {r['rho_max'].max():.1f} |")
    L.append("")
    L.append(f"The impact on the far wall is acoustic: |rho/rho0 - 1| ~ U/c0 (water hammer "
             f"rho0 c0 U), bounded by the Ritter speed 2 sqrt(gH)/c0 = {acoustic:.1%}; before it "
             f"the flow stays within about 1 % (M² + gH/c0²).\n")
    if len(runs) > 1:
        lead = ", ".join(
            f"{compare_with_martin_moyce(r['T'], r['Z_over_a'], shift=GATE_SHIFT_T)['max']:.1%}"
            f" at a/dp = {r['n_across']}" for r in runs)
        shifts = ", ".join(f"{best_shift(r['T'], r['Z_over_a'], 'a2p25in', (0.5, 2.5)):.3f}"
                           for r in runs)
        L.append(f"**Convergence.** The front is not converged in dp: it speeds up as dp falls "
                 f"(less artificial viscosity, alpha h c0/8, and less DBC wall friction), at "
                 f"about first order. Largest difference from the a = 2.25 in series with the "
                 f"{GATE_SHIFT_T} shift over 0.5 <= T <= 2.5: {lead}; the best-fit shift grows "
                 f"accordingly ({shifts}). The close agreement at coarse resolution is partly "
                 f"numerical dissipation compensating the gate, which a constant shift models only "
                 f"crudely: the largest differences are at the earliest point (T_exp = 1.22).\n")
    (args.out / "dambreak_martin_moyce.md").write_text("\n".join(L), encoding="utf-8")
    print("\n".join(L))


if __name__ == "__main__":
    main()
