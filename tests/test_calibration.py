"""Calibration of the ghost velocity on cheap model problems with a known answer (no flume).

Model of a run (validation case H50s2ks10): the depth mean responds to the ghost velocity as
U(u_g) = U0 + K u_g + C u_g^2 (K = dU/du_g > 0: more negative u_g, more drag, slower flow),
the target is the log-law depth mean U_LOG and a run returns the relative error
(U - U_LOG)/U_LOG, optionally plus deterministic pseudo-noise of amplitude EPS (a real run is
a finite time average, physics.md §11).
"""

from __future__ import annotations

import json
import math
import struct

import h5py
import numpy as np
import pytest

from sphflume import calibration as cal
from sphflume import theory

H, S, KS = 0.05, 0.002, 0.01
U_LOG = theory.depth_mean_velocity(H, S, KS)  # 0.3128 m/s
U0, K, C = 0.34, 1.0, 2.0  # flow too fast at u_g = 0, so u_g* < 0
#: Root of U(u_g) = U_LOG: -0.02888 m/s, close to the paper's -0.025 m/s.
U_STAR = (-K + math.sqrt(K * K - 4.0 * C * (U0 - U_LOG))) / (2.0 * C)
#: Search range of the tests and the smallest slope |df/du_g| of the objective on it:
#: dU/du_g = K + 2 C u_g >= K - 0.4 = 0.6 on [-0.1, 0.05].
LO, HI = -0.1, 0.05
F_SLOPE_MIN = (K + 2.0 * C * LO) / U_LOG


def u_eq(u_g: float) -> float:
    return U0 + K * u_g + C * u_g * u_g


def pseudo_noise(x: float, seed: int) -> float:
    """Deterministic noise in [-1, 1], a different value for every x (bit pattern of x)."""
    bits = struct.unpack("<Q", struct.pack("<d", float(x)))[0]
    return float(np.random.default_rng([bits, seed]).uniform(-1.0, 1.0))


def model_run(eps: float = 0.0, seed: int = 0):
    def run(u_g: float) -> float:
        return (u_eq(u_g) - U_LOG) / U_LOG + eps * pseudo_noise(u_g, seed)

    return run


# ----------------------------------------------------------------------------
# method (a): search over runs
# ----------------------------------------------------------------------------


def _tolerance(eps: float, ftol: float, xtol: float) -> float:
    """|u_g - u_g*| bound: |f| <= ftol + eps at the result, f' >= F_SLOPE_MIN, plus xtol."""
    return (eps + ftol) / F_SLOPE_MIN + xtol


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize(("eps", "ftol"), [(0.0, 0.0), (0.0, 5e-3), (2e-3, 5e-3), (5e-3, 5e-3)])
def test_secant_finds_the_root(eps: float, ftol: float, seed: int) -> None:
    calls: list[dict[str, float]] = []
    res = cal.secant_over_runs(model_run(eps, seed), 0.0, -0.02,
                               xtol=1e-3, ftol=ftol, callback=calls.append)
    assert res.converged, res.message
    assert res.method == "secant"
    assert abs(res.value - U_STAR) <= _tolerance(eps, ftol, 1e-3)
    # Stated cost: a near-linear objective needs at most 5 runs (8 is the budget).
    assert len(res.evaluations) <= 5
    assert calls == res.evaluations
    assert [e["x"] for e in res.evaluations][:2] == [0.0, -0.02]
    assert res.cost_seconds == pytest.approx(sum(e["seconds"] for e in res.evaluations))
    if ftol > 0:
        # Stopped on ftol at a run: that run is the value, its objective the result's.
        assert abs(res.objective) <= ftol
        assert res.value in [e["x"] for e in res.evaluations]
    # Without noise the slope of the runs lies between f'(0) = 3.20 and f'(u*) = 2.83 per m/s.
    if eps == 0:
        assert (K + 2 * C * U_STAR) / U_LOG <= res.info["slope"] <= K / U_LOG


def test_secant_without_noise_converges_tightly() -> None:
    # Noise-free and ftol = 0: the secant converges superlinearly, so when the step falls
    # below xtol the estimate is far inside it.
    res = cal.secant_over_runs(model_run(), 0.0, -0.02, xtol=1e-6, ftol=0.0)
    assert res.converged
    assert res.value == pytest.approx(U_STAR, abs=1e-8)
    assert len(res.evaluations) <= 7


