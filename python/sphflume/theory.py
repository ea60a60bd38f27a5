"""Theoretical open-channel flow profiles used to validate the SPH solver.

Everything here is closed-form and pure Python (numpy / scipy). The formulas
follow the project specification ``physics.md`` (sections cited in each
docstring), which in turn follows

* I. Nezu and H. Nakagawa (1993), *Turbulence in Open-Channel Flows*,
  IAHR Monograph, Balkema (log law, log-wake law, mixing length, eddy
  viscosity, total shear stress, turbulence intensities), and
* Y. Shi, J. Wei, S. Li, P. Song, B. Zhang (2019), "A Meshless WCSPH Boundary
  Treatment for Open-Channel Flow over Small-Scale Rough Bed",
  *Mathematical Problems in Engineering* 2019:1573049,
  doi:10.1155/2019/1573049 (wall function with roughness offset, B(Re*),
  EPR-MOGA ghost velocity, zonal mean relative error, case grid).

Conventions (physics.md §1): SI units; ``y`` is bed-normal, ``H`` the flow
depth, ``s`` the bed slope, ``ks`` the Nikuradse equivalent sand roughness,
``u* = sqrt(g H s)``, ``Re* = u* ks / nu`` and ``xi = y / H``. Defaults are
``kappa = 0.41``, ``g = 9.81 m/s^2`` and ``nu = 1e-6 m^2/s`` (physics.md §12).

Scalar inputs give Python ``float`` results; array inputs give numpy arrays
(numpy broadcasting applies).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "GRAVITY",
    "KAPPA",
    "NU",
    "OFFSET_FRACTION",
    "UnverifiedFormulaWarning",
    "conditions_table",
    "depth_mean_velocity",
    "eddy_viscosity",
    "epr_ghost_velocity",
    "friction_velocity",
    "froude_number",
    "log_law",
    "log_law_constant",
    "mean_relative_error_by_zone",
    "mixing_length",
    "regime",
    "roughness_reynolds",
    "total_shear_stress",
    "turbulence_intensities",
]

KAPPA: float = 0.41
"""von Karman constant (physics.md §7, §12)."""
GRAVITY: float = 9.81
"""Gravitational acceleration in m/s^2 (physics.md §11.1)."""
NU: float = 1e-6
"""Kinematic viscosity of water in m^2/s (physics.md §1, §12)."""
OFFSET_FRACTION: float = 0.25
"""Delta y / ks: drop from the numerical bed to the log-law origin (physics.md §7)."""

#: Regime boundaries in Re* (physics.md §7, eq. 13).
RE_SMOOTH: float = 5.0
RE_ROUGH: float = 70.0

#: Zone limits in y/H of the paper's zonal mean relative error (physics.md §10).
ZONE_INNER_TOP: float = 0.2
ZONE_SURFACE_BOTTOM: float = 0.8
#: Absolute slack in y/H at the zone limits, to absorb floating-point rounding.
ZONE_TOLERANCE: float = 1e-12

#: Hydraulic conditions of the paper's case grid (physics.md §11, §11.1).
GRID_KS: tuple[float, ...] = (0.00005, 0.001, 0.002, 0.01)
GRID_H: tuple[float, ...] = (0.05, 0.08, 0.1)
GRID_S: tuple[float, ...] = (0.001, 0.002, 0.004)
GRID_DP_MM: tuple[int, ...] = (2, 3, 4)

FloatOrArray = Any  # float for scalar input, NDArray[np.float64] otherwise


class UnverifiedFormulaWarning(UserWarning):
    """Emitted when a formula known to be corrupt or unverified is evaluated."""


# ----------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------


def _arr(x: ArrayLike) -> NDArray[np.float64]:
    return np.asarray(x, dtype=np.float64)


def _out(x: NDArray[np.float64]) -> FloatOrArray:
    """Return a Python float for 0-d results, the array otherwise."""
    x = np.asarray(x, dtype=np.float64)
    return float(x) if x.ndim == 0 else x


def _require(name: str, value: ArrayLike, *, strict: bool = True) -> NDArray[np.float64]:
    """Convert to an array and check it is finite and > 0 (or >= 0 if not strict)."""
    a = _arr(value)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    bad = a <= 0.0 if strict else a < 0.0
    if np.any(bad):
        relation = "> 0" if strict else ">= 0"
        raise ValueError(f"{name} must be {relation}, got {value!r}")
    return a


def _wake_denominator(xi: NDArray[np.float64], Pi: float) -> NDArray[np.float64]:
    """1 + pi Pi xi sin(pi xi), the log-wake correction of du/dy (physics.md §5.2)."""
    return 1.0 + math.pi * Pi * xi * np.sin(math.pi * xi)


def _check_pi(Pi: float) -> float:
    if not math.isfinite(Pi) or Pi < 0.0:
        raise ValueError(f"wake strength Pi must be finite and >= 0, got {Pi!r}")
    return float(Pi)


# ----------------------------------------------------------------------------
# basic hydraulic scales
# ----------------------------------------------------------------------------


def friction_velocity(H: ArrayLike, s: ArrayLike, g: float = GRAVITY) -> FloatOrArray:
    """Friction (shear) velocity of uniform open-channel flow, physics.md §1.

    ``u* = sqrt(g H s)``, from the bed shear stress ``tau_b = rho g H s`` of
    uniform flow (physics.md §10). For ``s <= 0.004`` the small-angle
    approximation ``sin(theta) ~ tan(theta) = s`` is exact to 1e-5.

    Raises ``ValueError`` if ``H <= 0``, ``s < 0`` or ``g <= 0``.
    """
    H_ = _require("H", H)
    s_ = _require("s", s, strict=False)
    _require("g", g)
    return _out(np.sqrt(g * H_ * s_))


def roughness_reynolds(
    H: ArrayLike, s: ArrayLike, ks: ArrayLike, nu: float = NU, g: float = GRAVITY
) -> FloatOrArray:
    """Roughness (friction) Reynolds number ``Re* = ks+ = u* ks / nu``, physics.md §1.

    With ``u* = sqrt(g H s)``. Raises ``ValueError`` if ``ks <= 0`` or
    ``nu <= 0`` (and for the checks of :func:`friction_velocity`).
    """
    ks_ = _require("ks", ks)
    _require("nu", nu)
    return _out(_arr(friction_velocity(H, s, g)) * ks_ / nu)


def regime(re_star: ArrayLike) -> Any:
    """Hydraulic regime of the bed from ``Re*``, physics.md §7 (paper eq. 13).

    * ``"smooth"``:        Re* < 5
    * ``"transitional"``:  5 <= Re* <= 70
    * ``"rough"``:         Re* > 70

    Returns a ``str`` for a scalar, a numpy array of ``str`` otherwise.
    Raises ``ValueError`` for a negative or non-finite ``Re*``.
    """
    r = _require("re_star", re_star, strict=False)
    labels = np.where(r < RE_SMOOTH, "smooth", np.where(r <= RE_ROUGH, "transitional", "rough"))
    return str(labels) if labels.ndim == 0 else labels


def log_law_constant(re_star: ArrayLike) -> FloatOrArray:
    """Integration constant ``B(Re*)`` of the rough-wall log law, physics.md §7 (eq. 13).

    * smooth (Re* < 5):           B = 5.5 + 2.5 ln Re*
    * transitional (5..70):       B = 8.5 + (2.5 ln Re* - 3) exp[-0.121 (ln Re*)^2.42]
    * fully rough (Re* > 70):     B = 8.5

    The branches are kept as published, so B is discontinuous: B(5-) = 9.523
    vs B(5+) = 9.198 (a jump of 0.33) and B(70) = 8.638 vs 8.5 above 70.
    With ``u/u* = (1/kappa) ln(y/ks) + B`` the smooth branch recovers
    ``u+ = 2.5 ln y+ + 5.5`` up to the 2.5 vs 1/kappa mismatch.

    Raises ``ValueError`` for ``Re* <= 0`` (the smooth branch needs ln Re*).
    """
    r = _require("re_star", re_star)
    B = np.full(r.shape, 8.5, dtype=np.float64)
    smooth = r < RE_SMOOTH
    trans = (~smooth) & (r <= RE_ROUGH)
    B[smooth] = 5.5 + 2.5 * np.log(r[smooth])
    ln_t = np.log(r[trans])
    B[trans] = 8.5 + (2.5 * ln_t - 3.0) * np.exp(-0.121 * ln_t**2.42)
    return _out(B)


# ----------------------------------------------------------------------------
# velocity profile and depth mean
# ----------------------------------------------------------------------------


def log_law(
    y: ArrayLike,
    H: float,
    s: float,
    ks: float,
    offset: bool = False,
    wake: float = 0.0,
    *,
    kappa: float = KAPPA,
    g: float = GRAVITY,
    nu: float = NU,
) -> FloatOrArray:
    """Mean streamwise velocity of the (log-wake) law, physics.md §7 (eq. 12) and §10.

    ``u(y) = u* [ (1/kappa) ln((y + dy)/ks) + B(Re*) + (2 Pi/kappa) sin^2(pi xi / 2) ]``

    * ``dy = 0.25 ks`` if ``offset`` else 0: ``dy`` is the drop from the
      numerical bed (top of the roughness elements) to the reference bed,
      where the log profile is zero (physics.md §7).
    * ``y`` is the height above the numerical bed when ``offset`` is on, and
      above the reference bed when it is off.
    * ``xi = y / H`` in both cases, with the *same* ``y`` (so, with the offset,
      measured from the numerical bed): the wake term then runs from 0 at the
      numerical bed to ``2 Pi/kappa`` at the surface ``y = H``, and its depth
      mean is exactly ``Pi/kappa`` (physics.md §10).
    * ``wake`` is Coles' wake strength ``Pi`` (0 gives the plain log law;
      Nezu & Rodi 1986 found 0 to about 0.2).
    * ``B(Re*)`` is :func:`log_law_constant` with ``Re* = u* ks / nu``.

    Raises ``ValueError`` if any ``y + dy <= 0`` (the log law is undefined at
    and below its origin) or for invalid ``H``, ``s``, ``ks``, ``wake``.
    """
    _require("H", H)
    _require("kappa", kappa)
    Pi = _check_pi(wake)
    y_ = _arr(y)
    ks_ = float(_require("ks", ks))
    dy = OFFSET_FRACTION * ks_ if offset else 0.0
    if np.any(~np.isfinite(y_)) or np.any(y_ + dy <= 0.0):
        raise ValueError(f"log_law needs finite y with y + dy > 0 (dy = {dy:g} m); got y = {y!r}")
    u_star = friction_velocity(H, s, g)
    B = log_law_constant(roughness_reynolds(H, s, ks_, nu, g))
    xi = y_ / H
    u_plus = (
        np.log((y_ + dy) / ks_) / kappa + B + (2.0 * Pi / kappa) * np.sin(0.5 * math.pi * xi) ** 2
    )
    return _out(u_star * u_plus)


def depth_mean_velocity(
    H: float,
    s: float,
    ks: float,
    offset: bool = False,
    wake: float = 0.0,
    *,
    kappa: float = KAPPA,
    g: float = GRAVITY,
    nu: float = NU,
) -> float:
    """Depth-averaged velocity ``U = (1/H) int_0^H u(y) dy`` of :func:`log_law`, physics.md §10.

    * no offset:  ``U/u* = (1/kappa) [ln(H/ks) - 1] + B``
    * offset ``dy = 0.25 ks``:
      ``U/u* = (1/kappa) [((H+dy)/H) ln((H+dy)/ks) - 1 - (dy/H) ln(dy/ks)] + B``
    * Coles' wake ``Pi`` adds ``Pi/kappa`` (mean of ``(2Pi/kappa) sin^2(pi xi/2)``).

    The integral runs over ``0 <= y <= H`` with ``y`` as in :func:`log_law`
    (from the numerical bed when the offset is on). The no-offset value is the
    paper's buffer velocity: 0.3128 m/s for H50s2ks10 vs U_buf = 0.312 m/s (§11).
    """
    _require("H", H)
    _require("kappa", kappa)
    Pi = _check_pi(wake)
    ks_ = float(_require("ks", ks))
    u_star = float(friction_velocity(H, s, g))
    B = float(log_law_constant(roughness_reynolds(H, s, ks_, nu, g)))
    H_ = float(H)
    if offset:
        dy = OFFSET_FRACTION * ks_
        mean_ln = (
            ((H_ + dy) / H_) * math.log((H_ + dy) / ks_) - 1.0 - (dy / H_) * math.log(dy / ks_)
        )
    else:
        mean_ln = math.log(H_ / ks_) - 1.0
    return u_star * (mean_ln / kappa + B + Pi / kappa)


def froude_number(
    H: float,
    s: float,
    ks: float,
    *,
    kappa: float = KAPPA,
    g: float = GRAVITY,
    nu: float = NU,
) -> float:
    """Froude number ``Fr = U / sqrt(g H)``, physics.md §11 / §11.1.

    ``U`` is the no-offset, no-wake depth mean of the log law
    (:func:`depth_mean_velocity`). Fr = 0.45 for the validation case H50s2ks10.
    """
    U = depth_mean_velocity(H, s, ks, offset=False, wake=0.0, kappa=kappa, g=g, nu=nu)
    return U / math.sqrt(g * float(H))


# ----------------------------------------------------------------------------
# turbulence structure
# ----------------------------------------------------------------------------


def mixing_length(y: ArrayLike, H: float, Pi: float = 0.0, kappa: float = KAPPA) -> FloatOrArray:
    """Prandtl mixing length of uniform open-channel flow, physics.md §5.2 (paper eqs. 8-9).

    ``l_m = H kappa xi sqrt(1 - xi) / (1 + pi Pi xi sin(pi xi))``, ``xi = y/H``

    It follows from ``tau/rho = u*^2 (1 - xi) = l_m^2 (du/dy)^2`` with the
    log-wake law. For ``Pi = 0`` it is paper eq. 9, ``l_m = kappa y sqrt(1 - y/H)``
    (Nezu & Nakagawa 1993; TELEMAC-3D LONGML). ``xi`` is clipped to [0, 1],
    so ``l_m = 0`` at and below the bed and at and above the surface.

    ``y`` is measured from the log-law origin (the reference bed), i.e. a
    caller with an offset passes ``y = y_a - y_numbed + 0.25 ks`` (§5.2).
    """
    _require("H", H)
    _require("kappa", kappa)
    Pi_ = _check_pi(Pi)
    xi = np.clip(_arr(y) / H, 0.0, 1.0)
    lm = H * kappa * xi * np.sqrt(1.0 - xi) / _wake_denominator(xi, Pi_)
    return _out(lm)


def eddy_viscosity(
    y: ArrayLike,
    H: float,
    s: float,
    Pi: float = 0.0,
    *,
    kappa: float = KAPPA,
    g: float = GRAVITY,
) -> FloatOrArray:
    """Eddy viscosity of uniform open-channel flow, physics.md §10.

    ``nu_t = u* H kappa xi (1 - xi) / (1 + pi Pi xi sin(pi xi))``, ``xi = y/H``

    It equals ``l_m^2 |du/dy|`` and ``(tau/rho) / (du/dy)`` for the log-wake
    law; for ``Pi = 0`` it is the parabolic profile ``nu_t/(u* H) = kappa xi (1 - xi)``.
    ``xi`` is clipped to [0, 1] (zero at the bed and at and above the surface).
    """
    _require("H", H)
    _require("kappa", kappa)
    Pi_ = _check_pi(Pi)
    u_star = friction_velocity(H, s, g)
    xi = np.clip(_arr(y) / H, 0.0, 1.0)
    nut = u_star * H * kappa * xi * (1.0 - xi) / _wake_denominator(xi, Pi_)
    return _out(nut)


def total_shear_stress(y: ArrayLike, H: float, s: float, g: float = GRAVITY) -> FloatOrArray:
    """Kinematic total shear stress of uniform flow, physics.md §10.

    ``tau/rho = u*^2 (1 - y/H)`` for ``y <= H`` (linear from the bed value
    ``g H s`` to zero at the free surface) and 0 above the surface. Below the
    bed (``y < 0``) the linear law is continued.
    """
    _require("H", H)
    u_star = friction_velocity(H, s, g)
    xi = np.minimum(_arr(y) / H, 1.0)
    return _out(u_star**2 * (1.0 - xi))


def turbulence_intensities(
    y: ArrayLike,
    H: float,
    s: float,
    *,
    near_wall_damping: bool = False,
    g: float = GRAVITY,
    nu: float = NU,
) -> dict[str, FloatOrArray]:
    """Turbulence intensities and kinetic energy, physics.md §10 (Nezu & Nakagawa 1993).

    Semi-theoretical exponential laws, valid for about 0.1 < xi < 0.9:

    * ``u'/u* = 2.30 exp(-xi)`` (streamwise)
    * ``v'/u* = 1.27 exp(-xi)`` (bed-normal)
    * ``w'/u* = 1.63 exp(-xi)`` (spanwise)
    * ``k/u*^2 = 4.78 exp(-2 xi)`` (= (2.30^2 + 1.27^2 + 1.63^2)/2)

    With ``near_wall_damping`` the streamwise intensity uses the damped form
    ``u'/u* = 2.30 exp(-xi) Gamma + 0.3 y+ (1 - Gamma)``,
    ``Gamma = 1 - exp(-y+/10)``, ``y+ = y u*/nu`` (only ``'u'`` is damped).

    Returns a dict with ``'u'``, ``'v'``, ``'w'`` (RMS velocities, m/s) and
    ``'k'`` (m^2/s^2).
    """
    _require("H", H)
    _require("nu", nu)
    u_star = float(friction_velocity(H, s, g))
    y_ = _arr(y)
    xi = y_ / H
    decay = np.exp(-xi)
    u_rms = 2.30 * decay
    if near_wall_damping:
        y_plus = y_ * u_star / nu
        gamma = 1.0 - np.exp(-y_plus / 10.0)
        u_rms = u_rms * gamma + 0.3 * y_plus * (1.0 - gamma)
    return {
        "u": _out(u_star * u_rms),
        "v": _out(u_star * 1.27 * decay),
        "w": _out(u_star * 1.63 * decay),
        "k": _out(u_star**2 * 4.78 * np.exp(-2.0 * xi)),
    }


# ----------------------------------------------------------------------------
# the paper's ghost-velocity regression (unverified)
# ----------------------------------------------------------------------------


def epr_ghost_velocity(
    H: float,
    s: float,
    ks: float,
    dp: float,
    *,
    g: float = GRAVITY,
    nu: float = NU,
) -> float:
    """Ghost-particle velocity from the paper's EPR-MOGA fits, physics.md §8 (eqs. 17-19).

    UNVERIFIED: implemented exactly as OCR'd, and known to be corrupt. Every
    call emits :class:`UnverifiedFormulaWarning`. Treat ``u_g`` as a
    calibrated input instead (§8 recommendation).

    With ``h_dp = H/dp``, ``ks_dp = ks/dp``, ``h_ks = H/ks``, ``h* = H u*/nu``,
    ``d*_p = dp u*/nu``, ``k*_s = ks u*/nu`` (= Re*), and ``u*_g = u_g/u*``:

    * (17) Re* < 5:
      ``u*_g = 92609500.83 s^2/(h_dp h_ks^0.5) ln(k*_s^0.5/h_dp^0.5)
      + 1.53 ln(d*_p^1.5 k*_s^1.5/h_dp^0.5) + 0.00056 s^2 h*^2 k*_s^2 ln(k*_s^0.5) + 3.37``
    * (18) 5 <= Re* <= 70:
      ``u*_g = 0.033 d*_p/h_ks^0.5 ln(1/ks_dp^2) + 0.014 s^0.5 h* d*_p + 2.76``
    * (19) Re* > 70:
      ``u*_g = 1.5 ln(d*_p^2/ks_dp^0.5) + 7.9 s^1.5 k*_s^2
      + 1779.5 s^2 k*_s^1.5 ln(s^0.5 k*_s^0.5)``

    For the validation case (H = 0.05, s = 0.002, ks = 0.01, dp = 0.002) eq. 19
    gives 11.205 + 69.317 - 9.227 = 71.30, i.e. ``u_g = +2.23 m/s``, whereas
    the paper reports ``u_g = -0.025 m/s`` (``u*_g = -0.798``).

    Returns ``u_g = u*_g u*`` in m/s.
    """
    warnings.warn(
        "epr_ghost_velocity evaluates the paper's EPR-MOGA eqs. 17-19 as OCR'd; "
        "these formulas are unverified and known to be corrupt: for the "
        "validation case H50s2ks10(2) eq. 19 gives u_g = +2.23 m/s instead of "
        "the paper's -0.025 m/s (physics.md §8). Calibrate u_g instead.",
        UnverifiedFormulaWarning,
        stacklevel=2,
    )
    H_ = float(_require("H", H))
    s_ = float(_require("s", s))
    ks_ = float(_require("ks", ks))
    dp_ = float(_require("dp", dp))
    u_star = float(friction_velocity(H_, s_, g))
    h_dp = H_ / dp_
    ks_dp = ks_ / dp_
    h_ks = H_ / ks_
    h_star = H_ * u_star / nu
    dp_star = dp_ * u_star / nu
    ks_star = ks_ * u_star / nu
    re_star = ks_star
    if re_star < RE_SMOOTH:  # eq. 17
        ug_star = (
            92609500.83 * s_**2 / (h_dp * h_ks**0.5) * math.log(ks_star**0.5 / h_dp**0.5)
            + 1.53 * math.log(dp_star**1.5 * ks_star**1.5 / h_dp**0.5)
            + 0.00056 * s_**2 * h_star**2 * ks_star**2 * math.log(ks_star**0.5)
            + 3.37
        )
    elif re_star <= RE_ROUGH:  # eq. 18
        ug_star = (
            0.033 * dp_star / h_ks**0.5 * math.log(1.0 / ks_dp**2)
            + 0.014 * s_**0.5 * h_star * dp_star
            + 2.76
        )
    else:  # eq. 19
        ug_star = (
            1.5 * math.log(dp_star**2 / ks_dp**0.5)
            + 7.9 * s_**1.5 * ks_star**2
            + 1779.5 * s_**2 * ks_star**1.5 * math.log(s_**0.5 * ks_star**0.5)
        )
    return ug_star * u_star


# ----------------------------------------------------------------------------
# validation metric and the case table
# ----------------------------------------------------------------------------


def mean_relative_error_by_zone(
    y: ArrayLike, u_sim: ArrayLike, u_theory: ArrayLike, H: float
) -> dict[str, float]:
    """Zonal mean relative error of a velocity profile, physics.md §10 (paper's metric).

    ``MRE = mean(|u_sim - u_th| / |u_th|)`` over each zone:

    * ``'inner'``:   y/H < 0.2
    * ``'main'``:    0.2 <= y/H <= 0.8
    * ``'surface'``: y/H > 0.8

    The limits 0.2 and 0.8 belong to the main zone, with a slack of 1e-12 in
    y/H for rounding. Points where ``u_sim`` is NaN are ignored; a zone with no valid point
    gives NaN. ``y``, ``u_sim`` and ``u_theory`` are broadcast together.
    Raises ``ValueError`` if a valid point has ``u_theory == 0`` or NaN.
    """
    _require("H", H)
    y_, us, ut = np.broadcast_arrays(_arr(y), _arr(u_sim), _arr(u_theory))
    y_, us, ut = y_.ravel(), us.ravel(), ut.ravel()
    valid = ~np.isnan(us) & ~np.isnan(y_)
    if np.any(valid & (~np.isfinite(ut) | (ut == 0.0))):
        raise ValueError("u_theory must be finite and non-zero where u_sim is valid")
    xi = y_ / H
    # A point within ZONE_TOLERANCE of a zone limit (e.g. y = 0.02, H = 0.1,
    # where y/H rounds to 0.19999999999999998) counts as on the limit, i.e. main.
    in_main = (xi >= ZONE_INNER_TOP - ZONE_TOLERANCE) & (xi <= ZONE_SURFACE_BOTTOM + ZONE_TOLERANCE)
    zones = {
        "inner": (xi < ZONE_INNER_TOP) & ~in_main,
        "main": in_main,
        "surface": (xi > ZONE_SURFACE_BOTTOM) & ~in_main,
    }
    result: dict[str, float] = {}
    for name, mask in zones.items():
        m = mask & valid
        if not np.any(m):
            result[name] = math.nan
        else:
            result[name] = float(np.mean(np.abs(us[m] - ut[m]) / np.abs(ut[m])))
    return result


def conditions_table(
    *, kappa: float = KAPPA, g: float = GRAVITY, nu: float = NU
) -> list[dict[str, Any]]:
    """The 36 hydraulic conditions of the paper's case grid, physics.md §11.1.

    Rows run over ``ks`` in {0.05, 1, 2, 10} mm, then ``H`` in {0.05, 0.08,
    0.1} m, then ``s`` in {0.001, 0.002, 0.004} (the order of §11.1). Each row
    has (unrounded):

    * ``ks``, ``H``, ``s``: the condition (m, m, -)
    * ``u_star`` = sqrt(g H s), ``re_star`` = u* ks/nu, ``regime`` (§7)
    * ``B`` = B(Re*) (§7)
    * ``U``: depth mean, no offset; ``U_offset``: with dy = 0.25 ks (§10)
    * ``u_surface``: log law at y = H, no offset, no wake
    * ``Fr`` = U/sqrt(g H)
    * ``dp_small_scale``: the dp (mm, from {2, 3, 4}) with 0.25 ks < dp (§7)
    """
    rows: list[dict[str, Any]] = []
    for ks in GRID_KS:
        for H in GRID_H:
            for s in GRID_S:
                re_star = float(roughness_reynolds(H, s, ks, nu, g))
                kw = {"kappa": kappa, "g": g, "nu": nu}
                rows.append(
                    {
                        "ks": ks,
                        "H": H,
                        "s": s,
                        "u_star": float(friction_velocity(H, s, g)),
                        "re_star": re_star,
                        "regime": regime(re_star),
                        "B": float(log_law_constant(re_star)),
                        "U": depth_mean_velocity(H, s, ks, offset=False, **kw),
                        "U_offset": depth_mean_velocity(H, s, ks, offset=True, **kw),
                        "u_surface": float(log_law(H, H, s, ks, offset=False, **kw)),
                        "Fr": froude_number(H, s, ks, **kw),
                        "dp_small_scale": [
                            dp for dp in GRID_DP_MM if OFFSET_FRACTION * ks < dp * 1e-3
                        ],
                    }
                )
    return rows
