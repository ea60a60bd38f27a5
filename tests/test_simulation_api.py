"""The Python façade: effects actually switched off, zero-copy fields, state, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import sphflume
from sphflume import _core


def _tank(**overrides: object) -> sphflume.Simulation:
    scene = sphflume.still_tank(depth=0.05, width=0.05, dp=0.005)
    return sphflume.Simulation.from_scene(scene, **overrides)


def test_effects_not_named_are_not_run() -> None:
    sim = _tank(diffusion="none", viscosity="none")
    sim.reset_counters()
    sim.step(3)
    c = sim.counters()
    assert c["pair_forces"]["calls"] == 6  # two rates evaluations per step
    assert c["continuity"]["pairs"] > 0
    for term in ("density_diffusion", "laminar_viscosity", "artificial_viscosity", "sps_stress"):
        assert term not in c
    assert "sps_strain_rate" not in sim.stages
    assert sim.combination == "wendland_c2/none/none/over_rho_product"
    # With the effects named, their pair evaluations are counted and equal the pair count.
    sim2 = _tank(diffusion="molteni", viscosity="laminar", turbulence="smagorinsky")
    sim2.reset_counters()
    sim2.step(1)
    c2 = sim2.counters()
    assert c2["density_diffusion"]["pairs"] == c2["continuity"]["pairs"] > 0
    assert c2["sps_stress"]["pairs"] == c2["continuity"]["pairs"]
    assert c2["sps_strain_rate"]["calls"] == 2
    assert "sps_strain_rate" in sim2.stages


def test_fields_are_zero_copy_views() -> None:
    sim = _tank()
    v = sim.field("velocity")
    assert v.shape == (sim.size, 2) and v.dtype == np.float64
    assert not v.flags.owndata
    v[:, 0] = 0.125
    assert np.all(sim.field("velocity")[:, 0] == 0.125)
    assert sim.field("kind").dtype == np.int64


def test_state_round_trip_continues_bitwise() -> None:
    a = _tank()
    a.step(5)
    state = a.get_state()
    a.step(5)
    b = _tank()
    b.set_state(state)
    b.step(5)
    assert b.step_count == a.step_count == 10
    assert b.time == a.time
    for name in ("position", "velocity", "density"):
        assert np.array_equal(a.field(name), b.field(name)), name


def test_lagged_sps_stress_is_one_pass_and_state() -> None:
    # sps_lagged: no strain-rate pass in the step (the force pass sums the velocity gradient
    # and hands tau on), the carried tau is in the state, and a state without it (written
    # with the stress from the current strain rate) is refused by name.
    lagged = {"viscosity": "laminar", "turbulence": "smagorinsky", "sps_lagged": True}
    a = _tank(**lagged)
    # (the pass writes the next tau in place of the carried one: no stage of its own)
    assert "sps_strain_rate" not in a.stages and "sps_start" in a.stages
    a.reset_counters()
    a.step(1)
    assert "sps_strain_rate" not in a.counters()  # the start pass ran in the constructor
    a.field("velocity")[:, 0] += 1e-3 * np.sin(40 * a.field("position")[:, 1])
    a.step(4)
    assert np.abs(a.field("sps_stress")).max() > 0
    state = a.get_state()
    a.step(5)
    b = _tank(**lagged)
    b.set_state(state)
    b.step(5)
    for name in ("position", "velocity", "density", "sps_stress"):
        assert np.array_equal(a.field(name), b.field(name)), name
    del state["sps_stress"]
    with pytest.raises(ValueError, match="state lacks 'sps_stress'"):
        _tank(**lagged).set_state(state)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"kernal": "wendland_c2"}, "unknown parameter 'kernal'.*did you mean 'kernel'"),
        ({"kernel": "gaussian"}, "kernel = 'gaussian' is not allowed"),
        ({"cfl": 1.5}, "cfl = 1.5 is not allowed"),
        ({"cfl": "fast"}, "cfl must be a number"),
        ({"c0": float("nan")}, "c0 = nan is not allowed"),
        ({"h": -1.0}, "h = -1 is not allowed"),
        ({"periodic_x": 1}, "periodic_x must be true or false"),
        ({"gravity": [1.0]}, "gravity must have 2 components"),
        ({"viscosity": "artificial", "turbulence": "smagorinsky"}, "unsupported effect combination"),
        ({"periodic_x": True, "x_min": 0.0, "x_max": 0.01}, "shorter than 3 kernel supports"),
    ],
)
def test_bad_parameters_raise_value_error(overrides: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _tank(**overrides)


def test_bad_arrays_raise_value_error() -> None:
    scene = sphflume.still_tank(depth=0.05, width=0.05, dp=0.005)
    n = len(scene.kind)
    with pytest.raises(ValueError, match=rf"velocity must have shape \({n}, 2\)"):
        sphflume.Simulation(scene.params, scene.position, scene.velocity[:-1], scene.density,
                            scene.mass, scene.kind)
    bad_kind = scene.kind.copy()
    bad_kind[0] = 7
    with pytest.raises(ValueError, match="kind must be 0"):
        sphflume.Simulation(scene.params, scene.position, scene.velocity, scene.density,
                            scene.mass, bad_kind)
    bad_rho = scene.density.copy()
    bad_rho[3] = -1.0
    with pytest.raises(ValueError, match="density must be positive"):
        sphflume.Simulation(scene.params, scene.position, scene.velocity, scene.density * 0 + bad_rho,
                            scene.mass, scene.kind)
    with pytest.raises(ValueError, match="no field 'vorticity'"):
        sphflume.Simulation.from_scene(scene).field("vorticity")
    with pytest.raises(ValueError, match="until must be a finite time"):
        sphflume.Simulation.from_scene(scene).advance(float("inf"))
    with pytest.raises(ValueError, match="depth = -1"):
        sphflume.still_tank(depth=-1.0)
    with pytest.raises(ValueError, match="threads must be >= 1"):
        _core.set_num_threads(0)


def test_supported_combinations_listed() -> None:
    combos = _core.supported_combinations()
    # The full product of the engine's axes (kernel x diffusion x viscosity policy x pressure
    # form), counted from its own list, with the words the case accepts on each axis.
    axes = [sorted({c.split("/")[k] for c in combos}) for k in range(4)]
    assert len(combos) == len(set(combos)) == np.prod([len(a) for a in axes])
    choices = _core.Config.choices()
    assert axes[0] == sorted(choices["kernel"])
    assert axes[1] == sorted(choices["diffusion"])
    assert axes[3] == sorted(choices["pressure_form"])
    assert "wendland_c2/fourtakas/laminar_sps/over_rho_product" in combos


def test_the_neighbour_list_is_kept_between_steps_and_carried_in_the_state() -> None:
    # A still tank: no particle moves half the skin (0.05 h) in 20 steps, so after the first
    # search the list is kept; without list_reuse every step sorts and builds one.
    kept = _tank()
    assert kept.config.list_reuse and kept.config.list_skin == 0.1
    start = kept.list_builds  # the search of the first rates evaluation
    kept.step(20)
    assert kept.list_builds == start == 1
    every = _tank(list_reuse=False)
    start = every.list_builds
    every.step(20)
    assert every.list_builds == start + 20
    assert "list_origin" not in every.get_state()
    # The state carries the list's origin; a state without it (an older checkpoint, or a run
    # without list_reuse) makes the next search build a new list, and the run goes on.
    state = kept.get_state()
    assert np.isfinite(state["list_origin"]).all() and "list_wrap" in state
    old = {k: v for k, v in state.items() if not k.startswith("list_")}
    resumed = _tank()
    builds = resumed.list_builds
    resumed.set_state(old)  # its rates evaluation searches: a new list
    assert resumed.list_builds == builds + 1
    resumed.step(2)
    assert resumed.list_builds == builds + 1
    with_origin = _tank()
    builds = with_origin.list_builds
    with_origin.set_state(state)  # the origin given: the list is rebuilt from it, not searched
    with_origin.step(2)
    assert with_origin.list_builds == builds
    kept.step(2)
    for name in ("position", "velocity", "density"):
        assert np.array_equal(with_origin.field(name), kept.field(name)), name
    # Not bitwise (another list, sums in another order), the same flow to round-off.
    a = kept.field("position")[np.argsort(kept.field("id"))]
    b = resumed.field("position")[np.argsort(resumed.field("id"))]
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)


def test_list_skin_is_validated() -> None:
    with pytest.raises(ValueError, match="list_skin"):
        _tank(list_skin=-0.1)
    with pytest.raises(ValueError, match="list_skin"):
        _tank(list_skin=2.0)


def _buffered_flume():
    from sphflume import case as case_mod
    from sphflume.flume import scene_from_case

    case = case_mod.load("H50s2ks10(5)", ["flume.mode=buffers", "flume.length_H=8"])
    return sphflume.Simulation.from_scene(scene_from_case(case))


def test_buffer_velocity_can_be_changed_between_steps_and_is_checkpointed() -> None:
    sim = _buffered_flume()
    u_log = 0.3128
    assert sim.buffer_velocity == pytest.approx(u_log, abs=1e-4)
    sim.set_buffer_velocity(0.25)
    sim.step(3)
    x = sim.field("position")[:, 0]
    cfg = sim.config
    in_buf = sim.is_fluid & ((x < cfg.x_min + cfg.buffer_width) | (x >= cfg.x_max - cfg.buffer_width))
    assert in_buf.sum() > 10
    np.testing.assert_array_equal(sim.field("velocity")[in_buf, 0], 0.25)
    st = sim.get_state()
    assert st["buffer_velocity"] == 0.25
    other = _buffered_flume()
    other.set_state(st)
    assert other.buffer_velocity == 0.25
    sim.step(5)
    other.step(5)
    np.testing.assert_array_equal(sim.field("position"), other.field("position"))
    with pytest.raises(ValueError, match="finite"):
        sim.set_buffer_velocity(float("nan"))


def test_buffer_velocity_needs_buffers() -> None:
    from sphflume import case as case_mod
    from sphflume.flume import scene_from_case

    sim = sphflume.Simulation.from_scene(scene_from_case(case_mod.load("H50s2ks10(5)")))
    assert sim.buffer_velocity is None
    with pytest.raises(ValueError, match="no buffers"):
        sim.set_buffer_velocity(0.3)


def _buffer_particles(extra: list[str]) -> tuple[sphflume.Simulation, np.ndarray, np.ndarray,
                                                 np.ndarray]:
    """A short buffered H50s2ks10(5) flume with ``extra`` case keys, U_buf = 0.25 m/s, after
    3 steps: the simulation and its buffer particles' y, u and v."""
    from sphflume import case as case_mod
    from sphflume.flume import scene_from_case

    case = case_mod.load("H50s2ks10(5)", ["flume.mode=buffers", "flume.length_H=8", *extra])
    sim = sphflume.Simulation.from_scene(scene_from_case(case))
    sim.set_buffer_velocity(0.25)
    sim.step(3)
    x, y = sim.field("position")[:, 0], sim.field("position")[:, 1]
    cfg = sim.config
    in_buf = sim.is_fluid & ((x < cfg.x_min + cfg.buffer_width) | (x >= cfg.x_max - cfg.buffer_width))
    vel = sim.field("velocity")[in_buf]
    return sim, y[in_buf], vel[:, 0], vel[:, 1]


