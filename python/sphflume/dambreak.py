"""Dam break: the collapse of a water column in a closed tank (Martin & Moyce 1952).

Geometry. A column of width ``a`` and height ``H`` (Martin & Moyce's n² = H/a = 2 by default)
stands at the left end of a closed tank of inner length ``L``. The tank's inner walls are
x = 0 and x = L and the bed y = 0 (the numerical walls lie half a particle spacing beyond the
outermost fluid particles, as in :mod:`sphflume.scenes`). At t = 0 the gate is gone: the
column collapses and a surge runs along the bed towards the far wall, hits it and runs up.

Scaling (Martin & Moyce 1952, Phil. Trans. R. Soc. A 244:312-324, doi:10.1098/rsta.1952.0006):
the surge front Z (distance of the leading edge from the back wall) and time t are plotted as

    Z/a  against  T = n t sqrt(g/a) = t sqrt(2 g / a)   (n = sqrt(H/a) = sqrt(2)),

with Z/a = 1 at T = 0. Shallow-water theory (Ritter 1892) gives the asymptotic front speed
dZ/dt = 2 sqrt(g H), i.e. dZ/a / dT = 2 for n² = 2; the measured fronts approach it from
below (about 1.7 for T > 4). The experiment includes the gate opening, so simulated fronts
usually lead it: a shift of about +0.175 in T is common (T_exp = T_sim + shift).

Numerics: weakly compressible SPH with the Tait equation of state
p = B [(rho/rho0)^gamma - 1], B = c0² rho0 / gamma, gamma = 7, and c0 = 10 sqrt(2 g H) by
default (ten times the free-fall speed from the column height, so that density varies by
about M² ~ 1 % in the flow; Monaghan 1994). The impact on the far wall is the exception: a
front meeting a wall at speed U raises the pressure by the acoustic value rho0 c0 U, so
|rho/rho0 - 1| ~ U/c0 there, bounded by 2 sqrt(g H)/c0 = 14 % (measured 5-11 %, halving
when c0 is doubled). See :func:`dam_break` for the defaults and why.
"""

from __future__ import annotations

import math
import time as _time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from sphflume.scenes import (
    FLUID,
    RHO0,
    Scene,
    _assemble,
    _positive,
    _require,
    hydrostatic_density,
    lattice,
)

#: Digitised Martin & Moyce (1952) data carried by the package (its sources in the README
#: there).
VALIDATION_DIR = Path(__file__).parent / "data"
MARTIN_MOYCE_FILES = {
    "a2p25in": "dambreak_martin_moyce_1952_n2eq2_a2p25in_pysph.csv",
    "a1p125in": "dambreak_martin_moyce_1952_n2eq2_a1p125in_pysph.csv",
    "lethe": "dambreak_martin_moyce_1952_n2eq2_lethe.csv",
}
#: Time shift commonly applied to match the experiment's time origin (gate opening):
#: compare the simulated front at T with the experiment at T + GATE_SHIFT_T.
GATE_SHIFT_T = 0.175


