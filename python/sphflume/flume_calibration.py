"""Calibrating the bed's ghost velocity u_g on a flume case (physics.md §6.4, §8).

The target is the paper's acceptance test: the time- and space-averaged u(y) against the log
law of the case's ks (physics.md §10, no offset: the convention the paper's U_buf = 0.312 m/s
follows, §11) in the main and near-surface zones, y >= 0.2 H. The inner zone is left out on
purpose: the wall function cannot shape it (physics.md §7), and measured on H50s2ks10(4) the
SPH velocity at y/H = 0.04 is twice the log law's.

What was measured on H50s2ks10(4), periodic, 8 s, and why each objective was kept or not:

* depth-mean velocity (signed, monotone in u_g): matching it drove u_g to -0.043 m/s and the
  main-zone MRE from 2.5 % (at u_g = -0.025) to 4.7 %: the inner-zone excess forces the outer
  flow low. Rejected.
* outer-flow mean velocity (y >= 0.2 H, signed): the SPH profile is flatter than the log law
  (too fast low in the main zone, too slow near the surface), so equal means came at
  u_g = +0.009 m/s with MRE main 5.5 %. Rejected.
* near-bed shear: in uniform flow its time average is rho g H s whatever u_g. Cannot work.
* whole-profile error, MRE over the main and near-surface zones: the paper's own measure.
  Unsigned with a V-shaped minimum, so:

Methods:

* ``brent`` (over runs, default): bounded Brent minimisation (scipy ``minimize_scalar``) of
  the mean of the main and near-surface MREs, one full run per evaluation.
* ``secant`` (over runs): root of the signed relative error averaged over y >= 0.2 H,
  mean((u - u_log)/u_log), monotone in u_g; its root lies where the profile's positive and
  negative relative deviations balance, next to the MRE minimum, in fewer runs.
* ``controller`` (one run): the same signed relative error, measured on the particles of the
  test section every sample, drives an integrating controller during spin-up; u_g is frozen
  one second before the averaging window, so the reported profile comes from a run with a
  fixed u_g. It starts at half the spin-up, after the development phase that follows the
  log-law start. The flume answers a change of u_g with a lag of T = U/(2 g s) (the
  linearised bulk friction mode, 8 s for the validation case, longer than the spin-up), and
  it keeps that memory: the frozen u_g, rerun from the start, gives a profile that differs
  by the "spin-up memory" the calibration reports (:func:`memory_bias`; measured +2.5 % in
  the signed outer error at dp = 5 mm). Acting on the predicted steady error e + T de/dt
  (``predict=True``, derivative action that cancels the lag on a first-order model) is
  available but off: in the 4 H periodic flume the depth mean carries ~1 % fluctuations with
  periods of a few seconds, and T de/dt turns them into swings of the prediction from +2 %
  to -12 % within 1.5 s (H50s2ks10(4)); u_g followed the noise to +0.006 m/s.

Buffers mode (physics.md §6.4): u_g is a property of the bed and the resolution, so it is
calibrated in the periodic flume of the same case (4 H, cheap), and the buffered flume then
runs with that u_g while a second controller adjusts U_buf from the gauges, starting from the
log-law depth mean: it drives the surface tilt across the four gauges to zero. A U_buf below
the normal velocity at depth H makes the water pile up downstream (measured on
H50s2ks10(5), 50 H: U_buf 8 % low gave 49.1 mm at 25 H and 51.6 mm at 40 H). The mean depth
cannot be the signal: with recycling the particle count, hence the mean depth, is fixed.

U_buf does not set the discharge. The buffers force the velocity of whatever fluid is in them,
not their depth, so the discharge q = U_buf h_buffer adjusts through the buffers' depth.
Measured on H50s2ks10(4), 50 H, u_g = -0.025 m/s, U_buf = 0.3128 m/s, at 8 s: the depth-mean
velocity was 0.314-0.320 m/s from 2 to 48 H, and the inflow buffer held 48.6 mm of water, the
outflow buffer 51.4 mm. The discharge is set by the bed friction, as in the periodic flume;
U_buf equal to the flow's own depth mean leaves the surface flat, one that is too low dams
the outflow (the tilt above). So the gauges tell whether U_buf matches the flow, and the
test-section profile tells whether u_g matches the log law: calibrating u_g in the buffered
flume itself (``ug_flume="buffers"``) with U_buf at the log-law depth mean targets both at
once, the paper's procedure.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

from sphflume import calibration, case as case_mod, theory
from sphflume.probes import gauge_tilt
from sphflume.runner import RunResult, run_case


OUTER_XI = 0.2


def outer_log_mean(H: float, s: float, ks: float) -> float:
    """Mean of the log law over 0.2 H <= y <= H (no offset) [m/s]."""
    from scipy.integrate import quad

    val, _ = quad(lambda y: float(theory.log_law(y, H, s, ks)), OUTER_XI * H, H)
    return val / ((1 - OUTER_XI) * H)


def _outer_bins(y, u, H: float, s: float, ks: float):
    """(u, u_log) of the profile bins with 0.2 H <= y <= H and a finite u."""
    import numpy as np

    y = np.asarray(y, dtype=float)
    u = np.asarray(u, dtype=float)
    sel = (y >= OUTER_XI * H) & (y <= H) & np.isfinite(u)
    if not sel.any():
        raise ValueError("no profile bins in the outer zone y >= 0.2 H")
    return u[sel], theory.log_law(y[sel], H, s, ks)


def outer_relative_objective(y, u, H: float, s: float, ks: float) -> float:
    """mean((u - u_log)/u_log) over the profile bins with y >= 0.2 H (signed)."""
    import numpy as np

    uo, u_log = _outer_bins(y, u, H, s, ks)
    return float(np.mean(uo / u_log - 1))


def outer_objective(y, u, H: float, s: float, ks: float) -> float:
    """(U_outer,sim - U_outer,log)/U_outer,log on the binned profile (same bins for both); the
    outer-mean objective that was measured and rejected (module docstring)."""
    import numpy as np

    uo, u_log = _outer_bins(y, u, H, s, ks)
    return float(np.sum(uo) / np.sum(u_log) - 1)


def _with_ug(case: dict[str, dict[str, Any]], u_g: float) -> dict[str, dict[str, Any]]:
    c = copy.deepcopy(case)
    c["flume"]["ghost_velocity"] = float(u_g)
    return c


def _same_case(stored_toml: str, case: dict[str, dict[str, Any]]) -> bool:
    """Whether a case stored in a run file is ``case``, up to run.threads (results are
    bitwise identical for any thread count) and output.folder (where it was written)."""
    import tomllib

    try:
        a = case_mod.loads(stored_toml)
    except case_mod.CaseError:
        return False
    b = tomllib.loads(case_mod.dumps(case))
    for c in (a, b):
        c["run"].pop("threads", None)
        c["output"].pop("folder", None)
    return a == b


def completed_run(case: dict[str, dict[str, Any]], folder: Path) -> RunResult | None:
    """The result of ``case`` from ``folder/run.h5`` when that file holds the complete
    results of the same case (its stored case TOML compared key by key); otherwise None.

    The results group is written only when a run reaches its end time (and is removed when
    a run is resumed), so a file cut by a kill or a failure is never taken for a result."""
    import h5py
    import numpy as np

    from sphflume.probes import profile_errors

    path = Path(folder) / "run.h5"
    if not path.is_file():
        return None
    try:
        with h5py.File(path, "r") as f:
            text = f.attrs.get("case_toml", "")
            text = text.decode() if isinstance(text, bytes) else str(text)
            if "results" not in f or "profiles" not in f or not _same_case(text, case):
                return None
            r = dict(f["results"].attrs)
            if float(r.get("end_time", -1.0)) < case["run"]["end_time"] - 1e-9:
                return None
            prof = {k: f["profiles"][k][()] for k in f["profiles"]}
            fluid = 0
            if "frames" in f and len(f["frames"]):
                first = f["frames"][sorted(f["frames"])[0]]
                if "kind" in first:
                    fluid = int(np.count_nonzero(first["kind"][()] == 0))
    except OSError:
        return None  # a file cut by a crash
    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    errors = profile_errors(prof["y"], prof["u"], H, s, ks)
    return RunResult(case, prof, errors, np.asarray(r["gauge_depth"], dtype=float),
                     [float(x) for x in np.atleast_1d(r["gauge_x"])], float(r["depth_mean_u"]),
                     float(r["wall_seconds"]), int(r["steps"]), int(r["particles"]), fluid, path,
                     extra={"running_mean_rsd": float(r.get("running_mean_rsd", float("nan"))),
                            "reused": True})


def run_or_reuse(case: dict[str, dict[str, Any]], folder: Path, *, quiet: bool = True
                 ) -> RunResult:
    """Run ``case`` in ``folder``, unless the folder already holds its complete result.

    A run of the same case stopped midway (a kill, a crashed worker) continues from its
    newest checkpoint; a folder holding another case, or a checkpoint that cannot be read,
    is started afresh."""
    done = completed_run(case, folder)
    if done is not None:
        return done
    from sphflume.runner import _read_checkpoint, list_checkpoints

    cps = list_checkpoints(Path(folder))
    if cps:
        try:
            same = _same_case(_read_checkpoint(cps[-1])["case_toml"], case)
        except (OSError, KeyError):
            same = False
        if same:
            try:
                return run_case(case, folder, quiet=quiet, resume=True,
                                threads=case["run"]["threads"])
            except OSError:
                pass  # the run file was cut by the kill: start afresh below
    import shutil

    # Checkpoints of another case (or of a run that could not continue) must not be taken
    # for this run's by a later resume.
    shutil.rmtree(Path(folder) / "checkpoints", ignore_errors=True)
    return run_case(case, folder, quiet=quiet)


def calibrate_runs(case: dict[str, dict[str, Any]], out_dir: Path, *, method: str = "brent",
                   x1: float | None = None, maxiter: int = 6, quiet: bool = False,
                   xtol: float = 1e-3, reuse: bool = False
                   ) -> tuple[calibration.CalibrationResult, RunResult]:
    """u_g over full runs (module docstring), run k in ``out_dir/run-kk``.

    With ``reuse`` a run folder that already holds the complete result of the same case
    (same u_g) is read instead of run again, and a run of it stopped midway continues
    from its checkpoint (:func:`run_or_reuse`): the iteration is deterministic, so a
    calibration stopped after k runs repeats its first k steps from the files."""
    import time as _time

    from scipy.optimize import minimize_scalar

    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    results: dict[float, RunResult] = {}
    evals: list[dict[str, float]] = []
    reused: list[float] = []

    def run(u_g: float) -> RunResult:
        if u_g in results:
            return results[u_g]
        k = len(results)
        t0 = _time.perf_counter()
        folder = out_dir / f"run-{k:02d}"
        res = (run_or_reuse(_with_ug(case, u_g), folder) if reuse
               else run_case(_with_ug(case, u_g), folder, quiet=True))
        results[u_g] = res
        signed = outer_relative_objective(res.profiles["y"], res.profiles["u"], H, s, ks)
        mre = 0.5 * (res.errors["main"] + res.errors["surface"])
        evals.append({"x": u_g, "f": signed, "mre": mre, "seconds": _time.perf_counter() - t0})
        if res.extra.get("reused", False):
            reused.append(u_g)
        if not quiet:
            print(f"  run {k}: u_g = {u_g:+.5f} m/s -> MRE main {res.errors['main'] * 100:.2f} %, "
                  f"near-surface {res.errors['surface'] * 100:.2f} %, signed outer error "
                  f"{signed * 100:+.2f} %, {res.wall_seconds:.0f} s", flush=True)
        return res

    case = case_mod.with_resolved_ghost_velocity(case)
    x0 = case["flume"]["ghost_velocity"]
    u_star = theory.friction_velocity(H, s)
    U = theory.depth_mean_velocity(H, s, ks)
    x1 = x0 - 0.5 * u_star if x1 is None else x1
    if method == "brent":
        lo, hi = min(x0, x1) - 2 * u_star, max(x0, x1) + 2 * u_star
        opt = minimize_scalar(
            lambda u: 0.5 * (run(u).errors["main"] + run(u).errors["surface"]),
            bounds=(lo, hi), method="bounded", options={"xatol": xtol, "maxiter": maxiter})
        best = min(evals, key=lambda e: e["mre"])
        cal = calibration.CalibrationResult(
            value=best["x"], objective=best["mre"], evaluations=evals,
            converged=bool(opt.success), method="brent",
            message=f"bounded Brent on the main/near-surface MRE over [{lo:+.4f}, {hi:+.4f}] m/s",
            cost_seconds=sum(e["seconds"] for e in evals))
    else:
        cal = calibration.calibrate_by_runs(
            lambda u: outer_relative_objective(run(u).profiles["y"], run(u).profiles["u"], H, s, ks),
            x0, x1, method=method, maxiter=maxiter, xtol=xtol, bounds=(-3 * U, U))
    if reuse:
        cal.info["runs"] = len(results)
        cal.info["runs_reused"] = len(reused)
        cal.info["runs_wall_seconds"] = sum(r.wall_seconds for r in results.values())
    near = min(results, key=lambda u: abs(u - cal.value))
    return cal, results[near]


def lag_time(case: dict[str, dict[str, Any]]) -> float:
    """T = U/(2 g s): the flume's response time to a change of bed friction [s].

    Depth-averaged momentum of uniform flow, dU/dt = g s - tau_b/(rho H) with
    tau_b = rho C_f U^2, linearised about tau_b = rho g s H: d(dU)/dt = -(2 g s/U) dU.
    """
    f = case["flow"]
    return theory.depth_mean_velocity(f["H"], f["s"], f["ks"]) / (2 * 9.81 * f["s"])


#: Sensitivity of the signed outer-flow error to u_g in units of 1/U_log, measured on
#: H50s2ks10(5) with fixed u_g averaged over 12-20 s: +2.8 % at -0.025, -7.1 % at -0.05 m/s,
#: k = 4.0 /(m/s) = 1.25/U_log.
K_OUTER = 1.25


def memory_bias(history: list[tuple[float, float, float]], initial: float, final: float,
                t_eval: float, lag: float, k: float) -> float:
    """Expected signed outer error of the controller run minus that of a fresh run at the
    frozen u_g, at time ``t_eval``: the flow remembers the u_g it had during spin-up.

    First-order bulk mode of lag ``lag``: de/dt = (k (u_g(t) - u*) - e)/lag. The difference
    between the two runs obeys the same equation driven by u_g(t) - final, so at t_eval it is
    k sum_i (u_i - final) [exp(-(t_eval - b_i)/lag) - exp(-(t_eval - a_i)/lag)] over the
    piecewise-constant u_g of ``history`` ((t, measured, u_g) rows; ``initial`` before the
    first). Measured on H50s2ks10(5) (10-12 s window): estimated +3.7 % and +2.3 % for two
    controller settings, found +2.5 % and +2.5 % by rerunning at the frozen u_g.
    """
    import math

    times = [0.0] + [float(h[0]) for h in history]
    values = [float(initial)] + [float(h[2]) for h in history]
    total = 0.0
    for i, v in enumerate(values):
        a = min(times[i], t_eval)
        b = min(times[i + 1] if i + 1 < len(times) else t_eval, t_eval)
        if b > a:
            total += (v - final) * (math.exp(-(t_eval - b) / lag) - math.exp(-(t_eval - a) / lag))
    return k * total


def calibrate_controller(case: dict[str, dict[str, Any]], out_dir: Path, *, gain: float = 0.4,
                         interval: float = 0.5, predict: bool = False,
                         start_time: float | None = None, quiet: bool = False
                         ) -> tuple[calibration.CalibrationResult, RunResult]:
    """One run, u_g adjusted in spin-up from the signed outer-flow error (module docstring).

    ``gain`` is in units of U_log per unit relative error per interval. Measured on
    H50s2ks10(5) (fixed u_g, averaged over 12-20 s) the outer error fell from +2.8 % at
    u_g = -0.025 to -7.1 % at -0.05 m/s: k = de/du_g ~ 4 /(m/s) ~ 1.25/U_log, so gain 0.4
    removes half of a quasi-steady error per interval. On the 8 s lag of the bulk mode the
    loop is underdamped (the continuous model of GhostVelocityController gives a damping ratio
    of about 0.2); the 4 s control window ends before it rings, and the freeze averages u_g
    over the last second. ``predict`` acts on the predicted
    steady error (lag time U/(2 g s), trend over 1 s; off by default, module docstring).
    The controller starts at
    ``start_time`` (default half the spin-up): from the log-law start the flow first goes
    through a development phase (dp = 5 mm: the depth mean rose at a near-constant
    0.004 m/s^2 for 5 s, then levelled off) that no first-order prediction describes, and a
    controller acting in it overshot (u_g -0.08 m/s where the steady answer is about -0.03).
    """
    start_time = 0.5 * case["run"]["spinup"] if start_time is None else float(start_time)
    case = case_mod.with_resolved_ghost_velocity(case)
    if case["flume"]["mode"] != "periodic":
        raise ValueError("the u_g controller runs in the periodic flume; for buffers mode use "
                         "calibrate_buffered (u_g from the periodic flume, U_buf from the gauges)")
    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    U = theory.depth_mean_velocity(H, s, ks)
    spin = case["run"]["spinup"]
    # At least two intervals after the start: update() freezes before it updates, so a
    # freeze at start + interval would never move u_g.
    freeze = max(start_time + 2 * interval, spin - 1.0)
    ctrl = calibration.GhostVelocityController(
        0.0, gain * U, u_min=-3 * U, u_max=U, interval=interval, freeze_time=freeze,
        initial=case["flume"]["ghost_velocity"], freeze_average=min(1.0, freeze - start_time),
        lag_time=lag_time(case) if predict else 0.0, trend_window=1.0, start_time=start_time)
    ctrl.measure = "outer_relative"  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    res = run_case(case, out_dir, quiet=quiet, controller=ctrl)
    f = outer_relative_objective(res.profiles["y"], res.profiles["u"], H, s, ks)
    hist = [{"t": t, "measured": m, "u_g": u} for t, m, u in ctrl.history]
    t_mid = 0.5 * (spin + case["run"]["end_time"])
    bias = memory_bias(ctrl.history, case["flume"]["ghost_velocity"], ctrl.value, t_mid,
                       lag_time(case), K_OUTER / U)
    cal = calibration.CalibrationResult(
        value=ctrl.value, objective=f,
        evaluations=hist, converged=abs(f) <= calibration.DEFAULT_FTOL, method="controller",
        message=f"u_g frozen at t = {freeze:g} s, profile averaged from {spin:g} s",
        cost_seconds=time.perf_counter() - t0, info={"memory_bias": bias})
    return cal, res


def calibrate_buffer_velocity(case: dict[str, dict[str, Any]], out_dir: Path, *,
                              gain: float = 0.3, interval: float = 1.0, quiet: bool = False
                              ) -> tuple[calibration.CalibrationResult, RunResult]:
    """One buffered run with u_g as given; U_buf adjusted in spin-up to flatten the surface
    across the gauges (module docstring), starting from the case's U_buf ("auto": the log-law
    depth mean), frozen one second before the averaging window.

    ``gain`` in units of U_log per unit tilt per interval: on H50s2ks10(5) a U_buf 8 % low
    gave a tilt of +5 % of H across the gauges, k = d(-tilt)/dU_buf ~ 1.9 /(m/s) ~ 0.6/U_log,
    so gain 0.3 U_log gives gain k ~ 0.2 per interval: slow, because the surface also sloshes
    along the flume (period 2 L/sqrt(g H), 7 s for 50 H at H = 0.05 m).
    """
    if case["flume"]["mode"] != "buffers":
        raise ValueError("calibrate_buffer_velocity needs flume.mode = 'buffers'")
    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    U = theory.depth_mean_velocity(H, s, ks)
    ub = starting_buffer_velocity(case)
    spin = case["run"]["spinup"]
    freeze = max(2 * interval, spin - 1.0)  # at least one update before the freeze
    ctrl = calibration.GhostVelocityController(
        0.0, gain * U, u_min=0.5 * ub, u_max=1.5 * ub, interval=interval, freeze_time=freeze,
        initial=ub, freeze_average=min(1.0, freeze / 2))
    t0 = time.perf_counter()
    res = run_case(case, out_dir, quiet=quiet, buffer_controller=ctrl)
    tilt = gauge_tilt(res.gauge_x, res.gauges_mean, H)
    # The controller was fed -tilt; the evaluations record the tilt itself.
    hist = [{"t": t, "tilt": -m, "U_buf": u} for t, m, u in ctrl.history]
    worst = worst_gauge_error(res, H)
    cal = calibration.CalibrationResult(
        value=ctrl.value, objective=tilt, evaluations=hist,
        converged=bool(worst <= GAUGE_TOLERANCE), method="buffer_controller",
        message=(f"U_buf frozen at t = {freeze:g} s; gauges within {worst * 100:.2f} % of H "
                 f"(paper's criterion {GAUGE_TOLERANCE * 100:g} %)"),
        cost_seconds=time.perf_counter() - t0)
    return cal, res


#: "Stable" in the paper: every gauge within 2 % of the target depth (physics.md §11).
GAUGE_TOLERANCE = 0.02


def starting_buffer_velocity(case: dict[str, dict[str, Any]]) -> float:
    """The case's U_buf [m/s]; "auto" is the log-law depth mean."""
    ub = case["flume"]["buffer_velocity"]
    f = case["flow"]
    return theory.depth_mean_velocity(f["H"], f["s"], f["ks"]) if ub == "auto" else float(ub)


