"""Every CLI subcommand, in process (``sphflume.cli.main``) and once as ``python -m``."""

from __future__ import annotations

import subprocess
import sys

import h5py
import numpy as np
import pytest

from sphflume import case as case_mod
from sphflume.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, main
from sphflume.output import read_run
from sphflume.runner import DEFAULT_CASE_OVERRIDES

QUICK = ["--set", "run.end_time=0.12", "--set", "run.spinup=0.04", "--set",
         "run.output_interval=0.05", "--set", "flume.length_H=2"]


def test_info(capsys) -> None:
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "sphflume 0.1.0" in out
    assert "OpenMP:" in out and "threads:" in out
    assert "wendland_c2/fourtakas/laminar_sps/over_rho_product" in out


def test_run_default_case_quick(tmp_path, capsys) -> None:
    out_dir = tmp_path / "run"
    assert main(["run", "--out", str(out_dir), "--quiet", *QUICK]) == 0
    data = read_run(out_dir / "run.h5")
    res = data["results"]
    # The run reached its end time and averaged profiles in one bin per lattice row
    # (H / dp = 12.5 -> 12 rows of 4.17 mm).
    assert res["end_time"] >= 0.12
    assert data["profiles"]["u"].shape == (12,)
    assert np.isfinite(data["profiles"]["u"]).all()
    # Frames at t = 0, 0.05, 0.10 (and XDMF listing exactly those).
    assert len(data["frame_times"]) == 3
    xdmf = (out_dir / "run.xdmf").read_text()
    assert xdmf.count('<Grid Name="/frames/') == 3
    with h5py.File(out_dir / "run.h5") as f:
        n = f["frames/000000/position"].shape[0]
        assert f["frames/000002/velocity"].shape == (n, 2)
        stored = case_mod.loads(f.attrs["case_toml"])  # the stored case parses as a case file
    # ... and it is the case that ran: the embedded default with the overrides.
    overrides = [QUICK[i + 1] for i in range(0, len(QUICK), 2)]
    assert stored == case_mod.load(None, [*DEFAULT_CASE_OVERRIDES, *overrides])
    assert stored.name == "H50s2ks10(4)-quick" and stored.run.end_time == 0.12
    gauges = data["probes"]["gauges"]
    assert gauges.shape[1] == 4
    assert np.abs(np.nanmean(gauges, axis=0) / 0.05 - 1).max() < 0.02


def test_run_prints_progress_lines_in_batch(tmp_path, capsys) -> None:
    assert main(["run", "H50s2ks10(4)", "--out", str(tmp_path), *QUICK]) == 0
    out = capsys.readouterr().out
    assert "case H50s2ks10(4)" in out
    assert "t = 0.1" in out and "steps/s" in out
    assert "profile MRE against the log law" in out


def test_check(capsys) -> None:
    assert main(["check", "H50s2ks10(2)"]) == 0
    out = capsys.readouterr().out
    assert "Re* = u* ks / nu = 313.2 (rough)" in out
    assert "2500 fluid + 300 bed" in out  # 100 x 25 lattice, 3 bed layers
    assert "small-scale roughness condition" in out
    # The default SPS stress is lagged: no strain-rate pass among the stages, and it says so.
    assert "sps_start" in out and "sps_strain_rate" not in out
    assert "SPS stress, lagged" in out
    assert main(["check", "H50s2ks10(2)", "--set", "turbulence.stress_update='current'"]) == 0
    out = capsys.readouterr().out
    assert "sps_strain_rate" in out and "sps_start" not in out
    assert "SPS stress, current" in out


def test_init_writes_a_loadable_template(tmp_path, capsys) -> None:
    p = tmp_path / "case.toml"
    assert main(["init", str(p)]) == 0
    assert case_mod.load(p).flow.H == 0.05
    assert main(["init", str(p)]) == EXIT_BAD_INPUT  # no silent overwrite
    assert "exists" in capsys.readouterr().err


def test_plot(tmp_path) -> None:
    assert main(["run", "--out", str(tmp_path), "--quiet", *QUICK]) == 0
    assert main(["plot", str(tmp_path)]) == 0
    for name in ("profiles.png", "gauges.png"):
        png = (tmp_path / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def _trapezoid(f: np.ndarray, x: np.ndarray) -> float:
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))


