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
  test section every sample, drives a PI controller during spin-up; u_g is frozen one second
  before the averaging window, so the reported profile comes from a run with a fixed u_g.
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


def calibrate_runs(case: dict[str, dict[str, Any]], out_dir: Path, *, method: str = "brent",
                   x1: float | None = None, maxiter: int = 6, quiet: bool = False,
                   xtol: float = 1e-3) -> tuple[calibration.CalibrationResult, RunResult]:
    import time as _time

    from scipy.optimize import minimize_scalar

    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    results: dict[float, RunResult] = {}
    evals: list[dict[str, float]] = []

    def run(u_g: float) -> RunResult:
        if u_g in results:
            return results[u_g]
        k = len(results)
        t0 = _time.perf_counter()
        res = run_case(_with_ug(case, u_g), out_dir / f"run-{k:02d}", quiet=True)
        results[u_g] = res
        signed = outer_relative_objective(res.profiles["y"], res.profiles["u"], H, s, ks)
        mre = 0.5 * (res.errors["main"] + res.errors["surface"])
        evals.append({"x": u_g, "f": signed, "mre": mre, "seconds": _time.perf_counter() - t0})
        if not quiet:
            print(f"  run {k}: u_g = {u_g:+.5f} m/s -> MRE main {res.errors['main'] * 100:.2f} %, "
                  f"near-surface {res.errors['surface'] * 100:.2f} %, signed outer error "
                  f"{signed * 100:+.2f} %, {res.wall_seconds:.0f} s", flush=True)
        return res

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
    near = min(results, key=lambda u: abs(u - cal.value))
    return cal, results[near]


def calibrate_controller(case: dict[str, dict[str, Any]], out_dir: Path, *, gain: float = 0.5,
                         interval: float = 0.5, quiet: bool = False
                         ) -> tuple[calibration.CalibrationResult, RunResult]:
    H, s, ks = case["flow"]["H"], case["flow"]["s"], case["flow"]["ks"]
    U = theory.depth_mean_velocity(H, s, ks)
    spin = case["run"]["spinup"]
    freeze = max(interval, spin - 1.0)
    # Signed relative error of the outer flow, target 0; gain in m/s per unit relative error:
    # 0.5 U per interval is 0.5/k with k = dU_rel/du_g ~ 1/U (measured order of magnitude).
    ctrl = calibration.GhostVelocityController(
        0.0, gain * U, u_min=-3 * U, u_max=U, interval=interval, freeze_time=freeze,
        initial=case["flume"]["ghost_velocity"], freeze_average=min(1.0, freeze / 2))
    ctrl.measure = "outer_relative"  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    res = run_case(case, out_dir, quiet=quiet, controller=ctrl)
    f = outer_relative_objective(res.profiles["y"], res.profiles["u"], H, s, ks)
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
        f"objective {cal.objective * 100:+.2f} % ({'main/near-surface MRE' if cal.method == 'brent' else 'signed relative error over y >= 0.2 H'}); "
        f"depth mean {res.depth_mean_u:.4f} m/s (log law {theory.depth_mean_velocity(H, s, ks):.4f})",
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