def test_no_root_spends_the_budget_and_reports_the_best_run() -> None:
    def never(u_g: float) -> float:  # flow too fast whatever u_g
        return 0.1 + u_g * u_g

    # The secant spends its budget and reports the best run. (Its third step here is to
    # u_g = 5 m/s: x2 = x1 - f1 (x1 - x0)/(f1 - f0) = -0.02 + 0.1004/0.02.)
    res = cal.secant_over_runs(never, 0.0, -0.02, maxiter=6)
    assert not res.converged and "budget" in res.message
    assert len(res.evaluations) == 6
    assert res.evaluations[2]["x"] == pytest.approx(5.0)
    assert res.objective == min(e["f"] for e in res.evaluations)
    # With bounds, that step is not run: the secant stops.
    res = cal.secant_over_runs(never, 0.0, -0.02, bounds=(-0.2, 0.2))
    assert not res.converged and "left bounds" in res.message
    assert [e["x"] for e in res.evaluations] == [0.0, -0.02]


def test_budget_and_argument_errors() -> None:
    res = cal.secant_over_runs(model_run(), 0.0, 0.01, ftol=0.0, maxiter=2)
    assert not res.converged and "budget" in res.message
    assert len(res.evaluations) == 2
    assert res.value == 0.0  # the better of the two runs (smaller |f|)
    with pytest.raises(ValueError, match="non-finite"):
        cal.secant_over_runs(lambda x: math.nan, 0.0, 0.01)
    with pytest.raises(ValueError, match="different"):
        cal.secant_over_runs(model_run(), 0.01, 0.01)
    with pytest.raises(ValueError, match="within bounds"):
        cal.secant_over_runs(model_run(), 0.0, 0.3, bounds=(-0.2, 0.2))
    # Bounds that contain the search do not change it.
    res = cal.secant_over_runs(model_run(), 0.0, -0.02, ftol=0.0, bounds=(LO, HI))
    assert res.converged and abs(res.value - U_STAR) <= 1e-3


def test_result_as_dict_is_json_and_hdf5_friendly(tmp_path) -> None:
    res = cal.secant_over_runs(model_run(1e-3), 0.0, -0.02)
    d = res.as_dict()
    n = len(res.evaluations)
    assert d["n_evaluations"] == n
    np.testing.assert_array_equal(d["evaluations_x"], [e["x"] for e in res.evaluations])
    np.testing.assert_array_equal(d["evaluations_f"], [e["f"] for e in res.evaluations])
    assert d["value"] == res.value and d["converged"] is True and d["method"] == "secant"
    back = json.loads(json.dumps(res.as_dict(lists=True)))
    assert back["evaluations_f"] == [e["f"] for e in res.evaluations]
    with h5py.File(tmp_path / "c.h5", "w") as f:
        f.create_group("calibration").attrs.update(d)
    with h5py.File(tmp_path / "c.h5", "r") as f:
        attrs = dict(f["calibration"].attrs)
    assert attrs["value"] == res.value
    np.testing.assert_array_equal(attrs["evaluations_x"], d["evaluations_x"])


# ----------------------------------------------------------------------------
# method (b): controller in a single run
# ----------------------------------------------------------------------------


def drive(plant_step, controller: cal.IntegratingController, t_end: float, dt: float) -> float:
    """Drive ``plant_step(u_g, t, dt) -> measured`` with ``controller`` from 0 to ``t_end`` in
    steps of ``dt`` (the flume's sample hook does the same at every sample); returns the last
    measurement."""
    u = controller.value
    measured = math.nan
    for i in range(max(1, math.ceil(t_end / dt - 1e-9))):
        measured = float(plant_step(u, i * dt, dt))
        u = controller.update((i + 1) * dt, measured)
    return measured


class LagPlant:
    """dU/dt = (U_eq(u_g) - U)/T_r, integrated exactly over each step (u_g held)."""

    def __init__(self, t_r: float = 1.0, u_start: float = U0, shift: float = 0.0) -> None:
        self.t_r = t_r
        self.U = u_start
        self.shift = shift  # added to U_eq (a disturbance)

    def __call__(self, u_g: float, t: float, dt: float) -> float:
        target = u_eq(u_g) + self.shift
        self.U = target + (self.U - target) * math.exp(-dt / self.t_r)
        return self.U


