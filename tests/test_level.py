"""flume.level_window: the water of a buffered flume topped up so that its gauges read H."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from sphflume import case as case_mod
from sphflume import probes
from sphflume.flume import gauge_positions, scene_from_case
from sphflume.level import top_up
from sphflume.runner import RunInterrupted, run_case
from sphflume.simulation import Simulation


def _gauges(sim: Simulation, case, scene) -> np.ndarray:
    h, dp = scene.params["h"], case.numerics.dp
    fl = sim.is_fluid
    return probes.free_surface_elevation(
        sim.field("position")[fl], sim.field("mass")[fl], gauge_positions(case), h,
        scene.meta["rho0"], density=sim.field("density")[fl], period=scene.meta["length"],
        width=dp * round(4 * h / dp))


def test_top_up_deepens_a_still_column_by_its_factor_and_keeps_it_hydrostatic() -> None:
    # A periodic flume at rest (the slope's drive is 0.02 m/s^2: the water barely moves in
    # the 0.1 s below). Scaling heights, masses and pressures by f must deepen every column
    # by (f - 1) H exactly on the lattice (the volume gauge is exact there), leave each
    # particle's density on the equation of state at its scaled pressure, and start no more
    # than the acoustic transient of the pressure it adds, velocities of order
    # g (f - 1) H / c0 (2e-4 m/s here).
    case = case_mod.load("H50s2ks10(4)", ["flume.initial='rest'", "flume.length_H=3"])
    scene = scene_from_case(case)
    H, f = case.flow.H, 1.004
    topped, twin = Simulation.from_scene(scene), Simulation.from_scene(scene)
    fl = topped.is_fluid
    mass0 = topped.field("mass")[fl].sum()
    p0 = topped.field("pressure")[fl].copy()
    y0 = topped.field("position")[fl, 1].copy()
    np.testing.assert_allclose(_gauges(topped, case, scene), H, rtol=1e-12)
    top_up(topped, f)
    # The gauge counts m / rho: the added pressure (f - 1) rho0 g (H - y) compresses each
    # particle by (f - 1) g (H - y) / c0^2, 2e-5 here, and the column reads that much less.
    compression = (f - 1) * 9.81 * H / topped.config.c0 ** 2
    np.testing.assert_allclose(_gauges(topped, case, scene), f * H, rtol=compression)
    assert (_gauges(topped, case, scene) < f * H).all()
    np.testing.assert_allclose(topped.field("mass")[fl].sum(), f * mass0, rtol=1e-12)
    np.testing.assert_allclose(topped.field("position")[fl, 1], f * y0, rtol=1e-15)
    cfg = topped.config
    rho = topped.field("density")[fl]
    p_eos = cfg.rho0 * cfg.c0 ** 2 / cfg.gamma * ((rho / cfg.rho0) ** cfg.gamma - 1)
    np.testing.assert_allclose(p_eos, f * p0, rtol=0, atol=1e-9 * cfg.rho0 * 9.81 * H)
    # The bed is not touched.
    np.testing.assert_array_equal(topped.field("position")[~fl], twin.field("position")[~fl])
    topped.advance(0.1)
    twin.advance(0.1)
    order_a, order_b = np.argsort(topped.field("id")), np.argsort(twin.field("id"))
    dv = topped.field("velocity")[order_a] - twin.field("velocity")[order_b]
    transient = 9.81 * (f - 1) * H / cfg.c0
    assert np.abs(dv).max() < 5 * transient
    # The water added stays: the gauges read f H to the weak compressibility's share.
    np.testing.assert_allclose(_gauges(topped, case, scene), f * H, rtol=2e-4)


SETTINGS = ["flume.mode=buffers", "flume.length_H=6", "numerics.dp=0.005",
            "run.end_time=0.5", "run.spinup=0.4", "run.checkpoint_interval=0.1",
            "run.sample_interval=0.02", "output.frames=false",
            "flume.level_window=[0.1, 0.3]"]


def test_level_window_tops_up_by_the_gauges_mean_and_resumes_exactly(tmp_path) -> None:
    case = case_mod.load("H50s2ks10", [*SETTINGS, "output.frames=true", "run.output_interval=0.2"])
    straight = run_case(case, tmp_path / "a", quiet=True)
    lv = straight.extra["level"]
    with h5py.File(straight.path) as f:
        t = f["probes/time"][()].ravel()
        g = f["probes/gauges"][()]
        attrs = dict(f["results"].attrs)
    window = (t >= 0.1 - 1e-9) & (t < 0.3 - 1e-9)
    assert window.sum() == 10
    mean = float(g[window].mean())
    assert lv["level_gauge_mean"] == pytest.approx(mean, rel=1e-12)
    assert lv["level_factor"] == pytest.approx(case.flow.H / mean, rel=1e-12)
    sim = straight.extra["sim"]
    # At the first sample at or after t1 (samples fall on the first step end past k * 0.02 s).
    assert 0.3 - 1e-9 <= lv["level_time"] < 0.3 + 2 * sim.dt
    assert attrs["level_factor"] == lv["level_factor"]
    scene = scene_from_case(case)
    fluid0 = scene.mass[scene.kind == 0].sum()
    np.testing.assert_allclose(sim.field("mass")[sim.is_fluid].sum(), lv["level_factor"] * fluid0,
                               rtol=1e-12)
    # The frames carry the masses: the original ones before the top-up, scaled after it.
    with h5py.File(straight.path) as f:
        frames = sorted((f["frames"][k] for k in f["frames"]), key=lambda g: g.attrs["time"])
        times = [float(g.attrs["time"]) for g in frames]
        assert min(times) < lv["level_time"] < max(times)
        for g, tf in zip(frames, times):
            fl = g["kind"][()] == 0
            expect = fluid0 * (lv["level_factor"] if tf > lv["level_time"] else 1.0)
            assert g["mass"][()][fl].sum() == pytest.approx(expect, rel=1e-12), tf
    # Interrupted before the top-up and after it, the resumed runs end where the straight
    # one does (the hook's sums and its factor are in the checkpoint).
    from sphflume.output import list_checkpoints, read_checkpoint

    for k, steps in enumerate((300, 900)):
        with pytest.raises(RunInterrupted):
            run_case(case, tmp_path / f"b{k}", quiet=True, max_steps=steps)
        # The first resumes before the top-up, the second after it.
        held = read_checkpoint(list_checkpoints(tmp_path / f"b{k}")[-1])["level"]["factor"]
        assert np.isnan(held) if k == 0 else held == lv["level_factor"]
        resumed = run_case(case, tmp_path / f"b{k}", quiet=True, resume=True)
        assert resumed.extra["level"] == lv
        rs = resumed.extra["sim"]
        oa, ob = np.argsort(sim.field("id")), np.argsort(rs.field("id"))
        for name in ("position", "velocity", "density", "mass"):
            assert np.array_equal(sim.field(name)[oa], rs.field(name)[ob]), name


@pytest.mark.parametrize("extra, match", [
    (["flume.mode=periodic"], "buffered flume"),
    (["flume.mode=periodic", "flume.level_window=[]", "flume.buffer_control=discharge"],
     "buffered flume"),
    (["flume.buffer_profile=measured"], "at least two finite velocities"),
    (["flume.buffer_profile=measured", "flume.buffer_shape=[1.0]"], "at least two"),
    (["flume.buffer_profile=measured", "flume.buffer_shape=[1.0, -0.1]"], ">= 0"),
    (["flume.buffer_profile=measured", "flume.buffer_shape=[0, 0]"], "not all 0"),
    (["flume.buffer_profile=measured", "flume.buffer_shape=[1, 2]", "flume.mode=periodic",
      "flume.level_window=[]"], "buffered flume"),
    (["flume.buffer_shape=[1.0, 1.2]"], "only with flume.buffer_profile = measured"),
    (["flume.buffer_discharge_filter=0"], "must be positive"),
    (["flume.level_window=[0.1, 0.45]"], "run.spinup"),
    (["flume.level_window=[0.1, 0.39]"], "run.spinup"),  # its top-up sample is 0.4 = spinup
    (["flume.level_window=[0.3, 0.1]"], "t0 < t1"),
    (["flume.level_window=[0.1]"], "t0 < t1"),
    (["flume.level_window=[0.101, 0.135]"], "fewer than two"),
    (["flume.level_window=[0.1, 0.2]", "run.sample_interval=0"], "run.sample_interval"),
])
def test_level_window_is_checked(extra: list[str], match: str) -> None:
    with pytest.raises(case_mod.CaseError, match=match):
        case_mod.load("H50s2ks10", [*SETTINGS, *extra])


def _seam_flux(res, t0: float) -> tuple[float, int, np.ndarray, np.ndarray]:
    """From the frames after t0: the volume per unit time that crossed the recycling seam (a
    particle whose x fell by more than half the flume between two frames re-entered at the
    inflow), how many particles crossed, and the frames' times and buffers' depths h_b (the
    volume gauge over both buffers, 6 dp across the seam)."""
    sim = res.extra["sim"]
    cfg = sim.config
    mass = dict(zip(sim.field("id").tolist(), sim.field("mass").tolist()))
    L = cfg.x_max - cfg.x_min
    volume, count, prev, times, depths = 0.0, 0, None, [], []
    with h5py.File(res.path) as f:
        frames = sorted((f["frames"][k] for k in f["frames"]), key=lambda g: g.attrs["time"])
        for g in (g for g in frames if g.attrs["time"] >= t0 - 1e-9):
            fl = g["kind"][()] == 0
            ids, pos, rho = g["id"][()][fl], g["position"][()][fl], g["density"][()][fl]
            order = np.argsort(ids)
            ids, pos, rho = ids[order], pos[order], rho[order]
            m = np.array([mass[i] for i in ids.tolist()])
            times.append(float(g.attrs["time"]))
            depths.append(probes.free_surface_elevation(
                pos, m, [0.0], cfg.h, cfg.rho0, density=rho, width=2 * cfg.buffer_width,
                period=L)[0])
            if prev is not None:
                assert np.array_equal(prev[0], ids)
                wrapped = pos[:, 0] < prev[1] - 0.5 * L
                volume += float(np.sum(m[wrapped] / rho[wrapped]))
                count += int(wrapped.sum())
            prev = (ids, pos[:, 0])
    t = np.asarray(times)
    return volume / (t[-1] - t[0]), count, t, np.asarray(depths)


FILTER = 0.05  # s: the short flume's depth moves fast (its long wave's period is 0.9 s)


def _net_change(t: np.ndarray, h: np.ndarray, span: float = 0.3) -> float:
    """h at the window's end minus at its start, each a mean over ``span`` s (a frame's
    strip depth moves by particle counts)."""
    return float(h[t >= t[-1] - span].mean() - h[t <= t[0] + span].mean())


def test_discharge_control_passes_u_buf_h_where_velocity_control_passes_u_buf_h_b(tmp_path) -> None:
    # The buffers force u = U_buf, so the seam passes U_buf times the depth the buffers hold,
    # h_b, which the outflow buffer piles up above H when the arriving flow is faster than
    # U_buf (here U_buf = 0.25 m/s against the flow's 0.31); with buffer_control = discharge
    # their velocity is U_buf H / h_f, h_f the depth filtered over FILTER, and the seam
    # passes U_buf H. Counted particle by particle across the seam over 0.5-3.5 s (about
    # 1500 crossings at dp = 5 mm, 3.5 periods of the short flume's long wave): within the
    # count's resolution, 2 particles, plus what the buffers' depth changes over the window,
    # Delta h: the water they store, 2 w Delta h (h_b is their mean; the seam's flux lies
    # between what enters the outflow buffer and what leaves the inflow one), and, with the
    # control, the filter's lag, whose integral is exactly FILTER Delta h_f / h.
    base = ["flume.mode=buffers", "flume.length_H=6", "numerics.dp=0.005",
            "run.end_time=3.5", "run.spinup=3.3", "run.output_interval=0.01",
            "flume.buffer_velocity=0.25", f"flume.buffer_discharge_filter={FILTER}",
            "output.frames=true"]
    case_v = case_mod.load("H50s2ks10", base)
    U0, H = float(scene_from_case(case_v).meta["buffer_velocity"]), case_v.flow.H
    res_v = run_case(case_v, tmp_path / "v", quiet=True)
    w2 = 2 * res_v.extra["sim"].config.buffer_width
    T = 3.0
    flux_v, n_v, t_v, h_v = _seam_flux(res_v, 0.5)
    assert n_v > 1200
    storage_v = w2 * abs(_net_change(t_v, h_v)) / (T * U0 * h_v.mean())
    assert flux_v == pytest.approx(U0 * h_v.mean(), rel=2.0 / n_v + storage_v)
    # The pile-up: more than U_buf H passes, by more than the count's resolution.
    assert flux_v / (U0 * H) - 1 > 3 * 2.0 / n_v

    case_q = case_mod.load("H50s2ks10", [*base, "flume.buffer_control=discharge"])
    res_q = run_case(case_q, tmp_path / "q", quiet=True)
    flux_q, n_q, t_q, h_q = _seam_flux(res_q, 0.5)
    lv = res_q.extra["level"]
    assert lv["buffer_discharge"] == pytest.approx(U0 * H, rel=1e-12)
    assert res_q.extra["sim"].buffer_velocity == pytest.approx(U0 * H / lv["buffer_depth"],
                                                                 rel=1e-12)
    dh = abs(_net_change(t_q, h_q))
    tol = 2.0 / n_q + (FILTER / H + w2 / (U0 * H)) * dh / T
    assert flux_q == pytest.approx(U0 * H, rel=tol)
    # ... which the velocity control's flux is not.
    assert abs(flux_v / (U0 * H) - 1) > 2 * tol


@pytest.mark.parametrize("shape", [
    ["flume.buffer_profile=log_law"],
    # a measured shape far from the plug, fastest at the top: above H, where the outflow
    # buffer piles the water up, the buffers carry its top value
    ["flume.buffer_profile=measured", "flume.buffer_shape=[0.5, 0.8, 1.0, 1.2, 1.6]"],
])
def test_discharge_control_with_a_shaped_buffer_passes_u_buf_h(tmp_path, shape) -> None:
    # With a velocity shape f in the buffers, buffers holding h pass U_buf times their
    # particles' int_0^h f dy (the volume gauge with each volume weighted by f(y)), which is
    # neither h nor, on the discrete rows, the shape's own integral (the log-law shape's
    # lowest row, where f ~ ln y, carries 1 % more at dp = 5 mm). The discharge control sets
    # their velocity to U_buf H over that shaped depth, filtered, and the seam passes U_buf
    # H, to the tolerance of the plug's test above.
    base = ["flume.mode=buffers", "flume.length_H=6", "numerics.dp=0.005",
            "run.end_time=3.5", "run.spinup=3.3", "run.output_interval=0.01",
            "flume.buffer_velocity=0.25", f"flume.buffer_discharge_filter={FILTER}",
            "output.frames=true", "flume.buffer_control=discharge", *shape]
    case = case_mod.load("H50s2ks10", base)
    scene = scene_from_case(case)
    U0, H = float(scene.meta["buffer_velocity"]), case.flow.H
    res = run_case(case, tmp_path, quiet=True)
    flux, n, t, h = _seam_flux(res, 0.5)
    assert n > 1200
    lv = res.extra["level"]
    assert res.extra["sim"].buffer_velocity == pytest.approx(
        U0 * H / lv["buffer_shaped_depth"], rel=1e-12)
    w2 = 2 * res.extra["sim"].config.buffer_width
    dh = abs(_net_change(t, h))
    tol = 2.0 / n + (FILTER / H + w2 / (U0 * H)) * dh / T_WINDOW
    assert flux == pytest.approx(U0 * H, rel=tol)
    # ... which the plug's rule, U_buf H / h_b, would miss by the shaped depth's excess
    assert abs(lv["buffer_shaped_depth"] / lv["buffer_depth"] - 1) > 2 * tol


T_WINDOW = 3.0  # s: the seam's count runs over 0.5-3.5 s


@pytest.mark.slow
def test_paper_flume_with_discharge_and_level_holds_h_and_its_discharge(tmp_path) -> None:
    # The paper's 50 H flume at dp = 4 mm with nothing calibrated: the wall function's bed,
    # the buffers carrying the discharge of the periodic wall-function run at depth H (its
    # depth mean 0.3194 m/s, benchmarks/results/case_grid_wall_function_eddy.csv), the water
    # topped up at 18 s, 24 s averaged over 20-24 s, as the dp = 3 and 2 mm runs of
    # benchmarks/results/long_flume_50H_dp*_discharge_level.md (README: The buffered flume's
    # level). The gauges' mean reads H within the paper's 0.1 % (the top-up aims at it; what
    # is left is the long wave's residual in the window's mean: measured +0.036 %, and
    # +0.061 % with a window of one wave period, 10.86-18 s), and the test section carries
    # the discharge at depth H: its depth-mean velocity is U_buf to that 0.1 % and the
    # running mean's scatter. Gauge by gauge this dp misses the paper's 0.1 % at 25 H, in
    # the stretch still developing (+0.105 %; 30-40 H +0.016 to +0.025 %), where dp = 3 and
    # 2 mm hold all four within 0.08 and 0.06 %.
    U_buf = 0.3194
    case = case_mod.load("H50s2ks10(4)", [
        "flume.mode=buffers", "flume.length_H=50", "flume.buffer_bed_hold_H=1",
        "flume.bed=wall_function", f"flume.buffer_velocity={U_buf}",
        "flume.buffer_control=discharge", "flume.level_window=[12, 18]",
        "run.end_time=24", "run.spinup=20", "output.frames=false", "run.stations_H=[]"])
    res = run_case(case, tmp_path, quiet=True)
    depth = np.asarray(res.gauges_mean)
    assert abs(depth.mean() / case.flow.H - 1) <= 1e-3, depth
    assert res.depth_mean_u == pytest.approx(U_buf, rel=5e-3)
    assert res.extra["level"]["level_factor"] > 1  # the plug's stretch holds more than H
    print(f"gauges {depth * 1e3} mm, depth mean {res.depth_mean_u:.4f} m/s")


@pytest.mark.slow
def test_paper_flume_fed_the_periodic_profile_is_developed_from_10_h(tmp_path) -> None:
    # The plug leaves the inflow buffer with its upper rows at U_buf, below the law's
    # 0.39 m/s, and they catch up over the whole flume: with the wall function at dp = 4 mm
    # the near-surface MRE is 7.1 % at 10 H and 2.0 % at 40 H
    # (benchmarks/results/long_flume_50H_dp4_measured_shape.md). Fed the periodic flume's
    # own averaged profile (flume.buffer_profile = measured, the shape from
    # flume.shape_from_run, U_buf its depth mean), the flow arrives developed: every station
    # from 10 H holds the paper's 2 % in both zones (measured 1.03-1.23 / 0.58-0.77 %, the
    # periodic run's 0.99 / 0.69 %), as does the test section. With the same controls the
    # gauges' mean reads H within the paper's 0.1 % (what the top-up aims at) and the
    # surface across them is flat: a slope below 5 % of the bed's, where the plug over the
    # ghost bed fell at 17 % (-3.4e-4). One by one the gauges scatter by about 0.1 % in a 4 s
    # window at this dp: 0.07 % at most in the benchmark's run, 0.105 % in this test's,
    # whose U_buf and shape differ from it only past the fifth decimal.
    from sphflume.flume import shape_from_run

    periodic = case_mod.load("H50s2ks10(4)", ["flume.bed=wall_function",
                                              "flume.ghost_velocity=0.09"])
    pres = run_case(periodic, tmp_path / "periodic", quiet=True)
    shape = shape_from_run(tmp_path / "periodic")
    case = case_mod.load("H50s2ks10(4)", [
        "flume.mode=buffers", "flume.length_H=50", "flume.buffer_bed_hold_H=1",
        "flume.bed=wall_function", "flume.ghost_velocity=0.09",
        f"flume.buffer_velocity={pres.depth_mean_u!r}", "flume.buffer_profile=measured",
        f"flume.buffer_shape=[{', '.join(repr(v) for v in shape)}]",
        "flume.buffer_control=discharge", "flume.level_window=[12, 18]",
        "run.end_time=24", "run.spinup=20", "output.frames=false",
        "run.stations_H=[10, 20, 30, 40]"])
    res = run_case(case, tmp_path / "buffers", quiet=True)
    for x_H, st in res.extra["stations"].items():
        assert st["errors"]["main"] < 0.02 and st["errors"]["surface"] < 0.02, (x_H, st["errors"])
    assert res.errors["main"] < 0.02 and res.errors["surface"] < 0.02, res.errors
    depth = np.asarray(res.gauges_mean)
    assert abs(depth.mean() / case.flow.H - 1) <= 1e-3, depth
    slope = np.polyfit(np.asarray(res.gauge_x), depth, 1)[0]
    assert abs(slope) < 0.05 * case.flow.s, (slope, depth)
    assert res.depth_mean_u == pytest.approx(pres.depth_mean_u, rel=5e-3)
