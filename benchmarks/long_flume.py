"""How a long buffered run settles: gauges by window, the surface along the flume, stations.

Reads one or more finished run folders of the buffered flume (``sphflume run ... --out DIR``,
with ``run.gauges_H`` and ``run.stations_H`` set) and writes a Markdown summary:
- the gauges' means over consecutive windows (``--window`` s), to see whether the long waves
  between the buffers die out and where the level settles;
- the surface along the whole flume from the frames at or after ``--from`` s: the fluid
  volume sum m/rho in bins of ``--bin`` H divided by the bin length (each particle's mass
  from its volume dp dy at t = 0, matched by id), and the least-squares slope of the
  surface between the first and last gauge, against the bed's;
- the test section's total shear stress against u*^2 (1 - y/H), median over the main zone;
- the profile stations' depth-mean velocity and MRE by zone.

    python benchmarks/long_flume.py RUN [RUN ...] [--from 20] [--window 2] [--bin 5]
        [--out benchmarks/results/long_flume.md] [--title TEXT]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import h5py
import numpy as np

from sphflume import case as case_mod
from sphflume import flume


def _masses(frames: h5py.Group, dp: float, dy: float) -> dict[int, float]:
    g = frames[sorted(frames.keys())[0]]
    ids = g["id"][:]
    return dict(zip(ids.tolist(), (g["density"][:] * dp * dy).tolist()))


def summarise(run: Path, t_from: float, window: float, bin_H: float) -> list[str]:
    with h5py.File(run / "run.h5", "r") as f:
        case = case_mod.loads(f.attrs["case_toml"], str(run))
        H, dp, s = case.flow.H, case.numerics.dp, case.flow.s
        d = flume.derive(H, s, case.flow.ks, dp, case.flume.length_H * H)
        res = dict(f["results"].attrs)
        t = f["probes/time"][:].ravel()
        g = f["probes/gauges"][:] * 1e3
        gx = np.asarray(res["gauge_x"]) / H
        frames = f["frames"]
        mass = _masses(frames, dp, d.dy)
        L = case.flume.length_H * H
        edges = np.arange(0.0, L + 1e-12, bin_H * H)
        surf = []
        for k in sorted(frames.keys()):
            fr = frames[k]
            if fr.attrs["time"] < t_from - 1e-9:
                continue
            fluid = fr["kind"][:] == 0
            if "mass" in fr:  # frames carry the masses (after a top-up, the scaled ones)
                vol = fr["mass"][:][fluid] / fr["density"][:][fluid]
            else:
                ids = fr["id"][:][fluid]
                vol = np.array([mass[i] for i in ids.tolist()]) / fr["density"][:][fluid]
                if fr.attrs["time"] > res.get("level_time", np.inf):
                    # flume.level_window scaled every fluid mass (a frame at the top-up's own
                    # time was written before it)
                    vol *= res["level_factor"]
            V, _ = np.histogram(fr["position"][:][fluid, 0], edges, weights=vol)
            surf.append(V / np.diff(edges))
        prof = {k: f["profiles"][k][()] for k in ("y", "tau_total", "tau_balance", "tau_theory")}
        stations = {name: dict(st.attrs) for name, st in f["stations"].items()}
        st_u = {}
        for name, st in f["stations"].items():
            u, c = st["u"][:], st["count"][:]
            ok = c > 0  # a bin above the surface has no sample (u = NaN)
            st_u[name] = float(np.sum(u[ok] * c[ok]) / np.sum(c[ok]))
        st_rows = {name: (st["u"][:], st["u_theory"][:]) for name, st in f["stations"].items()}
    out = [f"## `{run.name}`", "",
           f"U_buf = {res['buffer_velocity']:.4f} m/s, u_g = {res['ghost_velocity']:+.4f} m/s, "
           f"{case.flume.length_H:g} H, dp = {dp * 1e3:g} mm, {int(res['steps'])} steps, "
           f"{int(res['particles'])} particles, {res['wall_seconds']:.0f} s wall; "
           f"MRE inner / main / near-surface {100 * res['mre_inner']:.2f} / "
           f"{100 * res['mre_main']:.2f} / {100 * res['mre_surface']:.2f} %", ""]
    xi = prof["y"] / H
    band = (xi > 0.2) & (xi < 0.8) & (np.abs(prof["tau_theory"]) > 0)
    ratios = {k: float(np.nanmedian(prof[k][band] / prof["tau_theory"][band]))
              for k in ("tau_total", "tau_balance")}
    out += [f"Test section's total stress over u*^2 (1 - y/H), median over 0.2-0.8 H: "
            f"{ratios['tau_total']:.3f} ({ratios['tau_balance']:.3f} with the measured unsteady "
            "term).", ""]
    if "buffer_discharge" in res:
        out += [f"Discharge control (flume.buffer_control = discharge): the buffers carry "
                f"{res['buffer_discharge'] * 1e3:.3f} l/s per m; their depth at the end "
                f"{res['buffer_depth'] * 1e3:.2f} mm, so U_buf at the end "
                f"{res['buffer_velocity']:.4f} m/s (the U_buf above).", ""]
    if "level_factor" in res:
        out += [f"Level (flume.level_window = {case.flume.level_window}): the gauges' mean over "
                f"the window read {res['level_gauge_mean'] * 1e3:.3f} mm; at "
                f"{res['level_time']:.2f} s the water was topped up by "
                f"{(res['level_factor'] - 1) * 100:.3f} %.", ""]
    out += [
           "### Gauges [mm], means over windows", "",
           "| window [s] | " + " | ".join(f"{x:g} H" for x in gx) + " | max off H |",
           "|---|" + "---:|" * (len(gx) + 1)]
    for a in np.arange(0.0, t[-1] - window + 1e-9, window):
        m = (t >= a) & (t < a + window)
        mean = g[m].mean(0)
        out.append(f"| {a:g}-{a + window:g} | " + " | ".join(f"{v:.2f}" for v in mean)
                   + f" | {np.max(np.abs(mean / (H * 1e3) - 1)) * 100:.2f} % |")
    m = t >= t_from
    mean = g[m].mean(0)
    out.append(f"| {t_from:g}-{t[-1]:.0f} | " + " | ".join(f"{v:.2f}" for v in mean)
               + f" | {np.max(np.abs(mean / (H * 1e3) - 1)) * 100:.2f} % |")
    slope = np.polyfit(gx * H, mean * 1e-3, 1)[0]
    out += ["", f"Surface slope across the gauges ({t_from:g}-{t[-1]:.0f} s): {slope:+.2e} "
            f"(the bed's is {s:g}; 0 in uniform flow).", ""]
    if surf:
        h = np.mean(surf, axis=0) * 1e3
        centres = 0.5 * (edges[1:] + edges[:-1]) / H
        out += [f"### Surface along the flume, frames at {t_from:g}-{t[-1]:.0f} s "
                f"({len(surf)} frames, {bin_H:g} H bins) [mm]", "",
                "| x [H] | " + " | ".join(f"{c:g}" for c in centres) + " |",
                "|---|" + "---:|" * len(centres),
                "| depth | " + " | ".join(f"{v:.2f}" for v in h) + " |", ""]
    out += ["### Profile stations (the run's averaging window)", "",
            "| station | depth-mean u [m/s] | MRE inner | MRE main | MRE near-surface "
            "| u of the lowest 3 bins [m/s] | log law there | u of the top bin | log law there |",
            "|---|---:|---:|---:|---:|---|---|---:|---:|"]
    for name in sorted(stations, key=lambda n: float(stations[n]["x_H"])):
        a = stations[name]
        u, ut = st_rows[name]
        out.append(f"| {name} | {st_u[name]:.4f} | {100 * a['mre_inner']:.1f} % | "
                   f"{100 * a['mre_main']:.2f} % | {100 * a['mre_surface']:.2f} % | "
                   + " ".join(f"{v:.3f}" for v in u[:3]) + " | "
                   + " ".join(f"{v:.3f}" for v in ut[:3]) + f" | {u[-1]:.3f} | {ut[-1]:.3f} |")
    return out + [""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--from", dest="t_from", type=float, default=20.0,
                    help="start of the settled window [s] (default 20)")
    ap.add_argument("--window", type=float, default=2.0, help="gauge window [s] (default 2)")
    ap.add_argument("--bin", type=float, default=5.0, help="surface bin [H] (default 5)")
    ap.add_argument("--title", default="Long buffered runs: how the surface settles")
    ap.add_argument("--preamble", default="", help="text after the title (Markdown)")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/long_flume.md"))
    a = ap.parse_args()
    lines = [f"# {a.title}", "", "Written by `python benchmarks/long_flume.py`.", ""]
    if a.preamble:
        lines += [a.preamble, ""]
    for r in a.runs:
        lines += summarise(r, a.t_from, a.window, a.bin)
    a.out.write_text("\n".join(lines))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