def _k_from_two_runs(u1: float = 0.0, u2: float = -0.05) -> float:
    """k = dU/du_g from two steady runs, as the controller docstring says."""
    return (u_eq(u2) - u_eq(u1)) / (u2 - u1)  # = K + C (u1 + u2) = 0.9


def test_controller_law_on_a_quasi_steady_linear_plant() -> None:
    # Plant U = U_LOG + k (u_g - u*) instantly: every update must multiply u_g - u* by
    # exactly (1 - gain k) (the samples of an interval are all equal, so their mean is).
    k, u_star, gain = 0.8, -0.03, 0.5 / 0.8 * 1.2  # gain k = 0.6
    ctl = cal.IntegratingController(U_LOG, gain, u_min=-0.2, u_max=0.2, interval=0.5,
                                    freeze_time=5.0)
    drive(lambda u, t, dt: U_LOG + k * (u - u_star), ctl, 6.0, 0.05)
    hist = np.array([(t, u) for t, _, u in ctl.history])
    updates = hist[:-1]  # the last entry is the freeze
    np.testing.assert_allclose(updates[:, 0], 0.5 * np.arange(1, 10), atol=1e-9)
    expected = u_star + (0.0 - u_star) * (1 - gain * k) ** np.arange(1, 10)
    np.testing.assert_allclose(updates[:, 1], expected, rtol=0, atol=1e-14)
    assert ctl.frozen and ctl.value == updates[-1, 1]


def test_controller_integral_term_and_anti_windup() -> None:
    # Quasi-steady linear plant with its root u* = -0.03 below the clamp u_min = -0.02: the
    # controller must hold u_g at -0.02 and not accumulate the integral while there. Then
    # (t >= 6 s) the plant shifts so its root is -0.01 > u_min: a wound-up integral
    # (I ~ e * 5 s) would hold u_g at the clamp; with anti-windup it leaves at once.
    k, interval, lam = 1.0, 0.5, 0.2
    gain = 0.5 / k

    def plant(u: float, t: float, dt: float) -> float:
        root = -0.03 if t < 6.0 else -0.01
        return U_LOG + k * (u - root)

    ctl = cal.IntegratingController(U_LOG, gain, u_min=-0.02, u_max=0.05, interval=interval,
                                      freeze_time=20.0, integral_gain=lam)
    t, dt, seen = 0.0, 0.05, []
    for i in range(int(10.0 / dt)):
        u = ctl.value
        t = (i + 1) * dt
        ctl.update(t, plant(u, t - dt, dt))
        seen.append((t, ctl.value, ctl.integral))
    seen = np.array(seen)
    assert np.all(seen[:, 1] >= -0.02) and np.all(seen[:, 1] <= 0.05)
    held = (seen[:, 0] > 3.0) & (seen[:, 0] < 6.0)
    assert np.all(seen[held, 1] == -0.02)  # saturated
    assert np.ptp(seen[held, 2]) == 0.0  # integral frozen while saturated
    # First update after the shift (t = 6.5 s) moves u_g off the clamp, towards -0.01.
    after = seen[np.isclose(seen[:, 0], 6.5)][0]
    assert after[1] > -0.02
    # The integral term follows its recursion: I <- I + e dt; du = -gain (e + lam I).
    ctl2 = cal.IntegratingController(0.0, gain, u_min=-1, u_max=1, interval=1.0,
                                       freeze_time=50.0, integral_gain=lam, initial=0.1)
    u_ref, i_ref = 0.1, 0.0
    for n in range(1, 11):
        e = k * u_ref  # quasi-steady plant with root 0
        i_ref += e * 1.0
        u_ref = u_ref - gain * (e + lam * i_ref)
        assert ctl2.update(float(n), k * ctl2.value) == pytest.approx(u_ref, abs=1e-15)


def test_controller_late_updates_scale_with_the_elapsed_time() -> None:
    # Samples every 0.3 s with interval 1 s: updates fall at 1.2, 2.4, ... s, dt = 1.2 s, so
    # the controller must integrate over 1.2 s: I <- I + e dt, du = -gain (e + lam I) dt/interval.
    k, gain, lam = 0.9, 0.4, 0.1
    ctl = cal.IntegratingController(0.0, gain, u_min=-1, u_max=1, interval=1.0,
                                      freeze_time=50.0, integral_gain=lam, initial=0.05)
    u_ref, i_ref, n_upd = 0.05, 0.0, 0
    for n in range(1, 41):
        t = 0.3 * n
        u = ctl.update(t, k * ctl.value)  # quasi-steady plant with root 0
        if n % 4 == 0:
            e = k * u_ref
            i_ref += e * 1.2
            u_ref -= gain * (e + lam * i_ref) * 1.2
            n_upd += 1
        assert u == pytest.approx(u_ref, abs=1e-15)
    assert len(ctl.history) == n_upd == 10
    np.testing.assert_allclose([h[0] for h in ctl.history], 1.2 * np.arange(1, 11))


