"""The sloping open-channel flume over a rough bed (physics.md §6–§7, §11; paper §2.3).

Coordinates are aligned with the bed: x streamwise, y bed-normal, gravity
(g sinθ, −g cosθ) with tanθ = s. The numerical bed (top of the bed particles' reach) is y = 0;
``wall_layers`` rows of bed particles lie below it at spacing dp, and all of them carry the
streamwise ghost velocity u_g in the shear terms (laminar and SPS) while the continuity
equation sees their true velocity 0.

The fluid fills 0 < y < H on a lattice of dp streamwise and H/round(H/dp) bed-normal, so that
the initial depth is exactly H for any dp (H = 50 mm, dp = 4 mm gives 13 rows of 3.85 mm).
The flume length is a whole number of dp columns (:func:`lattice_length`): the x-seam, where a
particle leaving at x_max re-enters at x_min, then joins the lattice without a gap or an
overlap. A length of 4 H = 200 mm at dp = 3 mm (66.7 columns) used to be filled with 67
columns in 200 mm, so that the periodic bed had two columns 2 mm apart at the seam, a bump
the flow met once per pass. Measured on the periodic H50s2ks10(3) at u_g = -0.025 m/s, 8 s:
signed outer-flow error -19.0 % with the bump, -8.8 % in a 66-column (198 mm) flume, which
puts dp = 3 mm between dp = 4 mm (-0.7 %) and dp = 2 mm (-11.4 %).

Modes:
* ``periodic``: fully periodic in x, driven by gravity alone, a few H long, no buffers.
* ``buffers``: the paper's flume, inflow and outflow buffers 3 dp wide where the velocity is
  forced to U_buf and the state to hydrostatic; particles leaving the outflow re-enter at the
  inflow. The bed extends one kernel support beyond both ends. ``buffer_profile = "log_law"``
  forces U_buf u_log(y)/U_log instead of the paper's uniform U_buf; ``"measured"`` forces
  U_buf f(y) with f a measured profile of depth mean 1 (``flume.buffer_shape``), typically
  the periodic flume's, so that the flume receives a developed flow at its inflow.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from sphflume import ghost_formula, theory
from sphflume.case import (
    AUTO,
    VELOCITY_BOUND,
    Case,
    lattice_length,
    resolved_sps_form,
    with_resolved_sps_form,
)
from sphflume.case import loads as load_case_text
from sphflume.output.hdf5 import read_run
from sphflume.scenes import RHO0, Scene, _assemble, hydrostatic_density

MODES = ("periodic", "buffers")
BUFFER_PROFILES = ("uniform", "log_law", "measured")
#: Samples of the buffers' log-law shape over the depth (linear between them in the engine).
PROFILE_SAMPLES = 101


def log_law_shape(H: float, s: float, ks: float, *, g: float = theory.GRAVITY,
                  nu: float = theory.NU, samples: int = PROFILE_SAMPLES) -> list[float]:
    """u_log(y) / U_log at ``samples`` equally spaced heights over 0 <= y <= H, clipped at 0:
    the buffers' velocity shape for ``buffer_profile = "log_law"``, whose depth mean is
    U_buf (the same log law as the initial condition)."""
    y = np.linspace(0.0, H, samples)
    y[0] = 1e-3 * H  # the law diverges at the bed; no particle sits below dy/2 anyway
    u = np.maximum(theory.log_law(y, H, s, ks, g=g, nu=nu), 0.0)
    return [float(v) for v in u / theory.depth_mean_velocity(H, s, ks, g=g, nu=nu)]


def measured_shape(values: Sequence[float]) -> list[float]:
    """``values``, velocities at equally spaced heights from the bed to H (any scale), scaled
    so that the engine's shape (linear between the samples) has depth mean 1 over 0..H: the
    buffers' velocity shape for ``buffer_profile = "measured"``."""
    v = np.asarray(values, dtype=float)
    if v.ndim != 1 or v.size < 2 or not np.isfinite(v).all() or (v < 0).any() or not v.sum() > 0:
        raise ValueError(f"a measured buffer shape needs at least two finite velocities >= 0, "
                         f"not all 0; got {list(values)!r}")
    mean = float(np.sum(0.5 * (v[1:] + v[:-1]))) / (v.size - 1)  # trapezoid = the engine's
    return [float(x) for x in v / mean]


