"""Calibrating the bed's ghost velocity u_g and the buffers' U_buf on a flume case
(physics.md §6.4, §8).

The target is the paper's acceptance test: the time- and space-averaged u(y) against the log
law of the case's ks (physics.md §10, no offset) in the main and near-surface zones,
y >= 0.2 H. The inner zone is left out: the wall function cannot shape it (physics.md §7).
The README (Calibrating) has the measurements behind every choice here.

Methods for u_g:

* ``bounded-brent`` (over runs, default): bounded Brent minimisation (scipy
  ``minimize_scalar(method="bounded")``) of the mean of the main and near-surface MREs, one
  full run per evaluation.
* ``secant`` (over runs): secant root (scipy ``root_scalar``) of the signed outer-flow error
  :func:`sphflume.probes.outer_relative_error` of the averaged profile, monotone in u_g.
* ``controller`` (one run): the same signed error, measured on the particles every sample,
  drives an :class:`~sphflume.calibration.IntegratingController` during spin-up
  (:class:`GhostVelocityHook`); u_g is frozen one second before the averaging window.

U_buf (buffers mode): the same controller, fed the surface tilt across the gauges
(:class:`BufferVelocityHook`), in one buffered run at the calibrated u_g.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sphflume import calibration, theory
from sphflume import case as case_mod
from sphflume.case import AUTO, Case
from sphflume.flume import with_resolved_ghost_velocity
from sphflume.output import CheckpointError, list_checkpoints, read_checkpoint, write_attrs
from sphflume.probes import gauge_tilt, outer_relative_error, profile_errors
from sphflume.runner import RunResult, Sample, run_case
from sphflume.simulation import Simulation

#: The search methods over runs, and the single-run controller.
METHODS = ("bounded-brent", "secant", "controller")


class GhostVelocityHook:
    """Sample hook: the bed's ghost velocity u_g from an integrating controller fed the signed
    outer-flow error (:func:`sphflume.probes.outer_relative_error`) of the particles in the
    profile's x-window, every sample."""

    name = "controller"

    def __init__(self, controller: calibration.IntegratingController, case: Case) -> None:
        self.controller = controller
        self.flow = case.flow

    def on_sample(self, sim: Simulation, sample: Sample) -> None:
        sel = sample.in_window
        f = self.flow
        error = outer_relative_error(sample.snapshot["position"][sel, 1],
                                     sample.snapshot["velocity"][sel, 0], f.H, f.s, f.ks,
                                     g=f.g, nu=f.nu)
        sim.field("wall_velocity")[~sim.is_fluid, 0] = self.controller.update(sample.time, error)

    def state(self) -> dict[str, Any]:
        return self.controller.state()

    def load_state(self, state: dict[str, Any]) -> None:
        self.controller.load_state(state)


class BufferVelocityHook:
    """Sample hook: the buffers' U_buf from an integrating controller fed the surface tilt
    across the gauges, every sample.

    The tilt is (h_last - h_first)/H from a least-squares line. The flow piles up downstream
    (tilt > 0) when U_buf is below the normal velocity at depth H (measured on H50s2ks10(5),
    50 H). The controller lowers its value when the measured quantity is above target, so it
    is fed -tilt: a positive tilt raises U_buf.
    """

    name = "buffer_controller"

    def __init__(self, controller: calibration.IntegratingController, case: Case) -> None:
        self.controller = controller
        self.H = case.flow.H

    def on_sample(self, sim: Simulation, sample: Sample) -> None:
        tilt = gauge_tilt(sample.gauge_x, sample.gauges, self.H)
        sim.set_buffer_velocity(self.controller.update(sample.time, -tilt))

    def state(self) -> dict[str, Any]:
        return self.controller.state()

    def load_state(self, state: dict[str, Any]) -> None:
        self.controller.load_state(state)


def outer_error(res: RunResult) -> float:
    """The signed outer-flow error of a run's averaged profile (NaN without outer bins)."""
    f = res.case.flow
    return outer_relative_error(res.profiles["y"], res.profiles["u"], f.H, f.s, f.ks,
                                g=f.g, nu=f.nu)


def _with_ug(case: Case, u_g: float) -> Case:
    """The case at a given u_g, with turbulence.sps_form pinned to what it resolved to
    before: "auto" with u_g = "auto" is the eddy form, with a number the stress form, so
    a calibration started from the formula, and the case file it writes, keep the form
    the start was made for."""
    return case_mod.with_resolved_sps_form(case).replace(flume={"ghost_velocity": float(u_g)})


