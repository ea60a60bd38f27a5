"""Calibrating the bed's ghost velocity u_g on a flume case (physics.md §6.4, §8).

Two methods, both on the same target: the mean velocity of the outer flow, y >= 0.2 H, equal
to that of the log law of the case's ks there (physics.md §10, no offset: the convention the
paper's U_buf = 0.312 m/s follows, §11). Why the outer mean and not the depth mean: the wall
function cannot shape the inner zone (physics.md §7: "expect errors for y/H < 0.2"); measured
on H50s2ks10(4), the SPH velocity at y/H = 0.04 is twice the log law's, so matching the depth
mean (tried first) drove the main-zone MRE from 2.1 % to 4.7 % while the mean itself matched
to 0.6 %. The outer mean is signed and falls monotonically as u_g is made more negative, so a
root finder works, and it averages over 80 % of the particles, so it is far less noisy than a
single-height velocity. The near-bed shear cannot be used: in uniform flow its time average
equals rho g H s whatever u_g. The whole-profile MRE is reported for the result but has a
V-shaped minimum, unsuited to a root finder.

* ``runs``: root finding over full runs (secant or Brent, :func:`calibration.calibrate_by_runs`)
  on (U_outer,sim - U_outer,log)/U_outer,log of the time- and space-averaged profile.
* ``controller``: one run in which a controller (:class:`calibration.GhostVelocityController`)
  adjusts u_g during spin-up from the running depth-mean velocity of the test section, then
  freezes it one second before the averaging window, so the reported profile comes from a
  run with a fixed u_g.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

from sphflume import calibration, case as case_mod, theory
from sphflume.runner import RunResult, run_case


OUTER_XI = 0.2


def outer_log_mean(H: float, s: float, ks: float) -> float:
    """Mean of the log law over 0.2 H <= y <= H (no offset) [m/s]."""
    from scipy.integrate import quad

    val, _ = quad(lambda y: float(theory.log_law(y, H, s, ks)), OUTER_XI * H, H)
    return val / ((1 - OUTER_XI) * H)


def outer_objective(y, u, H: float, s: float, ks: float) -> float:
    """(U_outer,sim - U_outer,log)/U_outer,log on the binned profile (same bins for both)."""
    import numpy as np

    y = np.asarray(y, dtype=float)
    u = np.asarray(u, dtype=float)
    sel = (y >= OUTER_XI * H) & (y <= H) & np.isfinite(u)
    if not sel.any():
        raise ValueError("no profile bins in the outer zone y >= 0.2 H")
    u_log = theory.log_law(y[sel], H, s, ks)
    return float(np.sum(u[sel]) / np.sum(u_log) - 1)


def _with_ug(case: dict[str, dict[str, Any]], u_g: float) -> dict[str, dict[str, Any]]:
    c = copy.deepcopy(case)
    c["flume"]["ghost_velocity"] = float(u_g)
    return c


def calibrate_runs(case: dict[str, dict[str, Any]], out_dir: Path, *, method: str = "secant",
                   x1: float | None = None, maxiter: int = 6, quiet: bool = False,
                   xtol: float = 1e-3) -> tuple[calibration.CalibrationResult, RunResult]:
    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    results: dict[float, RunResult] = {}

    def run(u_g: float) -> float:
        k = len(results)
        res = run_case(_with_ug(case, u_g), out_dir / f"run-{k:02d}", quiet=True)
        results[u_g] = res
        f = outer_objective(res.profiles["y"], res.profiles["u"], H, s, ks)
        if not quiet:
            print(f"  run {k}: u_g = {u_g:+.5f} m/s -> outer-mean error {f * 100:+.2f} %, "
                  f"MRE main {res.errors['main'] * 100:.2f} %, {res.wall_seconds:.0f} s", flush=True)
        return f

    x0 = case["flume"]["ghost_velocity"]
    u_star = theory.friction_velocity(H, s)
    x1 = x0 - 0.5 * u_star if x1 is None else x1
    cal = calibration.calibrate_by_runs(run, x0, x1, method=method, maxiter=maxiter, xtol=xtol,
                                        bounds=(-3 * theory.depth_mean_velocity(H, s, ks),
                                                theory.depth_mean_velocity(H, s, ks)))
    best = min(results, key=lambda u: abs(u - cal.value))
    return cal, results[best]


def calibrate_controller(case: dict[str, dict[str, Any]], out_dir: Path, *, gain: float = 0.5,
                         interval: float = 0.5, quiet: bool = False
                         ) -> tuple[calibration.CalibrationResult, RunResult]:
    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    U = theory.depth_mean_velocity(H, s, ks)
    target = outer_log_mean(H, s, ks)
    spin = case["run"]["spinup"]
    freeze = max(interval, spin - 1.0)
    ctrl = calibration.GhostVelocityController(
        target, gain, u_min=-3 * U, u_max=U, interval=interval, freeze_time=freeze,
        initial=case["flume"]["ghost_velocity"], freeze_average=min(1.0, freeze / 2))
    ctrl.measure = "outer_mean"  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    res = run_case(case, out_dir, quiet=quiet, controller=ctrl)
    f = outer_objective(res.profiles["y"], res.profiles["u"], H, s, ks)
    hist = [{"t": t, "measured": m, "u_g": u} for t, m, u in ctrl.history]
    cal = calibration.CalibrationResult(
        value=ctrl.value, objective=f,
        evaluations=hist, converged=abs(f) <= calibration.DEFAULT_FTOL, method="controller",
        message=f"u_g frozen at t = {freeze:g} s, profile averaged from {spin:g} s",
        cost_seconds=time.perf_counter() - t0)
    return cal, res


def report_lines(case: dict[str, dict[str, Any]], cal: calibration.CalibrationResult,
                 res: RunResult) -> list[str]:
    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    u_star = theory.friction_velocity(H, s)
    e = res.errors
    return [
        f"calibrated u_g = {cal.value:+.5f} m/s, u_g/u* = {cal.value / u_star:+.3f} "
        f"({cal.method}, {'converged' if cal.converged else 'NOT converged'}: {cal.message})",
        f"outer-flow (y >= 0.2 H) mean error {cal.objective * 100:+.2f} % (log law "
        f"{outer_log_mean(H, s, ks):.4f} m/s); depth mean {res.depth_mean_u:.4f} m/s "
        f"(log law {theory.depth_mean_velocity(H, s, ks):.4f})",
        f"profile MRE: inner {e['inner'] * 100:.2f} %, main {e['main'] * 100:.2f} %, "
        f"near-surface {e['surface'] * 100:.2f} %",
        f"cost: {len(cal.evaluations) if cal.method != 'controller' else 1} run(s), "
        f"{cal.cost_seconds:.0f} s wall, {res.particles} particles, {res.steps} steps per run",
    ]


def store(cal: calibration.CalibrationResult, res: RunResult) -> None:
    """Write the calibration into the run's HDF5 file (/calibration)."""
    import h5py

    if res.path is None:
        return
    with h5py.File(res.path, "a") as f:
        g = f.require_group("calibration")
        for k, v in cal.as_dict().items():
            try:
                g.attrs[k] = v
            except TypeError:
                g.attrs[k] = str(v)


def write_case(case: dict[str, dict[str, Any]], u_g: float, path: str | Path) -> Path:
    c = _with_ug(case, u_g)
    p = Path(path)
    p.write_text(f"# calibrated ghost velocity u_g = {u_g:+.6f} m/s\n" + case_mod.dumps(c))
    return p


def calibrate_command(args: Any) -> int:
    case = case_mod.load(args.case, list(args.set))
    out = Path(args.out or Path("runs") / (case["case"]["name"] + "-calibration"))
    out.mkdir(parents=True, exist_ok=True)
    if args.method == "controller":
        cal, res = calibrate_controller(case, out, gain=args.gain, quiet=args.quiet)
    else:
        cal, res = calibrate_runs(case, out, method=args.method, maxiter=args.max_runs,
                                  quiet=args.quiet)
    store(cal, res)
    print("\n".join(report_lines(case, cal, res)))
    if args.write_case:
        print(f"wrote {write_case(case, cal.value, args.write_case)}")
    return 0 if cal.converged else 1
