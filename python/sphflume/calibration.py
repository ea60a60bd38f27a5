"""Calibration of the bed ghost velocity ``u_g`` against the log law (physics.md §6.1, §8).

The rough bed is a set of wall particles that carry a streamwise "ghost" velocity ``u_g``
in the shear terms (physics.md §6.1). A more negative ``u_g`` drags the flow harder, so
the flow gets slower: the depth-mean velocity ``U`` *increases* with ``u_g``, with a slope

    k = dU/du_g > 0,   of order 0.5-2 (m/s per m/s) for the validation case H50s2ks10.

The EPR-MOGA formulas of the paper that should give ``u_g`` are corrupt (physics.md §8), so
``u_g`` is calibrated: chosen such that the time- and space-averaged profile of a run
matches the log law (physics.md §7, §10). A flume run costs minutes to hours, so the
routines here take the run (or one time step of it) as a callable and never import the C++
engine; they are tested on cheap model problems with a known answer.

Contents
--------
Objectives on a binned profile ``(y, u)`` (``y`` in m above the numerical bed):

* :func:`depth_mean_objective`: signed relative error of the depth mean; monotone in
  ``u_g``, the one to give a root finder.
* :func:`profile_objective`: mean zonal MRE (paper's metric, physics.md §10); unsigned, for
  a minimiser or as a report.
* :func:`near_bed_shear_objective`: signed relative error of the near-bed velocity
  (``y < 0.2 H``); see its docstring for why the bed *shear* itself cannot be used.

Method (a), a search over runs: :func:`calibrate_by_runs` (secant or Brent on the signed
objective of whole runs). Method (b), a controller inside a single run:
:class:`GhostVelocityController` and :func:`calibrate_by_controller`. Both return a
:class:`CalibrationResult`.

Which method
------------
(a) costs one full run per evaluation (about 6 s of spin-up plus a 2 s average each,
physics.md §11) but every evaluation is a clean steady run at a fixed ``u_g``; with a near
linear objective the secant needs 3-5 runs. (b) adjusts ``u_g`` while the flow spins up,
freezes it, and then averages at a fixed ``u_g`` within the same run: one run instead of
several, at the price of a controller tuning (gain, interval) and of a residual error set by
the measurement noise at the freeze.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import trapezoid
from scipy.optimize import root_scalar

from sphflume import probes, theory

__all__ = [
    "BracketError",
    "CalibrationResult",
    "GhostVelocityController",
    "calibrate_by_controller",
    "calibrate_by_runs",
    "depth_mean",
    "depth_mean_objective",
    "near_bed_shear_objective",
    "profile_objective",
]

#: Default largest stretch of the depth (fraction of H) without a valid bin.
MAX_GAP_FRACTION: float = 0.25
#: Default ftol of :func:`calibrate_by_runs`: the running mean of an averaged run converges to
#: about +-0.5 % (physics.md §11), so a smaller depth-mean error is not resolvable.
DEFAULT_FTOL: float = 5e-3
#: Relative slack on the controller interval, so an update due at t = n * interval is not
#: missed by floating-point rounding of t.
_INTERVAL_SLACK: float = 1e-9


# ----------------------------------------------------------------------------
# result
# ----------------------------------------------------------------------------


@dataclass
class CalibrationResult:
    """Outcome of a calibration.

    * ``value``: the calibrated ``u_g`` [m/s].
    * ``objective``: the objective at ``value`` (see the method for what exactly).
    * ``evaluations``: one dict per run (``x``, ``f``, ``seconds``) for
      :func:`calibrate_by_runs`; one per controller update (``t``, ``measured``, ``u_g``) for
      :func:`calibrate_by_controller`.
    * ``converged``, ``method``, ``message``: status.
    * ``cost_seconds``: wall-clock time spent in the runs (or in the controlled run).
    * ``info``: further method-specific scalars (e.g. ``slope``, ``bracket_low``).
    """

    value: float
    objective: float
    evaluations: list[dict[str, float]] = field(default_factory=list)
    converged: bool = False
    method: str = ""
    message: str = ""
    cost_seconds: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    def as_dict(self, *, lists: bool = False) -> dict[str, Any]:
        """Flat dict of scalars and 1D float arrays, ready for HDF5 attributes.

        The evaluations become one array per key, ``evaluations_<key>`` (NaN where an
        evaluation lacks the key). ``info`` entries are merged in at top level. With
        ``lists=True`` the arrays are Python lists, so ``json.dumps`` accepts the dict.
        """
        out: dict[str, Any] = {
            "value": float(self.value),
            "objective": float(self.objective),
            "converged": bool(self.converged),
            "method": str(self.method),
            "message": str(self.message),
            "cost_seconds": float(self.cost_seconds),
            "n_evaluations": len(self.evaluations),
        }
        keys: list[str] = []
        for ev in self.evaluations:
            keys.extend(k for k in ev if k not in keys)
        for key in keys:
            arr = np.array([float(ev.get(key, math.nan)) for ev in self.evaluations], dtype=float)
            out[f"evaluations_{key}"] = arr.tolist() if lists else arr
        for key, val in self.info.items():
            if key in out:
                raise ValueError(f"info key {key!r} collides with a result field")
            if isinstance(val, (bool, np.bool_)):
                out[key] = bool(val)
            elif isinstance(val, (int, np.integer)):
                out[key] = int(val)
            elif isinstance(val, (float, np.floating)):
                out[key] = float(val)
            else:
                out[key] = str(val)
        return out


class BracketError(ValueError):
    """No sign change of the objective was found; ``result`` holds the runs made so far."""

    def __init__(self, message: str, result: CalibrationResult) -> None:
        super().__init__(message)
        self.result = result


# ----------------------------------------------------------------------------
# objectives
# ----------------------------------------------------------------------------


def _valid_profile(
    y: ArrayLike, u: ArrayLike, H: float, max_gap: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """Finite bins with 0 < y <= H, sorted by y; check the depth is covered."""
    if not (math.isfinite(H) and H > 0.0):
        raise ValueError(f"H must be finite and > 0, got {H!r}")
    y_ = np.asarray(y, dtype=float).ravel()
    u_ = np.asarray(u, dtype=float).ravel()
    if y_.shape != u_.shape:
        raise ValueError(f"y and u must have the same length, got {y_.size} and {u_.size}")
    ok = np.isfinite(y_) & np.isfinite(u_) & (y_ > 0.0) & (y_ <= H)
    if np.count_nonzero(ok) < 2:
        raise ValueError(
            f"the profile needs at least 2 finite bins with 0 < y <= H = {H:g} m, "
            f"got {np.count_nonzero(ok)}"
        )
    order = np.argsort(y_[ok], kind="stable")
    yv, uv = y_[ok][order], u_[ok][order]
    if max_gap is not None:
        gaps = np.diff(np.concatenate([[0.0], yv, [H]]))
        if gaps.max() > max_gap * H:
            i = int(np.argmax(gaps))
            lo = 0.0 if i == 0 else yv[i - 1]
            hi = H if i == len(yv) else yv[i]
            raise ValueError(
                f"the valid bins leave y in [{lo:g}, {hi:g}] m uncovered, more than "
                f"max_gap = {max_gap:g} H; the depth mean would be a guess"
            )
    return yv, uv


def _quadrature(yv: np.ndarray, uv: np.ndarray, H: float) -> float:
    """Trapezoid over the bins, the end values held to y = 0 and y = H, divided by H."""
    inner = float(trapezoid(uv, yv))
    return (inner + uv[0] * yv[0] + uv[-1] * (H - yv[-1])) / H


def depth_mean(
    y: ArrayLike, u: ArrayLike, H: float, *, max_gap: float | None = MAX_GAP_FRACTION
) -> float:
    """Depth mean ``(1/H) int_0^H u dy`` of a binned profile, by the trapezoid rule.

    * Bins with a NaN (empty bins, e.g. above the surface), ``y <= 0`` or ``y > H`` are
      dropped; the trapezoid then bridges interior gaps linearly.
    * Below the lowest and above the highest valid bin the nearest value is held (no
      information there; for a linear profile with bins symmetric in [0, H] the two end
      errors cancel exactly).
    * ``max_gap`` (fraction of H, None to disable): raise ``ValueError`` if any stretch of
      the depth without a valid bin (bed gap, interior gap or surface gap) is longer.

    This is the raw mean; :func:`depth_mean_objective` corrects its quadrature error.
    """
    yv, uv = _valid_profile(y, u, H, max_gap)
    return _quadrature(yv, uv, float(H))


def depth_mean_objective(
    y: ArrayLike,
    u: ArrayLike,
    H: float,
    s: float,
    ks: float,
    *,
    offset: bool = False,
    wake: float = 0.0,
    max_gap: float | None = MAX_GAP_FRACTION,
) -> float:
    """Signed relative error ``(U_sim - U_log) / U_log`` of the depth-mean velocity.

    ``U_log`` is :func:`theory.depth_mean_velocity` (physics.md §10). ``U_sim`` is the
    trapezoid depth mean of the binned profile (:func:`depth_mean`, NaN bins dropped),
    corrected for the quadrature error by applying the *same* quadrature, on the same valid
    bins, to the log law: ``U_sim = Q[u] * U_log / Q[u_log]``. Without the correction the
    log law itself would score +0.34 % on 2 mm bins (+0.61 % on 4 mm bins) in the validation
    case, mostly from its steep ln(y) near the bed, a bias as large as the averaging noise
    (+-0.5 %, §11) that the calibration would then build into ``u_g``. With it, the log law
    gives exactly 0 and ``c * u_log`` gives exactly ``c - 1`` on any bins.

    Why it is a good objective: ``U`` rises monotonically with ``u_g`` (more negative ``u_g``,
    more drag, slower flow) and nearly linearly, ``dU/du_g = k > 0``, so the objective has a
    single sign change and a root finder (:func:`calibrate_by_runs`) converges in a few
    runs. The depth mean is also the quantity the inflow buffer imposes (``U_buf`` equals the
    log-law depth mean, §6.4, §11) and averages out most of the turbulent noise of a profile.
    Its limit: it says nothing about the *shape*; check :func:`profile_objective` too.

    ``offset`` and ``wake`` select the log-law variant as in :func:`theory.log_law` (``y``
    from the numerical bed). Raises ``ValueError`` for a profile with < 2 valid bins or a
    gap larger than ``max_gap * H``.
    """
    yv, uv = _valid_profile(y, u, H, max_gap)
    u_ref = np.asarray(theory.log_law(yv, H, s, ks, offset=offset, wake=wake), dtype=float)
    q_sim = _quadrature(yv, uv, float(H))
    q_ref = _quadrature(yv, u_ref, float(H))
    if not q_ref > 0.0:
        raise ValueError(f"the log law has a non-positive depth mean on these bins ({q_ref:g})")
    u_log = theory.depth_mean_velocity(H, s, ks, offset=offset, wake=wake)
    u_sim = q_sim * u_log / q_ref
    return (u_sim - u_log) / u_log


_ZONES = ("inner", "main", "surface")


def profile_objective(
    y: ArrayLike,
    u: ArrayLike,
    H: float,
    s: float,
    ks: float,
    zones: Sequence[str] = ("main", "surface"),
    *,
    offset: bool = False,
    wake: float = 0.0,
) -> float:
    """Mean over ``zones`` of the zonal mean relative error against the log law (unsigned).

    Uses :func:`probes.profile_errors` (the paper's metric, physics.md §10: zones
    inner ``y/H < 0.2``, main ``0.2..0.8``, surface ``> 0.8``). The default leaves out the
    inner zone, which the wall function cannot resolve (physics.md §7).

    Why (and when) to use it: it scores the *shape* of the whole profile, which is what the
    user ultimately wants, and it is the number the paper reports (< 2 % in main and
    surface). But it is unsigned (a sum of ``|u_sim - u_log|``): it does not tell whether
    the flow is too fast or too slow, it has a V-shaped, non-smooth minimum, and that
    minimum is not zero if the shape is wrong. So it cannot drive a root finder or a
    controller; use it with a bounded scalar minimiser (e.g.
    ``scipy.optimize.minimize_scalar(method="bounded")``, several more runs than a secant)
    or as the acceptance check after calibrating on :func:`depth_mean_objective`. Near its
    minimum it is flat to first order in ``u_g`` relative to the noise, so the minimiser's
    ``u_g`` is less precise than the root of a signed objective.

    Raises ``ValueError`` for an unknown zone or a zone without a valid bin.
    """
    names = tuple(zones)
    if not names:
        raise ValueError("zones must name at least one of 'inner', 'main', 'surface'")
    bad = [z for z in names if z not in _ZONES]
    if bad:
        raise ValueError(f"unknown zone(s) {bad}; choose from {_ZONES}")
    errors = probes.profile_errors(
        np.asarray(y, dtype=float), np.asarray(u, dtype=float), H, s, ks,
        offset=offset, wake=wake,
    )
    values = []
    for z in names:
        if not math.isfinite(errors[z]):
            raise ValueError(f"zone {z!r} has no valid bin of the profile")
        values.append(errors[z])
    return float(np.mean(values))


def near_bed_shear_objective(
    y: ArrayLike,
    u: ArrayLike,
    H: float,
    s: float,
    ks: float,
    *,
    offset: bool = False,
    wake: float = 0.0,
    xi_max: float = theory.ZONE_INNER_TOP,
) -> float:
    """Signed relative error of the near-bed velocity (``y < xi_max H``) against the log law.

    Why not the bed shear itself (physics.md §8 suggests "simply the near-bed shear"): in a
    periodic or uniform flow the x-momentum balance of a reach of length L is
    ``rho g H s L = tau_b L`` (gravity drives, the bed resists, the surface is stress-free,
    in- and outflow fluxes cancel), so the time-averaged bed shear is ``tau_b = rho g H s``
    *whatever* ``u_g``. ``u_g`` changes the velocity the flow needs to produce that shear,
    not the shear; an error in ``u_g`` shows up as a wrong velocity (and, with the inflow
    buffer imposing ``U_buf``, as a wrong depth at the gauges), never as
    ``tau_b != rho g H s``. A shear-based objective would therefore be flat in ``u_g``.

    What it measures instead is the near-bed part of the profile, the first fluid layers
    (``y/H < 0.2``, the paper's inner zone, §10), which the ghost velocity acts on
    directly: ``sum(u_sim) / sum(u_log) - 1`` over the valid bins there (NaN bins dropped).
    The ratio of sums (a velocity-weighted mean of the pointwise ratio) keeps a bin where
    the log law is near zero (``y`` near ``ks exp(-kappa B)``) from dominating. It is
    signed and increases with ``u_g``, so it can drive a root finder, but the wall function
    cannot resolve this zone (physics.md §7): the log law is only an approximate target
    there, and the inner zone is the noisiest. Prefer :func:`depth_mean_objective`.

    Raises ``ValueError`` if there is no valid bin with ``0 < y < xi_max H``.
    """
    if not (math.isfinite(H) and H > 0.0):
        raise ValueError(f"H must be finite and > 0, got {H!r}")
    if not 0.0 < xi_max <= 1.0:
        raise ValueError(f"xi_max must be in (0, 1], got {xi_max!r}")
    y_ = np.asarray(y, dtype=float).ravel()
    u_ = np.asarray(u, dtype=float).ravel()
    if y_.shape != u_.shape:
        raise ValueError(f"y and u must have the same length, got {y_.size} and {u_.size}")
    # Same zone limit as theory.mean_relative_error_by_zone: y/H = 0.2 belongs to 'main'.
    near = (
        np.isfinite(y_) & np.isfinite(u_) & (y_ > 0.0)
        & (y_ / H < xi_max - theory.ZONE_TOLERANCE)
    )
    if not np.any(near):
        raise ValueError(f"no valid bin with 0 < y < {xi_max:g} H = {xi_max * H:g} m")
    u_ref = np.asarray(theory.log_law(y_[near], H, s, ks, offset=offset, wake=wake), dtype=float)
    ref = float(np.sum(u_ref))
    if not ref > 0.0:
        raise ValueError("the log law sums to <= 0 over the near-bed bins; move the bins up")
    return float(np.sum(u_[near])) / ref - 1.0


# ----------------------------------------------------------------------------
# method (a): search over runs
# ----------------------------------------------------------------------------


class _Stop(Exception):
    """Raised inside the objective wrapper to leave a scipy solver early."""


class _FtolReached(_Stop):
    def __init__(self, x: float) -> None:
        super().__init__(x)
        self.x = x


class _BudgetExhausted(_Stop):
    pass


class _OutOfBounds(_Stop):
    def __init__(self, x: float) -> None:
        super().__init__(x)
        self.x = x


class _Evaluator:
    """Wraps ``run``: records every call, caches by exact x, enforces the budget and ftol."""

    def __init__(
        self, run: Callable[[float], float], maxiter: int, ftol: float,
        callback: Callable[[dict[str, float]], Any] | None,
        bounds: tuple[float, float] | None = None,
    ) -> None:
        self.run = run
        self.bounds = bounds
        self.maxiter = maxiter
        self.ftol = ftol
        self.callback = callback
        self.evaluations: list[dict[str, float]] = []
        self.cache: dict[float, float] = {}

    def __call__(self, x: float) -> float:
        x = float(x)
        if x in self.cache:
            return self.cache[x]
        if self.bounds is not None and not self.bounds[0] <= x <= self.bounds[1]:
            raise _OutOfBounds(x)
        if len(self.evaluations) >= self.maxiter:
            raise _BudgetExhausted
        t0 = time.perf_counter()
        f = float(self.run(x))
        seconds = time.perf_counter() - t0
        ev = {"x": x, "f": f, "seconds": seconds}
        self.evaluations.append(ev)
        self.cache[x] = f
        if self.callback is not None:
            self.callback(dict(ev))
        if not math.isfinite(f):
            raise ValueError(f"run(u_g={x:g}) returned a non-finite objective ({f!r})")
        if abs(f) <= self.ftol:
            raise _FtolReached(x)
        return f

    def best(self) -> dict[str, float]:
        return min(self.evaluations, key=lambda ev: abs(ev["f"]))

    def nearest(self, x: float) -> dict[str, float]:
        return min(self.evaluations, key=lambda ev: abs(ev["x"] - x))

    @property
    def cost(self) -> float:
        return float(sum(ev["seconds"] for ev in self.evaluations))

    def slope(self) -> float:
        """Least-squares df/dx over the evaluations (NaN with < 2 distinct x)."""
        xs = np.array([ev["x"] for ev in self.evaluations])
        fs = np.array([ev["f"] for ev in self.evaluations])
        if len(np.unique(xs)) < 2:
            return math.nan
        return float(np.polyfit(xs, fs, 1)[0])


def _expand_bracket(
    ev: _Evaluator, x0: float, x1: float, growth: float
) -> tuple[float, float]:
    """Geometric search for a sign change, starting from [x0, x1] (Numerical Recipes zbrac).

    The end with the smaller |f| (the one nearer the root of a monotone f) is pushed away
    from the other by ``growth`` times the current width, so the width grows by a factor
    ``1 + growth`` per run. Returns the tightest pair of evaluated points with a sign change.
    """
    a, b = x0, x1
    fa, fb = ev(a), ev(b)
    while np.sign(fa) == np.sign(fb):
        if abs(fa) < abs(fb):
            new = a + growth * (a - b)
            fn = ev(new)
            if np.sign(fn) != np.sign(fa):
                return new, a
            a, fa = new, fn
        else:
            new = b + growth * (b - a)
            fn = ev(new)
            if np.sign(fn) != np.sign(fb):
                return b, new
            b, fb = new, fn
    return a, b


def calibrate_by_runs(
    run: Callable[[float], float],
    x0: float,
    x1: float,
    *,
    method: str = "secant",
    bracket: tuple[float, float] | None = None,
    xtol: float = 1e-3,
    ftol: float = DEFAULT_FTOL,
    maxiter: int = 8,
    callback: Callable[[dict[str, float]], Any] | None = None,
    growth: float = 1.6,
    bounds: tuple[float, float] | None = None,
) -> CalibrationResult:
    """Find the root in ``u_g`` of a signed objective, one run per evaluation.

    ``run(u_g) -> float`` runs the flume at ``u_g`` (to steady state, then time-averaged)
    and returns a signed objective that increases with ``u_g``, e.g.
    ``depth_mean_objective`` of the averaged profile. Uses ``scipy.optimize.root_scalar``:

    * ``method="secant"`` (default): from ``x0``, ``x1``. Fast on a near-linear objective
      (3-5 runs for the validation case), but not safeguarded: noise in ``f`` perturbs the
      slope estimate by ``~2 eps / |x_n - x_{n-1}|``, so keep ``xtol`` at least about
      ``eps / |f'|`` and start with ``|x1 - x0|`` well above it (e.g. 0 and -0.02 m/s).
    * ``method="brent"``: ``brentq`` on ``bracket`` (``[lo, hi]`` with a sign change). If
      ``bracket`` is None, one is searched geometrically from ``[x0, x1]`` (the end with
      the smaller |f| is pushed outwards by ``growth`` times the width per run). Robust to
      noise: it always keeps a sign change within its interval.

    Stopping: ``|f| <= ftol`` at an evaluated point (that point is returned), or the step /
    bracket shrinks below ``xtol`` [m/s]. The default ftol = 0.5 % is the convergence of a
    2 s running mean (physics.md §11); use ``ftol=0`` to stop on ``xtol`` only.

    Accuracy with noise: if each run returns ``f(u_g) + n`` with a smooth ``f`` of root
    ``u_g*`` and ``|n| <= eps``, a returned point with ``|f + n| <= ftol`` has
    ``|f| <= ftol + eps``, and a sign change of ``f + n`` within ``xtol`` has
    ``|f| <= eps`` at a point within ``xtol``; so ``|u_g - u_g*| <= (ftol + eps)/min|f'| +
    xtol`` (``ftol`` drops out for Brent's bracket, and for the secant when the slope
    estimate is good, i.e. steps >> ``eps/|f'|``). For the relative depth-mean objective,
    ``f' = k / U_log``, e.g. 1/0.313 m/s = 3.2 per m/s, so ``eps`` = 0.5 % gives 1.6 mm/s.

    ``bounds`` (``(lo, hi)``, optional) is the range of ``u_g`` a run may be made at (a
    flume at an absurd ``u_g`` wastes a run or blows up): a secant step outside it stops
    the search (``converged=False``), and a bracket search that would leave it raises
    :class:`BracketError`. ``x0``, ``x1`` and ``bracket`` must lie inside.

    ``maxiter`` is the budget of *runs* (calls of ``run``, including those of the bracket
    search); repeated points are served from a cache. If it runs out the best run so far
    (smallest |f|) is returned with ``converged=False``. ``callback(evaluation)`` is called
    after each run with ``{"x", "f", "seconds"}``.

    Returns a :class:`CalibrationResult`: ``value`` is the root estimate, ``objective`` the
    objective of the run nearest to it (the same point when stopped on ftol or by Brent;
    within xtol of it when the secant stopped on xtol, the secant's last estimate not being
    run), ``evaluations`` every run, ``info["slope"]`` the least-squares ``df/du_g`` of the
    runs (the ``k`` of :class:`GhostVelocityController` is ``slope * U_log`` for the
    relative depth-mean objective).

    Raises ``ValueError`` for bad arguments, a non-finite objective, and
    :class:`BracketError` (a ``ValueError``) if Brent finds no sign change within
    ``maxiter`` runs or in the given ``bracket``.
    """
    if method not in ("secant", "brent"):
        raise ValueError(f"method must be 'secant' or 'brent', got {method!r}")
    x0, x1 = float(x0), float(x1)
    if not (math.isfinite(x0) and math.isfinite(x1)) or x0 == x1:
        raise ValueError(f"x0 and x1 must be finite and different, got {x0!r}, {x1!r}")
    if not xtol > 0.0:
        raise ValueError(f"xtol must be > 0, got {xtol!r}")
    if not ftol >= 0.0:
        raise ValueError(f"ftol must be >= 0, got {ftol!r}")
    if int(maxiter) < 2:
        raise ValueError(f"maxiter (the run budget) must be >= 2, got {maxiter!r}")
    if not growth > 0.0:
        raise ValueError(f"growth must be > 0, got {growth!r}")
    if method == "secant" and bracket is not None:
        raise ValueError("bracket is only used by method='brent'")
    if bounds is not None:
        bounds = (float(bounds[0]), float(bounds[1]))
        if not bounds[0] < bounds[1]:
            raise ValueError(f"bounds must be (lo, hi) with lo < hi, got {bounds!r}")
        inside = [x0, x1] + ([] if bracket is None else [float(v) for v in bracket])
        if any(not bounds[0] <= v <= bounds[1] for v in inside):
            raise ValueError(f"x0, x1 and bracket must lie within bounds {bounds!r}")
    ev = _Evaluator(run, int(maxiter), float(ftol), callback, bounds)
    found: dict[str, float] = {}  # the bracket handed to brentq, once known

    def result(value: float, converged: bool, message: str) -> CalibrationResult:
        near = ev.nearest(value) if ev.evaluations else {"f": math.nan}
        return CalibrationResult(
            value=float(value), objective=float(near["f"]), evaluations=list(ev.evaluations),
            converged=converged, method=method, message=message, cost_seconds=ev.cost,
            info={"slope": ev.slope(), "xtol": float(xtol), "ftol": float(ftol), **found},
        )

    def out_of_budget(where: str) -> CalibrationResult:
        best = ev.best()
        return result(
            best["x"], False,
            f"run budget maxiter={maxiter} exhausted {where}; returning the best run "
            f"u_g={best['x']:.6g} (objective {best['f']:+.3g})",
        )

    try:
        if method == "secant":
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                sol = root_scalar(ev, method="secant", x0=x0, x1=x1, xtol=xtol,
                                  maxiter=10 * int(maxiter) + 10)
            notes = "; ".join(str(w.message) for w in caught)
            if sol.converged:
                return result(sol.root, True, f"secant step below xtol={xtol:g} m/s"
                              + (f" ({notes})" if notes else ""))
            return result(ev.best()["x"], False, f"secant did not converge: {sol.flag}"
                          + (f" ({notes})" if notes else ""))

        # Brent
        if bracket is None:
            try:
                lo, hi = _expand_bracket(ev, x0, x1, float(growth))
            except (_BudgetExhausted, _OutOfBounds) as stop:
                xs = [e["x"] for e in ev.evaluations]
                fs = ", ".join(f"f({e['x']:.4g})={e['f']:+.3g}" for e in ev.evaluations)
                limit = (f"within bounds {bounds!r}" if isinstance(stop, _OutOfBounds)
                         else f"within maxiter={maxiter} runs")
                raise BracketError(
                    f"no sign change of the objective found {limit}; "
                    f"searched u_g in [{min(xs):.6g}, {max(xs):.6g}] m/s ({fs}). The objective "
                    "may have no root (target unreachable) or the start points are far "
                    "from it: widen [x0, x1] or raise maxiter.",
                    out_of_budget("while searching a bracket"),
                ) from None
        else:
            lo, hi = (float(v) for v in bracket)
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo == hi:
                raise ValueError(f"bracket must be two different finite numbers, got {bracket!r}")
            found.update(bracket_low=min(lo, hi), bracket_high=max(lo, hi))
            flo, fhi = ev(lo), ev(hi)
            if np.sign(flo) == np.sign(fhi):
                raise BracketError(
                    f"bracket [{lo:.6g}, {hi:.6g}] does not bracket a root: "
                    f"f({lo:.6g}) = {flo:+.3g} and f({hi:.6g}) = {fhi:+.3g} have the same sign",
                    result(ev.best()["x"], False, "invalid bracket"),
                )
        lo, hi = min(lo, hi), max(lo, hi)
        found.update(bracket_low=lo, bracket_high=hi)
        sol = root_scalar(ev, method="brentq", bracket=[lo, hi], xtol=xtol,
                          maxiter=10 * int(maxiter) + 10)
        if sol.converged:
            return result(sol.root, True,
                          f"brentq bracket below xtol={xtol:g} m/s, started from "
                          f"[{lo:.6g}, {hi:.6g}]")
        return result(ev.best()["x"], False, f"brentq did not converge: {sol.flag}")
    except _FtolReached as stop:
        return result(stop.x, True, f"|objective| <= ftol={ftol:g} at u_g={stop.x:.6g}")
    except _BudgetExhausted:
        return out_of_budget(f"during the {method} iteration")
    except _OutOfBounds as stop:
        best = ev.best()
        return result(
            best["x"], False,
            f"{method} step to u_g={stop.x:.6g} left bounds {bounds!r}; returning the best "
            f"run u_g={best['x']:.6g} (objective {best['f']:+.3g}). The objective may have no "
            "root in the bounds; try method='brent'.",
        )


# ----------------------------------------------------------------------------
# method (b): controller in a single run
# ----------------------------------------------------------------------------

_CONFIG_KEYS = (
    "target", "gain", "u_min", "u_max", "integral_gain", "interval", "freeze_time",
    "initial", "start_time", "freeze_average", "lag_time", "trend_window",
)


class GhostVelocityController:
    """Adjusts ``u_g`` during one run so a measured quantity reaches ``target``, then freezes.

    Feed it the measured quantity (typically the depth-mean velocity of the test section,
    or :func:`depth_mean_objective` with ``target=0``) with ``update(t, measured)`` as
    often as you like; it returns the ``u_g`` to use from then on.

    Control law (incremental PI, the state being ``u_g`` itself). Samples are averaged
    between updates; every ``interval`` seconds, with ``e`` the mean of the samples minus
    ``target`` and ``dt`` the time since the last update,

        I    <- I + e dt
        u_g  <- clamp(u_g - gain (e + integral_gain I) dt / interval,  u_min, u_max)

    If the flow is too fast (``e > 0``) ``u_g`` decreases (more drag). With
    ``integral_gain = 0`` this is an integrating controller: each update removes the
    fraction ``gain k`` of the error of a quasi-steady flow, and it converges without
    steady-state offset. ``integral_gain`` [1/s] (= 1/T_i) adds a second integration that
    removes the lag behind a drifting flow (a ramp while the flow develops); it lowers the
    stability margin, so keep ``integral_gain <~ gain k / (4 interval)``.

    Choosing the gain (physical units): let ``k = dU/du_g > 0`` (more negative ``u_g``
    gives a slower flow, so ``U`` rises with ``u_g``), of order 0.5-2 for the validation
    case. Estimate it from two runs at ``u_g1 != u_g2``: ``k ~ (U2 - U1)/(u_g2 - u_g1)``
    (or ``info["slope"]`` of :func:`calibrate_by_runs` times ``U_log`` for the relative
    depth-mean objective). Then:

    * Quasi-steady flow (response much faster than ``interval``): each update multiplies the
      error by ``1 - gain k``: monotone for ``gain k < 1``, oscillating up to 2, unstable
      beyond.
    * With the flow's response time ``T_r ~ 1 s`` the loop is, in continuous terms,
      ``T_r e'' + e' + (gain k / interval) e = 0``: ``gain k = 0.5 interval / T_r`` gives a
      damping ratio 0.7 and the fastest possible envelope decay of an integrating
      controller on a lagging flow, ``exp(-t / (2 T_r))``. The interval averaging adds about
      half an interval of delay; on the model plant of the tests (``T_r`` = 1 s, interval
      0.5-2 s) ``gain k`` = 0.25-0.5 decays the error as ``exp(-(0.32-0.48) t / T_r)`` and
      the loop goes unstable near ``gain k ~ 2``.

    So take ``gain ~ 0.5 / k`` per interval with ``interval ~ T_r ~ 1 s``: stable if ``k``
    is underestimated by up to ~4x (overestimating it only slows the loop), and the error
    falls to ~0.1 of its initial value in the 6 s of spin-up (physics.md §11), so start from
    a good first guess. ``gain`` has the units of ``u_g`` per unit of ``measured`` (1 for
    a velocity; m/s for a relative objective, whose ``k`` is ``k / U_log``).

    ``u_min``/``u_max`` clamp ``u_g`` (anti-windup: ``I`` is not accumulated while the
    output is held at a clamp by an error pushing further out). Updates start at
    ``start_time + interval``. From ``freeze_time`` on ``update`` returns one constant
    value: the last ``u_g``, or with ``freeze_average > 0`` its time-weighted mean over
    ``[freeze_time - freeze_average, freeze_time]`` (which averages out the noise the
    integrator picked up). Let the flow settle (a few ``T_r``) after the freeze before
    averaging the profile. Non-finite samples are ignored.

    Lagging flows (``lag_time`` > 0). A flume responds to u_g with the bulk friction mode:
    ``dU/dt = g s - tau_b/(rho H)`` linearised about uniform flow gives a first-order lag of
    time ``T = U/(2 g s)``, 8 s for the validation case, longer than the paper's 6 s spin-up.
    An integrating controller on such a plant must be slow (``gain k ~ 0.5 interval / T``) and
    does not settle in the spin-up. With ``lag_time = T_d`` the controller acts instead on
    the predicted steady value ``e + T_d de/dt`` (derivative action), from a least-squares
    line through the samples of the last ``trend_window`` seconds (``e`` and its slope at the
    samples' centroid). For a first-order plant with ``T_d = T`` this is exactly the
    steady state the current u_g leads to, so the loop sees a quasi-steady plant and
    ``gain ~ 0.5 / k`` per interval applies again. The price is noise: the slope of a noisy
    signal times T_d; the trend window filters it.

    ``history`` holds ``(t, measured, u_g)`` per update (``measured`` the interval mean, or
    with ``lag_time`` the predicted steady value the update acted on), plus one entry
    ``(t, nan, u_g)`` at the freeze. ``state()``/``load_state()`` give
    and take a flat dict of floats and arrays for checkpoints.
    """

    def __init__(
        self,
        target: float,
        gain: float,
        *,
        u_min: float,
        u_max: float,
        integral_gain: float = 0.0,
        interval: float,
        freeze_time: float,
        initial: float = 0.0,
        start_time: float = 0.0,
        freeze_average: float = 0.0,
        lag_time: float = 0.0,
        trend_window: float = 1.0,
    ) -> None:
        vals = {"target": target, "gain": gain, "u_min": u_min, "u_max": u_max,
                "integral_gain": integral_gain, "interval": interval,
                "freeze_time": freeze_time, "initial": initial, "start_time": start_time,
                "freeze_average": freeze_average, "lag_time": lag_time,
                "trend_window": trend_window}
        for name, v in vals.items():
            if not math.isfinite(float(v)):
                raise ValueError(f"{name} must be finite, got {v!r}")
        if not gain > 0.0:
            raise ValueError(f"gain must be > 0 (u_g decreases when the flow is too fast), "
                             f"got {gain!r}")
        if not integral_gain >= 0.0:
            raise ValueError(f"integral_gain must be >= 0, got {integral_gain!r}")
        if not interval > 0.0:
            raise ValueError(f"interval must be > 0, got {interval!r}")
        if not u_min < u_max:
            raise ValueError(f"need u_min < u_max, got {u_min!r}, {u_max!r}")
        if not u_min <= initial <= u_max:
            raise ValueError(f"initial u_g {initial!r} is outside [{u_min!r}, {u_max!r}]")
        if freeze_time < start_time:
            raise ValueError(f"freeze_time {freeze_time!r} is before start_time {start_time!r}")
        if not freeze_average >= 0.0:
            raise ValueError(f"freeze_average must be >= 0, got {freeze_average!r}")
        if not lag_time >= 0.0:
            raise ValueError(f"lag_time must be >= 0, got {lag_time!r}")
        if not trend_window > 0.0:
            raise ValueError(f"trend_window must be > 0, got {trend_window!r}")
        self.target = float(target)
        self.gain = float(gain)
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.integral_gain = float(integral_gain)
        self.interval = float(interval)
        self.freeze_time = float(freeze_time)
        self.initial = float(initial)
        self.start_time = float(start_time)
        self.freeze_average = float(freeze_average)
        self.lag_time = float(lag_time)
        self.trend_window = float(trend_window)
        self._trend: list[tuple[float, float]] = []  # (t, measured) of the last trend_window
        self.value = self.initial
        self.integral = 0.0
        self.frozen = False
        self.saturated = False
        self._t_last = self.start_time
        self._acc_sum = 0.0
        self._acc_count = 0
        self.history: list[tuple[float, float, float]] = []

    # -- control ---------------------------------------------------------------

    def update(self, t: float, measured: float) -> float:
        """Take a sample of the measured quantity at time ``t``; return the ``u_g`` to use."""
        t = float(t)
        if self.frozen:
            return self.value
        if t >= self.freeze_time:
            self._freeze(t)
            return self.value
        if t < self.start_time:
            return self.value
        m = float(measured)
        if math.isfinite(m):
            self._acc_sum += m
            self._acc_count += 1
            if self.lag_time > 0.0:
                self._trend.append((t, m))
                while self._trend and self._trend[0][0] < t - self.trend_window:
                    self._trend.pop(0)
        dt = t - self._t_last
        if dt < self.interval * (1.0 - _INTERVAL_SLACK):
            return self.value
        if self._acc_count == 0:  # no valid sample in this interval: skip the update
            self._t_last = t
            return self.value
        mean = self._acc_sum / self._acc_count
        if self.lag_time > 0.0:
            mean = self._predicted(t, mean)
        e = mean - self.target
        integral = self.integral + e * dt
        step = -self.gain * (e + self.integral_gain * integral) * dt / self.interval
        raw = self.value + step
        new = min(max(raw, self.u_min), self.u_max)
        self.saturated = new != raw
        # Conditional integration (anti-windup): hold I when the clamp is hit by an error
        # that pushes further out (e > 0 pushes u_g down, e < 0 up).
        winding = (raw < self.u_min and e > 0.0) or (raw > self.u_max and e < 0.0)
        if not winding:
            self.integral = integral
        self.value = new
        self.history.append((t, mean, new))
        self._t_last = t
        self._acc_sum = 0.0
        self._acc_count = 0
        return self.value

    def _predicted(self, t: float, fallback: float) -> float:
        """Mean of the trend samples plus ``lag_time`` times their least-squares slope;
        ``fallback`` until the samples span half the trend window.

        The line is read at the samples' centroid, where its value (the mean) and slope are
        both second-order accurate: for e = e_inf + A exp(-t/T) and lag_time = T the result
        is e_inf up to A W^2/T^2 terms, while reading the line at its end would bias the
        slope by the curvature times half the window (A W/(2 T)).
        """
        if len(self._trend) < 3:
            return fallback
        ts = np.array([a for a, _ in self._trend]) - t
        ms = np.array([b for _, b in self._trend])
        if ts[-1] - ts[0] < 0.5 * self.trend_window:
            return fallback
        slope = np.polyfit(ts, ms, 1)[0]
        return float(ms.mean() + self.lag_time * slope)

    def _freeze(self, t: float) -> None:
        value = self.value
        if self.freeze_average > 0.0:
            w0, w1 = self.freeze_time - self.freeze_average, self.freeze_time
            # u_g is piecewise constant: `initial` until the first update, then each update's
            # value until the next one.
            times = [-math.inf] + [h[0] for h in self.history] + [math.inf]
            values = [self.initial] + [h[2] for h in self.history]
            total = 0.0
            for i, v in enumerate(values):
                lo, hi = max(times[i], w0), min(times[i + 1], w1)
                if hi > lo:
                    total += v * (hi - lo)
            value = total / (w1 - w0)
        self.value = min(max(value, self.u_min), self.u_max)
        self.frozen = True
        self.history.append((t, math.nan, self.value))

    # -- checkpoints ------------------------------------------------------------

    def config(self) -> dict[str, float]:
        """The constructor arguments."""
        return {k: getattr(self, k) for k in _CONFIG_KEYS}

    def state(self) -> dict[str, Any]:
        """Flat dict (floats, bools, a (n, 3) float array) of the state, plus ``config_*``."""
        return {
            "value": self.value,
            "integral": self.integral,
            "frozen": bool(self.frozen),
            "saturated": bool(self.saturated),
            "t_last": self._t_last,
            "acc_sum": self._acc_sum,
            "acc_count": int(self._acc_count),
            "history": np.array(self.history, dtype=float).reshape(-1, 3),
            "trend": np.array(self._trend, dtype=float).reshape(-1, 2),
            **{f"config_{k}": v for k, v in self.config().items()},
        }

    def load_state(self, st: dict[str, Any]) -> None:
        """Restore the dynamic state from :meth:`state`.

        The configuration (gain, clamps, freeze_time, ...) stays the constructor's, so a
        restart may change it deliberately; use :meth:`from_state` to restore it too.
        """
        self.value = float(st["value"])
        self.integral = float(st["integral"])
        self.frozen = bool(st["frozen"])
        self.saturated = bool(st["saturated"])
        self._t_last = float(st["t_last"])
        self._acc_sum = float(st["acc_sum"])
        self._acc_count = int(st["acc_count"])
        hist = np.asarray(st["history"], dtype=float).reshape(-1, 3)
        self.history = [(float(a), float(b), float(c)) for a, b, c in hist]
        trend = np.asarray(st.get("trend", np.zeros((0, 2))), dtype=float).reshape(-1, 2)
        self._trend = [(float(a), float(b)) for a, b in trend]

    @classmethod
    def from_state(cls, st: dict[str, Any]) -> GhostVelocityController:
        """A controller with the configuration and the state of :meth:`state`."""
        defaults = {"lag_time": 0.0, "trend_window": 1.0}  # checkpoints from before these
        ctl = cls(**{k: float(st[f"config_{k}"]) if f"config_{k}" in st else defaults[k]
                     for k in _CONFIG_KEYS})
        ctl.load_state(st)
        return ctl


def calibrate_by_controller(
    plant_step: Callable[[float, float, float], float],
    controller: GhostVelocityController,
    t_end: float,
    dt: float,
    *,
    tol: float | None = None,
) -> CalibrationResult:
    """Drive ``plant_step`` with ``controller`` from t = 0 to ``t_end`` in steps of ``dt``.

    ``plant_step(u_g, t, dt) -> measured`` advances the plant from ``t`` to ``t + dt`` with
    ``u_g`` held and returns the measured quantity at ``t + dt``; the controller then gets
    ``update(t + dt, measured)``. (The flume run calls ``controller.update`` itself; this
    loop is for model plants and tests.)

    Returns a :class:`CalibrationResult` with ``value`` the final ``u_g``, ``objective`` the
    final signed error ``measured - target``, ``evaluations`` the controller history
    (``t``, ``measured``, ``u_g``), and ``converged`` true if the controller froze, is not
    held at a clamp and (if ``tol`` is given) ``|objective| <= tol``.
    """
    if not (t_end > 0.0 and dt > 0.0):
        raise ValueError(f"t_end and dt must be > 0, got {t_end!r}, {dt!r}")
    n = max(1, math.ceil(t_end / dt - 1e-9))
    t0 = time.perf_counter()
    u = controller.value
    measured = math.nan
    for i in range(n):
        measured = float(plant_step(u, i * dt, dt))
        u = controller.update((i + 1) * dt, measured)
    cost = time.perf_counter() - t0
    err = measured - controller.target
    at_clamp = controller.value in (controller.u_min, controller.u_max)
    converged = controller.frozen and not at_clamp and (tol is None or abs(err) <= tol)
    if not controller.frozen:
        message = f"not frozen: t_end={t_end:g} s < freeze_time={controller.freeze_time:g} s"
    elif at_clamp:
        message = f"u_g={controller.value:.6g} is held at a clamp; the target may be unreachable"
    elif tol is not None and abs(err) > tol:
        message = f"final error {err:+.3g} exceeds tol={tol:g}"
    else:
        message = f"frozen at u_g={controller.value:.6g} (final error {err:+.3g})"
    return CalibrationResult(
        value=controller.value,
        objective=err,
        evaluations=[{"t": a, "measured": b, "u_g": c} for a, b, c in controller.history],
        converged=bool(converged),
        method="controller",
        message=message,
        cost_seconds=cost,
        info={"target": controller.target, "gain": controller.gain, "t_end": float(t_end),
              "dt": float(dt), "freeze_time": controller.freeze_time},
    )

