"""Calibration machinery of the bed ghost velocity ``u_g`` (physics.md §6.1, §8) and the
buffer velocity ``U_buf``: the result record, the secant over runs and the integrating
controller of a single run.

A more negative ``u_g`` drags the flow harder, so the flow gets slower: the velocity rises
with ``u_g``. The EPR-MOGA formulas of the paper that should give ``u_g`` are corrupt
(physics.md §8), so ``u_g`` is calibrated against the log law. A flume run costs minutes to
hours, so the routines here take the run (or the measurement of one sample) as a callable or
a value and never import the C++ engine; they are tested on cheap model problems with a
known answer. :mod:`sphflume.flume_calibration` applies them to flume cases; the README
(Calibrating) has the measurements behind the choices.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import root_scalar

__all__ = [
    "CalibrationResult",
    "IntegratingController",
    "secant_over_runs",
]

#: Default ftol of :func:`secant_over_runs`: the running mean of an averaged run converges to
#: about +-0.5 % (physics.md §11), so a smaller error is not resolvable.
DEFAULT_FTOL: float = 5e-3
#: Relative slack on the controller interval, so an update due at t = n * interval is not
#: missed by floating-point rounding of t.
_INTERVAL_SLACK: float = 1e-9


@dataclass
class CalibrationResult:
    """Outcome of a calibration.

    * ``value``: the calibrated ``u_g`` [m/s].
    * ``objective``: the objective at ``value`` (see the method for what exactly).
    * ``evaluations``: one dict per run (``x``, ``f``, ``seconds``) for a search over runs;
      one per controller update (``t``, ``measured``, ``u_g``) for the controller.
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



# ----------------------------------------------------------------------------
# the search over runs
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


def secant_over_runs(
    run: Callable[[float], float],
    x0: float,
    x1: float,
    *,
    xtol: float = 1e-3,
    ftol: float = DEFAULT_FTOL,
    maxiter: int = 8,
    callback: Callable[[dict[str, float]], Any] | None = None,
    bounds: tuple[float, float] | None = None,
) -> CalibrationResult:
    """The root in ``u_g`` of a signed objective by the secant (``scipy.optimize.root_scalar``),
    one run per evaluation.

    ``run(u_g) -> float`` runs the flume at ``u_g`` and returns a signed objective that
    increases with ``u_g`` (the signed outer-flow error of the averaged profile). The secant
    starts from ``x0``, ``x1``; it is fast on a near-linear objective but not safeguarded:
    noise in ``f`` perturbs the slope estimate by ``~2 eps / |x_n - x_{n-1}|``, so keep
    ``xtol`` at least about ``eps / |f'|`` and start with ``|x1 - x0|`` well above it.

    Stopping: ``|f| <= ftol`` at an evaluated point (that point is returned), or the step
    shrinks below ``xtol`` [m/s]. ``bounds`` (``(lo, hi)``) is the range of ``u_g`` a run may
    be made at: a step outside it stops the search (``converged=False``). ``maxiter`` is the
    budget of *runs*; repeated points are served from a cache. If it runs out, the best run
    so far (smallest |f|) is returned with ``converged=False``. ``callback(evaluation)`` is
    called after each run with ``{"x", "f", "seconds"}``.

    Returns a :class:`CalibrationResult`: ``value`` the root estimate, ``objective`` the
    objective of the run nearest to it, ``evaluations`` every run, ``info["slope"]`` the
    least-squares ``df/du_g`` of the runs. Raises ``ValueError`` for bad arguments and a
    non-finite objective.
    """
    x0, x1 = float(x0), float(x1)
    if not (math.isfinite(x0) and math.isfinite(x1)) or x0 == x1:
        raise ValueError(f"x0 and x1 must be finite and different, got {x0!r}, {x1!r}")
    if not xtol > 0.0:
        raise ValueError(f"xtol must be > 0, got {xtol!r}")
    if not ftol >= 0.0:
        raise ValueError(f"ftol must be >= 0, got {ftol!r}")
    if int(maxiter) < 2:
        raise ValueError(f"maxiter (the run budget) must be >= 2, got {maxiter!r}")
    if bounds is not None:
        bounds = (float(bounds[0]), float(bounds[1]))
        if not bounds[0] < bounds[1]:
            raise ValueError(f"bounds must be (lo, hi) with lo < hi, got {bounds!r}")
        if any(not bounds[0] <= v <= bounds[1] for v in (x0, x1)):
            raise ValueError(f"x0 and x1 must lie within bounds {bounds!r}")
    ev = _Evaluator(run, int(maxiter), float(ftol), callback, bounds)

    def result(value: float, converged: bool, message: str) -> CalibrationResult:
        near = ev.nearest(value) if ev.evaluations else {"f": math.nan}
        return CalibrationResult(
            value=float(value), objective=float(near["f"]), evaluations=list(ev.evaluations),
            converged=converged, method="secant", message=message, cost_seconds=ev.cost,
            info={"slope": ev.slope(), "xtol": float(xtol), "ftol": float(ftol)},
        )

    try:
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
    except _FtolReached as stop:
        return result(stop.x, True, f"|objective| <= ftol={ftol:g} at u_g={stop.x:.6g}")
    except _BudgetExhausted:
        best = ev.best()
        return result(best["x"], False,
                      f"run budget maxiter={maxiter} exhausted during the secant iteration; "
                      f"returning the best run u_g={best['x']:.6g} (objective {best['f']:+.3g})")
    except _OutOfBounds as stop:
        best = ev.best()
        return result(
            best["x"], False,
            f"secant step to u_g={stop.x:.6g} left bounds {bounds!r}; returning the best "
            f"run u_g={best['x']:.6g} (objective {best['f']:+.3g}). The objective may have no "
            "root in the bounds; try the bounded Brent search.")


# ----------------------------------------------------------------------------
# the controller of a single run
# ----------------------------------------------------------------------------

_CONFIG_KEYS = (
    "target", "gain", "u_min", "u_max", "integral_gain", "interval", "freeze_time",
    "initial", "start_time", "freeze_average", "lag_time", "trend_window",
)


class IntegratingController:
    """Adjusts one control value during a run so a measured quantity reaches ``target``, then
    freezes it. The flume drives two with it: the bed's ghost velocity u_g (fed the signed
    outer-flow error) and the buffers' U_buf (fed minus the surface tilt across the gauges);
    the text below speaks of u_g.

    Feed it the measured quantity with ``update(t, measured)`` as often as you like; it
    returns the value to use from then on.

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
    (or ``info["slope"]`` of :func:`secant_over_runs` times ``U_log`` for a relative
    objective). Then:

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
    def from_state(cls, st: dict[str, Any]) -> IntegratingController:
        """A controller with the configuration and the state of :meth:`state`."""
        defaults = {"lag_time": 0.0, "trend_window": 1.0}  # checkpoints from before these
        ctl = cls(**{k: float(st[f"config_{k}"]) if f"config_{k}" in st else defaults[k]
                     for k in _CONFIG_KEYS})
        ctl.load_state(st)
        return ctl