def shape_from_profile(y: ArrayLike, u: ArrayLike, H: float,
                       samples: int | None = None) -> list[float]:
    """A measured buffer shape from an averaged vertical profile: ``u`` at the bin centres
    ``y`` (above the numerical bed) interpolated onto ``samples`` equally spaced heights over
    0..H (default one per bin plus one), constant below the lowest centre and above the
    highest, and normalised by :func:`measured_shape`. Bins without particles (NaN) are
    skipped."""
    y_ = np.asarray(y, dtype=float)
    u_ = np.asarray(u, dtype=float)
    ok = np.isfinite(y_) & np.isfinite(u_)
    if ok.sum() < 2:
        raise ValueError("the profile has fewer than two bins with a velocity")
    n = int(samples) if samples is not None else int(y_.size) + 1
    if n < 2:
        raise ValueError(f"samples = {samples!r}: at least 2")
    heights = np.linspace(0.0, H, n)
    return measured_shape(np.maximum(np.interp(heights, y_[ok], u_[ok]), 0.0))


def shape_from_run(path: str | Path, samples: int | None = None) -> list[float]:
    """The measured buffer shape of a finished run's averaged profile (its folder or run file's
    ``/profiles``; H from the case it ran): typically the periodic flume of the same case, bed
    and dp, whose developed profile the buffered flume then receives at its inflow."""
    path = Path(path)
    if path.is_dir():
        path = path / "run.h5"
    if not path.is_file():
        raise ValueError(f"{path} does not exist (a run folder or its run.h5)")
    data = read_run(path)
    prof = data["profiles"]
    if "u" not in prof or "y" not in prof:
        raise ValueError(f"{path}: no averaged profile (/profiles/u); did the run reach its "
                         "spin-up?")
    case = load_case_text(str(data["attrs"]["case_toml"]), source=str(path))
    return shape_from_profile(prof["y"], prof["u"], case.flow.H, samples)


INITIAL = ("log_law", "uniform", "rest")


@dataclass(frozen=True)
class FlumeDerived:
    """Quantities derived from the case, printed by ``sphflume check`` and ``run``."""

    u_star: float
    re_star: float
    regime: str
    B: float
    U_mean: float
    u_surface: float
    froude: float
    c0: float
    h: float
    dy: float
    rows: int
    columns: int
    log_offset: float

    def lines(self) -> list[str]:
        return [
            f"u* = sqrt(g H s) = {self.u_star:.5f} m/s",
            f"Re* = u* ks / nu = {self.re_star:.1f} ({self.regime}), B = {self.B:.3f}",
            f"log-law depth mean U = {self.U_mean:.4f} m/s, u(H) = {self.u_surface:.4f} m/s, "
            f"Fr = {self.froude:.2f}",
            f"c0 = {self.c0:.3f} m/s, h = {self.h * 1e3:.3f} mm, "
            f"lattice {self.columns} x {self.rows} (dy = {self.dy * 1e3:.3f} mm)",
            f"log-law offset (reference bed below the numerical bed) = {self.log_offset * 1e3:.3f} mm",
        ]


