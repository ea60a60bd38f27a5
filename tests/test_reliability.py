"""Checkpoints and exact restart, kills and signals, run-time diagnostics."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from sphflume import case as case_mod
from sphflume.output import list_checkpoints
from sphflume.runner import RunFailed, RunInterrupted, run_case

QUICK = ["run.end_time=0.3", "run.spinup=0.1", "run.output_interval=0.1",
         "run.checkpoint_interval=0.05", "flume.length_H=2", "run.sample_interval=0.02"]


def _case(*extra: str) -> dict:
    return case_mod.load("H50s2ks10(4)", [*QUICK, *extra])


def _final_state(res) -> dict[str, np.ndarray]:
    sim = res.extra["sim"]
    order = np.argsort(sim.field("id"))
    return {k: sim.field(k)[order].copy() for k in ("position", "velocity", "density", "wall_velocity")}


@pytest.mark.parametrize("bed", ["ghost_velocity", "wall_function", "wall_average_time",
                                 "sps_current"])
def test_restart_is_bitwise_exact(tmp_path, bed: str) -> None:
    # The wall function's filtered reference velocities, the bed's running mean density of
    # numerics.wall_average_time, and the SPS stress carried between evaluations (the
    # default turbulence.stress_update = "lagged") are part of the checkpoint; "current"
    # carries none.
    extra = {"wall_average_time": "numerics.wall_average_time=0.05",
             "sps_current": "turbulence.stress_update='current'"}
    case = _case(extra.get(bed, f"flume.bed='{bed}'"))
    straight = run_case(case, tmp_path / "a", quiet=True)
    with pytest.raises(RunInterrupted, match="checkpoint was written"):
        run_case(case, tmp_path / "b", quiet=True, max_steps=700)
    assert list_checkpoints(tmp_path / "b")
    from sphflume.output import read_checkpoint

    before = float(read_checkpoint(list_checkpoints(tmp_path / "b")[-1])["loop"]["wall_seconds"])
    resumed = run_case(case, tmp_path / "b", quiet=True, resume=True)
    assert resumed.steps == straight.steps
    # The wall time reported counts the steps before the resume too.
    assert 0 < before < resumed.wall_seconds
    a, b = _final_state(straight), _final_state(resumed)
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    # Probe accumulators and time series continue exactly too.
    for k in ("u", "tau_sps", "tau_resolved", "count"):
        assert np.array_equal(straight.profiles[k], resumed.profiles[k], equal_nan=True), k
    with h5py.File(straight.path) as fa, h5py.File(resumed.path) as fb:
        assert np.array_equal(fa["probes/time"][()], fb["probes/time"][()])
        assert np.array_equal(fa["probes/gauges"][()], fb["probes/gauges"][()], equal_nan=True)
        assert sorted(fa["frames"]) == sorted(fb["frames"])
        if bed == "wall_function":
            ua, ub = fa["probes/bed_friction_velocity"][()], fb["probes/bed_friction_velocity"][()]
            assert ua.shape == (len(fa["probes/time"]), 2) and (ua > 0).all()
            assert np.array_equal(ua, ub)
        else:
            assert "bed_friction_velocity" not in fa["probes"]
    # Only the last two checkpoints are kept.
    assert len(list_checkpoints(tmp_path / "b")) <= 2


def test_resume_on_another_thread_count(tmp_path) -> None:
    # run_case(resume=True, threads=N) continues a run on N threads, the case stored in the
    # checkpoint otherwise kept. This flume (30 H, 5625 particles) is above the engine's
    # parallel threshold (min_parallel_particles = 5000), so the resumed part runs its loops
    # on 2 threads; gather-only loops with a static schedule make it end bitwise where the
    # uninterrupted 1-thread run does.
    from sphflume import _core
    from sphflume.simulation import set_threads

    settings = ["flume.length_H=30", "run.end_time=0.03", "run.spinup=0.01",
                "run.checkpoint_interval=0.01", "run.output_interval=0.03", "run.threads=1"]
    case = case_mod.load("H50s2ks10(4)", settings)
    try:
        straight = run_case(case, tmp_path / "a", quiet=True)
        sim = straight.extra["sim"]
        assert sim.size > sim.config.min_parallel_particles
        with pytest.raises(RunInterrupted):
            run_case(case, tmp_path / "b", quiet=True, max_steps=80)
        resumed = run_case(None, tmp_path / "b", quiet=True, resume=True, threads=2)
        assert _core.max_threads() == (2 if _core.openmp else 1)
    finally:
        set_threads(0)
    assert resumed.case.run.threads == 2 and resumed.steps == straight.steps
    a, b = _final_state(straight), _final_state(resumed)
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    for k in ("u", "tau_sps", "tau_total"):
        assert np.array_equal(straight.profiles[k], resumed.profiles[k], equal_nan=True), k
    with h5py.File(list_checkpoints(tmp_path / "b")[-1]) as f:
        assert case_mod.loads(f.attrs["case_toml"]).run.threads == 2
    with pytest.raises(ValueError, match="threads = -1"):
        run_case(_case(), tmp_path / "c", quiet=True, threads=-1)


def test_restart_with_both_controllers_is_bitwise_exact(tmp_path) -> None:
    # A buffered flume with the u_g and the U_buf controllers, stopped mid-spin-up and
    # resumed with fresh controllers: their states, U_buf and the fields continue exactly.
    from sphflume.calibration import IntegratingController
    from sphflume.flume_calibration import BufferVelocityHook, GhostVelocityHook

    settings = ["flume.mode=buffers", "flume.length_H=6", "numerics.dp=0.005",
                "run.end_time=0.5", "run.spinup=0.4", "run.checkpoint_interval=0.1",
                "run.sample_interval=0.02", "output.frames=false"]

    def controllers():
        ug = IntegratingController(0.0, 0.1, u_min=-0.3, u_max=0.3, interval=0.05,
                                     freeze_time=0.35, initial=-0.025)
        ub = IntegratingController(0.0, 0.2, u_min=0.1, u_max=0.5, interval=0.05,
                                     freeze_time=0.35, initial=0.3128)
        return ug, ub

    case = case_mod.load("H50s2ks10", settings)
    ug_a, ub_a = controllers()
    def hooks(ug, ub):
        return [GhostVelocityHook(ug, case), BufferVelocityHook(ub, case)]

    straight = run_case(case, tmp_path / "a", quiet=True, hooks=hooks(ug_a, ub_a))
    ug_b, ub_b = controllers()
    with pytest.raises(RunInterrupted):
        # 750 of the run's ~1170 steps (CFL 0.4)
        run_case(case, tmp_path / "b", quiet=True, hooks=hooks(ug_b, ub_b), max_steps=750)
    ug_c, ub_c = controllers()
    resumed = run_case(case, tmp_path / "b", quiet=True, resume=True, hooks=hooks(ug_c, ub_c))
    assert ub_a.value != 0.3128 and ug_a.value != -0.025  # both acted
    assert ub_c.history == ub_a.history and ug_c.history == ug_a.history
    assert resumed.extra["sim"].buffer_velocity == straight.extra["sim"].buffer_velocity == ub_a.value
    a, b = _final_state(straight), _final_state(resumed)
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def _spawn_run(folder, *extra: str) -> subprocess.Popen:
    args = [sys.executable, "-m", "sphflume", "run", "H50s2ks10(4)", "--out", str(folder), "--quiet"]
    for s in (*QUICK, "run.end_time=5.0", *extra):
        args += ["--set", s]
    err = open(folder.parent / f"{folder.name}.stderr", "w")  # noqa: SIM115 - closed by the caller
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=err, text=True)
    proc.errfile = err  # type: ignore[attr-defined]
    return proc


def _stderr(folder, proc: subprocess.Popen) -> str:
    proc.errfile.close()  # type: ignore[attr-defined]
    return (folder.parent / f"{folder.name}.stderr").read_text()


def _wait_for_checkpoint(folder, proc: subprocess.Popen, n: int = 1, timeout: float = 120) -> None:
    t0 = time.time()
    while len(list(folder.glob("checkpoints/ckpt-*.h5"))) < n:
        assert proc.poll() is None, _stderr(folder, proc)
        assert time.time() - t0 < timeout
        time.sleep(0.1)


def test_sigkill_loses_at_most_one_interval_and_output_stays_readable(tmp_path) -> None:
    rng = np.random.default_rng()
    proc = _spawn_run(tmp_path)
    _wait_for_checkpoint(tmp_path, proc, 2)
    time.sleep(float(rng.uniform(0.0, 2.0)))
    # The simulated time reached just before the kill, from the probe series on disk.
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _stderr(tmp_path, proc)
    with h5py.File(tmp_path / "run.h5", "r") as f:
        t_reached = float(f["probes/time"][-1, 0])
        assert f["probes/gauges"].shape[0] == f["probes/time"].shape[0]
        nframes = len(f["frames"])
    root = ET.parse(tmp_path / "run.xdmf").getroot()
    assert len(root.findall(".//Grid/Grid")) == nframes
    cps = list_checkpoints(tmp_path)
    with h5py.File(cps[-1]) as f:
        t_ckpt = float(f.attrs["time"])
    # checkpoint_interval = 0.05 s simulated; sample_interval 0.02 s.
    assert t_reached - t_ckpt <= 0.05 + 0.02 + 1e-9
    with h5py.File(cps[-1]) as f:
        step_ckpt = int(f.attrs["step"])
    # Resuming continues from the newest checkpoint (here for 100 more steps).
    with pytest.raises(RunInterrupted):
        run_case(None, tmp_path, quiet=True, resume=True, max_steps=100)
    with h5py.File(list_checkpoints(tmp_path)[-1]) as f:
        assert int(f.attrs["step"]) == step_ckpt + 100
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert float(f["probes/time"][-1, 0]) >= t_ckpt


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_sigterm_write_a_checkpoint_and_exit_3(tmp_path, sig) -> None:
    proc = _spawn_run(tmp_path)
    _wait_for_checkpoint(tmp_path, proc, 1)
    before = {p.name for p in list_checkpoints(tmp_path)}
    proc.send_signal(sig)
    proc.wait(timeout=60)
    err = _stderr(tmp_path, proc)
    assert proc.returncode == 3, err
    assert "checkpoint was written" in err and "--resume" in err
    # The checkpoint of the step the run stopped at exists (it may coincide with a periodic
    # one when the signal lands right after it, so compare by step, not by new file names).
    import re

    step = int(re.search(r"step (\d+)", err).group(1))
    after = {p.name for p in list_checkpoints(tmp_path)}
    assert f"ckpt-{step:010d}.h5" in after, (step, sorted(after), sorted(before))
    h5py.File(tmp_path / "run.h5", "r").close()


def test_diagnostics_stop_with_one_clear_message(tmp_path) -> None:
    # A density band far below the flow's acoustic level fails at the first check.
    with pytest.raises(RunFailed) as info:
        run_case(_case("run.density_band=1e-5"), tmp_path, quiet=True)
    msg = str(info.value)
    assert "run stopped at step 50" in msg and "density outside rho0" in msg
    assert "worst particles: id " in msg and "last frame written" in msg
    with h5py.File(tmp_path / "run.h5", "r") as f:
        last = sorted(f["frames"])[-1]
        assert int(f["frames"][last].attrs["step"]) == 50


def test_diagnostics_catch_a_blow_up(tmp_path) -> None:
    from sphflume import diagnostics
    from sphflume.flume import scene_from_case
    from sphflume.simulation import Simulation

    case = _case()
    sim = Simulation.from_scene(scene_from_case(case))
    limits = diagnostics.Limits(bed_y=0.0, bed_tolerance=0.002, x_range=(-0.006, 0.106), y_max=0.15)
    assert diagnostics.check(sim, limits) is None
    ids = sim.field("id")
    fluid = np.nonzero(sim.is_fluid)[0]
    pos = sim.field("position")
    pos[fluid[3], 1] = -0.01  # through the bed
    fail = diagnostics.check(sim, limits)
    assert fail is not None and "inside or below the bed" in fail.what
    assert fail.ids[0] == int(ids[fluid[3]])
    pos[fluid[3], 1] = 0.02
    sim.field("velocity")[fluid[5], 0] = np.nan
    fail = diagnostics.check(sim, limits)
    assert fail is not None and "non-finite values (velocity of 1)" in fail.what
    assert fail.ids == [int(ids[fluid[5]])]


class _NaNVelocity:
    """A hook that gives one fluid particle an absurd density (1e-300 kg/m^3, finite and
    positive, so the API accepts it) at ``at`` s: its pressure term overflows in the engine."""

    name = "nan_velocity"

    def __init__(self, at: float) -> None:
        self.at, self.done, self.id = at, False, -1

    def on_sample(self, sim, sample) -> None:
        if not self.done and sample.time >= self.at:
            i = int(np.nonzero(sim.is_fluid)[0][7])
            self.id = int(sim.field("id")[i])
            sim.field("density")[i] = 1e-300
            self.done = True

    def state(self) -> dict:
        return {}

    def load_state(self, st) -> None:
        pass


def test_a_nan_born_mid_run_is_named_by_field_and_particle(tmp_path) -> None:
    # The overflow makes accelerations, then velocities, then positions non-finite; the run
    # stops (in the neighbour search or at the next check) with a message that names the
    # fields in that order, the origin in the pair forces, and the worst particles.
    hook = _NaNVelocity(0.1)
    with pytest.raises(RunFailed) as err:
        run_case(_case(), tmp_path, quiet=True, hooks=[hook])
    msg = str(err.value)
    assert "fluid particles have non-finite values (velocity of" in msg, msg
    assert "the pair forces diverged" in msg and "worst particles: id " in msg, msg
    assert "last frame written" in msg, msg


# -- output folders, checkpoints and write failures ---------------------------------------


def test_a_second_run_into_a_busy_folder_is_refused_and_the_first_survives(tmp_path) -> None:
    folder = tmp_path / "F"
    folder.mkdir()
    first = _spawn_run(folder)
    _wait_for_checkpoint(folder, first, 1)
    args = [sys.executable, "-m", "sphflume", "run", "H50s2ks10(4)", "--out", str(folder),
            "--quiet", "--overwrite", "--set", "run.end_time=0.3", "--set", "run.spinup=0.1"]
    second = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert second.returncode == 2, second.stderr
    assert f"'{folder}' is in use by another run (pid {first.pid})" in second.stderr
    assert "Traceback" not in second.stderr
    first.send_signal(signal.SIGINT)
    first.wait(timeout=60)
    err = _stderr(folder, first)
    assert first.returncode == 3, err
    with h5py.File(folder / "run.h5", "r") as f:  # the first run's file is whole
        assert f["probes/time"].shape[0] > 0 and len(f["frames"]) >= 1


def test_a_used_folder_is_refused_unless_overwrite_and_resume_checks_the_case(tmp_path) -> None:
    folder = tmp_path / "F"
    a = _case("run.end_time=0.1", "run.spinup=0.05")
    b = _case("flow.ks=0.002", "run.end_time=0.1", "run.spinup=0.05")
    run_case(a, folder, quiet=True)
    with pytest.raises(ValueError, match=r"holds another run .*--overwrite"):
        run_case(b, folder, quiet=True)
    with pytest.raises(RunInterrupted):
        run_case(b, folder, quiet=True, overwrite=True, max_steps=200)
    # the old case's checkpoints are gone; the ones there are b's
    for p in list_checkpoints(folder):
        with h5py.File(p) as f:
            assert case_mod.loads(f.attrs["case_toml"]).flow.ks == 0.002
    with pytest.raises(ValueError, match="holds another case"):
        run_case(a, folder, quiet=True, resume=True)
    res = run_case(None, folder, quiet=True, resume=True)
    assert res.case.flow.ks == 0.002
    assert main_exit(["run", "H50s2ks10(4)", "--out", str(folder), "--quiet"]) == 2


def main_exit(argv: list[str]) -> int:
    from sphflume.cli import main

    return main(argv)


class _SignalAtTheEnd:
    """A hook that sends SIGINT to this process at the sample taken at the end time: the
    signal lands after the last step, as one arriving during the last chunk of steps does."""

    name = "signal"

    def __init__(self, end_time: float) -> None:
        self.end_time = end_time

    def on_sample(self, sim, sample) -> None:
        if sample.time >= self.end_time - 1e-12:
            os.kill(os.getpid(), signal.SIGINT)

    def state(self) -> dict:
        return {}

    def load_state(self, state: dict) -> None:
        pass


def test_a_signal_in_the_last_chunk_still_writes_the_results(tmp_path) -> None:
    case = _case("run.end_time=0.06", "run.spinup=0.02")
    with pytest.raises(RunInterrupted, match="the run is complete and its results are written"):
        run_case(case, tmp_path, quiet=True, hooks=[_SignalAtTheEnd(0.06)])
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert float(f["results"].attrs["end_time"]) >= 0.06 - 1e-12
        assert np.isfinite(f["profiles/u"][()]).any()
    with h5py.File(list_checkpoints(tmp_path)[-1]) as f:
        assert float(f.attrs["time"]) >= 0.06 - 1e-12


def _interrupted_run(folder, case) -> None:
    # 250 steps of 3.4e-4 s (CFL 0.4): 0.086 s, past the checkpoints at 0.03 and 0.06 s
    with pytest.raises(RunInterrupted):
        run_case(case, folder, quiet=True, max_steps=250)
    assert len(list_checkpoints(folder)) == 2


DAMAGE_CASE = ["run.end_time=0.12", "run.spinup=0.05", "run.checkpoint_interval=0.03"]


@pytest.fixture(scope="module")
def interrupted_and_straight(tmp_path_factory):
    """An uninterrupted run and the same run stopped after 250 steps (two checkpoints)."""
    root = tmp_path_factory.mktemp("damage")
    case = _case(*DAMAGE_CASE)
    straight = run_case(case, root / "straight", quiet=True)
    _interrupted_run(root / "stopped", case)
    return root / "stopped", _final_state(straight), straight.profiles["u"]


@pytest.mark.parametrize("seed", range(6))
def test_a_damaged_checkpoint_is_skipped_for_the_one_before(tmp_path, seed: int,
                                                            interrupted_and_straight) -> None:
    # 4 KB of random bytes at a random offset of the newest checkpoint: it is unreadable, fails
    # its checksum, or (bytes in unused space) stays intact; in every case the resumed run ends
    # bitwise where the uninterrupted one does.
    import shutil

    stopped, state, u = interrupted_and_straight
    folder = tmp_path / "run"
    shutil.copytree(stopped, folder)
    (folder / ".lock").unlink(missing_ok=True)
    newest = list_checkpoints(folder)[-1]
    rng = np.random.default_rng(seed)
    data = bytearray(newest.read_bytes())
    at = int(rng.integers(0, len(data) - 4096))
    data[at:at + 4096] = rng.integers(0, 256, 4096, dtype=np.uint8).tobytes()
    newest.write_bytes(bytes(data))
    resumed = run_case(None, folder, quiet=True, resume=True)
    b = _final_state(resumed)
    for k in state:
        assert np.array_equal(state[k], b[k]), k
    assert np.array_equal(u, resumed.profiles["u"], equal_nan=True)


def test_nan_in_the_state_or_a_missing_group_is_caught(tmp_path, capsys) -> None:
    case = _case("run.end_time=0.12", "run.spinup=0.05", "run.checkpoint_interval=0.03")
    _interrupted_run(tmp_path, case)
    older, newest = list_checkpoints(tmp_path)
    with h5py.File(newest, "a") as f:
        f["state/velocity"][0, 0] = np.nan
    with h5py.File(older, "a") as f:
        del f["accumulator"]
    with pytest.raises(ValueError, match="no intact checkpoint"):
        run_case(None, tmp_path, quiet=True, resume=True)
    err = capsys.readouterr().err
    assert "fails its checksum" in err and "trying the one before" in err


def test_a_missing_or_cut_run_file_is_refused_on_resume(tmp_path) -> None:
    case = _case("run.end_time=0.12", "run.spinup=0.05", "run.checkpoint_interval=0.03")
    _interrupted_run(tmp_path, case)
    with h5py.File(tmp_path / "run.h5", "a") as f:
        for ds in f["probes"].values():
            ds.resize(2, axis=0)
    with pytest.raises(ValueError, match="is cut: 2 probe samples"):
        run_case(None, tmp_path, quiet=True, resume=True)
    (tmp_path / "run.h5").unlink()
    with pytest.raises(ValueError, match=r"run\.h5. is missing.*--overwrite"):
        run_case(None, tmp_path, quiet=True, resume=True)


def test_a_file_size_limit_gives_exit_4_one_message_and_a_readable_file(tmp_path) -> None:
    import resource

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (100 * 1024, 100 * 1024))

    args = [sys.executable, "-m", "sphflume", "run", "H50s2ks10(5)", "--quiet", "--out",
            str(tmp_path), "--set", "run.end_time=0.5", "--set", "run.spinup=0.2",
            "--set", "run.output_interval=0.05", "--set", "run.threads=1"]
    r = subprocess.run(args, capture_output=True, text=True, timeout=300, preexec_fn=limit)
    assert r.returncode == 4, r.stderr
    assert r.stderr.count("\n") == 1 and "file-size limit" in r.stderr
    with h5py.File(tmp_path / "run.h5", "r") as f:
        n = len(f["frames"])
        assert n >= 1 and f["frames"][sorted(f["frames"])[-1]]["position"].shape[1] == 2
        assert f["probes/time"].shape[0] == f["probes/gauges"].shape[0] > 0


class _NaNAtTheEnd(_SignalAtTheEnd):
    """A hook that spoils the measurements from ``end_time`` on (their velocities become NaN)."""

    name = "nan"

    def on_sample(self, sim, sample) -> None:
        if sample.time >= self.end_time - 1e-12:
            sample.snapshot["velocity"][:] = np.nan


def test_undefined_results_end_with_run_failed(tmp_path) -> None:
    case = _case("run.end_time=0.05", "run.spinup=0.03")  # one sample in the window, at 0.04
    with pytest.raises(RunFailed, match="results are undefined: the profile error"):
        run_case(case, tmp_path, quiet=True, hooks=[_NaNAtTheEnd(0.03)])
    with h5py.File(tmp_path / "run.h5") as f:  # written, for inspection
        assert np.isnan(f["profiles/u"][()]).all()


def test_a_signal_before_the_first_step_gives_exit_130_or_a_checkpoint(tmp_path, monkeypatch,
                                                                       capsys) -> None:
    import sphflume.case
    import sphflume.runner
    from sphflume.cli import EXIT_INTERRUPTED, EXIT_STOPPED, main

    real_load, real_scene = sphflume.case.load, sphflume.runner.scene_from_case

    def load_then_signal(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # while the case is read: before any run
        return real_load(*args, **kwargs)

    monkeypatch.setattr(sphflume.case, "load", load_then_signal)
    assert main(["run", "H50s2ks10(5)", "--quiet", "--out", str(tmp_path / "a")]) == EXIT_INTERRUPTED
    assert capsys.readouterr().err == "sphflume: interrupted\n"
    assert not (tmp_path / "a").exists()
    monkeypatch.setattr(sphflume.case, "load", real_load)

    def scene_then_signal(case):
        os.kill(os.getpid(), signal.SIGTERM)  # while the flume is built: inside the run
        return real_scene(case)

    monkeypatch.setattr(sphflume.runner, "scene_from_case", scene_then_signal)
    argv = ["run", "H50s2ks10(5)", "--quiet", "--out", str(tmp_path / "b"), "--set",
            "flume.length_H=2"]
    assert main(argv) == EXIT_STOPPED
    assert "by signal 15" in capsys.readouterr().err
    with h5py.File(list_checkpoints(tmp_path / "b")[-1]) as f:
        assert int(f.attrs["step"]) == 0


@pytest.mark.parametrize("delay", [0.15, 0.3, 0.5])
def test_a_signal_while_the_command_loads_gives_exit_130_and_no_traceback(delay: float) -> None:
    # The console script's launcher (_sphflume_launch) catches a Ctrl-C while numpy, h5py and
    # the engine load. A signal before the interpreter itself is up kills the process
    # (returncode -2), one after the import reaches the command's own handler (also 130);
    # a fast machine may have finished `info` (0). None of them prints a traceback.
    from pathlib import Path

    exe = Path(sys.executable).with_name("sphflume")
    proc = subprocess.Popen([str(exe), "info"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode in (130, -signal.SIGINT, 0), (proc.returncode, err)
    assert "Traceback" not in err, err
    if proc.returncode == 130:
        assert err.strip().endswith("sphflume: interrupted"), err


def test_stations_tile_the_main_profile_and_resume_exactly(tmp_path) -> None:
    # Two stations whose windows tile the 2 H periodic flume see every particle of the main
    # profile's window once: their count-weighted mean is the main profile (to round-off).
    # Their accumulators are in the checkpoint, so a resumed run ends with the same ones.
    case = _case("run.stations_H=[0.5, 1.5]", "run.station_width_H=1.0")
    straight = run_case(case, tmp_path / "a", quiet=True)
    st = straight.extra["stations"]
    assert sorted(st) == [0.5, 1.5]
    c1, c2 = st[0.5]["count"], st[1.5]["count"]
    assert (c1 > 0).all() and (c2 > 0).all()
    combined = (c1 * st[0.5]["u"] + c2 * st[1.5]["u"]) / (c1 + c2)
    np.testing.assert_allclose(combined, straight.profiles["u"], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(c1 + c2, straight.profiles["count"])
    with h5py.File(straight.path) as f:
        assert np.array_equal(f["stations/0.5H/u"][()], st[0.5]["u"])
        assert f["stations/1.5H"].attrs["mre_main"] == pytest.approx(st[1.5]["errors"]["main"])
    with pytest.raises(RunInterrupted):
        run_case(case, tmp_path / "b", quiet=True, max_steps=700)
    resumed = run_case(case, tmp_path / "b", quiet=True, resume=True)
    for x in (0.5, 1.5):
        assert np.array_equal(resumed.extra["stations"][x]["u"], st[x]["u"])


def test_station_windows_must_fit_the_flume() -> None:
    with pytest.raises(case_mod.CaseError, match=r"run\.stations_H"):
        _case("run.stations_H=[0.2]", "run.station_width_H=1.0")
    # auto: none in a periodic flume, 10-40 H in the 50 H buffered one
    from sphflume.flume import station_windows

    assert station_windows(_case()) == []
    buffered = case_mod.load("H50s2ks10(4)", ["flume.mode=buffers", "flume.length_H=50"])
    assert [x for x, _ in station_windows(buffered)] == [10.0, 20.0, 30.0, 40.0]


def test_resume_of_a_checkpoint_written_before_a_key_was_added(tmp_path) -> None:
    # A run in progress survives an upgrade that adds case keys: its checkpoint and run file
    # hold the older key set (here: without run.stations_H and run.station_width_H), which
    # reads as the new defaults, and the resume continues it (it once refused every
    # checkpoint: "its case does not match its hash").
    from sphflume.output import read_checkpoint
    from sphflume.output.hdf5 import checksum

    case = _case()
    with pytest.raises(RunInterrupted):
        run_case(case, tmp_path, quiet=True, max_steps=700)

    def older(text: str) -> str:
        lines = [ln for ln in text.splitlines() if not ln.startswith(("stations_H", "station_width_H"))]
        assert len(lines) == len(text.splitlines()) - 2
        return "\n".join(lines) + "\n"

    for p in list_checkpoints(tmp_path):
        ck = read_checkpoint(p)
        groups = {k: v for k, v in ck.items() if k not in ("case_toml", "case_hash", "time", "step")}
        text = older(ck["case_toml"])
        with h5py.File(p, "a") as f:
            f.attrs["case_toml"] = text
            f.attrs["checksum"] = checksum(text, groups)
    with h5py.File(tmp_path / "run.h5", "a") as f:
        f.attrs["case_toml"] = older(str(f.attrs["case_toml"]))
    resumed = run_case(case, tmp_path, quiet=True, resume=True)
    straight = run_case(case, tmp_path / "a", quiet=True)
    assert resumed.steps == straight.steps
    a, b = _final_state(straight), _final_state(resumed)
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_progress_of_a_resumed_run_counts_from_where_it_resumed(monkeypatch, capsys) -> None:
    """A run resumed at t = 6 s after 38,000 steps: 1,000 steps in 50 s of wall time are
    20 steps/s, and the remaining 1.5 s take 150 s more (not the whole run's 38,000 steps
    over 50 s, nor 8 s / 6.5 s of the wall)."""
    from sphflume import runner

    clock = iter([100.0, 150.0])
    monkeypatch.setattr(runner.time, "perf_counter", lambda: next(clock))
    p = runner._Progress(8.0, quiet=False, t_start=6.0, steps_start=38_000)
    p.tty, p.bar = False, None
    p.update(6.5, 39_000)
    out = capsys.readouterr().out
    assert "20 steps/s" in out and "ETA 150 s" in out, out