def _comparable(case: Case) -> Case:
    """A case with what does not change a run's result left out: run.threads and
    run.adaptive_threads (results are bitwise identical for any thread count) and output.folder (where it was written), with
    turbulence.sps_form resolved (case.with_resolved_sps_form)."""
    return case_mod.with_resolved_sps_form(case).replace(
        run={"threads": 0, "adaptive_threads": True}, output={"folder": ""})


def _stored_case(text: Any) -> Case | None:
    text = text.decode() if isinstance(text, bytes) else str(text)
    try:
        return case_mod.loads(text)
    except case_mod.CaseError:
        return None


def completed_run(case: Case, folder: Path) -> RunResult | None:
    """The result of ``case`` read from ``folder/run.h5`` when that file holds the complete
    results of the same case (its stored case compared key by key, run.threads and
    output.folder left out); otherwise None.

    The results group is written only when a run reaches its end time (and a resume cuts
    the file back to its checkpoint), so a file cut by a kill or a failure is never taken
    for a result."""
    import h5py

    path = Path(folder) / "run.h5"
    if not path.is_file():
        return None
    try:
        with h5py.File(path, "r") as fh:
            stored = _stored_case(fh.attrs.get("case_toml", ""))
            if ("results" not in fh or "profiles" not in fh or stored is None
                    or _comparable(stored) != _comparable(case)):
                return None
            r = dict(fh["results"].attrs)
            if float(r.get("end_time", -1.0)) < case.run.end_time - 1e-9:
                return None
            prof = {k: fh["profiles"][k][()] for k in fh["profiles"]}
            fluid = 0
            if "frames" in fh and len(fh["frames"]):
                first = fh["frames"][sorted(fh["frames"])[0]]
                if "kind" in first:
                    fluid = int(np.count_nonzero(first["kind"][()] == 0))
    except (OSError, KeyError):
        return None  # a file cut by a crash
    f = case.flow
    errors = profile_errors(prof["y"], prof["u"], f.H, f.s, f.ks, g=f.g, nu=f.nu)
    return RunResult(case, prof, errors, np.asarray(r["gauge_depth"], dtype=float),
                     [float(x) for x in np.atleast_1d(r["gauge_x"])], float(r["depth_mean_u"]),
                     float(r["wall_seconds"]), int(r["steps"]), int(r["particles"]), fluid, path,
                     extra={"running_mean_rsd": float(r.get("running_mean_rsd", math.nan)),
                            "reused": True})


def run_or_reuse(case: Case, folder: Path, *, quiet: bool = True,
                 overwrite: bool = False) -> RunResult:
    """Run ``case`` in ``folder``, unless the folder already holds its complete result.

    A run of the same case stopped midway (a kill, a crashed worker) continues from its
    newest intact checkpoint, or starts afresh when it cannot be continued (a run file cut
    by the kill, no intact checkpoint). A folder that holds a run of another case is
    replaced only with ``overwrite`` (refused otherwise, as by :func:`run_case`)."""
    done = completed_run(case, folder)
    if done is not None:
        return done
    folder = Path(folder)
    cps = list_checkpoints(folder)
    same = False
    if cps:
        try:
            stored = _stored_case(read_checkpoint(cps[-1])["case_toml"])
            same = stored is not None and _comparable(stored) == _comparable(case)
        except (OSError, KeyError, CheckpointError):
            same = False
        if same:
            try:
                return run_case(case, folder, quiet=quiet, resume=True,
                                threads=case.run.threads)
            except (ValueError, OSError, CheckpointError):
                pass  # cannot be continued (a run file cut by the kill): start afresh below
    elif (folder / "run.h5").is_file():
        try:
            import h5py

            with h5py.File(folder / "run.h5", "r") as fh:
                stored = _stored_case(fh.attrs.get("case_toml", ""))
            same = stored is not None and _comparable(stored) == _comparable(case)
        except OSError:
            same = True  # a run file cut by the kill before its first checkpoint
    return run_case(case, folder, quiet=quiet, overwrite=overwrite or same)