def derive(H: float, s: float, ks: float, dp: float, length: float, *, h_over_dp: float = 1.5,
           c0: float | None = None, offset: bool = True, g: float = theory.GRAVITY,
           nu: float = theory.NU) -> FlumeDerived:
    u_star = theory.friction_velocity(H, s, g=g)
    re_star = theory.roughness_reynolds(H, s, ks, nu=nu, g=g)
    U = theory.depth_mean_velocity(H, s, ks, g=g, nu=nu)
    u_surf = float(theory.log_law(H, H, s, ks, g=g, nu=nu))
    # physics.md §4.3: c0 = 10 max(1.3 u_surface, sqrt(g H)).
    c0_auto = 10.0 * max(1.3 * u_surf, math.sqrt(g * H))
    rows = max(1, round(H / dp))
    return FlumeDerived(
        u_star=u_star, re_star=re_star, regime=theory.regime(re_star),
        B=float(theory.log_law_constant(re_star)), U_mean=U, u_surface=u_surf,
        froude=U / math.sqrt(g * H), c0=c0_auto if c0 is None else c0, h=h_over_dp * dp,
        dy=H / rows, rows=rows, columns=max(1, round(length / dp)),
        log_offset=theory.OFFSET_FRACTION * ks if offset else 0.0,
    )


def build_flume(
    H: float,
    s: float,
    ks: float,
    dp: float,
    *,
    mode: str = "periodic",
    length_H: float = 4.0,
    wall_layers: int = 3,
    ghost_velocity: float = 0.0,
    initial: str = "log_law",
    buffer_velocity: float | None = None,
    buffer_width_dp: float = 3.0,
    buffer_profile: str = "uniform",
    buffer_shape: Sequence[float] | None = None,
    buffer_bed_ramp_H: float = 0.0,
    buffer_bed_hold_H: float = 0.0,
    h_over_dp: float = 1.5,
    c0: float | None = None,
    offset: bool = True,
    g: float = theory.GRAVITY,
    nu: float = theory.NU,
    rho0: float = RHO0,
    **params: Any,
) -> Scene:
    """Particles and engine parameters of a flume; ``params`` override engine keys."""
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r} is not allowed; choose one of {', '.join(MODES)}")
    if buffer_profile not in BUFFER_PROFILES:
        raise ValueError(f"buffer_profile = {buffer_profile!r} is not allowed; choose one of "
                         f"{', '.join(BUFFER_PROFILES)}")
    if initial not in INITIAL:
        raise ValueError(f"initial = {initial!r} is not allowed; choose one of {', '.join(INITIAL)}")
    length = lattice_length(length_H * H, dp)
    d = derive(H, s, ks, dp, length, h_over_dp=h_over_dp, c0=c0, offset=offset, g=g, nu=nu)
    theta = math.atan(s)
    gx, gy = g * math.sin(theta), g * math.cos(theta)
    xs = (np.arange(d.columns) + 0.5) * dp
    ys = (np.arange(d.rows) + 0.5) * d.dy
    X, Y = np.meshgrid(xs, ys)
    fluid = np.column_stack([X.ravel(), Y.ravel()])
    extra = 0 if mode == "periodic" else math.ceil(2 * h_over_dp)  # bed beyond the ends
    wx = (np.arange(-extra, d.columns + extra) + 0.5) * dp
    wy = -(np.arange(wall_layers) + 0.5) * dp
    WX, WY = np.meshgrid(wx, wy)
    walls = np.column_stack([WX.ravel(), WY.ravel()])

    if initial == "log_law":
        u0 = np.maximum(theory.log_law(fluid[:, 1], H, s, ks, g=g, nu=nu), 0.0)
    elif initial == "uniform":
        u0 = np.full(len(fluid), d.U_mean)
    else:
        u0 = np.zeros(len(fluid))
    fluid_velocity = np.column_stack([u0, np.zeros_like(u0)])
    wall_velocity = np.column_stack([np.full(len(walls), ghost_velocity), np.zeros(len(walls))])
    U_buf = d.U_mean if buffer_velocity is None else buffer_velocity
    if buffer_profile == "log_law":
        shape: list[float] | None = log_law_shape(H, s, ks, g=g, nu=nu)
    elif buffer_profile == "measured":
        if buffer_shape is None:
            raise ValueError("buffer_profile = 'measured' needs buffer_shape")
        shape = measured_shape(buffer_shape)
    else:
        shape = None
    if mode == "buffers" and buffer_bed_ramp_H > 0:
        # The bed under the inflow buffer shows the shear terms the buffer's near-bed velocity
        # (its lowest row's), and past the buffer it ramps to u_g: the plug's bottom row is
        # then not stopped at once by a bed at u_g, which threw it up over the near-bed fluid
        # and compressed the bed column at that corner (boundaries/buffers.hpp).
        u_low = U_buf * (float(np.interp(ys[0] / H, np.linspace(0, 1, len(shape)), shape))
                         if shape is not None else 1.0)
        xi = (walls[:, 0] - buffer_width_dp * dp) / (buffer_bed_ramp_H * H)
        ramp = np.where(xi <= 0, 1.0, np.where(xi >= 1, 0.0, 0.5 * (1 + np.cos(np.pi * xi))))
        wall_velocity[:, 0] = ghost_velocity + (u_low - ghost_velocity) * ramp
    rho_f = hydrostatic_density(H - fluid[:, 1], d.c0, gy, rho0)
    rho_w = hydrostatic_density(H - walls[:, 1], d.c0, gy, rho0)

    p: dict[str, Any] = {
        "h": d.h, "dp": dp, "c0": d.c0, "gravity": [gx, -gy], "nu0": nu, "rho0": rho0,
        "diffusion": "fourtakas", "viscosity": "laminar", "turbulence": "mixing_length",
        "depth": H, "bed_y": 0.0, "log_offset": d.log_offset, "wall_pressure": "dbc",
        "no_slip": "prescribed", "integrator": "symplectic", "x_min": 0.0, "x_max": length,
    }
    if mode == "periodic":
        p["periodic_x"] = True
    else:
        p.update(buffers=True, buffer_width=buffer_width_dp * dp, buffer_velocity=U_buf,
                 buffer_bed_hold=buffer_bed_hold_H * H)
        if shape is not None:
            p["buffer_profile"] = shape
    p.update(params)
    meta = {
        "H": H, "s": s, "ks": ks, "dp": dp, "mode": mode, "length": length,
        "ghost_velocity": ghost_velocity, "wall_layers": wall_layers, "g": g, "nu": nu,
        "rho0": rho0, "derived": d,
    }
    if mode == "buffers":
        meta["buffer_velocity"] = p["buffer_velocity"]
    return _assemble(f"flume_{mode}", p, fluid, walls, rho_f, rho_w, dp,
                     fluid_velocity=fluid_velocity, wall_velocity=wall_velocity, meta=meta,
                     fluid_volume=dp * d.dy)