def dam_break(
    column_width: float = 0.1,
    column_height: float = 0.2,
    tank_length: float | None = None,
    dp: float | None = None,
    *,
    wall_layers: int = 3,
    h_over_dp: float = 1.5,
    c0: float | None = None,
    g: float = 9.81,
    wall_height: float | None = None,
    **params: Any,
) -> Scene:
    """A water column of width a = ``column_width`` and height H = ``column_height`` at the
    left end of a closed tank of inner length L = ``tank_length`` (default 4a).

    Inner walls: x = 0 (back wall, behind the column), x = L (far wall) and the bed y = 0;
    the side walls rise to ``wall_height`` (default 3H: the run-up on the far wall peaks at
    about 2.3H, at T ~ 7.5, measured at a/dp = 20). Fluid fills [0, a) x [0, H) on a square
    lattice of spacing ``dp`` (default a/40); walls are ``wall_layers`` lattice layers thick.

    Initial state: at rest with hydrostatic density rho = rho0 (1 + rho0 g (H - y)/B)^(1/7),
    wall particles under and beside the column likewise, all other wall particles rho0;
    masses m = rho dp² (see :func:`sphflume.scenes._assemble`).

    Defaults (any engine key can be overridden through ``params``):

    * c0 = 10 sqrt(2 g H): the largest flow speed is about the Ritter front speed
      2 sqrt(g H) = sqrt(2) sqrt(2 g H), so the Mach number stays below 0.15.
    * DBC walls (Crespo et al. 2007), Fourtakas et al. (2019) density diffusion with
      delta = 0.1 (the hydrostatic part removed, so the column starts in equilibrium).
      Measured at a = 0.1 m, a/dp = 20: Molteni & Colagrossi (2009) diffusion gives the same
      front (within 0.5 %) and a similar impact (fluid density 955-1071 against 935-1054
      kg/m³); neither is better, and Fourtakas keeps the initial column at rest.
    * Monaghan (1992) artificial viscosity, alpha = 0.02: the effective viscosity
      nu = alpha h c0 / 8 is 3.7e-4 m²/s at a = 0.1 m, a/dp = 20. Measured there:
      alpha = 0.01 moves the front by < 0.5 % but is noisier (density within +-0.9 % before
      the impact instead of +-0.7 %, down to 910 kg/m³ in it instead of 935); alpha = 0.05
      slows the front by about 1.5 %.
    * symplectic time integration, CFL 0.2.

    The front is not converged in dp: the numerical dissipation (artificial viscosity, DBC
    wall friction) falls with dp and the front speeds up, at about first order. With the
    +0.175 shift the largest lead over Martin & Moyce (a = 2.25 in, 0.5 <= T <= 2.5) is
    1.5 % at a/dp = 20, 5.1 % at 40 and 6.8 % at 80, all at the earliest points (T ~ 1) where
    the gate opening matters most (benchmarks/results/dambreak_martin_moyce.md).

    ``scene.meta`` holds the geometry and the time scale ``t_scale`` = sqrt(a / (2 g)), so
    T = t / t_scale.
    """
    a = _positive("column_width", column_width)
    height = _positive("column_height", column_height)
    dp = a / 40 if dp is None else _positive("dp", dp)
    length = 4.0 * a if tank_length is None else _positive("tank_length", tank_length)
    _require(length >= a, "tank_length", tank_length,
             f"must be at least the column width {a} m")
    _require(isinstance(wall_layers, int) and wall_layers >= 1, "wall_layers", wall_layers,
             "must be an integer >= 1")
    _require(a >= 4 * dp, "dp", dp, f"need at least 4 particles across the column width {a} m")
    _require(height >= 4 * dp, "dp", dp, f"need at least 4 particles over the height {height} m")
    for key, v in (("column_width", a), ("column_height", height), ("tank_length", length)):
        n = v / dp
        _require(abs(n - round(n)) < 1e-6 * max(1.0, n), key, v,
                 f"must be a whole number of particle spacings dp = {dp} m")
    c0 = 10.0 * math.sqrt(2.0 * g * height) if c0 is None else _positive("c0", c0)
    top = 3.0 * height if wall_height is None else _positive("wall_height", wall_height)
    _require(top >= height + 4 * dp, "wall_height", wall_height,
             "must exceed the column height by at least 4 dp")
    fluid = lattice(0.0, a, 0.0, height, dp)
    lw = wall_layers * dp
    bed = lattice(-lw, length + lw, -lw, 0.0, dp)
    left = lattice(-lw, 0.0, 0.0, top, dp)
    right = lattice(length, length + lw, 0.0, top, dp)
    walls = np.vstack([bed, left, right])
    rho_f = hydrostatic_density(height - fluid[:, 1], c0, g)
    wet = walls[:, 0] < a  # under or beside the column: hydrostatic, elsewhere rho0
    rho_w = np.where(wet, hydrostatic_density(height - walls[:, 1], c0, g), RHO0)
    p: dict[str, Any] = {
        "h": h_over_dp * dp, "dp": dp, "c0": c0, "gravity": [0.0, -g],
        "diffusion": "fourtakas", "delta": 0.1, "viscosity": "artificial", "alpha": 0.02,
        "wall_pressure": "dbc", "integrator": "symplectic",
    }
    p.update(params)
    meta = {
        "column_width": a, "column_height": height, "tank_length": length, "dp": dp,
        "h": p["h"], "c0": c0, "g": g, "wall_height": top, "x_wall": 0.0, "bed_y": 0.0,
        "t_scale": math.sqrt(a / (2.0 * g)),
    }
    return _assemble("dam_break", p, fluid, walls, rho_f, rho_w, dp, meta=meta)


def surge_front(
    position: np.ndarray,
    kind: np.ndarray,
    h: float,
    *,
    x_wall: float = 0.0,
    min_neighbours: int = 3,
    offset: float = 0.0,
) -> float:
    """Surge-front position Z: the largest x of the fluid particles that have at least
    ``min_neighbours`` other fluid particles within the kernel support 2h, measured from the
    back (left inner) wall at ``x_wall``:

        Z = max { x_i - x_wall : i fluid, #{j fluid, j != i, |r_i - r_j| <= 2h} >= min_neighbours }

    Isolated spray ahead of the surge is ignored. ``offset`` is added (e.g. dp/2 to count the
    front particle's own half spacing, so that Z = a exactly at t = 0); the default 0 is the
    usual SPH convention (PySPH, DualSPHysics). NaN if no particle qualifies.
    """
    pos = np.asarray(position, dtype=float)
    fl = pos[np.asarray(kind) == FLUID]
    if len(fl) == 0:
        return float("nan")
    tree = cKDTree(fl)
    counts = np.array([len(nb) - 1 for nb in tree.query_ball_point(fl, 2.0 * h)])
    ok = counts >= min_neighbours
    if not ok.any():
        return float("nan")
    return float(fl[ok, 0].max() - x_wall + offset)


def front_of(sim: Any, scene: Scene, **kwargs: Any) -> float:
    """:func:`surge_front` of a running :class:`sphflume.Simulation` built from ``scene``."""
    return surge_front(sim.field("position"), sim.field("kind"), scene.meta["h"],
                       x_wall=scene.meta["x_wall"], **kwargs)


