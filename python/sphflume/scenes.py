"""Scene builders: particle arrays plus the parameters of a simulation.

Every builder returns a :class:`Scene`. Lengths in m, velocities in m/s, densities in kg/m³.
Fluid particles sit on a square lattice of spacing ``dp`` with their centres ``dp/2`` from
walls; wall particles continue the lattice for ``wall_layers`` layers, so the numerical wall
lies half a spacing beyond the last fluid row (at y = 0 for a bed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

FLUID, WALL = 0, 1
RHO0 = 1000.0
GAMMA = 7.0


@dataclass
class Scene:
    """Particle arrays and engine parameters of a scene."""

    name: str
    params: dict[str, Any]
    position: np.ndarray
    velocity: np.ndarray
    density: np.ndarray
    mass: np.ndarray
    kind: np.ndarray
    wall_velocity: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_fluid(self) -> int:
        return int(np.count_nonzero(self.kind == FLUID))

    @property
    def n_wall(self) -> int:
        return int(np.count_nonzero(self.kind == WALL))

    def summary(self) -> str:
        lines = [f"scene {self.name}: {self.n_fluid} fluid + {self.n_wall} wall particles"]
        for key in sorted(self.meta):
            lines.append(f"  {key} = {self.meta[key]}")
        return "\n".join(lines)


def _require(ok: bool, key: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ValueError(f"{key} = {value!r} is not allowed: {allowed}")


def _positive(key: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{key} = {value!r} is not allowed: must be a number") from None
    _require(math.isfinite(v) and v > 0, key, value, "must be a positive finite number")
    return v


def lattice(x0: float, x1: float, y0: float, y1: float, dp: float) -> np.ndarray:
    """Points (x0 + (i + 1/2) dp, y0 + (j + 1/2) dp) filling [x0, x1) x [y0, y1)."""
    nx = int(round((x1 - x0) / dp))
    ny = int(round((y1 - y0) / dp))
    xs = x0 + (np.arange(nx) + 0.5) * dp
    ys = y0 + (np.arange(ny) + 0.5) * dp
    X, Y = np.meshgrid(xs, ys)
    return np.column_stack([X.ravel(), Y.ravel()])


def hydrostatic_density(depth_below_surface: np.ndarray, c0: float, g: float,
                        rho0: float = RHO0) -> np.ndarray:
    """rho = rho0 (1 + p/B)^(1/gamma), p = rho0 g d (d < 0 gives rho0)."""
    b = c0 * c0 * rho0 / GAMMA
    p = rho0 * g * np.maximum(depth_below_surface, 0.0)
    return rho0 * (1.0 + p / b) ** (1.0 / GAMMA)


def _assemble(
    name: str,
    params: dict[str, Any],
    fluid: np.ndarray,
    walls: np.ndarray,
    rho_fluid: np.ndarray,
    rho_walls: np.ndarray,
    dp: float,
    fluid_velocity: np.ndarray | None = None,
    wall_velocity: np.ndarray | None = None,
    meta: dict[str, Any] | None = None,
    fluid_volume: float | None = None,
) -> Scene:
    n_f, n_w = len(fluid), len(walls)
    position = np.vstack([fluid, walls])
    velocity = np.zeros_like(position)
    if fluid_velocity is not None:
        velocity[:n_f] = fluid_velocity
    wvel = np.zeros_like(position)
    if wall_velocity is not None:
        wvel[n_f:] = wall_velocity
    kind = np.concatenate([np.full(n_f, FLUID), np.full(n_w, WALL)]).astype(np.int64)
    density = np.concatenate([rho_fluid, rho_walls])
    # m_a = rho_a dp^2, so that the particle volumes m/rho tile the initial lattice. A uniform
    # m = rho0 dp^2 with a hydrostatic initial density (DualSPHysics' choice) leaves the volumes
    # inconsistent with the spacing; measured on the still tank (40 rows, c0 = 10 sqrt(gH)) it
    # raised the settled bed-row pressure error from 1.1 % to 2.4 %.
    volume = np.full(n_f + n_w, dp * dp)
    if fluid_volume is not None:
        volume[:n_f] = fluid_volume
    mass = density * volume
    return Scene(name, params, position, velocity, density, mass, kind, wvel, meta or {})


def still_tank(
    depth: float = 0.4,
    width: float = 0.4,
    dp: float = 0.01,
    *,
    wall_layers: int = 3,
    h_over_dp: float = 1.5,
    c0: float | None = None,
    g: float = 9.81,
    **params: Any,
) -> Scene:
    """A rectangular tank of still water: the hydrostatic test.

    The tank's inner walls are x = 0, x = width and the bed y = 0; walls rise 4 dp above the
    water. Density starts hydrostatic. Defaults: c0 = 10 sqrt(g H), DBC walls, Fourtakas
    density diffusion, artificial viscosity alpha = 0.02 to damp the start-up waves.
    """
    depth = _positive("depth", depth)
    width = _positive("width", width)
    dp = _positive("dp", dp)
    _require(isinstance(wall_layers, int) and wall_layers >= 1, "wall_layers", wall_layers,
             "must be an integer >= 1")
    _require(depth >= 4 * dp, "dp", dp, f"need at least 4 particles over the depth {depth} m")
    c0 = 10.0 * math.sqrt(g * depth) if c0 is None else _positive("c0", c0)
    fluid = lattice(0.0, width, 0.0, depth, dp)
    top = depth + 4 * dp
    lw = wall_layers * dp
    bed = lattice(-lw, width + lw, -lw, 0.0, dp)
    left = lattice(-lw, 0.0, 0.0, top, dp)
    right = lattice(width, width + lw, 0.0, top, dp)
    walls = np.vstack([bed, left, right])
    rho_f = hydrostatic_density(depth - fluid[:, 1], c0, g)
    rho_w = hydrostatic_density(depth - walls[:, 1], c0, g)
    p: dict[str, Any] = {
        "h": h_over_dp * dp, "dp": dp, "c0": c0, "gravity": [0.0, -g],
        "diffusion": "fourtakas", "viscosity": "artificial", "alpha": 0.02,
        "wall_pressure": "dbc",
    }
    p.update(params)
    meta = {"depth": depth, "width": width, "dp": dp, "c0": c0, "g": g, "bed_y": 0.0}
    return _assemble("still_tank", p, fluid, walls, rho_f, rho_w, dp, meta=meta)


def poiseuille_channel(
    width: float = 1e-3,
    n_across: int = 30,
    *,
    body_force: float = 2e-4,
    nu: float = 1e-6,
    length_cells: int = 12,
    wall_layers: int = 3,
    h_over_dp: float = 1.5,
    c0: float | None = None,
    **params: Any,
) -> Scene:
    """Plane Poiseuille flow between walls y = 0 and y = width, periodic in x, driven by a
    body force (Morris, Fox & Zhu 1997: L = 1 mm, nu = 1e-6 m²/s, F = 2e-4 m/s², so
    u_max = F L²/(8 nu) = 2.5e-5 m/s and Re = 0.0125).

    Steady solution: u(y) = F/(2 nu) y (L - y). c0 defaults to 10 u_max.
    """
    width = _positive("width", width)
    body_force = _positive("body_force", body_force)
    nu = _positive("nu", nu)
    _require(isinstance(n_across, int) and n_across >= 6, "n_across", n_across,
             "must be an integer >= 6")
    _require(isinstance(length_cells, int) and length_cells >= 10, "length_cells", length_cells,
             "must be an integer >= 10 (the period must hold 3 kernel supports)")
    dp = width / n_across
    u_max = body_force * width**2 / (8 * nu)
    c0 = 10.0 * u_max if c0 is None else _positive("c0", c0)
    length = length_cells * dp
    fluid = lattice(0.0, length, 0.0, width, dp)
    lw = wall_layers * dp
    walls = np.vstack([lattice(0.0, length, -lw, 0.0, dp), lattice(0.0, length, width, width + lw, dp)])
    p: dict[str, Any] = {
        "h": h_over_dp * dp, "dp": dp, "c0": c0, "gravity": [body_force, 0.0], "nu0": nu,
        "diffusion": "none", "viscosity": "laminar", "no_slip": "adami", "periodic_x": True,
        "x_min": 0.0, "x_max": length,
    }
    p.update(params)
    meta = {"width": width, "dp": dp, "u_max": u_max, "nu": nu, "body_force": body_force,
            "c0": c0, "length": length}
    rho_f = np.full(len(fluid), RHO0)
    rho_w = np.full(len(walls), RHO0)
    return _assemble("poiseuille_channel", p, fluid, walls, rho_f, rho_w, dp, meta=meta)


def couette_channel(
    width: float = 1e-3,
    n_across: int = 30,
    *,
    wall_speed: float = 2.5e-5,
    nu: float = 1e-6,
    length_cells: int = 12,
    wall_layers: int = 3,
    h_over_dp: float = 1.5,
    c0: float | None = None,
    **params: Any,
) -> Scene:
    """Plane Couette flow started from rest: the wall y = width moves at ``wall_speed`` from
    t = 0 (its particles carry it as their prescribed velocity; Adami no-slip), the wall y = 0
    is at rest, periodic in x, no body force. Geometry and defaults as
    :func:`poiseuille_channel` (Morris, Fox & Zhu 1997 use U0 = 2.5e-5 m/s). Solution:
    :func:`couette_profile`. c0 defaults to 10 U0.
    """
    wall_speed = _positive("wall_speed", wall_speed)
    c0 = 10.0 * wall_speed if c0 is None else _positive("c0", c0)
    scene = poiseuille_channel(width, n_across, body_force=1.0, nu=nu, length_cells=length_cells,
                               wall_layers=wall_layers, h_over_dp=h_over_dp, c0=c0, **params)
    scene.name = "couette_channel"
    scene.params["gravity"] = [0.0, 0.0]
    top = (scene.kind == WALL) & (scene.position[:, 1] > width)
    scene.wall_velocity[top, 0] = wall_speed
    scene.meta = {"width": width, "dp": scene.meta["dp"], "wall_speed": wall_speed, "nu": nu,
                  "c0": c0, "length": scene.meta["length"]}
    return scene


def poiseuille_profile(y: np.ndarray, width: float, body_force: float, nu: float,
                       t: float | None = None, terms: int = 200) -> np.ndarray:
    """Plane Poiseuille profile: steady u(y) = F/(2 nu) y (L - y), or with ``t`` the start
    from rest (Morris, Fox & Zhu 1997, eq. 23):
    u = F/(2 nu) y (L - y) - sum_{k odd} 4 F L^2/(nu pi^3 k^3) sin(k pi y/L) exp(-k^2 pi^2 nu t/L^2).
    """
    y = np.asarray(y, dtype=float)
    u = body_force / (2 * nu) * y * (width - y)
    if t is not None:
        for k in range(1, 2 * terms, 2):
            lam = k * np.pi / width
            u = u - 4 * body_force / (nu * width * lam**3) * np.sin(lam * y) * np.exp(-nu * lam**2 * t)
    return u


def couette_profile(y: np.ndarray, width: float, wall_speed: float, nu: float,
                    t: float | None = None, terms: int = 400) -> np.ndarray:
    """Plane Couette profile: steady u = U0 y/L, or with ``t`` the start from rest,
    u = U0 y/L + sum_{n>=1} 2 U0 (-1)^n/(n pi) sin(n pi y/L) exp(-n^2 pi^2 nu t/L^2)."""
    y = np.asarray(y, dtype=float)
    u = wall_speed * y / width
    if t is not None:
        for n in range(1, terms):
            lam = n * np.pi / width
            u = u + 2 * wall_speed * (-1) ** n / (n * np.pi) * np.sin(lam * y) * np.exp(-nu * lam**2 * t)
    return u


def film_profile(y: np.ndarray, depth: float, g_slope: float, nu: float,
                 t: float | None = None, terms: int = 200) -> np.ndarray:
    """Laminar open channel (a film of depth H on a slope, no slip at y = 0, no stress at
    y = H), driven by the along-slope gravity G: steady u = G/nu (H y - y^2/2), or with ``t``
    the start from rest,
    u = G/nu (H y - y^2/2) - sum_{n>=0} 2 G/(nu H l_n^3) sin(l_n y) exp(-nu l_n^2 t),
    l_n = (2n + 1) pi/(2H).
    """
    y = np.asarray(y, dtype=float)
    u = g_slope / nu * (depth * y - y * y / 2)
    if t is not None:
        for n in range(terms):
            lam = (2 * n + 1) * np.pi / (2 * depth)
            u = u - 2 * g_slope / (nu * depth * lam**3) * np.sin(lam * y) * np.exp(-nu * lam**2 * t)
    return u
