"""Hard flume cases at coarse resolution must stay numerically stable.

Each asserts: no NaN, density within +-3 % (the run's own diagnostics stop it otherwise,
checked every 25 steps), no fluid particle through the bed, exact particle count and mass,
and depth within 5 % at every gauge (time mean after spin-up). The default suite runs each
case briefly; ``-m slow`` runs them for long (8 s, and 30 s for the long case).
"""

from __future__ import annotations

import numpy as np
import pytest

from sphflume import case as case_mod
from sphflume import theory
from sphflume.runner import run_case

# name, case source, overrides
CASES = {
    # The steepest smooth condition of the paper's grid: supercritical, Fr = 1.55 (log law).
    # Smooth bed: u_g first guess 0.5 U (physics.md §8).
    "supercritical_smooth": ("H100s4ks005(4)", [
        f"flume.ghost_velocity={0.5 * theory.depth_mean_velocity(0.1, 0.004, 5e-5):.4f}"]),
    # The roughest bed, ks = 10 mm, at dp = 4 mm.
    "roughest": ("H50s2ks10(4)", []),
    # Shallow: only 10 particles over the depth.
    "shallow_10_particles": ("H40s2ks2(4)", ["flume.ghost_velocity=0.0"]),
    # A strongly negative ghost velocity, of the order of the mean flow itself.
    "strongly_negative_ug": ("H50s2ks10(4)", ["flume.ghost_velocity=-0.3"]),
    # Starts from rest and from the log-law profile.
    "start_from_rest": ("H50s2ks10(4)", ["flume.initial=rest"]),
    "start_from_log_law": ("H50s2ks10(4)", ["flume.initial=log_law"]),
    # The buffered flume (inflow/outflow buffers, recycling, non-periodic neighbour search),
    # 10 H long in the 8 s run. Its ends once dammed the flow (bed compressed at the outflow)
    # and, at dp = 2 mm, stopped it on the density check next to the inflow buffer; neither
    # shows in a periodic flume.
    "buffered_paper_plug": ("H50s2ks10(4)", ["flume.mode=buffers", "flume.length_H=10"]),
    "buffered_fine_log_law": ("H50s2ks10(2)", [
        "flume.mode=buffers", "flume.length_H=10", "flume.buffer_profile=log_law"]),
    # The paper's plug at dp = 3 and 2 mm with the bed held at the hydrostatic state 1 H
    # past the inflow buffer (boundaries/buffers.hpp): without the hold these stopped on the
    # density check next to the inflow buffer at 6.22 s and 3.31 s (README, buffers).
    "buffered_plug_bed_held_dp3": ("H50s2ks10(3)", [
        "flume.mode=buffers", "flume.length_H=10", "flume.buffer_bed_hold_H=1"]),
    "buffered_fine_plug_bed_held": ("H50s2ks10(2)", [
        "flume.mode=buffers", "flume.length_H=10", "flume.buffer_bed_hold_H=1"]),
}
# The same hard cases with the wall function's bed instead of the ghost velocity (the u_g of
# a case does not enter them; the strongly negative u_g case has no counterpart).
CASES.update({
    f"{name}+wall_function": (source, [o for o in overrides if "ghost_velocity" not in o]
                              + ["flume.bed=wall_function"])
    for name, (source, overrides) in list(CASES.items()) if name != "strongly_negative_ug"
})


def _run(tmp_path, source: str, overrides: list[str], end_time: float, spinup: float):
    case = case_mod.load(source, [
        *overrides, f"run.end_time={end_time}", f"run.spinup={spinup}", "run.density_band=0.03",
        "run.check_every=25", "output.frames=false", "run.sample_interval=0.02",
    ])
    res = run_case(case, tmp_path, quiet=True)
    return case, res


def _assert_stable(case, res) -> None:
    sim = res.extra["sim"]
    H, dp = case.flow.H, case.numerics.dp
    f = sim.is_fluid
    pos, vel, rho = sim.field("position")[f], sim.field("velocity")[f], sim.field("density")[f]
    assert np.isfinite(pos).all() and np.isfinite(vel).all() and np.isfinite(rho).all()
    assert np.abs(rho / 1000.0 - 1).max() < 0.03
    # Nobody through the numerical bed (y = 0): the first fluid row starts at dy/2.
    assert pos[:, 1].min() > 0.0, pos[:, 1].min()
    # Exact particle count and mass (the flume recycles, it never adds or removes).
    from sphflume.flume import scene_from_case

    scene = scene_from_case(case)
    assert f.sum() == scene.n_fluid and sim.size == len(scene.kind)
    assert sim.field("mass")[f].sum() == pytest.approx(scene.mass[scene.kind == 0].sum(), rel=1e-15)
    depth = np.asarray(res.gauges_mean)
    assert np.isfinite(depth).all()
    assert np.abs(depth / H - 1).max() < 0.05, depth / H
    _ = dp


@pytest.mark.parametrize("name", sorted(CASES))
def test_hard_case_briefly(tmp_path, name: str) -> None:
    source, overrides = CASES[name]
    # 0.25 s in a flume 2 H long: the start-up transient, where a bad case blows up first.
    case, res = _run(tmp_path, source, [*overrides, "flume.length_H=2"], end_time=0.25,
                     spinup=0.1)
    _assert_stable(case, res)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_hard_case_8s(tmp_path, name: str) -> None:
    source, overrides = CASES[name]
    case, res = _run(tmp_path, source, overrides, end_time=8.0, spinup=6.0)
    _assert_stable(case, res)


@pytest.mark.slow
def test_long_run_30s(tmp_path) -> None:
    case, res = _run(tmp_path, "H50s2ks10(4)", [], end_time=30.0, spinup=20.0)
    _assert_stable(case, res)


# The same hard cases at CFL 0.2, half the flume's default time step (the engine's default,
# and the flume's before benchmarks/results/cfl_grid.md): a smaller step must not be the
# one that fails. The case at dp = 2 mm in the 10 H buffered flume is left out for its cost.
@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(n for n in CASES if not n.startswith("buffered_fine")))
def test_hard_case_8s_at_cfl_0_2(tmp_path, name: str) -> None:
    source, overrides = CASES[name]
    case, res = _run(tmp_path, source, [*overrides, "numerics.cfl=0.2"], end_time=8.0, spinup=6.0)
    assert case.numerics.cfl == 0.2
    _assert_stable(case, res)