@pytest.mark.parametrize("interval", [0.5, 1.0])
def test_controller_converges_on_a_lagging_plant_and_freezes(interval: float) -> None:
    # First-order flow (T_r = 1 s), k estimated from two runs, gain = 0.5 k^-1 per interval
    # scaled by interval/T_r as documented (damping ~0.7). The error envelope of this loop
    # decays at >= 0.3 /s (the documented 0.32-0.48 T_r^-1); from |u0 - u*| = 0.029, allowing
    # an overshoot factor 1.5, after 10 s it is below 0.029 * 1.5 * exp(-3) = 2.2e-3.
    k = _k_from_two_runs()
    assert k == pytest.approx(0.9)
    gain = 0.5 / k * interval / 1.0
    ctl = cal.IntegratingController(U_LOG, gain, u_min=-0.1, u_max=0.05, interval=interval,
                                      freeze_time=10.0)
    plant = LagPlant()
    error = drive(plant, ctl, 16.0, 0.01) - ctl.target
    assert ctl.frozen and ctl.value not in (ctl.u_min, ctl.u_max) and abs(error) <= 2e-3 * K
    assert abs(ctl.value - U_STAR) < 0.029 * 1.5 * math.exp(-3.0)
    # After the freeze u_g is constant and the flow relaxes to U_eq(u_g) (6 s = 6 T_r).
    assert error == pytest.approx(u_eq(ctl.value) - U_LOG, abs=0.03 * math.exp(-6.0))
    frozen_at = ctl.value
    n_hist = len(ctl.history)
    for t in np.arange(16.0, 20.0, 0.01):
        assert ctl.update(t, 10.0) == frozen_at  # even an absurd measurement is ignored
    assert len(ctl.history) == n_hist
    assert ctl.history[-1][0] == pytest.approx(10.0) and math.isnan(ctl.history[-1][1])
    # No update before start_time + interval, none at or after freeze_time.
    ts = [h[0] for h in ctl.history[:-1]]
    assert ts[0] == pytest.approx(interval) and ts[-1] < 10.0


def test_controller_freeze_average_is_the_time_weighted_mean() -> None:
    # With noisy measurements the integrator wanders; freezing to the mean over the last
    # 3 s must give the time-weighted mean of the piecewise-constant u_g over [7, 10] s.
    def noisy(plant: LagPlant):
        def step(u: float, t: float, dt: float) -> float:
            return plant(u, t, dt) + 0.01 * pseudo_noise(t, 3)
        return step

    ctl = cal.IntegratingController(U_LOG, 0.5 / 0.9, u_min=-0.1, u_max=0.05, interval=1.0,
                                      freeze_time=10.0, freeze_average=3.0)
    drive(noisy(LagPlant()), ctl, 11.0, 0.01)
    upd = [(t, v) for t, m, v in ctl.history if not math.isnan(m)]
    times = [t for t, _ in upd]
    assert times == pytest.approx(list(np.arange(1.0, 10.0)))  # updates at 1..9 s
    # u_g(t) on [7, 10]: the update at 7 s holds until 8, at 8 until 9, at 9 until 10.
    expected = (upd[6][1] + upd[7][1] + upd[8][1]) / 3.0
    assert ctl.value == pytest.approx(expected, abs=1e-15)
    assert ctl.value != upd[-1][1]