def test_buffer_shape_prints_a_runs_profile_as_a_loadable_measured_shape(tmp_path, capsys) -> None:
    # The averaged profile of a run, printed as the [flume] lines of a buffered case: the
    # heights are the bin edges 0..H, the values the profile interpolated there (constant
    # below the lowest bin centre and above the highest), scaled to the engine's depth mean
    # 1 (trapezoid over the samples, as the engine interpolates them linearly); U_buf is the
    # run's depth mean.
    from sphflume.flume import scene_from_case

    assert main(["run", "--out", str(tmp_path), "--quiet", *QUICK]) == 0
    capsys.readouterr()
    assert main(["buffer-shape", str(tmp_path)]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if not ln.startswith("#")]
    run = read_run(tmp_path / "run.h5")
    y, u = run["profiles"]["y"], run["profiles"]["u"]
    H = 0.05
    text = "[flume]\nmode = \"buffers\"\nlength_H = 8\n" + "\n".join(lines) + "\n"
    case = case_mod.loads(text)
    assert case.flume.buffer_profile == "measured"
    assert case.flume.buffer_velocity == pytest.approx(run["results"]["depth_mean_u"], abs=5e-6)
    shape = np.asarray(case.flume.buffer_shape)
    heights = np.linspace(0, H, len(y) + 1)
    expect = np.interp(heights, y, u)
    expect /= _trapezoid(expect, heights) / H
    np.testing.assert_allclose(shape, expect, atol=6e-6)  # printed to 5 decimals
    assert shape[-1] > 1.1 * shape[0]  # a sheared profile, not a plug
    cfg = scene_from_case(case).params["buffer_profile"]
    assert _trapezoid(np.asarray(cfg), heights) / H == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "H50s2ks"], "not a paper-style name"),
        (["run", "missing.toml"], "does not exist"),
        (["run", "--set", "flow.H=-1"], "flow.H = -1.0 is not allowed"),
        (["check", "--set", "flume.wall_layers=2"], "at least 3 layers"),
        (["plot", "/nonexistent/run"], "does not exist"),
        (["buffer-shape", "/nonexistent/run"], "does not exist"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv: list[str], message: str, capsys) -> None:
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err


def test_unwritable_output_folder(tmp_path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["run", "--out", str(blocker / "sub"), "--quiet", *QUICK]) == EXIT_BAD_INPUT
    assert "cannot be created" in capsys.readouterr().err


def test_python_dash_m() -> None:
    r = subprocess.run([sys.executable, "-m", "sphflume", "--version"], capture_output=True,
                       text=True, check=True)
    assert r.stdout.strip() == "sphflume 0.1.0"


def test_calibrate_controller_writes_hdf5_and_case(tmp_path, capsys) -> None:
    out_case = tmp_path / "calibrated.toml"
    argv = ["calibrate", "H50s2ks10(4)", "--method", "controller", "--out", str(tmp_path / "c"),
            "--write-case", str(out_case), "--set", "run.end_time=4.2", "--set", "run.spinup=4.0",
            "--set", "flume.length_H=2", "--set", "output.frames=false",
            "--set", "flume.ghost_velocity=-0.025"]  # the start asserted below
    rc = main(argv)
    out = capsys.readouterr().out
    assert "calibrated u_g = " in out and "u_g/u* = " in out and "cost:" in out
    with h5py.File(tmp_path / "c" / "run.h5") as f:
        g = f["calibration"].attrs
        u_g = float(g["value"])
        assert g["method"] == "controller"
        converged = bool(g["converged"])
        # converged: the signed outer error of the averaged profile within 0.5 %
        assert converged == (abs(float(g["objective"])) <= 5e-3)
    # exit 0 when the calibration converged, 1 when not (the values are written either way)
    assert rc == (EXIT_OK if converged else EXIT_FAILED)
    assert ("NOT converged" in out) == (not converged)
    assert case_mod.load(out_case).flume.ghost_velocity == pytest.approx(u_g, abs=1e-6)
    # The controller moved u_g from its start (-0.025) in the 0.5-s updates between half the
    # spin-up (2 s) and the freeze (3 s).
    assert u_g != -0.025


