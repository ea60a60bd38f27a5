"""Case files: defaults, overrides, paper-style names and every validation error."""

from __future__ import annotations

import pytest

from sphflume import case as case_mod
from sphflume import theory
from sphflume.case import CaseError


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("H50s2ks10(2)", {"H": 0.05, "s": 0.002, "ks": 0.01, "dp": 0.002}),
        ("H50s001ks1", {"H": 0.05, "s": 0.001, "ks": 0.001}),
        ("H100s004ks005", {"H": 0.1, "s": 0.004, "ks": 0.00005}),
        ("H80s1ks2(3)", {"H": 0.08, "s": 0.001, "ks": 0.002, "dp": 0.003}),
    ],
)
def test_parse_paper_names(name: str, expected: dict[str, float]) -> None:
    got = case_mod.parse_name(name)
    assert got.keys() == expected.keys()
    for k, v in expected.items():
        assert got[k] == pytest.approx(v, rel=1e-12)


@pytest.mark.parametrize("H", [0.05, 0.08, 0.1])
@pytest.mark.parametrize("s", [0.001, 0.002, 0.004])
@pytest.mark.parametrize("ks", [0.00005, 0.001, 0.002, 0.01])
@pytest.mark.parametrize("dp", [0.002, 0.003, 0.004])
def test_name_round_trip_over_the_paper_grid(H: float, s: float, ks: float, dp: float) -> None:
    name = case_mod.make_name(H, s, ks, dp)
    back = case_mod.parse_name(name)
    assert (back["H"], back["s"], back["ks"], back["dp"]) == pytest.approx((H, s, ks, dp), rel=1e-12)
    assert case_mod.make_name(**back) == name


def test_canonical_names() -> None:
    assert case_mod.make_name(0.05, 0.002, 0.01, 0.002) == "H50s2ks10(2)"
    assert case_mod.make_name(0.1, 0.004, 0.00005) == "H100s4ks005"


@pytest.mark.parametrize("bad", ["H50s2", "50s2ks10", "H50s2ks10(2", "Hxs2ks1", "H0s2ks10", ""])
def test_malformed_names_refused(bad: str) -> None:
    with pytest.raises(CaseError, match=r"paper-style name|must be positive"):
        case_mod.parse_name(bad)


def test_defaults_and_overrides() -> None:
    c = case_mod.load(None, ["flume.ghost_velocity=-0.03", "flume.mode=buffers", "run.end_time=2",
                            "run.spinup=1"])
    assert c.flume.ghost_velocity == -0.03
    assert c.flume.mode == "buffers"
    assert c.run.end_time == 2.0
    assert c.flow.H == 0.05
    assert c.case.name == "H50s2ks10(4)"


def test_toml_round_trip(tmp_path) -> None:
    c = case_mod.load("H80s1ks2(3)", ["turbulence.model=smagorinsky", "run.gauges_H=[1, 2]"])
    p = tmp_path / "c.toml"
    p.write_text(case_mod.dumps(c))
    assert case_mod.load(p) == c


def test_template_is_a_valid_case_with_defaults(tmp_path) -> None:
    p = tmp_path / "t.toml"
    p.write_text(case_mod.template())
    c = case_mod.load(p).to_dict()
    for section, values in case_mod.DEFAULTS.items():
        for key, value in values.items():
            if key != "name":
                assert c[section][key] == value, (section, key)
    # Every key is there with its comment, unit and allowed words (from the schema).
    text = case_mod.template()
    for keys in case_mod.schema().values():
        for k in keys:
            assert f"{k.name} = " in text and k.doc in text, k.path
    assert "# flow depth [m]" in text
    assert "one of periodic | buffers" in text
    assert "one of none | molteni | fourtakas" in text  # the engine's words


def test_engine_words_come_from_the_engine() -> None:
    from sphflume import _core

    words = _core.Config.choices()
    assert words["kernel"] == ["wendland_c2", "cubic_spline"]
    keys = {k.path: k for keys in case_mod.schema().values() for k in keys}
    assert keys["turbulence.model"].words() == tuple(words["turbulence"])
    with pytest.raises(CaseError, match=r"numerics.cfl = 1.5 is not allowed: must lie in \(0, 1\] "
                                        r"\(engine key cfl\)"):
        case_mod.load(None, ["numerics.cfl=1.5"])
    with pytest.raises(CaseError, match=r"numerics.h_over_dp = 5.0 is not allowed: h/dp must lie"):
        case_mod.load(None, ["numerics.h_over_dp=5"])


def test_flow_constants_reach_the_theory() -> None:
    # g, nu and rho0 of the case are used, not theory's defaults.
    from sphflume.flume import scene_from_case

    c = case_mod.load("H50s2ks10(4)", ["flow.g=9.0", "flow.nu=2e-6", "flow.rho0=998.0"])
    scene = scene_from_case(c)
    assert scene.params["rho0"] == 998.0 and scene.params["nu0"] == 2e-6
    assert scene.meta["derived"].u_star == pytest.approx((9.0 * 0.05 * 0.002) ** 0.5, rel=1e-12)
    from sphflume.flume_calibration import lag_time

    assert lag_time(c) == pytest.approx(
        theory.depth_mean_velocity(0.05, 0.002, 0.01, g=9.0, nu=2e-6) / (2 * 9.0 * 0.002))


def test_replace_validates() -> None:
    c = case_mod.load("H50s2ks10(4)")
    assert c.replace(flume={"ghost_velocity": -0.03}).flume.ghost_velocity == -0.03
    assert c.flume.ghost_velocity == "auto"  # frozen: the original is unchanged
    with pytest.raises(CaseError, match=r"flow\.H = -1\.0 is not allowed"):
        c.replace(flow={"H": -1.0})