def calibrate_runs(case: Case, out_dir: Path, *, method: str = "bounded-brent",
                   x1: float | None = None, maxiter: int = 6, quiet: bool = False,
                   xtol: float = 1e-3, overwrite: bool = False, reuse: bool = False
                   ) -> tuple[calibration.CalibrationResult, RunResult]:
    """u_g by a search over full runs at fixed u_g (``bounded-brent`` or ``secant``), from the
    case's u_g ("auto": the fitted formula's estimate) and ``x1`` (default: the first minus
    u*/2); at most ``maxiter`` runs, run k in ``out_dir/run-kk``.

    With ``reuse`` a run folder that already holds the complete result of the same case
    (same u_g) is read instead of run again, and a run of it stopped midway continues from
    its checkpoint (:func:`run_or_reuse`): the search is deterministic, so a calibration
    stopped after k runs repeats its first k steps from the files. ``info`` of the result
    then holds the runs made, those reused and their summed wall time."""
    from scipy.optimize import minimize_scalar

    if method not in ("bounded-brent", "secant"):
        raise ValueError(f"method = {method!r}: the searches over runs are 'bounded-brent' "
                         "and 'secant'")
    case = with_resolved_ghost_velocity(case)
    f = case.flow
    results: dict[float, RunResult] = {}
    evals: list[dict[str, float]] = []
    reused: list[float] = []

    def run(u_g: float) -> RunResult:
        if u_g in results:
            return results[u_g]
        k = len(results)
        t0 = time.perf_counter()
        folder = out_dir / f"run-{k:02d}"
        res = (run_or_reuse(_with_ug(case, u_g), folder, overwrite=overwrite) if reuse
               else run_case(_with_ug(case, u_g), folder, quiet=True, overwrite=overwrite))
        results[u_g] = res
        if res.extra.get("reused", False):
            reused.append(u_g)
        signed = outer_error(res)
        mre = 0.5 * (res.errors["main"] + res.errors["surface"])
        evals.append({"x": u_g, "f": signed, "mre": mre, "seconds": time.perf_counter() - t0})
        if not quiet:
            print(f"  run {k}: u_g = {u_g:+.5f} m/s -> MRE main {res.errors['main'] * 100:.2f} %, "
                  f"near-surface {res.errors['surface'] * 100:.2f} %, signed outer error "
                  f"{signed * 100:+.2f} %, {res.wall_seconds:.0f} s", flush=True)
        return res

    x0 = float(case.flume.ghost_velocity)
    u_star = theory.friction_velocity(f.H, f.s, g=f.g)
    U = theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu)
    x1 = x0 - 0.5 * u_star if x1 is None else x1
    if method == "bounded-brent":
        lo, hi = min(x0, x1) - 2 * u_star, max(x0, x1) + 2 * u_star
        opt = minimize_scalar(
            lambda u: 0.5 * (run(u).errors["main"] + run(u).errors["surface"]),
            bounds=(lo, hi), method="bounded", options={"xatol": xtol, "maxiter": maxiter})
        best = min(evals, key=lambda e: e["mre"])
        cal = calibration.CalibrationResult(
            value=best["x"], objective=best["mre"], evaluations=evals,
            converged=bool(opt.success), method="bounded-brent",
            message=f"bounded Brent on the main/near-surface MRE over [{lo:+.4f}, {hi:+.4f}] m/s",
            cost_seconds=sum(e["seconds"] for e in evals))
    else:
        def signed(u: float) -> float:
            value = outer_error(run(u))
            if not math.isfinite(value):
                raise ValueError(f"the run at u_g = {u:+.5f} m/s has no profile bins in the "
                                 "outer zone y >= 0.2 H")
            return value

        cal = calibration.secant_over_runs(signed, x0, x1, maxiter=maxiter, xtol=xtol,
                                           bounds=(-3 * U, U))
    if reuse:
        cal.info = {**(cal.info or {}), "runs": len(results), "runs_reused": len(reused),
                    "runs_wall_seconds": sum(r.wall_seconds for r in results.values())}
    near = min(results, key=lambda u: abs(u - cal.value))
    return cal, results[near]


def lag_time(case: Case) -> float:
    """T = U/(2 g s): the flume's response time to a change of bed friction [s].

    Depth-averaged momentum of uniform flow, dU/dt = g s - tau_b/(rho H) with
    tau_b = rho C_f U^2, linearised about tau_b = rho g s H: d(dU)/dt = -(2 g s/U) dU.
    """
    f = case.flow
    return theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu) / (2 * f.g * f.s)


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
    times = [0.0] + [float(h[0]) for h in history]
    values = [float(initial)] + [float(h[2]) for h in history]
    total = 0.0
    for i, v in enumerate(values):
        a = min(times[i], t_eval)
        b = min(times[i + 1] if i + 1 < len(times) else t_eval, t_eval)
        if b > a:
            total += (v - final) * (math.exp(-(t_eval - b) / lag) - math.exp(-(t_eval - a) / lag))
    return k * total