def test_controller_state_round_trip(tmp_path) -> None:
    cfg = {"u_min": -0.1, "u_max": 0.05, "interval": 1.0, "freeze_time": 9.0,
           "integral_gain": 0.05, "initial": 0.01}
    a = cal.IntegratingController(U_LOG, 0.5 / 0.9, **cfg)
    plant_a = LagPlant()
    dt = 0.01
    steps = 430  # stop mid-interval (t = 4.3 s) so the sample accumulator is non-empty
    for i in range(steps):
        a.update((i + 1) * dt, plant_a(a.value, i * dt, dt))
    st = a.state()
    assert st["acc_count"] > 0 and st["history"].shape == (4, 3)
    b = cal.IntegratingController(U_LOG, 0.5 / 0.9, **cfg)
    b.load_state(st)
    # Through an HDF5 checkpoint too.
    with h5py.File(tmp_path / "ck.h5", "w") as f:
        f.create_group("controller").attrs.update(st)
    with h5py.File(tmp_path / "ck.h5", "r") as f:
        c = cal.IntegratingController.from_state(dict(f["controller"].attrs))
    plant_b, plant_c = LagPlant(), LagPlant()
    plant_b.U = plant_c.U = plant_a.U
    for i in range(steps, 1200):
        t, t1 = i * dt, (i + 1) * dt
        ua = a.update(t1, plant_a(a.value, t, dt))
        ub = b.update(t1, plant_b(b.value, t, dt))
        uc = c.update(t1, plant_c(c.value, t, dt))
        assert ua == ub == uc
    assert a.history == b.history
    np.testing.assert_array_equal(np.array(a.history), np.array(c.history))
    assert a.frozen and b.frozen and c.frozen
    # The restored controller did not start over: its history begins at the first update.
    assert b.history[0][0] == pytest.approx(1.0)


def test_controller_rejects_bad_configurations() -> None:
    base = {"u_min": -0.1, "u_max": 0.05, "interval": 1.0, "freeze_time": 6.0}
    with pytest.raises(ValueError, match="gain must be > 0"):
        cal.IntegratingController(U_LOG, -0.5, **base)
    with pytest.raises(ValueError, match="u_min < u_max"):
        cal.IntegratingController(U_LOG, 0.5, **{**base, "u_min": 0.1})
    with pytest.raises(ValueError, match="outside"):
        cal.IntegratingController(U_LOG, 0.5, **base, initial=0.2)
    with pytest.raises(ValueError, match="interval"):
        cal.IntegratingController(U_LOG, 0.5, **{**base, "interval": 0.0})


