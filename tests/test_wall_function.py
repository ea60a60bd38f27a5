"""The wall function's bed (flume.bed = "wall_function", boundaries/wall_function.hpp).

The engine's parts are checked in tests/cpp/test_wall_function.cpp and against the
brute-force reference (tests/cpp/test_reference.cpp); exact restart in test_reliability.py and
the hard cases in tests/stability. Here: the case keys, what a run reports, and (slow) the
momentum balance of the bed it sets.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from sphflume import case as case_mod
from sphflume import ghost_formula, theory
from sphflume.case import CaseError
from sphflume.flume import scene_from_case
from sphflume.runner import describe, run_case

WF = "flume.bed='wall_function'"


@pytest.mark.parametrize("key, value, words", [
    ("flume.wall_function_height", 1.2, "inside the flow"),
    ("flume.wall_function_band", 0.6, "below y_r"),
    ("flume.wall_function_band", "0.3 flume.wall_function_height=0.8", "inside the flow"),
    ("flume.wall_function_band", 0.01, "hold a particle row"),
    ("flume.wall_function_spacing", 0.0, "node spacing"),
    ("flume.wall_function_filter", -1.0, ">= 0"),
    ("flume.wall_function_response", 0.0, "positive"),
    ("flume.wall_function_form", "'drag'", "ghost_velocity"),
])
def test_bad_wall_function_keys_are_refused_by_name(key: str, value: object, words: str) -> None:
    sets = f"{key}={value}".split(" ")
    with pytest.raises(CaseError, match=key.split(".")[1]) as err:
        case_mod.load("H50s2ks10(4)", [WF, *sets])
    assert words in str(err.value)


def test_the_wall_function_needs_dbc_walls() -> None:
    with pytest.raises(CaseError, match="wall_pressure = 'dbc'"):
        case_mod.load("H50s2ks10(4)", [WF, "numerics.no_slip='adami'"])


def test_check_prints_the_bed_model_and_its_defaults() -> None:
    case = case_mod.load("H50s2ks10(4)", [WF, "flume.ghost_velocity=-0.025"])
    lines = "\n".join(describe(case, scene_from_case(case)))
    assert "bed: wall function, law of the wall over the band 0.2-0.8 H (10.0-40.0 mm" in lines
    assert "filter 0.1 s" in lines and "response 0.2 s" in lines and "from -0.0250 m/s" in lines
    paper = case_mod.load("H50s2ks10(4)", ["flume.ghost_velocity=-0.025"])
    assert "bed: ghost velocity u_g = -0.025 m/s" in "\n".join(describe(paper, scene_from_case(paper)))
    default = case_mod.load("H50s2ks10(4)")  # u_g = auto: the eddy form's fitted formula's
    u_g, _err = ghost_formula.estimate(0.05, 0.002, 0.01, 0.004, sps_form="eddy_laplacian")
    text = "\n".join(describe(default, scene_from_case(default)))
    assert f"bed: ghost velocity u_g = auto: {u_g:+.4f} m/s" in text, text


@pytest.mark.parametrize("form", ["ghost_velocity", "force"])
def test_a_run_records_the_friction_velocity_of_every_node(tmp_path, form: str) -> None:
    case = case_mod.load("H50s2ks10(4)", [
        WF, f"flume.wall_function_form='{form}'", "flume.length_H=2", "run.end_time=0.3",
        "run.spinup=0.1", "output.frames=false", "run.sample_interval=0.02"])
    res = run_case(case, tmp_path, quiet=True)
    u_star = theory.friction_velocity(0.05, 0.002)
    with h5py.File(res.path) as f:
        u_tau = f["probes/bed_friction_velocity"][()]
        assert u_tau.shape == (len(f["probes/time"]), 2)  # 2 H long, a node every H
        # The log-law start: the band's mean is the law's at u* within the start-up transient.
        assert np.abs(u_tau / u_star - 1).max() < 0.05
        assert np.allclose(f["probes/bed_stress"][()], 1000 * u_tau * np.abs(u_tau), rtol=1e-14)
        r = f["results"].attrs
        assert r["bed"] == "wall_function"
        assert abs(r["bed_friction_velocity"] / u_star - 1) < 0.05
        ug = f["probes/bed_ghost_velocity"][()] if form == "ghost_velocity" else None
    sim = res.extra["sim"]
    ghost = sim.field("wall_velocity")[~sim.is_fluid, 0]
    if form == "ghost_velocity":
        # The nodes' u_g left the case's -0.025 m/s and the bed particles carry them.
        assert ug is not None and ug.shape == u_tau.shape and np.abs(ug[-1] + 0.025).max() > 1e-4
        nodes = sim.wall_function_nodes()
        assert nodes is not None
        assert ghost.min() >= nodes["ghost_velocity"].min() - 1e-15
        assert ghost.max() <= nodes["ghost_velocity"].max() + 1e-15
    else:
        assert np.all(ghost == 0.0)  # the force form leaves the bed at rest


@pytest.mark.slow
@pytest.mark.parametrize("sps_form", ["stress", "eddy_laplacian"])
def test_the_wall_function_bed_balances_gravity_over_a_long_window(tmp_path, sps_form: str) -> None:
    # H50s2ks10(4), periodic, no calibration, 16 s averaged over 8-16 s (as the ghost-velocity
    # bed's long-window test): the law of the wall's mean bed stress rho u_tau^2 within 3 % of
    # rho g H s, and the total stress within 10 % of u*^2 (1 - xi) over the main zone.
    case = case_mod.load("H50s2ks10(4)", [WF, "run.end_time=16", "run.spinup=8",
                                          "output.frames=false", "run.sample_interval=0.01",
                                          f"turbulence.sps_form={sps_form}"])
    res = run_case(case, tmp_path, quiet=True)
    H, s = 0.05, 0.002
    u_star = theory.friction_velocity(H, s)
    assert abs(res.extra["bed_stress"] / (1000 * u_star**2) - 1) < 0.03
    xi = res.profiles["y"] / H
    band = (xi > 0.2) & (xi < 0.8)
    ratio = res.profiles["tau_total"][band] / (u_star**2 * (1 - xi[band]))
    assert np.abs(ratio - 1).max() < 0.10, ratio