# -- the flume of a case --------------------------------------------------------------------

def ghost_velocity_estimate(case: Case, formula_path: str | Path | None = None
                            ) -> tuple[float, float]:
    """(u_g, expected error) [m/s] of sphflume's fitted formula for the case's H, s, ks, dp,
    g and nu (:func:`sphflume.ghost_formula.estimate`): the shipped formula of the SPS form
    the case runs (turbulence.sps_form resolved), or ``formula_path``, another formula file."""
    f = case.flow
    form = resolved_sps_form(case)
    if formula_path is not None:
        made = ghost_formula.load_data(formula_path)["source"].get("sps_form", "stress")
        if made != form:
            raise ValueError(f"the formula file {formula_path} was fitted on runs of the {made} "
                             f"SPS form and the case runs the {form} form "
                             "(turbulence.sps_form): their u_g differ for one flow; set "
                             f"turbulence.sps_form = \"{made}\" or fit the {form} form's rows")
    return ghost_formula.estimate(f.H, f.s, f.ks, case.numerics.dp, f.g, f.nu,
                                  path=formula_path, sps_form=form)


def resolved_ghost_velocity(case: Case, formula_path: str | Path | None = None) -> float:
    """flume.ghost_velocity as a number [m/s]: "auto" is the fitted formula's estimate. An
    estimate far outside the u_g/u* the formula was fitted on (ghost_formula.explain's
    ``beyond_targets``) or beyond the velocity bound is refused on the ghost-velocity bed;
    for the wall function, whose nodes only start there, it is brought to the nearest end
    of the fitted range."""
    u = case.flume.ghost_velocity
    if u != AUTO:
        return float(u)
    u_g, _err = ghost_velocity_estimate(case, formula_path)
    f = case.flow
    e = ghost_formula.explain(f.H, f.s, f.ks, case.numerics.dp, f.g, f.nu, path=formula_path,
                              sps_form=resolved_sps_form(case))
    if e["beyond_targets"] and case.flume.bed == "wall_function":
        # only the nodes' start: the nearest end of the range the formula was fitted on
        lo, hi = e["u_g_over_u_star_trained"]
        u_g = min(max(e["u_g_over_u_star"], lo), hi) * math.sqrt(f.g * f.H * f.s)
    elif e["beyond_targets"]:
        lo, hi = e["u_g_over_u_star_trained"]
        raise ValueError(
            f"flume.ghost_velocity = auto: the fitted formula ({e['sps_form']} SPS form, "
            f"{e['fit']}) gives u_g/u* = {e['u_g_over_u_star']:+.3g} for this case, far outside "
            f"the {lo:.3g} to {hi:.3g} of the cases it was fitted on (an extrapolation: "
            f"{', '.join(e['outside']) or 'its inputs'} outside the fitted range); use "
            "flume.bed = \"wall_function\", which needs no u_g, or give flume.ghost_velocity a "
            "number, or calibrate it (`sphflume calibrate`)")
    U_log = theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu)
    if not (math.isfinite(u_g) and abs(u_g) <= VELOCITY_BOUND * U_log):
        # the same bound as for a number (sphflume.case): an extrapolation gone astray
        raise ValueError(f"flume.ghost_velocity = auto: the fitted formula gives u_g = {u_g:+.4g} "
                         f"m/s for this case, beyond {VELOCITY_BOUND:g} times the log-law depth mean "
                         f"{U_log:.4g} m/s (an extrapolation far outside the calibrated grid, "
                         "`sphflume check` lists the inputs outside it); give flume.ghost_velocity "
                         "a number, or calibrate it (`sphflume calibrate`)")
    return u_g