def test_log_law_buffer_profile_forces_the_log_law_in_the_buffers() -> None:
    # flume.buffer_profile = "log_law": buffer particles move at U_buf u_log(y)/U_log (the
    # engine interpolates 101 samples linearly), so their depth mean is U_buf and their
    # surface speed the log law's u(H); the paper's "uniform" keeps the plug.
    from sphflume import theory

    H, s, ks = 0.05, 0.002, 0.01
    sim, y, u, v = _buffer_particles(["flume.buffer_profile=log_law"])
    shape = np.asarray(sim.config.buffer_profile)
    assert len(shape) == 101
    np.testing.assert_allclose(u, 0.25 * np.interp(y, np.linspace(0, H, 101), shape),
                               rtol=1e-12, atol=1e-15)
    # against the law itself: within 1 % of U_buf above the lowest row
    U = theory.depth_mean_velocity(H, s, ks)
    exact = 0.25 * theory.log_law(y, H, s, ks) / U
    assert np.max(np.abs(u - exact)) < 0.01 * 0.25
    top = y > 0.9 * H
    assert u[top].max() > 1.2 * 0.25  # faster than the plug near the surface
    np.testing.assert_array_equal(v, 0.0)


def test_measured_buffer_profile_forces_the_given_shape_at_depth_mean_u_buf() -> None:
    # flume.buffer_profile = "measured": the given velocities at equally spaced heights over
    # 0..H, scaled so that the engine's shape (linear between them) has depth mean 1, so the
    # buffer particles move at U_buf times it: here a shape rising linearly from 1 to 3,
    # whose trapezoid mean is 2, becomes 0.5 to 1.5.
    from sphflume.flume import measured_shape, shape_from_profile

    H = 0.05
    sim, y, u, _ = _buffer_particles(["flume.buffer_profile=measured",
                                      "flume.buffer_shape=[1, 1.5, 2, 2.5, 3]"])
    np.testing.assert_allclose(sim.config.buffer_profile, [0.5, 0.75, 1.0, 1.25, 1.5],
                               rtol=1e-15)
    yc = np.clip(y, 0, H)  # constant beyond the ends
    np.testing.assert_allclose(u, 0.25 * (0.5 + yc / H), rtol=1e-12, atol=1e-15)
    # from a binned profile: interpolated onto the bin edges, constant beyond the centres
    yb = (np.arange(5) + 0.5) * H / 5
    shape = shape_from_profile(yb, 1 + yb / H, H)
    raw = np.interp(np.linspace(0, H, 6), yb, 1 + yb / H)
    np.testing.assert_allclose(shape, raw / (np.sum(raw[1:] + raw[:-1]) / 10), rtol=1e-14)
    assert shape[0] / shape[1] == pytest.approx(1.1 / 1.2, rel=1e-14)  # 1.1 below 0.1 H
    assert shape[-1] / shape[-2] == pytest.approx(1.9 / 1.8, rel=1e-14)  # 1.9 above 0.9 H
    with pytest.raises(ValueError, match="not all 0"):
        measured_shape([0.0, 0.0])


