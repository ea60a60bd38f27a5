"""Probes: water-level gauges, time- and space-averaged vertical profiles, shear stresses,
mixing length, profile error by zone and the convergence of the running mean.

All probes work on plain arrays (positions, velocities, ...) so they can be tested on
synthetic particle fields with a known answer; :func:`snapshot` takes those arrays from a
simulation. Heights are measured from the numerical bed y = 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from sphflume import theory


def wendland_c2(r: np.ndarray, h: float) -> np.ndarray:
    """2D Wendland C2 kernel, alpha = 7/(4 pi h^2), support 2h (physics.md §2)."""
    q = np.asarray(r, dtype=float) / h
    t = np.clip(1.0 - q / 2.0, 0.0, None)
    return 7.0 / (4.0 * np.pi * h * h) * t**4 * (2.0 * q + 1.0)


def gauge_tilt(x: ArrayLike, depth: ArrayLike, H: float) -> float:
    """(h_last - h_first)/H of the least-squares line through the finite gauge depths; NaN
    with fewer than two."""
    x = np.asarray(x, dtype=float)
    d = np.asarray(depth, dtype=float)
    ok = np.isfinite(d)
    if ok.sum() < 2:
        return float("nan")
    slope = np.polyfit(x[ok], d[ok], 1)[0]
    return float(slope * (x[ok].max() - x[ok].min()) / H)


def free_surface_elevation(
    position: np.ndarray, mass: np.ndarray, x_gauges: Sequence[float], h: float, rho0: float,
    *, density: np.ndarray | None = None, width: float | None = None, bed: float = 0.0,
    period: float | None = None, method: str = "volume", threshold: float = 0.5,
    resolution: float | None = None, weight: np.ndarray | None = None,
) -> np.ndarray:
    """Free-surface elevation at each gauge x.

    ``method="volume"`` (default): the elevation is ``bed`` plus the fluid volume per unit
    length of a vertical strip of ``width`` (default 4h) centred on the gauge, each particle
    counted with its volume V_b = m_b/rho_b (``density``; rho0 when it is not given) as a
    square cell of side sqrt(V_b) and weighted by the share of the cell inside the strip:

        d(x_g) = (1/width) sum_b V_b |[x_b - s_b/2, x_b + s_b/2] ∩ [x_g - width/2, x_g + width/2]| / s_b

    For particles whose cells tile the column (the initial lattice) this is the depth exactly,
    whatever the strip's phase; for a disordered column it is the mean depth over the strip,
    unbiased. The weight is continuous in the particle positions (no jumps as particles cross
    the strip's edges). The kernel mass threshold read a still flume ~0.1 dp high once the
    lattice disordered: the surface particles spread while their m/rho stays the same. A smooth
    kernel in place of the cell weight is not exact on a lattice: the 1D lattice sum of a
    Wendland C2 weight of half-width R misses 1 by up to (dp/R)^4 (1e-3 at R = 4 dp).
    It counts all fluid above the bed in the strip, so it assumes a single-valued surface
    over a fluid column that starts at ``bed`` (a flume: the fluid lattice starts at the
    numerical bed).

    ``method="threshold"``: along the vertical through the gauge, the kernel-summed density
    sum_b m_b W(|r - r_b|, h) is evaluated every ``resolution`` (default h/8); the elevation is
    the highest point where it is at least ``threshold`` rho0 (linear interpolation between
    samples). With a full kernel below and none above, the half-mass point of a flat lattice
    surface is the surface itself.

    ``weight`` (volume method only) multiplies each particle's volume: with the buffers'
    velocity shape f(y_b) the result less ``bed`` is int_0^h f dy of the strip's particles,
    the depth that the buffers' discharge is U_buf times (sphflume.level.DischargeHook).

    ``period`` makes x periodic. NaN where no fluid is found.
    """
    pos = np.asarray(position, dtype=float)
    m = np.asarray(mass, dtype=float)
    if method == "volume":
        w = 4.0 * h if width is None else float(width)
        if not (np.isfinite(w) and w > 0):
            raise ValueError(f"width = {width!r} is not allowed: must be a positive length")
        rho = np.full(len(m), float(rho0)) if density is None else np.asarray(density, float)
        vol = m / rho
        side = np.sqrt(vol)
        weighted = vol if weight is None else vol * np.asarray(weight, dtype=float)
        out = np.full(len(x_gauges), np.nan)
        for gi, xg in enumerate(x_gauges):
            dx = pos[:, 0] - float(xg)
            if period is not None:
                dx -= period * np.round(dx / period)
            # Overlap of [dx - s/2, dx + s/2] with [-w/2, w/2].
            overlap = np.clip(np.minimum(dx + side / 2, w / 2) - np.maximum(dx - side / 2, -w / 2),
                              0.0, None)
            if not overlap.any():
                continue
            out[gi] = bed + float(np.sum(weighted * overlap / side)) / w
        return out
    if method != "threshold":
        raise ValueError(f"method = {method!r} is not allowed: 'volume' or 'threshold'")
    if weight is not None:
        raise ValueError("weight is read by method = 'volume' only")
    res = h / 8.0 if resolution is None else resolution
    pts = pos.copy()
    if period is not None:
        pts = np.vstack([pts, pts + [period, 0.0], pts - [period, 0.0]])
        m = np.concatenate([m, m, m])
    tree = cKDTree(pts)
    y_lo, y_hi = pos[:, 1].min() - 2 * h, pos[:, 1].max() + 2 * h
    ys = np.arange(y_lo, y_hi + res, res)
    out = np.full(len(x_gauges), np.nan)
    for gi, xg in enumerate(x_gauges):
        probe = np.column_stack([np.full_like(ys, float(xg)), ys])
        rho = np.zeros(len(ys))
        for i, nb in enumerate(tree.query_ball_point(probe, 2 * h)):
            if nb:
                d = np.hypot(*(pts[nb] - probe[i]).T)
                rho[i] = np.sum(m[nb] * wendland_c2(d, h))
        above = rho >= threshold * rho0
        if not above.any():
            continue
        k = int(np.nonzero(above)[0].max())
        if k + 1 < len(ys):
            r0, r1 = rho[k], rho[k + 1]
            frac = (r0 - threshold * rho0) / (r0 - r1) if r0 != r1 else 0.0
            out[gi] = ys[k] + frac * res
        else:
            out[gi] = ys[k]
    return out


@dataclass
class ProfileAccumulator:
    """Time- and space-averaged vertical profiles in bins of height.

    Each sample adds, per bin and over particles in the x-window, the counts and sums of u, v,
    u², v², uv and of the modelled SPS shear stress tau_xy/rho. Averages are ensemble means
    over all particle samples in a bin; the resolved Reynolds stress is
    -<u'v'> = -(<uv> - <u><v>).
    """

    y_edges: np.ndarray
    x_window: tuple[float, float] | None = None
    count: np.ndarray = field(init=False)
    sums: dict[str, np.ndarray] = field(init=False)
    samples: int = 0
    times: list[float] = field(default_factory=list)

    KEYS = ("u", "v", "uu", "vv", "uv", "tau_sps")
    flux_sum: np.ndarray | None = None  # pair-force flux across each edge [m^2/s^2]
    flux_samples: int = 0
    # Least-squares sums of the per-sample bin means against time, for d<u>/dt per bin.
    trend: dict[str, np.ndarray] | None = None

    def __post_init__(self) -> None:
        self.y_edges = np.asarray(self.y_edges, dtype=float)
        nb = len(self.y_edges) - 1
        if nb < 1 or np.any(np.diff(self.y_edges) <= 0):
            raise ValueError("y_edges must be increasing with at least 2 edges")
        self.count = np.zeros(nb)
        self.sums = {k: np.zeros(nb) for k in self.KEYS}

    @property
    def y(self) -> np.ndarray:
        return 0.5 * (self.y_edges[1:] + self.y_edges[:-1])

    def add(self, position: np.ndarray, velocity: np.ndarray, tau_sps_xy: np.ndarray | None = None,
            time: float | None = None) -> None:
        x, y = position[:, 0], position[:, 1]
        sel = np.ones(len(x), dtype=bool)
        if self.x_window is not None:
            sel &= (x >= self.x_window[0]) & (x < self.x_window[1])
        idx = np.searchsorted(self.y_edges, y[sel], side="right") - 1
        ok = (idx >= 0) & (idx < len(self.count))
        idx = idx[ok]
        u = velocity[sel, 0][ok]
        v = velocity[sel, 1][ok]
        nb = len(self.count)
        self.count += np.bincount(idx, minlength=nb)
        vals = {"u": u, "v": v, "uu": u * u, "vv": v * v, "uv": u * v}
        vals["tau_sps"] = np.zeros_like(u) if tau_sps_xy is None else tau_sps_xy[sel][ok]
        for k, arr in vals.items():
            self.sums[k] += np.bincount(idx, weights=arr, minlength=nb)
        self.samples += 1
        if time is not None:
            self.times.append(float(time))
            cnt = np.bincount(idx, minlength=nb)
            ub = np.bincount(idx, weights=u, minlength=nb) / np.maximum(cnt, 1)
            has = (cnt > 0).astype(float)
            if self.trend is None:
                self.trend = {k: np.zeros(nb) for k in ("n", "t", "tt", "u", "tu")}
            tr, t = self.trend, float(time)
            tr["n"] += has
            tr["t"] += has * t
            tr["tt"] += has * t * t
            tr["u"] += has * ub
            tr["tu"] += has * t * ub

    def add_flux(self, tau_edges: np.ndarray) -> None:
        """Add one sample of the pair-force shear flux tau/rho at each edge (see
        ``Simulation.shear_stress_flux``)."""
        tau_edges = np.asarray(tau_edges, dtype=float)
        if tau_edges.shape != self.y_edges.shape:
            raise ValueError("flux sample must have one value per edge")
        self.flux_sum = tau_edges.copy() if self.flux_sum is None else self.flux_sum + tau_edges
        self.flux_samples += 1

    def mean(self, key: str) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.count > 0, self.sums[key] / np.maximum(self.count, 1), np.nan)

    def profiles(self, nu: float = theory.NU) -> dict[str, np.ndarray]:
        """u, v and the shear stresses [m²/s²]: resolved -<u'v'>, the particles' modelled SPS
        stress, viscous nu du/dy, the pair-force flux (``tau_pair``, which contains the
        discrete SPS and viscous forces) and ``tau_total`` = tau_pair + resolved."""
        u, v = self.mean("u"), self.mean("v")
        resolved = -(self.mean("uv") - u * v)
        dudy = np.gradient(u, self.y) if len(u) > 1 else np.zeros_like(u)
        viscous = nu * dudy
        sps = self.mean("tau_sps")
        if self.flux_sum is not None and self.flux_samples > 0:
            # The stress the discrete momentum equation transmits (pair forces across the bin
            # edges, averaged to the bin centre) plus the advective part.
            fe = self.flux_sum / self.flux_samples
            pair = 0.5 * (fe[1:] + fe[:-1])
        else:
            pair = sps + viscous
        total = resolved + pair
        # Unsteadiness: rho d<u>/dt integrated from the surface down is the part of the driving
        # force that accelerates the fluid above y instead of being transmitted as stress, so
        # tau_total + tau_unsteady = g s (H - y) holds even while the flow still drifts.
        dudt = np.full(len(u), np.nan)
        if self.trend is not None:
            tr = self.trend
            with np.errstate(invalid="ignore", divide="ignore"):
                var = tr["tt"] - tr["t"] ** 2 / np.maximum(tr["n"], 1)
                cov = tr["tu"] - tr["t"] * tr["u"] / np.maximum(tr["n"], 1)
                dudt = np.where((tr["n"] > 2) & (var > 0), cov / var, np.nan)
        widths = np.diff(self.y_edges)
        a = np.nan_to_num(dudt) * widths
        # integral from the bin centre to the top edge: half the own bin plus all bins above
        unsteady = np.cumsum(a[::-1])[::-1] - 0.5 * a
        turbulent = np.clip(resolved + sps, 0.0, None)
        with np.errstate(invalid="ignore", divide="ignore"):
            lm = np.where(np.abs(dudy) > 0, np.sqrt(turbulent) / np.abs(dudy), np.nan)
        return {
            "y": self.y, "count": self.count.copy(), "u": u, "v": v,
            "u_rms": np.sqrt(np.clip(self.mean("uu") - u * u, 0, None)),
            "v_rms": np.sqrt(np.clip(self.mean("vv") - v * v, 0, None)),
            "tau_resolved": resolved, "tau_sps": sps, "tau_viscous": viscous,
            "tau_pair": pair, "tau_total": total, "dudt": dudt, "tau_unsteady": unsteady,
            "tau_balance": total + unsteady, "dudy": dudy, "mixing_length": lm,
        }

    # checkpoint support
    def state(self) -> dict[str, Any]:
        st = {"count": self.count.copy(), **{f"sum_{k}": v.copy() for k, v in self.sums.items()},
              "samples": self.samples, "times": np.asarray(self.times),
              "flux_samples": self.flux_samples}
        if self.flux_sum is not None:
            st["flux_sum"] = self.flux_sum.copy()
        if self.trend is not None:
            st.update({f"trend_{k}": v.copy() for k, v in self.trend.items()})
        return st

    def load_state(self, st: dict[str, Any]) -> None:
        self.count = np.asarray(st["count"], dtype=float).copy()
        for k in self.KEYS:
            self.sums[k] = np.asarray(st[f"sum_{k}"], dtype=float).copy()
        self.samples = int(st["samples"])
        self.times = [float(t) for t in np.asarray(st["times"]).ravel()]
        self.flux_samples = int(st.get("flux_samples", 0))
        self.flux_sum = np.asarray(st["flux_sum"], dtype=float).copy() if "flux_sum" in st else None
        keys = ("n", "t", "tt", "u", "tu")
        self.trend = ({k: np.asarray(st[f"trend_{k}"], dtype=float).copy() for k in keys}
                      if "trend_n" in st else None)


def running_mean_rsd(series: ArrayLike, window: int) -> np.ndarray:
    """Relative standard deviation of the running mean over the trailing ``window`` samples
    (paper Fig. 6b): rsd_k = std(M_{k-w+1..k}) / |M_k|, M_k = mean(series[:k+1])."""
    s = np.asarray(series, dtype=float)
    if window < 2:
        raise ValueError("window must be >= 2 samples")
    run = np.cumsum(s) / np.arange(1, len(s) + 1)
    out = np.full(len(s), np.nan)
    for k in range(window - 1, len(s)):
        w = run[k - window + 1 : k + 1]
        out[k] = np.std(w) / abs(run[k]) if run[k] != 0 else np.nan
    return out


def profile_errors(y: np.ndarray, u: np.ndarray, H: float, s: float, ks: float, *,
                   offset: bool = False, wake: float = 0.0, g: float = theory.GRAVITY,
                   nu: float = theory.NU) -> dict[str, float]:
    """Mean relative error of u(y) against the log law, by the paper's zones."""
    ok = (y > 0) & (y <= H) & np.isfinite(u)
    u_th = np.full_like(u, np.nan)
    u_th[ok] = theory.log_law(y[ok], H, s, ks, offset=offset, wake=wake, g=g, nu=nu)
    sel = ok & (u_th > 0)
    return theory.mean_relative_error_by_zone(y[sel], u[sel], u_th[sel], H)


#: Lower edge (y/H) of the outer flow, the zone the wall function is meant to reproduce
#: (the main and near-surface zones of the paper's error, y >= 0.2 H).
OUTER_XI = 0.2


def outer_relative_error(y: np.ndarray, u: np.ndarray, H: float, s: float, ks: float, *,
                         g: float = theory.GRAVITY, nu: float = theory.NU) -> float:
    """Signed outer-flow error mean((u - u_log(y)) / u_log(y)) over the points with
    y >= 0.2 H and a finite u (heights above H count at H; NaN when there are none).

    The points are particles (the calibration controller, every sample) or the bins of an
    averaged profile (the search over runs); it is monotone in the ghost velocity u_g.
    """
    y = np.asarray(y, dtype=float)
    u = np.asarray(u, dtype=float)
    sel = (y >= OUTER_XI * H) & np.isfinite(u)
    if not sel.any():
        return float("nan")
    u_log = theory.log_law(np.minimum(y[sel], H), H, s, ks, g=g, nu=nu)
    return float(np.mean(u[sel] / u_log - 1))


def snapshot(sim: Any) -> dict[str, np.ndarray]:
    """Fluid-particle arrays of a simulation for the probes (copies)."""
    f = sim.is_fluid
    out = {
        "position": sim.field("position")[f].copy(),
        "velocity": sim.field("velocity")[f].copy(),
        "mass": sim.field("mass")[f].copy(),
        "density": sim.field("density")[f].copy(),
    }
    if "sps_stress" in sim.field_names:
        # The engine stores tau/rho^2; the profile wants tau_xy/rho.
        out["tau_sps_xy"] = sim.field("sps_stress")[f][:, 1] * out["density"]
    return out