def test_accuracy_cost_quick_runs(tmp_path, monkeypatch) -> None:
    """The benchmark script's --quick mode (what the suite exercises) writes its table."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).parent.parent / "benchmarks" / "accuracy_cost.py"
    spec = importlib.util.spec_from_file_location("accuracy_cost", path)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    monkeypatch.setattr(mod, "RESULTS", tmp_path)
    monkeypatch.setattr(sys, "argv", ["accuracy_cost.py", "--quick", "--out", str(tmp_path / "runs")])
    mod.main()
    md = (tmp_path / "accuracy_cost_quick.md").read_text()
    assert md.count("| periodic |") == 2
    with open(tmp_path / "accuracy_cost_quick.csv") as fh:
        rows = list(__import__("csv").DictReader(fh))
    for r in rows:
        # 1 s from the log-law start at coarse dp with the paper's u_g: the depth mean has
        # not left the log law's by 5 % yet (it drifts by < 1 %/s, dp = 5 mm measured) and
        # the gauges are within 2 % of H.
        assert abs(float(r["depth_mean_error"])) < 0.05
        assert float(r["gauge_max_error"]) < 0.02
    assert (tmp_path / "accuracy_cost_quick.png").stat().st_size > 10_000


def test_outer_error_ignores_the_inner_zone() -> None:
    from sphflume.probes import outer_relative_error

    H, s, ks = 0.05, 0.002, 0.01
    y = (np.arange(25) + 0.5) * H / 25
    u = theory.log_law(y, H, s, ks)
    assert outer_relative_error(y, u, H, s, ks) == pytest.approx(0.0, abs=1e-12)
    assert outer_relative_error(y, 1.05 * u, H, s, ks) == pytest.approx(0.05, rel=1e-12)
    u_bad_inner = np.where(y < 0.2 * H, 2 * u, u)  # the SPH near-bed excess does not count
    assert outer_relative_error(y, u_bad_inner, H, s, ks) == pytest.approx(0.0, abs=1e-12)
    # Particles above the surface count at y = H; NaN bins are left out; none: NaN.
    y_hi = np.append(y, 1.1 * H)
    u_hi = np.append(u, 1.05 * float(theory.log_law(H, H, s, ks)))
    assert outer_relative_error(y_hi, u_hi, H, s, ks) == pytest.approx(0.05 / 21, rel=1e-9)
    assert outer_relative_error(y, np.where(y > 0.5 * H, np.nan, u), H, s, ks) == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(outer_relative_error(y[:3], u[:3], H, s, ks))
    # g and nu of the case reach the log law.
    assert outer_relative_error(y, u, H, s, ks, g=9.0) != pytest.approx(0.0, abs=1e-6)


@pytest.mark.slow
def test_end_to_end_secant_calibration_reproduces_its_profile(tmp_path, capsys) -> None:
    """`sphflume calibrate --method secant --write-case` at dp = 5 mm (paper protocol: 8 s,
    averaged over 6-8 s), then `sphflume run` of the written case: the rerun at the fixed,
    calibrated u_g reproduces the reported profile and errors. The flow is chaotic (the
    ensemble spread of the signed outer error of a 2 s average is about 1.1 % at this
    resolution, six runs differing only in the sixth decimal of u_g), so anything but the
    exact u_g and the exact protocol would show up at that level."""
    from sphflume.cli import main

    settings = ["--set", "run.end_time=8", "--set", "run.spinup=6", "--set", "output.frames=false",
                "--set", "run.threads=1"]
    written = tmp_path / "calibrated.toml"
    main(["calibrate", "H50s2ks10(5)", "--method", "secant", "--max-runs", "3",
          "--out", str(tmp_path / "cal"), "--write-case", str(written), *settings])
    out = capsys.readouterr().out
    assert "calibrated u_g = " in out
    runs = sorted((tmp_path / "cal").glob("run-*/run.h5"))
    # the eddy form's formula may start within the tolerance: one run is then the answer
    assert 1 <= len(runs) <= 3
    reported = [r for r in runs if "calibration" in h5py.File(r, "r")]
    assert len(reported) == 1
    with h5py.File(reported[0], "r") as f:
        res_cal = dict(f["results"].attrs)
        u_cal = f["profiles/u"][()]
    # started from u_g = auto, the calibration ran the eddy form, and the case it wrote
    # says so (a bare number would resolve sps_form = auto to the stress form)
    assert 'sps_form = "eddy_laplacian"' in written.read_text()
    assert main(["run", str(written), "--out", str(tmp_path / "rerun"), "--quiet"]) == 0
    with h5py.File(tmp_path / "rerun" / "run.h5", "r") as f:
        res_re = dict(f["results"].attrs)
        u_re = f["profiles/u"][()]
    assert res_re["ghost_velocity"] == res_cal["ghost_velocity"]
    np.testing.assert_array_equal(u_re, u_cal)
    for zone in ("mre_inner", "mre_main", "mre_surface"):
        assert res_re[zone] == res_cal[zone]


@pytest.mark.slow
def test_single_run_controller_profile_remembers_its_spin_up(tmp_path) -> None:
    """The single-run controller's profile is not that of a fresh run at its frozen u_g: the
    flow remembers the u_g of its spin-up (flume_calibration.memory_bias). Started at
    -0.025 m/s and driven lower, the controlled run is faster than the fresh run, on the side
    the first-order memory model predicts (measured at dp = 5 mm, 12 s: controlled +0.75 %,
    six fresh runs -3.8 +- 1.1 %, model +2.3 %)."""
    from sphflume import case as case_mod
    from sphflume.flume_calibration import calibrate_controller, outer_error
    from sphflume.runner import run_case

    # started at -0.025 m/s as measured (the stress form: u_g = auto would start at the
    # eddy form's formula)
    settings = ["run.end_time=12", "run.spinup=10", "output.frames=false", "run.threads=1",
                "flume.ghost_velocity=-0.025"]
    result, _ = calibrate_controller(case_mod.load("H50s2ks10(5)", settings), tmp_path / "c",
                                     quiet=True)
    bias = result.info["memory_bias"]
    assert result.value < -0.025 and bias > 0
    fixed = case_mod.load("H50s2ks10(5)", [*settings, f"flume.ghost_velocity={result.value!r}"])
    rerun = run_case(fixed, tmp_path / "rerun", quiet=True)
    f_rerun = outer_error(rerun)
    assert f_rerun < result.objective


class SlowErrorPlant:
    """The flume's bulk mode as a model: the signed error relaxes to k (u_g - u*) with the lag
    T = U/(2 g s) = 8 s of the validation case (sphflume.flume_calibration.lag_time)."""

    def __init__(self, k: float = 1.7, u_star: float = -0.045, t_lag: float = 8.0) -> None:
        self.k, self.u_star, self.t_lag, self.e = k, u_star, t_lag, 0.0

    def __call__(self, u_g: float, t: float, dt: float) -> float:
        target = self.k * (u_g - self.u_star)
        self.e = target + (self.e - target) * math.exp(-dt / self.t_lag)
        return self.e


def _run_slow_plant(lag_time: float, noise: float = 0.0) -> float:
    plant = SlowErrorPlant()
    ctl = cal.IntegratingController(0.0, 0.5 / plant.k, u_min=-1.0, u_max=0.3, interval=0.5,
                                      freeze_time=5.0, initial=-0.025, freeze_average=1.0,
                                      lag_time=lag_time, trend_window=1.0)

    def step(u: float, t: float, dt: float) -> float:
        return plant(u, t, dt) + noise * pseudo_noise(t, 11)

    drive(step, ctl, 6.0, 0.02)
    return ctl.value


def test_predictive_controller_settles_a_slow_plant_within_the_spin_up() -> None:
    # With an 8 s lag and a 5 s control window, integrating on the raw error leaves u_g far
    # from u* (the loop must be slow); acting on e + T de/dt (T = the lag) removes the lag and
    # u_g ends within 2 % of the initial distance |u0 - u*| = 0.02, also with noise of
    # amplitude 0.003 (the spread of the measured outer error) within 5 %.
    u_star, dist = -0.045, 0.02
    plain = _run_slow_plant(0.0)
    predictive = _run_slow_plant(8.0)
    assert abs(plain - u_star) > 0.1 * dist
    assert abs(predictive - u_star) < 0.02 * dist
    assert abs(_run_slow_plant(8.0, noise=0.003) - u_star) < 0.05 * dist
    # A lag time off by a factor 1.5 either way still lands within 10 %.
    for lag in (8.0 / 1.5, 8.0 * 1.5):
        assert abs(_run_slow_plant(lag) - u_star) < 0.1 * dist


def test_prediction_of_an_exponential_approach_is_its_limit() -> None:
    # e(t) = e_inf + A exp(-t/T): the line through the last second gives e + T de/dt, which
    # for an exponential is e_inf up to the curvature over the window, |A| W^2/(12 T^2) ~ 1e-3 A.
    e_inf, amp, lag = 0.04, -0.1, 8.0
    ctl = cal.IntegratingController(0.0, 1e-12, u_min=-1.0, u_max=1.0, interval=0.5,
                                      freeze_time=100.0, lag_time=lag, trend_window=1.0)
    for i in range(1, 201):
        t = 0.02 * i
        ctl.update(t, e_inf + amp * math.exp(-t / lag))
    predicted = [m for t, m, _ in ctl.history if t >= 1.0]
    assert predicted and all(abs(p - e_inf) < 2e-3 * abs(amp) for p in predicted)


def test_predictive_controller_state_round_trip() -> None:
    cfg = {"u_min": -1.0, "u_max": 0.3, "interval": 0.5, "freeze_time": 5.0, "initial": -0.025,
           "lag_time": 8.0, "trend_window": 1.0}
    a = cal.IntegratingController(0.0, 0.3, **cfg)
    pa, pb = SlowErrorPlant(), SlowErrorPlant()
    for i in range(130):  # stop at t = 2.6 s, mid-interval, with a full trend window
        a.update(0.02 * (i + 1), pa(a.value, 0.02 * i, 0.02))
    st = a.state()
    assert st["trend"].shape[1] == 2 and len(st["trend"]) >= 40
    b = cal.IntegratingController.from_state(st)
    assert b.lag_time == 8.0 and b.trend_window == 1.0
    pb.e = pa.e
    for i in range(130, 300):
        t, t1 = 0.02 * i, 0.02 * (i + 1)
        assert a.update(t1, pa(a.value, t, 0.02)) == b.update(t1, pb(b.value, t, 0.02))
    assert a.history == b.history


def test_gauge_tilt_is_the_fitted_rise_across_the_gauges() -> None:
    from sphflume.flume_calibration import gauge_tilt

    H = 0.05
    x = np.array([25.0, 30.0, 35.0, 40.0]) * H
    assert gauge_tilt(x, np.full(4, 0.0502), H) == pytest.approx(0.0, abs=1e-12)
    rising = 0.05 + 0.0025 * (x - x[0]) / (x[-1] - x[0])  # +2.5 mm over the span
    assert gauge_tilt(x, rising, H) == pytest.approx(0.05, rel=1e-9)
    assert gauge_tilt(x, rising[::-1], H) == pytest.approx(-0.05, rel=1e-9)
    assert math.isnan(gauge_tilt(x, [np.nan, np.nan, np.nan, 0.05], H))


def test_memory_bias_is_the_first_order_response_to_the_spin_up_history() -> None:
    # Two first-order plants (lag 8 s, k = 4 /(m/s)) from rest: one driven by the controller's
    # piecewise-constant u_g history, one by the frozen value throughout; memory_bias is the
    # difference of their errors at t_eval, to the integration accuracy.
    from sphflume.flume_calibration import memory_bias

    lag, k, initial, final, t_eval = 8.0, 4.0, -0.025, -0.049, 11.0
    history = [(5.5, 0.1, -0.034), (6.5, -0.05, -0.024), (7.5, 0.09, -0.042), (8.5, 0.03, -0.051),
               (9.0, math.nan, final)]

    def u_of(t: float) -> float:
        u = initial
        for th, _, v in history:
            if t >= th:
                u = v
        return u

    dt = 1e-3
    e_ctl = e_fix = 0.0
    for i in range(int(round(t_eval / dt))):
        a = math.exp(-dt / lag)
        e_ctl = k * u_of(i * dt) + (e_ctl - k * u_of(i * dt)) * a
        e_fix = k * final + (e_fix - k * final) * a
    expected = e_ctl - e_fix
    assert expected > 0.01  # the run kept the memory of its faster start
    assert memory_bias(history, initial, final, t_eval, lag, k) == pytest.approx(expected, rel=1e-3)
    # A start below the frozen value leaves the run slower than a fresh one: the sign flips.
    mirrored = [(t, m, 2 * final - u) for t, m, u in history]
    assert memory_bias(mirrored, 2 * final - initial, final, t_eval, lag, k) == pytest.approx(-expected, rel=1e-3)


def test_calibration_reuses_the_finished_runs_of_its_folder(tmp_path) -> None:
    """calibrate_runs(reuse=True) in a folder it filled before reads every run (the same
    u_g sequence, the same result, no run made again); without reuse the folder is refused
    as holding a run; a folder holding another case's run is refused even with reuse
    unless overwrite."""
    from sphflume import case as case_mod
    from sphflume.flume_calibration import calibrate_runs, completed_run

    settings = ["run.end_time=0.2", "run.spinup=0.1", "output.frames=false", "run.threads=1",
                "flume.ghost_velocity=auto"]
    case = case_mod.load("H50s2ks10(5)", settings)
    first, res1 = calibrate_runs(case, tmp_path, method="secant", maxiter=2, quiet=True,
                                 reuse=True)
    assert first.info["runs"] == 2 and first.info["runs_reused"] == 0

    def created(k: int) -> str:
        with h5py.File(tmp_path / f"run-{k:02d}" / "run.h5", "r") as f:
            return str(f.attrs["created"]) + str(f["results"].attrs["wall_seconds"])

    stamps = [created(0), created(1)]
    again, res2 = calibrate_runs(case, tmp_path, method="secant", maxiter=2, quiet=True,
                                 reuse=True)
    assert again.info["runs"] == 2 and again.info["runs_reused"] == 2
    assert [created(0), created(1)] == stamps  # read, not run again
    assert [e["x"] for e in again.evaluations] == [e["x"] for e in first.evaluations]
    assert again.value == first.value
    assert res2.errors == pytest.approx(res1.errors, rel=1e-12)
    assert np.array_equal(res2.gauges_mean, res1.gauges_mean)
    # the first run started at the fitted formula's u_g
    from sphflume.flume import resolved_ghost_velocity

    assert first.evaluations[0]["x"] == pytest.approx(resolved_ghost_velocity(case))
    with pytest.raises(ValueError, match="holds another run"):
        calibrate_runs(case, tmp_path, method="secant", maxiter=2, quiet=True)
    other = case.replace(flow={"s": 0.003})
    assert completed_run(other.replace(flume={"ghost_velocity": first.evaluations[0]["x"]}),
                         tmp_path / "run-00") is None
    with pytest.raises(ValueError, match="holds another run"):
        calibrate_runs(other, tmp_path, method="secant", maxiter=2, quiet=True, reuse=True)
