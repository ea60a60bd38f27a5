"""Checkpoints and exact restart, kills and signals, run-time diagnostics."""

from __future__ import annotations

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


def test_restart_is_bitwise_exact(tmp_path) -> None:
    straight = run_case(_case(), tmp_path / "a", quiet=True)
    with pytest.raises(RunInterrupted, match="checkpoint was written"):
        run_case(_case(), tmp_path / "b", quiet=True, max_steps=700)
    assert list_checkpoints(tmp_path / "b")
    resumed = run_case(_case(), tmp_path / "b", quiet=True, resume=True)
    assert resumed.steps == straight.steps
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

    settings = ["flume.length_H=30", "run.end_time=0.05", "run.spinup=0.02",
                "run.checkpoint_interval=0.02", "run.output_interval=0.05", "run.threads=1"]
    case = case_mod.load("H50s2ks10(4)", settings)
    try:
        straight = run_case(case, tmp_path / "a", quiet=True)
        sim = straight.extra["sim"]
        assert sim.size > sim.config.min_parallel_particles
        with pytest.raises(RunInterrupted):
            run_case(case, tmp_path / "b", quiet=True, max_steps=120)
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
        run_case(case, tmp_path / "b", quiet=True, hooks=hooks(ug_b, ub_b), max_steps=1500)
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
        run_case(_case(), tmp_path, quiet=True, resume=True, max_steps=100)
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
    assert fail is not None and "non-finite" in fail.what and fail.ids == [int(ids[fluid[5]])]