def calibrate_controller(case: Case, out_dir: Path, *, gain: float = 0.4,
                         interval: float = 0.5, predict: bool = False,
                         start_time: float | None = None, quiet: bool = False,
                         overwrite: bool = False
                         ) -> tuple[calibration.CalibrationResult, RunResult]:
    """One run, u_g adjusted in spin-up by :class:`GhostVelocityHook`, frozen one second
    before the averaging window (at least two intervals after ``start_time``).

    ``gain`` is in units of U_log per unit relative error per interval; the controller starts
    at ``start_time`` (default half the spin-up, after the development that follows the
    log-law start); ``predict`` acts on the predicted steady error e + T de/dt (T =
    :func:`lag_time`, trend over 1 s; off). The README (Calibrating) has the measurements
    behind these defaults.
    """
    start_time = 0.5 * case.run.spinup if start_time is None else float(start_time)
    case = with_resolved_ghost_velocity(case)  # "auto": the controller starts there
    if case.flume.mode != "periodic":
        raise ValueError("the u_g controller runs in the periodic flume; for buffers mode use "
                         "calibrate_buffered (u_g from the periodic flume, U_buf from the gauges)")
    f = case.flow
    U = theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu)
    spin = case.run.spinup
    # At least two intervals after the start: update() freezes before it updates, so a
    # freeze at start + interval would never move u_g.
    freeze = max(start_time + 2 * interval, spin - 1.0)
    ctrl = calibration.IntegratingController(
        0.0, gain * U, u_min=-3 * U, u_max=U, interval=interval, freeze_time=freeze,
        initial=float(case.flume.ghost_velocity), freeze_average=min(1.0, freeze - start_time),
        lag_time=lag_time(case) if predict else 0.0, trend_window=1.0, start_time=start_time)
    t0 = time.perf_counter()
    res = run_case(case, out_dir, quiet=quiet, hooks=[GhostVelocityHook(ctrl, case)],
                   overwrite=overwrite)
    err = outer_error(res)
    hist = [{"t": t, "measured": m, "u_g": u} for t, m, u in ctrl.history]
    t_mid = 0.5 * (spin + case.run.end_time)
    bias = memory_bias(ctrl.history, float(case.flume.ghost_velocity), ctrl.value, t_mid,
                       lag_time(case), K_OUTER / U)
    cal = calibration.CalibrationResult(
        value=ctrl.value, objective=err,
        evaluations=hist, converged=abs(err) <= calibration.DEFAULT_FTOL, method="controller",
        message=f"u_g frozen at t = {freeze:g} s, profile averaged from {spin:g} s",
        cost_seconds=time.perf_counter() - t0, info={"memory_bias": bias})
    return cal, res


def calibrate_buffer_velocity(case: Case, out_dir: Path, *,
                              gain: float = 0.3, interval: float = 1.0, quiet: bool = False,
                              overwrite: bool = False, resume: bool = False
                              ) -> tuple[calibration.CalibrationResult, RunResult]:
    """One buffered run with u_g as given; U_buf adjusted in spin-up by
    :class:`BufferVelocityHook` to flatten the surface across the gauges, starting from the
    case's U_buf ("auto": the log-law depth mean), frozen one second before the averaging
    window. ``gain`` is in units of U_log per unit tilt per interval (README, Calibrating).
    With ``resume`` a run that ``out_dir`` holds checkpoints of continues from the newest
    (the controller's state is in the checkpoint); without checkpoints it starts afresh.
    """
    if case.flume.mode != "buffers":
        raise ValueError("calibrate_buffer_velocity needs flume.mode = 'buffers'")
    if case.flume.buffer_control != "velocity":
        raise ValueError("calibrate_buffer_velocity moves U_buf by the gauges' tilt, which "
                         "flume.buffer_control = 'discharge' sets at every sample itself: "
                         "calibrate with buffer_control = 'velocity'")
    f = case.flow
    U = theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu)
    ub = starting_buffer_velocity(case)
    spin = case.run.spinup
    freeze = max(2 * interval, spin - 1.0)  # at least one update before the freeze
    ctrl = calibration.IntegratingController(
        0.0, gain * U, u_min=0.5 * ub, u_max=1.5 * ub, interval=interval, freeze_time=freeze,
        initial=ub, freeze_average=min(1.0, freeze / 2))
    t0 = time.perf_counter()
    again = resume and bool(list_checkpoints(out_dir))
    res = run_case(case, out_dir, quiet=quiet, hooks=[BufferVelocityHook(ctrl, case)],
                   overwrite=overwrite and not again, resume=again)
    tilt = gauge_tilt(res.gauge_x, res.gauges_mean, f.H)
    # The controller was fed -tilt; the evaluations record the tilt itself.
    hist = [{"t": t, "tilt": -m, "U_buf": u} for t, m, u in ctrl.history]
    worst = worst_gauge_error(res, f.H)
    cal = calibration.CalibrationResult(
        value=ctrl.value, objective=tilt, evaluations=hist,
        converged=bool(worst <= GAUGE_TOLERANCE), method="buffer_controller",
        message=(f"U_buf frozen at t = {freeze:g} s; gauges within {worst * 100:.2f} % of H "
                 f"(paper's criterion {GAUGE_TOLERANCE * 100:g} %)"),
        cost_seconds=time.perf_counter() - t0)
    return cal, res