def test_ghost_velocity_takes_a_number_or_auto(tmp_path) -> None:
    c = case_mod.load("H50s2ks10(4)", ["flume.ghost_velocity=auto"])
    assert c.flume.ghost_velocity == "auto"
    p = tmp_path / "auto.toml"
    p.write_text(case_mod.dumps(c))
    assert case_mod.load(p) == c  # the case keeps the word
    keys = {k.path: k for keys in case_mod.schema().values() for k in keys}
    # the default where a case gives no u_g: the fitted formula
    assert keys["flume.ghost_velocity"].auto and keys["flume.ghost_velocity"].default == "auto"
    assert case_mod.load("H50s2ks10(4)").flume.ghost_velocity == "auto"
    assert "auto (default) = sphflume's formula fitted" in case_mod.template()


def test_committed_cases_load() -> None:
    from pathlib import Path

    files = sorted((Path(__file__).parent.parent / "cases").glob("*.toml"))
    assert len(files) >= 10
    for f in files:
        case_mod.load(f)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["flow.depth=0.05"], "unknown key flow.depth"),
        (["physics.H=0.05"], "unknown section"),
        (["flow.H=-0.05"], r"flow.H = -0.05 is not allowed"),
        (["flow.H='deep'"], "must be a number"),
        (["flow.H=nan"], "must be finite"),
        (["numerics.dp=0.02"], r"numerics.dp = 0.02 is not allowed: dp must be below H/4"),
        (["numerics.dp=0"], "particle spacing must be positive"),
        (["flow.s=0"], r"flow.s = 0.0 is not allowed"),
        (["flow.s=0.1"], "slope must lie in"),
        (["flow.ks=-0.001"], "roughness must be >= 0"),
        (["numerics.cfl=0"], "cfl"),
        (["numerics.cfl=1.5"], "cfl"),
        (["flume.wall_layers=2"], "at least 3 layers"),
        (["flume.wall_layers=3.5"], "must be an integer"),
        (["flume.mode=open"], "choose one of 'periodic', 'buffers'"),
        (["flume.ghost_velocity=fast"], r"flume.ghost_velocity = 'fast' is not allowed: must be "
                                        r"a number or 'auto'"),
        (["flume.ghost_velocity=2.0"], r"\|u_g\| must be at most 5 times"),
        (["turbulence.model=k_epsilon"], "choose one of"),
        (["flume.mode=buffers", "flume.buffer_width_dp=2"], "at least the kernel support"),
        (["turbulence.offset=1"], "must be true or false"),
        (["run.spinup=9"], "run.spinup"),
        (["run.x_window_H=[3, 1]"], "x_window_H"),
        (["noequals"], "expected SECTION.KEY=VALUE"),
        (["flow.H.x=1"], "SECTION.KEY"),
    ],
)
def test_invalid_cases_refused_with_the_key(overrides: list[str], message: str) -> None:
    with pytest.raises(CaseError, match=message):
        case_mod.load(None, overrides)


def test_missing_and_malformed_files(tmp_path) -> None:
    with pytest.raises(CaseError, match="does not exist"):
        case_mod.load(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[flow\nH = 1")
    with pytest.raises(CaseError, match="not valid TOML"):
        case_mod.load(bad)


def test_warnings_for_doubtful_cases() -> None:
    w = case_mod.warnings_for(case_mod.load("H50s2ks10(2)"))
    assert any("small-scale" in x for x in w)
    assert case_mod.warnings_for(case_mod.load("H50s2ks10(4)")) == []
    w = case_mod.warnings_for(case_mod.load("H100s4ks005(4)"))
    assert any("supercritical" in x and "1.55" in x for x in w)
    # The plug buffers at the paper's own dp (H/dp = 25) stopped; the log-law shape did not.
    w = case_mod.warnings_for(case_mod.load("H50s2ks10(2)", ["flume.mode=buffers"]))
    assert any("uniform plug at H/dp = 25.0" in x for x in w)
    for ov in (["flume.mode=buffers", "flume.buffer_profile=log_law"], ["flume.mode=periodic"]):
        assert not any("plug" in x for x in case_mod.warnings_for(case_mod.load("H50s2ks10(2)", ov)))
    assert case_mod.warnings_for(case_mod.load("H50s2ks10(4)", ["flume.mode=buffers"])) == []


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["numerics.c0=2.0"], r"numerics.c0 = 2.0 is not allowed: must be at least 10 times"),
        (["numerics.viscosity=artificial"], "unsupported effect combination"),
        (["numerics.viscosity=none", "turbulence.model=smagorinsky"], "unsupported effect"),
        (["numerics.viscosity=viscous"], "choose one of 'none', 'laminar', 'artificial'"),
    ],
)
def test_more_invalid_cases(overrides: list[str], message: str) -> None:
    with pytest.raises(CaseError, match=message):
        case_mod.load(None, overrides)


def test_supported_combination_without_turbulence_loads() -> None:
    c = case_mod.load(None, ["numerics.viscosity=artificial", "turbulence.model=none"])
    assert c.numerics.viscosity == "artificial"


def test_periodic_length_of_exactly_three_supports_is_refused_by_the_case() -> None:
    # Found by the property test: L = 3 x 2h passed the case check, then floor(L / 2h) = 2 in
    # floating point made the engine refuse it. The case check now refuses it first.
    H = 0.0171384357423653
    with pytest.raises(CaseError, match="3 kernel supports"):
        case_mod.load(None, [f"flow.H={H!r}", f"numerics.dp={H / 4.5!r}", "flume.length_H=2"])