def with_resolved_ghost_velocity(case: Case, formula_path: str | Path | None = None) -> Case:
    """The case with flume.ghost_velocity a number (a copy if it was "auto"), and
    turbulence.sps_form pinned to the form "auto" resolved to with u_g = "auto" (the form
    whose formula gave the number: a number alone would resolve to the stress form)."""
    if case.flume.ghost_velocity != AUTO:
        return case
    u_g = resolved_ghost_velocity(case, formula_path)
    return with_resolved_sps_form(case).replace(flume={"ghost_velocity": u_g})


def scene_from_case(case: Case) -> Scene:
    """The flume (particles and engine parameters) of a resolved case; flume.ghost_velocity =
    "auto" is resolved here, from the fitted formula (the case keeps the word, the run
    file's /results holds the value used)."""
    f, n, fl, t = case.flow, case.numerics, case.flume, case.turbulence
    engine = {
        "kernel": n.kernel, "integrator": n.integrator, "cfl": n.cfl,
        "diffusion": n.diffusion, "delta": n.delta, "pressure_form": n.pressure_form,
        "wall_pressure": n.wall_pressure, "no_slip": n.no_slip,
        "viscosity": n.viscosity, "alpha": n.alpha,
        "wall_average_time": n.wall_average_time,
        "symmetric_pairs": n.pair_loop == "symmetric",
        "turbulence": t.model, "cs": t.cs, "ci": t.ci, "coles_pi": t.coles_pi,
        "sps_lagged": t.stress_update == "lagged", "sps_form": resolved_sps_form(case),
        "wall_force": True,
    }
    ghost = resolved_ghost_velocity(case)
    if fl.bed == "wall_function":
        # The law of the wall sets the bed stress (boundaries/wall_function.hpp). Ghost form:
        # the nodes' u_g start at the case's; force form: the bed particles keep their true
        # velocity 0 in the SPS strain rate.
        if fl.wall_function_form == "force":
            ghost = 0.0
        engine.update(bed="wall_function", roughness=f.ks,
                      wall_function_form=fl.wall_function_form,
                      wall_function_response=fl.wall_function_response,
                      wall_function_height=fl.wall_function_height * f.H,
                      wall_function_band=fl.wall_function_band * f.H,
                      wall_function_spacing=fl.wall_function_spacing * f.H,
                      wall_function_filter=fl.wall_function_filter,
                      wall_function_offset=theory.OFFSET_FRACTION * f.ks
                      if fl.wall_function_offset else 0.0)
    return build_flume(
        f.H, f.s, f.ks, n.dp, mode=fl.mode, length_H=fl.length_H,
        wall_layers=fl.wall_layers, ghost_velocity=ghost,
        initial=fl.initial,
        buffer_velocity=None if fl.buffer_velocity == AUTO else float(fl.buffer_velocity),
        buffer_width_dp=fl.buffer_width_dp, buffer_profile=fl.buffer_profile,
        buffer_shape=fl.buffer_shape or None,
        buffer_bed_ramp_H=fl.buffer_bed_ramp_H if fl.bed == "ghost_velocity" else 0.0,
        buffer_bed_hold_H=fl.buffer_bed_hold_H,
        h_over_dp=n.h_over_dp, c0=None if n.c0 == AUTO else float(n.c0), offset=t.offset,
        g=f.g, nu=f.nu, rho0=f.rho0, **engine,
    )


