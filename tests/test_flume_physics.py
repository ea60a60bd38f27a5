"""Open-channel physics: the laminar half-parabola (default suite) and the rough turbulent
periodic flume of the paper's validation condition (slow)."""

from __future__ import annotations

import numpy as np
import pytest

import sphflume
from sphflume import case as case_mod
from sphflume import probes, theory
from sphflume.flume import build_flume
from sphflume.runner import run_case
from sphflume.scenes import film_profile


def test_laminar_open_channel_half_parabola() -> None:
    # A viscous film (nu = 4e-4 m^2/s) 10 mm deep on a slope of 0.01: u_max = g s H^2/(2 nu)
    # = 0.012 m/s, Re = 0.3, laminar. Turbulence off, u_g = 0 (Adami no-slip u_w = 2 u_g - u~).
    # Compared with the start-from-rest series (scenes.film_profile).
    H, s, nu = 0.01, 0.01, 4e-4
    dp = H / 20
    scene = build_flume(H, s, 5e-5, dp, length_H=12 * dp / H, ghost_velocity=0.0,
                        initial="rest", turbulence="none", nu=nu, c0=10 * np.sqrt(9.81 * H),
                        no_slip="adami")
    sim = sphflume.Simulation.from_scene(scene)
    g_s = 9.81 * np.sin(np.arctan(s))
    u_max = g_s * H * H / (2 * nu)

    def error() -> np.ndarray:
        f = sim.is_fluid
        y = sim.field("position")[f][:, 1]
        return (sim.field("velocity")[f][:, 0] - film_profile(y, H, g_s, nu, sim.time)) / u_max

    # Early transient (measured L2 0.09 % and 0.33 %). Later (0.1-0.25 s) the rows near the
    # bed have slid past each other by a spacing and the profile deviates by 1.5-2 % L2 at
    # 10, 20 and 40 across alike; with g_y ten times smaller it is 0.3 % at 0.1 s, so this is
    # the pressure term across sliding rows, not the viscous operator (README, Tests).
    for t, bound in ((0.025, 0.002), (0.05, 0.005)):
        sim.advance(t)
        assert np.sqrt(np.mean(error() ** 2)) < bound, t
    # Steady: the slowest mode decays like exp(-(pi/2)^2 nu t / H^2), 4e-4 of u_max at 0.8 s.
    # The row means over 0.8-1.0 s (measured L2 0.29 %, worst row 0.55 %; the same rows
    # fluctuate by about 1 % as they slide).
    rows_sum, samples = np.zeros(20), 0
    for t in np.arange(0.8, 1.0001, 0.01):
        sim.advance(t)
        f = sim.is_fluid
        rows = np.clip(np.round(sim.field("position")[f][:, 1] / dp - 0.5).astype(int), 0, 19)
        rows_sum += np.bincount(rows, weights=error(), minlength=20) / np.bincount(rows, minlength=20)
        samples += 1
    mean_error = rows_sum / samples
    assert np.sqrt(np.mean(mean_error**2)) < 0.005, mean_error
    assert np.abs(mean_error).max() < 0.01, mean_error
    assert np.abs(error()).max() < 0.02
    f = sim.is_fluid
    # Uniform flow: the bed-normal velocity (acoustic residue) is small against the profile
    # tolerance, and the depth is kept: the volume gauge reads H to 1e-3 (measured -6e-5).
    assert np.abs(sim.field("velocity")[f][:, 1]).max() < 0.01 * u_max
    surface = probes.free_surface_elevation(sim.field("position")[f], sim.field("mass")[f],
                                            [0.5 * 12 * dp], 1.5 * dp, 1000.0,
                                            density=sim.field("density")[f], period=12 * dp)[0]
    assert abs(surface / H - 1) < 1e-3


def _rough_periodic(tmp_path, end_time: float, spinup: float):
    case = case_mod.load("H50s2ks10(4)", [
        f"run.end_time={end_time}", f"run.spinup={spinup}", "output.frames=false",
        "run.sample_interval=0.01", "run.density_band=0.02",
    ])
    return run_case(case, tmp_path, quiet=True)


def _stress_ratio(res, key: str) -> np.ndarray:
    H, s = 0.05, 0.002
    xi = res.profiles["y"] / H
    band = (xi > 0.2) & (xi < 0.8)
    return res.profiles[key][band] / (theory.friction_velocity(H, s) ** 2 * (1 - xi[band]))


