"""Bounds on every input: a mistyped or impossible value is refused before anything is built,
with one message naming the key (exit 2), and long or large runs are announced."""

from __future__ import annotations

import pytest

from sphflume import case as case_mod
from sphflume.case import CaseError
from sphflume.cli import EXIT_BAD_INPUT, main


@pytest.mark.parametrize(
    ("name", "overrides", "message"),
    [
        # memory: the particle count is estimated before anything is built
        ("H50s2ks10(0.001)", [], "beyond this machine's"),
        ("H50s2ks10(5)", ["flume.length_H=1e9"], "beyond this machine's"),
        ("H50s2ks10(5)", ["flume.wall_layers=1000000"], "flume.wall_layers"),
        ("H50s2ks10(5)", ["flume.wall_layers=99999999999999999999"], "flume.wall_layers"),
        ("H50s2ks10(5)", ["flow.H=1e6"], "reduce flow.H"),
        # impossible flumes
        ("H50s2ks10(5)", ["flume.mode=buffers", "flume.length_H=12", "flume.buffer_width_dp=1e6"],
         "two buffers"),
        ("H50s2ks10(5)", ["flume.mode=buffers", "flume.length_H=0.1"], "two buffers"),
        ("H50s2ks10(5)", ["flow.ks=1.0"], "flow.ks = 1.0 is not allowed: the roughness must be smaller"),
        # sanity bounds on values a user can mistype
        ("H50s2ks10(5)", ["turbulence.cs=1e6"], "turbulence.cs"),
        ("H50s2ks10(5)", ["numerics.c0=1e12"], "numerics.c0 = 1000000000000.0 is not allowed: more than 10"),
        ("H50s2ks10(5)", ["flow.g=1e9"], "flow.g"),
        ("H50s2ks10(5)", ["run.end_time=1e300"], "run.end_time"),
        ("H50s2ks10(5)", ["flume.ghost_velocity=50"], "flume.ghost_velocity"),
        ("H50s2ks10(5)", ["flow.s=1e-300"], "flow.s"),
        # results that would be undefined are refused up front
        ("H50s2ks10(5)", ["run.sample_interval=10", "run.end_time=0.05", "run.spinup=0.02"],
         "no sample would fall in the averaging window"),
        ("H50s2ks10(5)", ["run.x_window_H=[0,0.01]"], "run.x_window_H"),
        ("H50s2ks10(5)", ["run.gauges_H=[]"], "at least one gauge"),
        # the periodic length check names its key and checks the length built
        ("H50s2ks10(5)", ["flow.H=0.016354328378400694", "numerics.dp=0.002138218740833864",
                          "flume.length_H=1.200996711630602"], "flume.length_H = 1.2"),
    ],
)
def test_refused_before_anything_is_built(name: str, overrides: list[str], message: str,
                                          capsys) -> None:
    with pytest.raises(CaseError, match=message.replace("(", r"\(").replace("[", r"\[")):
        case_mod.load(name, overrides)
    argv = ["check", name]
    for ov in overrides:
        argv += ["--set", ov]
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("sphflume: error: ") and err.count("\n") == 1
    assert "Traceback" not in err


def test_the_periodic_length_built_is_the_one_checked() -> None:
    # Requested 1.201 H = 19.64 mm, built as 9 columns of 2.138 mm = 19.24 mm: 3 supports
    # (19.24 mm) do not fit in the flume built, whatever the requested length says.
    with pytest.raises(CaseError, match=r"built 0\.0192\d* m long") as info:
        case_mod.load("H50s2ks10(5)", ["flow.H=0.016354328378400694",
                                        "numerics.dp=0.002138218740833864",
                                        "flume.length_H=1.200996711630602"])
    assert "flume.length_H" in str(info.value)


def test_estimates_and_long_run_warnings() -> None:
    c = case_mod.load("H50s2ks10(4)")
    est = case_mod.estimate(c)
    assert (est.fluid, est.wall) == (600, 150)  # 50 x 12 lattice, 3 bed layers (README)
    assert est.c0 == pytest.approx(7.004, abs=1e-3)  # the derived c0 of the README's example
    # dt = cfl h / c0 = 0.4 x 6 mm / 7.004 m/s; the 8 s run took 24,123 steps at CFL 0.4
    # (benchmarks/results/cfl_study.csv) and 48,195 at 0.2 (README ladder)
    assert est.steps == pytest.approx(24_123, rel=0.2)
    slow = case_mod.estimate(case_mod.load("H50s2ks10(4)", ["numerics.cfl=0.2"]))
    assert slow.steps == pytest.approx(48_195, rel=0.2)
    assert case_mod.warnings_for(c) == []
    long = case_mod.load("H50s2ks10(4)", ["run.end_time=1e5", "run.spinup=1"])
    assert any("run.warn_wall_hours" in w for w in case_mod.warnings_for(long))
    big = case_mod.load("H50s2ks10(4)", ["run.warn_particles=700"])
    assert any("750 particles" in w and "run.warn_particles" in w for w in case_mod.warnings_for(big))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "--resume", "somewhere", "--time", "2"], "--time cannot be given with it"),
        (["run", "--resume", "somewhere", "--threads", "-7"], "--threads -7"),
        (["run", "--scene", "still_tank", "--time", "-1"], "--time -1.0"),
        (["run", "--scene", "still_tank", "--set", "run.end_time=1"], "--set cannot be given"),
        (["calibrate", "H50s2ks10(5)", "--max-runs", "0"], "--max-runs 0"),
        (["calibrate", "H50s2ks10(5)", "--gain", "-1"], "--gain -1.0"),
    ],
)
def test_flags_are_refused_not_ignored(argv: list[str], message: str, capsys) -> None:
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_case_file_messages_name_the_file(tmp_path) -> None:
    import os

    cases = {"a directory": tmp_path / "dir.toml", "not a regular file": tmp_path / "fifo.toml"}
    cases["a directory"].mkdir()
    os.mkfifo(cases["not a regular file"])
    for message, path in cases.items():
        with pytest.raises(CaseError, match=f"{path.name}' is {message}"):
            case_mod.load(path)
    with pytest.raises(CaseError, match="'/dev/null' is not a regular file"):
        case_mod.load("/dev/null")
    utf16 = tmp_path / "utf16.toml"
    utf16.write_text("[flow]\nH = 0.05\n", encoding="utf-16")
    with pytest.raises(CaseError, match=r"utf16\.toml' is not UTF-8 text"):
        case_mod.load(utf16)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(256)))
    with pytest.raises(CaseError, match=r"binary\.toml' is not UTF-8 text"):
        case_mod.load(binary)


def test_plot_of_a_file_that_is_not_hdf5(tmp_path, capsys) -> None:
    bogus = tmp_path / "run.h5"
    bogus.write_text("not hdf5")
    assert main(["plot", str(bogus)]) == EXIT_BAD_INPUT
    assert "is not an HDF5 run file" in capsys.readouterr().err
