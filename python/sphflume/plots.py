"""Figures of a run (matplotlib, written as PNG): u(y), shear stress and mixing length
against theory, and the gauge time series."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def save_figure(fig: Any, path: Path, written: list[Path], dpi: int = 110) -> None:
    """Lay out, write and close a figure; append its path to ``written``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    written.append(path)


def plot_run(run_path: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sphflume import case as case_mod
    from sphflume.output import read_run

    run_path = Path(run_path)
    if run_path.is_dir():
        run_path = run_path / "run.h5"
    if not run_path.is_file():
        raise ValueError(f"run file {str(run_path)!r} does not exist")
    import h5py

    if not h5py.is_hdf5(run_path):
        raise ValueError(f"{str(run_path)!r} is not an HDF5 run file (sphflume run writes run.h5)")
    data = read_run(run_path)
    case = case_mod.loads(data["attrs"]["case_toml"], str(run_path))
    H = case.flow.H
    out = Path(out_dir) if out_dir else run_path.parent
    out.mkdir(parents=True, exist_ok=True)
    prof = data["profiles"]
    written: list[Path] = []
    name = case.name
    if prof:
        xi = prof["y"] / H
        fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), sharey=True)
        ax = axes[0]
        ax.plot(prof["u"], xi, "o", ms=4, label="SPH")
        ax.plot(prof["u_theory"], xi, "-", label="log law")
        ax.set_xlabel("u [m/s]")
        ax.set_ylabel("y / H")
        ax.legend()
        ax = axes[1]
        us2 = case.flow.g * H * case.flow.s
        for key, lab in (("tau_total", "total"), ("tau_sps", "SPS"), ("tau_resolved", "resolved -u'v'"),
                         ("tau_viscous", "viscous")):
            ax.plot(prof[key] / us2, xi, "o-" if key == "tau_total" else ".-", ms=3, label=lab)
        ax.plot(prof["tau_theory"] / us2, xi, "k-", label="u*²(1-ξ)")
        ax.set_xlabel("τ / (ρ u*²)")
        ax.legend(fontsize=8)
        ax = axes[2]
        ax.plot(prof["mixing_length"] / H, xi, "o", ms=4, label="SPH")
        ax.plot(prof["mixing_length_theory"] / H, xi, "-", label="theory")
        ax.set_xlabel("l_m / H")
        ax.legend()
        res = data["results"]
        fig.suptitle(f"{name}: MRE inner {res.get('mre_inner', np.nan) * 100:.1f} %, main "
                     f"{res.get('mre_main', np.nan) * 100:.1f} %, near-surface "
                     f"{res.get('mre_surface', np.nan) * 100:.1f} %")
        for a in axes:
            a.grid(alpha=0.3)
        save_figure(fig, out / "profiles.png", written)
    pr = data["probes"]
    if "gauges" in pr:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        t = pr["time"].ravel()
        g = np.atleast_2d(pr["gauges"])
        gx = data["results"].get("gauge_x", np.arange(g.shape[1]))
        for k in range(g.shape[1]):
            ax.plot(t, g[:, k] / H, label=f"x = {np.atleast_1d(gx)[k] / H:.1f} H")
        ax.axhline(1.02, color="k", ls=":")
        ax.axhline(0.98, color="k", ls=":")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("depth / H")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        save_figure(fig, out / "gauges.png", written)
    return written
