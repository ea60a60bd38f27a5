"""The SPS momentum term's two forms (turbulence.sps_form) on a row-to-row zigzag.

A uniform shear u = G y with a zigzag A (-1)^k on the particle rows k, on the undisturbed
lattice of a periodic channel. The SPH velocity gradient of the zigzag is zero at every interior
row (the rows k +- 1 give opposite terms, the rows k +- 2 the same velocity), so the stress
form's tau, and its divergence, do not see it: only the laminar term damps it. The
eddy-viscosity form puts nu_t into the laminar term's operator, so it damps the zigzag as the
laminar term does, scaled by nu_t / nu0 (viscosity.hpp, LaminarEddy).
"""

from __future__ import annotations

import numpy as np
import pytest

import sphflume
from sphflume.scenes import couette_channel

WIDTH, ACROSS = 0.03, 20
G, A = 2.0, 0.004  # shear [1/s] and zigzag amplitude [m/s]


def _rates(**overrides: object) -> tuple[np.ndarray, sphflume.Simulation]:
    scene = couette_channel(WIDTH, ACROSS, wall_speed=0.05, nu=1e-6)
    sim = sphflume.Simulation.from_scene(scene, **overrides)
    state = sim.get_state()
    pos, vel = state["position"], state["velocity"].copy()
    fluid = sim.is_fluid
    dp = WIDTH / ACROSS
    row = np.floor(pos[:, 1] / dp).astype(int)
    vel[fluid, 0] = G * pos[fluid, 1] + A * (-1.0) ** row[fluid]
    vel[fluid, 1] = 0.0
    state["velocity"] = vel
    sim.set_state(state)  # evaluates the rates of this state
    return sim.field("acceleration")[:, 0].copy(), sim


def _interior(sim: sphflume.Simulation) -> tuple[np.ndarray, np.ndarray]:
    """Fluid rows at least 6 rows from either wall (gradient and stress supports inside), and
    the zigzag's sign on them."""
    dp = WIDTH / ACROSS
    pos = sim.field("position")
    row = np.floor(pos[:, 1] / dp).astype(int)
    mask = sim.is_fluid & (row >= 6) & (row < ACROSS - 6)
    return mask, (-1.0) ** row[mask]


def test_stress_form_does_not_see_the_zigzag_and_the_eddy_form_damps_it() -> None:
    common = {"turbulence": "smagorinsky", "sps_lagged": False}
    a_lam, sim = _rates()
    a_stress, _ = _rates(**common, sps_form="stress")
    a_eddy, sim_e = _rates(**common, sps_form="eddy_laplacian")
    assert sim_e.combination.split("/")[2] == "laminar_eddy"
    mask, sign = _interior(sim)
    nu_t = sim_e.field("eddy_viscosity")[mask]
    # Uniform shear: nu_t = (C_s dp)^2 |S| the same at every interior particle, about
    # 6.5e-8 m^2/s here (6.5 % of nu0), far above the 1e-9 tolerance of the ratio below.
    assert np.ptp(nu_t) <= 1e-9 * nu_t.mean()
    nu0 = 1e-6
    lam_zig = np.mean(sign * a_lam[mask])  # the laminar term's damping of the zigzag
    assert lam_zig < 0  # it damps: acceleration against the zigzag
    # The stress form adds nothing on the interior rows (the zigzag is invisible to it and
    # the stress of the uniform shear is uniform): |a| at rounding level of the laminar term.
    assert np.max(np.abs(a_stress[mask] - a_lam[mask])) <= 1e-9 * abs(lam_zig)
    # The eddy form damps it as the laminar operator does with nu0 -> nu0 + nu_t.
    eddy_zig = np.mean(sign * (a_eddy[mask] - a_lam[mask]))
    assert eddy_zig / lam_zig == pytest.approx(nu_t.mean() / nu0, rel=1e-9)


def test_eddy_form_restarts_bitwise() -> None:
    # The eddy viscosity is state with the lagged stress (carried between evaluations).
    scene = couette_channel(WIDTH, ACROSS, wall_speed=0.05, nu=1e-6)
    kw = {"turbulence": "smagorinsky", "sps_lagged": True, "sps_form": "eddy_laplacian"}
    a = sphflume.Simulation.from_scene(scene, **kw)
    a.step(5)
    state = a.get_state()
    assert "eddy_viscosity_lagged" in state
    a.step(5)
    b = sphflume.Simulation.from_scene(scene, **kw)
    b.set_state(state)
    b.step(5)
    for name in ("position", "velocity", "density", "eddy_viscosity_lagged", "eddy_viscosity"):
        assert np.array_equal(a.field(name), b.field(name)), name
    del state["eddy_viscosity_lagged"]
    c = sphflume.Simulation.from_scene(scene, **kw)
    with pytest.raises(ValueError, match="eddy_viscosity_lagged"):
        c.set_state(state)