#: "Stable" in the paper: every gauge within 2 % of the target depth (physics.md §11).
GAUGE_TOLERANCE = 0.02


def starting_buffer_velocity(case: Case) -> float:
    """The case's U_buf [m/s]; "auto" is the log-law depth mean."""
    ub = case.flume.buffer_velocity
    f = case.flow
    return theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu) if ub == AUTO else float(ub)


def worst_gauge_error(res: RunResult, H: float) -> float:
    """max |h/H - 1| over the gauges of a run (NaN if a gauge saw no water)."""
    depths = np.asarray(res.gauges_mean, dtype=float)
    return float(np.max(np.abs(depths / H - 1))) if np.isfinite(depths).all() else float("nan")


def periodic_twin(case: Case) -> Case:
    """The periodic 4 H flume of a buffered case (same bed, resolution and run times)."""
    return case.replace(
        flume={"mode": "periodic", "length_H": 4.0, "buffer_velocity": AUTO},
        run={"x_window_H": AUTO, "gauges_H": AUTO},  # a 35-45 H window does not fit in 4 H
        case={"name": case.name + "-periodic"})


UG_FLUMES = ("periodic", "buffers")


def calibrate_buffered(case: Case, out_dir: Path, *, method: str = "controller",
                       max_runs: int = 6, gain: float = 0.4, quiet: bool = False,
                       ug_flume: str = "periodic", x1: float | None = None,
                       overwrite: bool = False
                       ) -> tuple[calibration.CalibrationResult, RunResult,
                                  calibration.CalibrationResult, RunResult]:
    """Buffers mode: u_g (by ``method``), then U_buf from the gauges in the buffered flume.

    ``ug_flume`` says where u_g is calibrated:

    * ``"periodic"`` (default): in the periodic 4 H flume of the same case, about a tenth of
      the cost of a buffered run;
    * ``"buffers"``: in the buffered flume itself, as the paper did, by ``secant`` or
      ``bounded-brent`` over runs with U_buf as given. The two answers can differ: the flow leaves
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
                "u_g in the buffered flume is calibrated over runs (--method secant or bounded-brent): "
                "the test section at 40 H sees a change of u_g only after the flow has crossed "
                "the flume, which is longer than a spin-up")
        if not quiet:
            print(f"step 1: u_g in the buffered flume ({method}, U_buf fixed)", flush=True)
        cal_ug, res_b = calibrate_runs(case, out_dir / "buffers-ug", method=method,
                                       maxiter=max_runs, quiet=quiet, x1=x1, overwrite=overwrite)
        H = case.flow.H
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
                                                quiet=quiet, overwrite=overwrite)
        return cal_ug, res_b, cal_ub, res
    periodic = periodic_twin(case)
    if not quiet:
        print(f"step 1: u_g in the periodic 4 H flume ({method})", flush=True)
    if method == "controller":
        cal_ug, res_p = calibrate_controller(periodic, out_dir / "periodic", gain=gain, quiet=quiet,
                                             overwrite=overwrite)
    else:
        cal_ug, res_p = calibrate_runs(periodic, out_dir / "periodic", method=method,
                                       maxiter=max_runs, quiet=quiet, x1=x1, overwrite=overwrite)
    if not quiet:
        print(f"  u_g = {cal_ug.value:+.5f} m/s\nstep 2: U_buf from the gauges in the buffered "
              f"flume", flush=True)
    cal_ub, res = calibrate_buffer_velocity(_with_ug(case, cal_ug.value), out_dir / "buffers",
                                            quiet=quiet, overwrite=overwrite)
    return cal_ug, res_p, cal_ub, res


def report_lines(case: Case, cal: calibration.CalibrationResult,
                 res: RunResult) -> list[str]:
    f = case.flow
    u_star = theory.friction_velocity(f.H, f.s, g=f.g)
    U = theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu)
    what = ("main/near-surface MRE" if cal.method == "bounded-brent"
            else "signed relative error over y >= 0.2 H")
    e = res.errors
    return [
        f"calibrated u_g = {cal.value:+.5f} m/s, u_g/u* = {cal.value / u_star:+.3f} "
        f"({cal.method}, {'converged' if cal.converged else 'NOT converged'}: {cal.message})",
        f"objective {cal.objective * 100:+.2f} % ({what}); "
        f"depth mean {res.depth_mean_u:.4f} m/s (log law {U:.4f})",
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
    if res.path is not None:
        write_attrs(res.path, group, cal.as_dict())


def write_case(case: Case, u_g: float, path: str | Path,
               buffer_velocity: float | None = None) -> Path:
    c = _with_ug(case, u_g)
    head = f"# calibrated ghost velocity u_g = {u_g:+.6f} m/s\n"
    if buffer_velocity is not None:
        c = c.replace(flume={"buffer_velocity": float(buffer_velocity)})
        head += f"# calibrated buffer velocity U_buf = {buffer_velocity:.6f} m/s\n"
    p = Path(path)
    p.write_text(head + case_mod.dumps(c))
    return p


def buffer_report_lines(case: Case, cal: calibration.CalibrationResult,
                        res: RunResult) -> list[str]:
    H = case.flow.H
    U = theory.depth_mean_velocity(H, case.flow.s, case.flow.ks, g=case.flow.g, nu=case.flow.nu)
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


@dataclass
class Calibration:
    """What ``sphflume calibrate`` found: the report, u_g (and U_buf), and whether every
    step converged."""

    lines: list[str]
    ghost_velocity: float
    buffer_velocity: float | None
    converged: bool


def calibrate(case: Case, out_dir: Path, *, method: str = "bounded-brent",
              max_runs: int = 6, gain: float = 0.4, x1: float | None = None,
              ug_flume: str = "periodic", quiet: bool = False,
              overwrite: bool = False) -> Calibration:
    """Calibrate u_g of a case (and, in buffers mode, U_buf), store the results in the runs'
    HDF5 files and return the report. flume.ghost_velocity = "auto" starts the search at the
    fitted formula's estimate."""
    case = with_resolved_ghost_velocity(case)
    if ug_flume == "buffers" and case.flume.mode != "buffers":
        raise ValueError("--ug-flume buffers needs a buffered case (flume.mode = 'buffers')")
    out_dir.mkdir(parents=True, exist_ok=True)
    if case.flume.mode == "buffers":
        cal, res_p, cal_ub, res = calibrate_buffered(case, out_dir, method=method,
                                                     max_runs=max_runs, gain=gain, quiet=quiet,
                                                     ug_flume=ug_flume, x1=x1,
                                                     overwrite=overwrite)
        store(cal, res_p)
        if res is not res_p:
            store(cal, res)
        store(cal_ub, res, "calibration_buffer_velocity")
        where = ("in the periodic 4 H flume" if ug_flume == "periodic"
                 else "in the buffered flume, U_buf fixed")
        lines = ([f"u_g, {where}:"]
                 + ["  " + x for x in report_lines(
                     periodic_twin(case) if ug_flume == "periodic" else case, cal, res_p)]
                 + ["U_buf, in the buffered flume at that u_g:"]
                 + ["  " + x for x in buffer_report_lines(case, cal_ub, res)])
        return Calibration(lines, cal.value, cal_ub.value, cal.converged and cal_ub.converged)
    if method == "controller":
        cal, res = calibrate_controller(case, out_dir, gain=gain, quiet=quiet,
                                        overwrite=overwrite)
    else:
        cal, res = calibrate_runs(case, out_dir, method=method, maxiter=max_runs, quiet=quiet,
                                  x1=x1, overwrite=overwrite)
    store(cal, res)
    return Calibration(report_lines(case, cal, res), cal.value, None, cal.converged)