@pytest.mark.slow
def test_rough_periodic_flume_8s_stable_and_in_momentum_balance(tmp_path) -> None:
    # H50s2ks10(4), periodic, mixing-length SPS, the paper's u_g = -0.025 m/s, 8 s. The run's
    # diagnostics stop it if |rho/rho0 - 1| > 2 %, a fluid particle enters the bed or a
    # value turns non-finite (checked every 50 steps).
    res = _rough_periodic(tmp_path, 8.0, 6.0)
    H = 0.05
    sim = res.extra["sim"]
    f = sim.is_fluid
    assert np.isfinite(sim.field("velocity")[f]).all()
    assert np.abs(sim.field("density")[f] / 1000 - 1).max() < 0.02
    assert sim.field("position")[f][:, 1].min() > 0.0
    assert np.abs(res.gauges_mean / H - 1).max() < 0.02
    # Momentum balance over 6-8 s. At 8 s the depth-mean velocity still drifts by
    # ~0.1-0.3 % per second (measured: 0.3248 m/s over 4-6 s, 0.3215 over 6-8 s, 0.3288 over
    # 14-16 s), which moves up to ~20 % of the small stress near the surface; with the
    # measured d<u>/dt integrated from the surface the balance is exact, so that is what is
    # asserted here (the steady balance itself is asserted over a long window below).
    ratio = _stress_ratio(res, "tau_balance")
    assert np.abs(ratio - 1).max() < 0.10, ratio


@pytest.mark.slow
def test_rough_periodic_flume_total_stress_over_a_long_window(tmp_path) -> None:
    # Averaged over 8-16 s the drift averages out: the total stress itself is u*^2 (1 - xi).
    res = _rough_periodic(tmp_path, 16.0, 8.0)
    ratio = _stress_ratio(res, "tau_total")
    assert np.abs(ratio - 1).max() < 0.10, ratio


def test_bed_time_averaging_smooths_the_bed_density() -> None:
    # paper §3.3: the bed particles' state is time-averaged because near-bed turbulence makes
    # it noisy. An exponential running mean over 0.05 s (about 300 steps) must cut the
    # step-to-step noise of the top bed layer's density by far more than 10x while leaving its
    # mean (the hydrostatic bed pressure) within 0.02 %.
    stats = {}
    for T in (0.0, 0.05):
        scene = build_flume(0.05, 0.002, 0.01, 0.004, ghost_velocity=-0.025, wall_average_time=T)
        sim = sphflume.Simulation.from_scene(scene)
        assert ("wall_time_average" in sim.stages) == (T > 0)
        top = np.nonzero(scene.kind == 1)[0][:50]  # the first bed row lies just below y = 0
        rows = []
        for t in np.arange(0.2, 0.5, 0.005):
            sim.advance(t)
            rows.append(sim.field("density")[np.argsort(sim.field("id"))][top])
        v = np.asarray(rows)
        stats[T] = (v.mean(), v.std(axis=0).mean())
    assert stats[0.05][1] < 0.1 * stats[0.0][1]
    assert stats[0.05][0] == pytest.approx(stats[0.0][0], rel=2e-4)


@pytest.mark.parametrize("dp, length_H, columns", [(0.003, 4.0, 67), (0.004, 4.0, 50),
                                                   (0.002, 4.0, 100), (0.003, 3.96, 66)])
def test_periodic_seam_joins_the_lattice(dp: float, length_H: float, columns: int) -> None:
    # A periodic flume is a whole number of dp columns long, so that across the seam
    # (x_max -> x_min) the bed and the fluid rows keep their spacing dp. 4 H = 200 mm at
    # dp = 3 mm is 66.7 columns: built as 67 columns, 201 mm, not 67 columns in 200 mm (which
    # put two bed columns 2 mm apart at the seam).
    H = 0.05
    scene = build_flume(H, 0.002, 0.01, dp, length_H=length_H, ghost_velocity=-0.025)
    L = scene.meta["length"]
    assert pytest.approx(columns * dp, rel=1e-12) == L
    assert scene.params["x_max"] - scene.params["x_min"] == pytest.approx(L, rel=1e-12)
    for kind in (0, 1):
        x = scene.position[scene.kind == kind][:, 0]
        row = np.sort(x[np.isclose(scene.position[scene.kind == kind][:, 1],
                                   scene.position[scene.kind == kind][0, 1])])
        gaps = np.diff(np.concatenate([row, [row[0] + L]]))  # the last gap crosses the seam
        assert len(row) == columns
        assert gaps == pytest.approx(dp, rel=1e-9)


def test_lattice_length_keeps_whole_lengths_bit_for_bit() -> None:
    from sphflume.flume import lattice_length

    assert lattice_length(0.2, 0.004) == 0.2  # 50 columns: unchanged, so old runs reproduce
    assert lattice_length(2.5, 0.002) == 2.5
    assert lattice_length(0.2, 0.003) == pytest.approx(0.201, rel=1e-12)
    assert lattice_length(0.001, 0.003) == pytest.approx(0.003, rel=1e-12)  # at least one column