def test_buffer_profile_is_validated() -> None:
    from sphflume import case as case_mod
    from sphflume.flume import scene_from_case

    params = dict(scene_from_case(case_mod.load(
        "H50s2ks10(5)", ["flume.mode=buffers", "flume.length_H=8"])).params)
    for bad, match in (([1.0], "at least 2 samples"), ([1.0, -0.1], ">= 0"),
                       ([1.0, float("nan")], "finite")):
        with pytest.raises(ValueError, match=match):
            sphflume.make_config({**params, "buffer_profile": bad})
    with pytest.raises(ValueError, match="buffer_profile"):
        case_mod.load("H50s2ks10(5)", ["flume.buffer_profile=parabolic"])


def test_set_threads_is_process_wide_and_zero_means_the_default() -> None:
    from sphflume.simulation import DEFAULT_THREADS

    try:
        n = sphflume.set_threads(2)
        assert n == (2 if _core.openmp else 1) == _core.max_threads()
        # A simulation built later does not change it (no hidden per-object setting).
        sphflume.Simulation.from_scene(sphflume.still_tank())
        assert _core.max_threads() == n
        # 0 is all cores (or OMP_NUM_THREADS): the setting of an earlier run is not inherited.
        assert sphflume.set_threads(0) == (DEFAULT_THREADS if _core.openmp else 1)
        for bad in (-1, 1.5, True):
            with pytest.raises(ValueError, match="threads"):
                sphflume.set_threads(bad)  # type: ignore[arg-type]
    finally:
        sphflume.set_threads(0)