@pytest.mark.parametrize("form", ["stress", "eddy_laplacian"])
def test_a_step_hands_its_force_pass_stress_on(form: str) -> None:
    # The lagged stress: each force pass of a step computes the tau (the eddy form: the nu_t)
    # the next evaluation reads, and writes it in place of the carried one. From a carried
    # stress of zero under a uniform shear, one step must carry the stress of that shear: the
    # current-strain form's from the step's end state, up to the flow's change over half a step
    # (nearly steady here). A step that did not hand it on would leave zero (relative error 1).
    scene = couette_channel(WIDTH, ACROSS, wall_speed=0.05, nu=1e-6)
    common = {"turbulence": "smagorinsky", "sps_form": form}
    a = sphflume.Simulation.from_scene(scene, sps_lagged=True, **common)
    state = a.get_state()
    fluid = a.is_fluid
    vel = state["velocity"].copy()
    vel[fluid, 0] = G * state["position"][fluid, 1]
    vel[fluid, 1] = 0.0
    state["velocity"] = vel
    carried = "sps_stress" if form == "stress" else "eddy_viscosity_lagged"
    state[carried] = np.zeros_like(state[carried])
    a.set_state(state)
    a.step(1)
    b = sphflume.Simulation.from_scene(scene, sps_lagged=False, **common)
    b.set_state(a.get_state())  # evaluates the stress of the current strain
    current = "sps_stress" if form == "stress" else "eddy_viscosity"
    got, want = a.field(carried)[fluid], b.field(current)[fluid]
    assert np.abs(want).max() > 0
    assert np.abs(got - want).max() <= 1e-3 * np.abs(want).max()


def test_case_key_selects_the_form_and_refuses_a_bad_word() -> None:
    from sphflume import case as case_mod
    from sphflume.flume import scene_from_case
    from sphflume.runner import describe

    # auto: the stress form with the ghost-velocity bed at a given u_g, the eddy form with
    # the wall function and with u_g = auto (the eddy form's formula)
    ghost = case_mod.load("H50s2ks10(5)", ["flume.ghost_velocity=-0.025"])
    assert ghost.turbulence.sps_form == "auto"
    assert case_mod.resolved_sps_form(ghost) == "stress"
    sim = sphflume.Simulation.from_scene(scene_from_case(ghost))
    assert sim.combination == "wendland_c2/fourtakas/laminar_sps/over_rho_product"
    wf = case_mod.load("H50s2ks10(5)", ["flume.bed=wall_function"])
    assert case_mod.resolved_sps_form(wf) == "eddy_laplacian"
    sim = sphflume.Simulation.from_scene(scene_from_case(wf))
    assert sim.combination.split("/")[2] == "laminar_eddy"
    assert any("turbulence.sps_form = auto -> eddy_laplacian" in line
               for line in describe(wf, scene_from_case(wf), sim))
    pinned = case_mod.load("H50s2ks10(5)", ["flume.bed=wall_function", "turbulence.sps_form=stress"])
    assert case_mod.resolved_sps_form(pinned) == "stress"
    case = case_mod.load("H50s2ks10(5)", ["turbulence.sps_form=eddy_laplacian"])
    scene = scene_from_case(case)
    sim = sphflume.Simulation.from_scene(scene)
    assert sim.combination == "wendland_c2/fourtakas/laminar_eddy/over_rho_product"
    assert any("turbulence.sps_form = eddy_laplacian" in line for line in describe(case, scene, sim))
    with pytest.raises(ValueError, match="sps_form"):
        case_mod.load("H50s2ks10(5)", ["turbulence.sps_form=tau"])


def test_a_run_stored_with_the_form_written_out_is_the_same_case_as_auto() -> None:
    """Runs before "auto" stored sps_form = "stress": for the ghost-velocity bed that is the
    case "auto" resolves to (its runs are reused and resumed), for the wall function it is not."""
    from sphflume import case as case_mod
    from sphflume.runner import case_hash

    for bed, same in (("ghost_velocity", True), ("wall_function", False)):
        auto = case_mod.load("H50s2ks10(5)", [f"flume.bed={bed}", "flume.ghost_velocity=-0.025"])
        written = auto.replace(turbulence={"sps_form": "stress"})
        assert (case_hash(auto) == case_hash(written)) is same


def test_auto_ghost_velocity_runs_the_eddy_form_with_its_formula(tmp_path) -> None:
    """flume.ghost_velocity = auto on the ghost bed resolves sps_form = auto to the eddy
    form, whose formula (fitted on wall-function runs of that form) gives the number; the
    resolved case pins that form, so the number does not fall back to the stress form; a
    formula file of the other form is refused; a given u_g keeps the stress form."""
    from sphflume import case as case_mod
    from sphflume import ghost_formula
    from sphflume.flume import ghost_velocity_estimate, with_resolved_ghost_velocity

    auto = case_mod.load("H50s2ks10(4)")
    assert auto.flume.ghost_velocity == "auto" and auto.turbulence.sps_form == "auto"
    assert case_mod.resolved_sps_form(auto) == "eddy_laplacian"
    resolved = with_resolved_ghost_velocity(auto)
    assert resolved.turbulence.sps_form == "eddy_laplacian"
    u_eddy, _ = ghost_formula.estimate(0.05, 0.002, 0.01, 0.004, sps_form="eddy_laplacian")
    assert resolved.flume.ghost_velocity == pytest.approx(u_eddy)
    pinned = case_mod.load("H50s2ks10(4)", ["turbulence.sps_form=stress"])
    u_stress, _ = ghost_formula.estimate(0.05, 0.002, 0.01, 0.004)
    assert with_resolved_ghost_velocity(pinned).flume.ghost_velocity == pytest.approx(u_stress)
    # H50s2ks10(4): the stress form's calibrated u_g about -0.02 m/s, the eddy form's +0.07
    assert u_eddy - u_stress > 0.05
    number = case_mod.load("H50s2ks10(4)", ["flume.ghost_velocity=-0.025"])
    assert case_mod.resolved_sps_form(number) == "stress"
    with pytest.raises(ValueError, match="fitted on runs of the stress SPS form"):
        ghost_velocity_estimate(auto, ghost_formula.data_path("stress"))
    assert ghost_velocity_estimate(pinned, ghost_formula.data_path("stress"))[0] == pytest.approx(u_stress)