def x_window(case: Case) -> tuple[float, float]:
    """The streamwise window [x0, x1) of the averaged profile [m]."""
    H, fl, xw = case.flow.H, case.flume, case.run.x_window_H
    if isinstance(xw, list):
        return (xw[0] * H, xw[1] * H)
    if fl.mode == "periodic":
        return (0.0, lattice_length(fl.length_H * H, case.numerics.dp))
    # buffers: the developed test section around x = 40 H (paper §3.1), clipped to the flume
    L = fl.length_H
    lo, hi = (35.0, 45.0) if L >= 50 else (0.6 * L, 0.8 * L)
    return (lo * H, hi * H)


def station_windows(case: Case) -> list[tuple[float, tuple[float, float]]]:
    """The profile stations along the flume: (centre in H, window [x0, x1) in m)."""
    H, fl, r = case.flow.H, case.flume, case.run
    st = r.stations_H
    if not isinstance(st, list):
        st = [10.0, 20.0, 30.0, 40.0] if fl.mode == "buffers" and fl.length_H >= 50 else []
    half = 0.5 * r.station_width_H
    return [(float(x), ((x - half) * H, (x + half) * H)) for x in st]


def gauge_positions(case: Case) -> list[float]:
    """Streamwise positions of the water-level gauges [m]."""
    H, L, g = case.flow.H, case.flume.length_H, case.run.gauges_H
    if isinstance(g, list):
        return [x * H for x in g]
    if case.flume.mode == "buffers" and L >= 50:
        # WG1-WG4 of the paper's Table 1 sit at 50-80 H on the 100 H layout; on the 50 H
        # flume the equivalent positions are 25, 30, 35 and 40 H (half-way and beyond).
        return [x * H for x in (25.0, 30.0, 35.0, 40.0)]
    return [x * L * H for x in (0.2, 0.4, 0.6, 0.8)]