def test_calibrate_in_buffers_mode_sets_u_g_then_u_buf(tmp_path, capsys) -> None:
    # Buffers mode: u_g from the periodic 4 H flume of the case, then U_buf from the gauges
    # in the buffered flume; both are written to the run's HDF5 file and to the case.
    out_case = tmp_path / "calibrated.toml"
    argv = ["calibrate", "H50s2ks10(5)", "--method", "controller", "--out", str(tmp_path / "c"),
            "--write-case", str(out_case), "--set", "flume.mode=buffers",
            "--set", "flume.length_H=8", "--set", "run.end_time=2.7", "--set", "run.spinup=2.5",
            "--set", "output.frames=false", "--set", "flume.ghost_velocity=-0.025"]
    rc = main(argv)
    out = capsys.readouterr().out
    assert "calibrated u_g = " in out and "calibrated U_buf = " in out and "gauges: " in out
    with h5py.File(tmp_path / "c" / "buffers" / "run.h5") as f:
        u_g = float(f["calibration"].attrs["value"])
        u_buf = float(f["calibration_buffer_velocity"].attrs["value"])
        converged = (bool(f["calibration"].attrs["converged"])
                     and bool(f["calibration_buffer_velocity"].attrs["converged"]))
        assert f["calibration_buffer_velocity"].attrs["method"] == "buffer_controller"
        assert float(f["results"].attrs["buffer_velocity"]) == u_buf
        assert float(f["results"].attrs["ghost_velocity"]) == pytest.approx(u_g, abs=1e-12)
    assert rc == (EXIT_OK if converged else EXIT_FAILED)
    assert (tmp_path / "c" / "periodic" / "run.h5").exists()
    written = case_mod.load(out_case)
    assert written.flume.ghost_velocity == pytest.approx(u_g, abs=1e-6)
    assert written.flume.buffer_velocity == pytest.approx(u_buf, abs=1e-6)
    assert written.flume.mode == "buffers"
    # The gauge controller acted once (at 1 s, before the freeze at 2 s), and the u_g
    # controller of the periodic step between 1.25 s and its freeze at 2.25 s.
    assert u_buf != pytest.approx(0.3128, abs=1e-6)
    assert u_g != pytest.approx(-0.025, abs=1e-9)


def test_calibrate_u_g_in_the_buffered_flume_itself(tmp_path, capsys) -> None:
    # --ug-flume buffers: the secant runs in the buffered flume, U_buf fixed at the log-law
    # depth mean; if the gauges of the run it settles on hold H within 2 %, U_buf is kept and
    # no further run is made. Both calibrations land in that run's HDF5 file.
    argv = ["calibrate", "H50s2ks10(5)", "--method", "secant", "--max-runs", "2",
            "--ug-flume", "buffers", "--x1", "0.0", "--out", str(tmp_path / "c"),
            "--set", "flume.mode=buffers", "--set", "flume.length_H=8",
            "--set", "run.end_time=0.6", "--set", "run.spinup=0.4", "--set", "output.frames=false",
            "--set", "flume.ghost_velocity=-0.025"]  # the secant's first point asserted below
    rc = main(argv)
    out = capsys.readouterr().out
    assert "u_g, in the buffered flume, U_buf fixed:" in out and "calibrated U_buf = " in out
    runs = sorted((tmp_path / "c" / "buffers-ug").glob("run-*/run.h5"))
    assert len(runs) == 2 and not (tmp_path / "c" / "periodic").exists()
    u_gs, stored = [], 0
    for path in runs:
        with h5py.File(path) as f:
            u_gs.append(float(f["results"].attrs["ghost_velocity"]))
            assert float(f["results"].attrs["buffer_velocity"]) == pytest.approx(0.3128, abs=5e-5)
            if "calibration_buffer_velocity" in f:  # the run the secant settled on
                stored += 1
                assert f["calibration_buffer_velocity"].attrs["method"] == "buffer_kept"
                assert f["calibration"].attrs["method"] == "secant"
                converged = bool(f["calibration"].attrs["converged"])
    assert stored == 1
    assert u_gs == pytest.approx([-0.025, 0.0], abs=1e-12)
    # 2 runs of 0.6 s: the secant stops on its budget unless a run met ftol; U_buf was kept
    assert rc == (EXIT_OK if converged else EXIT_FAILED)


def test_calibrate_u_g_flume_choice_is_checked(tmp_path, capsys) -> None:
    base = ["calibrate", "H50s2ks10(5)", "--out", str(tmp_path / "c"), "--ug-flume", "buffers"]
    assert main([*base, "--method", "controller", "--set", "flume.mode=buffers"]) == EXIT_BAD_INPUT
    assert "over runs" in capsys.readouterr().err
    assert main([*base, "--method", "secant"]) == EXIT_BAD_INPUT  # a periodic case
    assert "needs a buffered case" in capsys.readouterr().err
    assert not list((tmp_path / "c").glob("**/run.h5"))


def test_exit_codes_of_a_failed_run_and_an_interrupt(tmp_path, capsys, monkeypatch) -> None:
    # 1: a run that fails a diagnostic check (a density band far below the flow's level)
    argv = ["run", "H50s2ks10(5)", "--quiet", "--out", str(tmp_path), "--set",
            "run.density_band=1e-5", *QUICK]
    assert main(argv) == EXIT_FAILED
    err = capsys.readouterr().err
    assert "density outside rho0" in err and "Traceback" not in err
    # 130: interrupted outside a run (here: while the command starts)
    from sphflume import cli

    def interrupted(args) -> int:
        raise KeyboardInterrupt

    monkeypatch.setitem(cli._COMMANDS, "info", interrupted)
    assert main(["info"]) == cli.EXIT_INTERRUPTED == 130
    assert capsys.readouterr().err == "sphflume: interrupted\n"