def test_the_run_time_thread_count_is_on_by_default_and_does_not_change_the_result() -> None:
    from sphflume import case as case_mod
    from sphflume.runner import case_hash

    sim = _tank()
    assert sim.adaptive_threads is True
    sim.step(2)
    use = sim.thread_use()
    assert set(use) == {"steps_at", "probes", "switches", "others"}
    # A 121-particle tank runs serially (min_parallel_particles): no team, nothing recorded.
    assert sum(use["steps_at"]) == 0
    sim.adaptive_threads = False
    assert sim.adaptive_threads is False
    for bad in (1, "yes", None):
        with pytest.raises(ValueError, match="adaptive_threads"):
            sim.adaptive_threads = bad  # type: ignore[assignment]
    # The case key exists, is documented, and leaves the case's hash (checkpoints, run files)
    # alone, like run.threads.
    on = case_mod.load("H50s2ks10(5)")
    off = case_mod.load("H50s2ks10(5)", ["run.adaptive_threads=false"])
    assert on.run.adaptive_threads is True and off.run.adaptive_threads is False
    assert case_hash(on) == case_hash(off)
    assert "adaptive_threads" in case_mod.template()


def test_a_run_with_threads_0_does_not_inherit_an_earlier_setting(tmp_path) -> None:
    from sphflume import case as case_mod
    from sphflume.runner import run_case
    from sphflume.simulation import DEFAULT_THREADS

    quick = ["run.end_time=0.004", "run.spinup=0.0", "output.frames=false", "flume.length_H=2"]
    try:
        run_case(case_mod.load("H50s2ks10(5)", [*quick, "run.threads=2"]), tmp_path / "a",
                 quiet=True)
        assert _core.max_threads() == (2 if _core.openmp else 1)
        run_case(case_mod.load("H50s2ks10(5)", [*quick, "run.threads=0"]), tmp_path / "b",
                 quiet=True)
        assert _core.max_threads() == (DEFAULT_THREADS if _core.openmp else 1)
    finally:
        sphflume.set_threads(0)