def load_martin_moyce(series: str = "a2p25in", directory: Path | str | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(T, Z/a) of a digitised Martin & Moyce (1952) n² = 2 series, T = t sqrt(2 g / a).

    ``series``: 'a2p25in' (a = 2.25 in, PySPH's digitisation; the best-supported series),
    'a1p125in' (a = 1.125 in) or 'lethe' (Lethe's transcription). Rows sorted by T.
    """
    _require(series in MARTIN_MOYCE_FILES, "series", series,
             f"choose one of {', '.join(sorted(MARTIN_MOYCE_FILES))}")
    path = Path(directory or VALIDATION_DIR) / MARTIN_MOYCE_FILES[series]
    with open(path, encoding="utf-8") as fh:
        rows = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    header = [c.strip() for c in rows[0].split(",")]
    data = np.loadtxt(rows[1:], delimiter=",", ndmin=2)
    t_col = header.index("T_t_sqrt_2g_over_a")
    z_col = header.index("Z_over_a")
    order = np.argsort(data[:, t_col])
    return data[order, t_col], data[order, z_col]


def compare_with_martin_moyce(
    T_sim: np.ndarray, Z_sim: np.ndarray, *, shift: float = 0.0, T_range: tuple[float, float]
    = (0.5, 2.5), series: str = "a2p25in",
) -> dict[str, Any]:
    """Relative difference of a simulated front Z/a(T) from Martin & Moyce.

    The experiment is compared at T + ``shift`` (shift > 0: the experiment lags, as its clock
    includes the gate opening). Compared at the experimental points whose shifted time lies in
    ``T_range`` (no interpolation of the sparse data): the simulated front is interpolated
    linearly in T. Returns the points, the relative differences (Z_sim - Z_exp)/Z_exp, their
    RMS and largest magnitude.
    """
    T_exp, Z_exp = load_martin_moyce(series)
    T_s = np.asarray(T_sim, dtype=float)
    Z_s = np.asarray(Z_sim, dtype=float)
    T_at = T_exp - shift  # simulated time matching each experimental point
    sel = (T_at >= T_range[0]) & (T_at <= T_range[1]) & (T_at >= T_s.min()) & (T_at <= T_s.max())
    z_sim = np.interp(T_at[sel], T_s, Z_s)
    rel = (z_sim - Z_exp[sel]) / Z_exp[sel]
    return {
        "T_sim": T_at[sel], "T_exp": T_exp[sel], "Z_exp": Z_exp[sel], "Z_sim": z_sim,
        "rel": rel, "rms": float(np.sqrt(np.mean(rel**2))) if rel.size else float("nan"),
        "max": float(np.abs(rel).max()) if rel.size else float("nan"), "shift": shift,
        "series": series,
    }


def run_dam_break(
    scene: Scene, T_end: float, *, dT: float = 0.01, threads: int | None = None,
    **overrides: Any,
) -> dict[str, Any]:
    """Run ``scene`` to the dimensionless time ``T_end`` (T = t sqrt(2 g / a)) and record,
    every ``dT``: the front Z/a (:func:`front_of`), the fluid density range, the fluid extent,
    NaN, the particle count and the total mass. Returns a dict of arrays plus ``wall_time``
    [s], ``steps`` and the final ``sim``.
    """
    from sphflume.simulation import Simulation, set_threads

    if threads is not None:
        set_threads(threads)
    sim = Simulation.from_scene(scene, **overrides)
    m = scene.meta
    ts, a = m["t_scale"], m["column_width"]
    rec: dict[str, list[float]] = {k: [] for k in (
        "T", "Z_over_a", "rho_min", "rho_max", "x_min", "x_max", "y_min", "y_max", "nan",
        "n", "n_fluid", "mass")}
    t0 = _time.perf_counter()
    n_out = math.floor(T_end / dT + 1e-9)
    for i in range(1, n_out + 1):
        sim.advance(i * dT * ts)
        kind = sim.field("kind")
        f = kind == FLUID
        pos = sim.field("position")
        rho = sim.field("density")
        vel = sim.field("velocity")
        pf, rf = pos[f], rho[f]
        rec["T"].append(sim.time / ts)
        rec["Z_over_a"].append(front_of(sim, scene) / a)
        rec["rho_min"].append(float(rf.min()))
        rec["rho_max"].append(float(rf.max()))
        rec["x_min"].append(float(pf[:, 0].min()))
        rec["x_max"].append(float(pf[:, 0].max()))
        rec["y_min"].append(float(pf[:, 1].min()))
        rec["y_max"].append(float(pf[:, 1].max()))
        rec["nan"].append(float(not (np.isfinite(pos).all() and np.isfinite(vel).all()
                                     and np.isfinite(rho).all())))
        rec["n"].append(float(sim.size))
        rec["n_fluid"].append(float(np.count_nonzero(f)))
        rec["mass"].append(float(np.sort(sim.field("mass"))[::-1].sum()))
    out: dict[str, Any] = {k: np.asarray(v) for k, v in rec.items()}
    out["wall_time"] = _time.perf_counter() - t0
    out["steps"] = sim.step_count
    out["sim"] = sim
    return out