def worst_gauge_error(res: RunResult, H: float) -> float:
    """max |h/H - 1| over the gauges of a run (NaN if a gauge saw no water)."""
    import numpy as np

    depths = np.asarray(res.gauges_mean, dtype=float)
    return float(np.max(np.abs(depths / H - 1))) if np.isfinite(depths).all() else float("nan")


def periodic_twin(case: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The periodic 4 H flume of a buffered case (same bed, resolution and run times)."""
    periodic = copy.deepcopy(case)
    periodic["flume"]["mode"] = "periodic"
    periodic["flume"]["length_H"] = 4.0
    periodic["flume"]["buffer_velocity"] = "auto"
    periodic["run"]["x_window_H"] = "auto"  # a 35-45 H window does not fit in 4 H
    periodic["run"]["gauges_H"] = "auto"
    periodic["case"]["name"] = case["case"]["name"] + "-periodic"
    case_mod.validate(periodic)
    return periodic


UG_FLUMES = ("periodic", "buffers")


def calibrate_buffered(case: dict[str, dict[str, Any]], out_dir: Path, *, method: str = "controller",
                       max_runs: int = 6, gain: float = 0.4, quiet: bool = False,
                       ug_flume: str = "periodic", x1: float | None = None
                       ) -> tuple[calibration.CalibrationResult, RunResult,
                                  calibration.CalibrationResult, RunResult]:
    """Buffers mode: u_g (by ``method``), then U_buf from the gauges in the buffered flume.

    ``ug_flume`` says where u_g is calibrated:

    * ``"periodic"`` (default): in the periodic 4 H flume of the same case, about a tenth of
      the cost of a buffered run;
    * ``"buffers"``: in the buffered flume itself, as the paper did, by ``secant`` or
      ``brent`` over runs with U_buf as given. The two answers can differ: the flow leaves
      the inflow buffer as a plug at U_buf and redevelops over ~40 H, so at the same u_g the
      test section at 35-45 H has a slower surface layer than the periodic flume (signed
      outer-flow error at u_g = -0.025 m/s, 8 s, H50s2ks10: -4.4 % against +2.5 % at
      dp = 5 mm, -2.5 % against -0.7 % at dp = 4 mm). If the gauges
      of the calibrated run already hold H within the paper's 2 %, U_buf is kept as given
      and no further run is made.

    Returns (u_g result, the run it came from, U_buf result, buffered run)."""
    if ug_flume not in UG_FLUMES:
        raise ValueError(f"ug_flume must be one of {UG_FLUMES}, got {ug_flume!r}")
    if ug_flume == "buffers":
        if method == "controller":
            raise ValueError(
                "u_g in the buffered flume is calibrated over runs (--method secant or brent): "
                "the test section at 40 H sees a change of u_g only after the flow has crossed "
                "the flume, which is longer than a spin-up")
        if not quiet:
            print(f"step 1: u_g in the buffered flume ({method}, U_buf fixed)", flush=True)
        cal_ug, res_b = calibrate_runs(case, out_dir / "buffers-ug", method=method,
                                       maxiter=max_runs, quiet=quiet, x1=x1)
        H = case["flow"]["H"]
        worst = worst_gauge_error(res_b, H)
        if worst <= GAUGE_TOLERANCE:
            ub = starting_buffer_velocity(case)
            cal_ub = calibration.CalibrationResult(
                value=ub, objective=gauge_tilt(res_b.gauge_x, res_b.gauges_mean, H),
                converged=True, method="buffer_kept",
                message=(f"gauges within {worst * 100:.2f} % of H at the starting U_buf (paper's "
                         f"criterion {GAUGE_TOLERANCE * 100:g} %): kept, no further run"),
                cost_seconds=0.0)
            return cal_ug, res_b, cal_ub, res_b
        if not quiet:
            print(f"  u_g = {cal_ug.value:+.5f} m/s; gauges off by up to {worst * 100:.2f} %\n"
                  "step 2: U_buf from the gauges in the buffered flume", flush=True)
        cal_ub, res = calibrate_buffer_velocity(_with_ug(case, cal_ug.value), out_dir / "buffers",
                                                quiet=quiet)
        return cal_ug, res_b, cal_ub, res
    periodic = periodic_twin(case)
    if not quiet:
        print(f"step 1: u_g in the periodic 4 H flume ({method})", flush=True)
    if method == "controller":
        cal_ug, res_p = calibrate_controller(periodic, out_dir / "periodic", gain=gain, quiet=quiet)
    else:
        cal_ug, res_p = calibrate_runs(periodic, out_dir / "periodic", method=method,
                                       maxiter=max_runs, quiet=quiet, x1=x1)
    if not quiet:
        print(f"  u_g = {cal_ug.value:+.5f} m/s\nstep 2: U_buf from the gauges in the buffered "
              f"flume", flush=True)
    cal_ub, res = calibrate_buffer_velocity(_with_ug(case, cal_ug.value), out_dir / "buffers",
                                            quiet=quiet)
    return cal_ug, res_p, cal_ub, res


def report_lines(case: dict[str, dict[str, Any]], cal: calibration.CalibrationResult,
                 res: RunResult) -> list[str]:
    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    u_star = theory.friction_velocity(H, s)
    e = res.errors
    return [
        f"calibrated u_g = {cal.value:+.5f} m/s, u_g/u* = {cal.value / u_star:+.3f} "
        f"({cal.method}, {'converged' if cal.converged else 'NOT converged'}: {cal.message})",
        f"objective {cal.objective * 100:+.2f} % ({'main/near-surface MRE' if cal.method == 'brent' else 'signed relative error over y >= 0.2 H'}); "
        f"depth mean {res.depth_mean_u:.4f} m/s (log law {theory.depth_mean_velocity(H, s, ks):.4f})",
        f"profile MRE: inner {e['inner'] * 100:.2f} %, main {e['main'] * 100:.2f} %, "
        f"near-surface {e['surface'] * 100:.2f} %",
        f"cost: {len(cal.evaluations) if cal.method != 'controller' else 1} run(s), "
        f"{cal.cost_seconds:.0f} s wall, {res.particles} particles, {res.steps} steps per run",
    ] + ([f"spin-up memory: a fresh run at this fixed u_g is expected to have a signed outer "
          f"error {cal.objective * 100 - cal.info['memory_bias'] * 100:+.1f} % "
          f"(this run {cal.objective * 100:+.1f} %, memory {cal.info['memory_bias'] * 100:+.1f} %, "
          f"first-order bulk mode)"] if "memory_bias" in (cal.info or {}) else [])


def store(cal: calibration.CalibrationResult, res: RunResult, group: str = "calibration") -> None:
    """Write a calibration into the run's HDF5 file (/calibration, or ``group``)."""
    import h5py

    if res.path is None:
        return
    with h5py.File(res.path, "a") as f:
        g = f.require_group(group)
        for k, v in cal.as_dict().items():
            try:
                g.attrs[k] = v
            except TypeError:
                g.attrs[k] = str(v)


def write_case(case: dict[str, dict[str, Any]], u_g: float, path: str | Path,
               buffer_velocity: float | None = None) -> Path:
    c = _with_ug(case, u_g)
    head = f"# calibrated ghost velocity u_g = {u_g:+.6f} m/s\n"
    if buffer_velocity is not None:
        c["flume"]["buffer_velocity"] = float(buffer_velocity)
        head += f"# calibrated buffer velocity U_buf = {buffer_velocity:.6f} m/s\n"
    p = Path(path)
    p.write_text(head + case_mod.dumps(c))
    return p


def buffer_report_lines(case: dict[str, dict[str, Any]], cal: calibration.CalibrationResult,
                        res: RunResult) -> list[str]:
    H = case["flow"]["H"]
    U = theory.depth_mean_velocity(H, case["flow"]["s"], case["flow"]["ks"])
    e = res.errors
    return [
        f"calibrated U_buf = {cal.value:.5f} m/s (log-law depth mean {U:.4f}; "
        f"{'converged' if cal.converged else 'NOT converged'}: {cal.message})",
        "gauges: " + ", ".join(f"x = {x / H:.0f} H: {d * 1e3:.2f} mm ({(d / H - 1) * 100:+.2f} %)"
                               for x, d in zip(res.gauge_x, res.gauges_mean)),
        f"surface tilt across the gauges {cal.objective * 100:+.2f} % of H",
        f"profile MRE in the test section: inner {e['inner'] * 100:.2f} %, main "
        f"{e['main'] * 100:.2f} %, near-surface {e['surface'] * 100:.2f} %; depth mean "
        f"{res.depth_mean_u:.4f} m/s",
        f"cost: {cal.cost_seconds:.0f} s wall, {res.particles} particles, {res.steps} steps",
    ]


def calibrate_command(args: Any) -> int:
    # "auto": the fitted formula's estimate is the first point of the calibration.
    case = case_mod.with_resolved_ghost_velocity(case_mod.load(args.case, list(args.set)))
    out = Path(args.out or Path("runs") / (case["case"]["name"] + "-calibration"))
    if getattr(args, "ug_flume", "periodic") == "buffers" and case["flume"]["mode"] != "buffers":
        raise ValueError("--ug-flume buffers needs a buffered case (flume.mode = 'buffers')")
    out.mkdir(parents=True, exist_ok=True)
    if case["flume"]["mode"] == "buffers":
        ug_flume = getattr(args, "ug_flume", "periodic")
        cal, res_p, cal_ub, res = calibrate_buffered(case, out, method=args.method,
                                                     max_runs=args.max_runs, gain=args.gain,
                                                     quiet=args.quiet, ug_flume=ug_flume,
                                                     x1=getattr(args, "x1", None))
        store(cal, res_p)
        if res is not res_p:
            store(cal, res)
        store(cal_ub, res, "calibration_buffer_velocity")
        where = ("in the periodic 4 H flume" if ug_flume == "periodic"
                 else "in the buffered flume, U_buf fixed")
        print("\n".join([f"u_g, {where}:"]
                        + ["  " + x for x in report_lines(
                            periodic_twin(case) if ug_flume == "periodic" else case, cal, res_p)]
                        + ["U_buf, in the buffered flume at that u_g:"]
                        + ["  " + x for x in buffer_report_lines(case, cal_ub, res)]))
        if args.write_case:
            print(f"wrote {write_case(case, cal.value, args.write_case, cal_ub.value)}")
        return 0 if (cal.converged and cal_ub.converged) else 1
    if args.method == "controller":
        cal, res = calibrate_controller(case, out, gain=args.gain, quiet=args.quiet)
    else:
        cal, res = calibrate_runs(case, out, method=args.method, maxiter=args.max_runs,
                                  quiet=args.quiet, x1=getattr(args, "x1", None))
    store(cal, res)
    print("\n".join(report_lines(case, cal, res)))
    if args.write_case:
        print(f"wrote {write_case(case, cal.value, args.write_case)}")
    return 0 if cal.converged else 1