def test_bed_ramp_under_the_inflow_buffer() -> None:
    # flume.buffer_bed_ramp_H: the bed under the inflow buffer shows the buffer's near-bed
    # velocity (U_buf for the plug, U_buf u_log(y1)/U_log for the log-law shape) to the shear
    # terms, and past the buffer the cosine ramp takes it to u_g over the given length.
    from sphflume.flume import scene_from_case

    H, dp = 0.05, 0.005
    for profile in ("uniform", "log_law"):
        case = case_mod.load("H50s2ks10(5)", ["flume.mode=buffers", "flume.length_H=8",
                                              "flume.ghost_velocity=-0.025",
                                              f"flume.buffer_profile='{profile}'",
                                              "flume.buffer_bed_ramp_H=2"])
        scene = scene_from_case(case)
        U = scene.meta["buffer_velocity"]
        expect = U if profile == "uniform" else U * float(np.interp(
            0.5 * scene.meta["derived"].dy / H, np.linspace(0, 1, len(scene.params["buffer_profile"])),
            scene.params["buffer_profile"]))
        walls = scene.kind != 0
        x, ug = scene.position[walls, 0], scene.wall_velocity[walls, 0]
        x_in = 3 * dp  # the buffer's width
        np.testing.assert_allclose(ug[x <= x_in], expect, rtol=1e-12)
        np.testing.assert_allclose(ug[x >= x_in + 2 * H], -0.025, rtol=1e-12)
        mid = (x > x_in) & (x < x_in + 2 * H)
        order = np.argsort(x[mid])
        assert np.all(np.diff(ug[mid][order]) <= 1e-15)  # falls monotonically
        xi = (x[mid] - x_in) / (2 * H)  # the cosine ramp itself
        np.testing.assert_allclose(ug[mid], -0.025 + (expect + 0.025) * 0.5 * (1 + np.cos(np.pi * xi)),
                                   rtol=1e-12)
    plain = scene_from_case(case.replace(flume={"buffer_bed_ramp_H": 0.0}))
    np.testing.assert_allclose(plain.wall_velocity[plain.kind != 0, 0], -0.025, rtol=1e-12)
    with pytest.raises(ValueError, match="buffer_bed_ramp_H"):
        case.replace(flume={"buffer_bed_ramp_H": -1.0})


def test_bed_hold_past_the_inflow_buffer() -> None:
    # flume.buffer_bed_hold_H: the bed keeps the buffers' hydrostatic state that far past the
    # inflow buffer as well; beyond it the bed's DBC density is its own again.
    from sphflume.flume import scene_from_case

    H = 0.05
    case = case_mod.load("H50s2ks10(5)", ["flume.mode=buffers", "flume.length_H=8",
                                          "flume.buffer_bed_hold_H=1"])
    sim = sphflume.Simulation.from_scene(scene_from_case(case))
    assert sim.config.buffer_bed_hold == pytest.approx(H)
    sim.advance(0.1)
    pos, p = sim.field("position"), sim.field("pressure")
    bed = ~sim.is_fluid
    hydro = 1000.0 * 9.81 * np.cos(np.arctan(0.002)) * (H - pos[:, 1])
    cfg = sim.config
    held = bed & (pos[:, 0] < cfg.x_min + cfg.buffer_width + H)
    free = bed & (pos[:, 0] >= cfg.x_min + cfg.buffer_width + H) & (
        pos[:, 0] < cfg.x_max - cfg.buffer_width)
    np.testing.assert_allclose(p[held], hydro[held], rtol=1e-9)
    assert np.max(np.abs(p[free] / hydro[free] - 1)) > 1e-4  # the free bed is not held
    with pytest.raises(ValueError, match="buffer_bed_hold"):
        case.replace(flume={"buffer_bed_hold_H": 8.0})


def test_buffered_flume_bed_keeps_its_hydrostatic_pressure_at_the_ends() -> None:
    # The neighbour search does not cross the buffered flume's seam, so the bed particles at
    # the outflow end see fluid arriving from one side only. Left to their continuity density
    # they compressed (515 Pa -> 1e5 Pa in 0.25 s at dp = 5 mm) and lifted the fluid off the
    # bed; at the inflow end they fell to 0 Pa. The buffers now give the bed under and beyond
    # them the hydrostatic state. Asserted after 0.3 s: the top bed row under and beyond the
    # buffers is at rho0 g (H - y); every other one is within 50 % of it (measured: within
    # 2 % in the interior, up to 32 % in the columns next to the buffers, where the plug meets
    # the developing flow; the unforced bed reached 100-400 times it).
    from sphflume import case as case_mod
    from sphflume.flume import scene_from_case

    H = 0.05
    case = case_mod.load("H50s2ks10(5)", ["flume.mode=buffers", "flume.length_H=8"])
    scene = scene_from_case(case)
    sim = sphflume.Simulation.from_scene(scene)
    sim.advance(0.3)
    pos, p = sim.field("position"), sim.field("pressure")
    bed = ~sim.is_fluid
    top = bed & (pos[:, 1] > -0.005)  # the top row sits at -dp/2
    hydro = 1000.0 * 9.81 * np.cos(np.arctan(0.002)) * (H - pos[top, 1])
    cfg = sim.config
    x = pos[:, 0]
    forced = (x[top] < cfg.x_min + cfg.buffer_width) | (x[top] >= cfg.x_max - cfg.buffer_width)
    assert forced.sum() == 2 * 6  # 3 columns under each buffer and 3 beyond each end
    np.testing.assert_allclose(p[top][forced], hydro[forced], rtol=1e-9)
    assert np.max(np.abs(p[top][~forced] / hydro[~forced] - 1)) < 0.5