def test_the_api_refuses_garbage_at_the_boundary() -> None:
    scene = sphflume.still_tank(depth=0.05, width=0.05, dp=0.005)
    args = (scene.params, scene.position, scene.velocity, scene.density, scene.mass)
    kind = scene.kind.astype(float)
    kind[0] = 0.5
    with pytest.raises(ValueError, match="kind must be 0"):
        sphflume.Simulation(*args, kind)
    with pytest.raises(ValueError, match="kind must be 0"):
        sphflume.Simulation(*args, np.where(scene.kind == 1, 7, 0))
    wv = np.zeros_like(scene.position)
    wv[3, 0] = np.nan
    with pytest.raises(ValueError, match="wall_velocity holds 1 non-finite"):
        sphflume.Simulation(*args, scene.kind, wv)
    sim = sphflume.Simulation.from_scene(scene)
    for bad in (-5, 1.5, True):
        with pytest.raises(ValueError, match="max_steps"):
            sim.advance(0.01, max_steps=bad)
    with pytest.raises(ValueError, match="more than 4 times"):
        sphflume.set_threads(10**6)


def test_fields_recomputed_every_step_are_read_only_views() -> None:
    scene = sphflume.still_tank(depth=0.05, width=0.05, dp=0.005)
    sim = sphflume.Simulation.from_scene(scene)
    for name in ("acceleration", "density_rate", "position_n", "kind", "id"):
        with pytest.raises(ValueError, match="read-only"):
            sim.field(name)[0] = 1
    for name in ("position", "velocity", "density", "pressure", "mass", "wall_velocity"):
        assert sim.field(name).flags.writeable, name
    # A write into the bed's ghost velocity is what the next step sees.
    wv = sim.field("wall_velocity")
    wv[~sim.is_fluid, 0] = 0.5
    sim.step()
    assert np.all(sim.field("wall_velocity")[~sim.is_fluid, 0] == 0.5)


def test_a_state_written_into_the_views_is_checked_naming_the_field() -> None:
    scene = sphflume.still_tank(depth=0.05, width=0.05, dp=0.005)
    for field, index, value, message in [
        ("pressure", (0,), np.nan, "field 'pressure' holds 1 non-finite"),
        ("velocity", (1, 0), np.nan, "field 'velocity' holds 1 non-finite"),
        ("kind", (0,), 7, "field 'kind' holds values other than 0"),
        ("id", (0,), -1, "field 'id' holds negative"),
        ("velocity", (2, 0), 1e6, "not below the sound speed"),
    ]:
        sim = sphflume.Simulation.from_scene(scene)
        if field in ("kind", "id"):
            # Read-only views; a writable one (as set_state uses) still cannot smuggle one in.
            with pytest.raises(ValueError, match="read-only"):
                sim.field(field)[index] = value
            sim._sim.field(field, True)[index] = value
        else:
            sim.field(field)[index] = value
        with pytest.raises(ValueError, match=message):
            sim.advance(0.001)
        with pytest.raises(ValueError, match=message):
            sim.step()


def test_pair_loops_agree_on_the_flume() -> None:
    """numerics.pair_loop: the symmetric loop (each fluid pair once, the default) and the
    gather loop (each pair twice) give the same rates on the paper's flume, with its bed, the
    mixing-length SPS stress and Fourtakas diffusion, to round-off; after 20 steps the states
    still agree far below the flow's scales. A word outside the two is refused."""
    from sphflume import case as case_mod
    from sphflume.flume import scene_from_case

    sims = {}
    for loop in ("symmetric", "gather"):
        case = case_mod.load("H50s2ks10(5)", [f"numerics.pair_loop={loop}"])
        sims[loop] = sphflume.Simulation.from_scene(scene_from_case(case))
        assert sims[loop].config.symmetric_pairs == (loop == "symmetric")
    a, b = sims["symmetric"], sims["gather"]
    g = 9.81
    acc_a, acc_b = a.field("acceleration"), b.field("acceleration")
    # Accelerations are sums of terms of order g: 1e-12 g is some thousand ulps of them.
    assert np.max(np.abs(acc_a - acc_b)) < 1e-12 * g
    # The pair sums themselves are of order g (the pressure gradient holds the water up).
    grav = np.asarray(a.config.gravity)
    assert np.max(np.abs(acc_a - grav)) > 0.5 * g
    drho_a, drho_b = a.field("density_rate"), b.field("density_rate")
    assert np.max(np.abs(drho_a - drho_b)) < 1e-10 * max(1.0, float(np.max(np.abs(drho_b))))
    a.step(20)
    b.step(20)
    u_scale = 0.3  # m/s, the flow's depth mean
    assert np.max(np.abs(a.field("velocity") - b.field("velocity"))) < 1e-9 * u_scale
    with pytest.raises(ValueError, match="pair_loop"):
        case_mod.load("H50s2ks10(5)", ["numerics.pair_loop=scatter"])
