"""The case grid on Dask: grid files, a tiny sweep through a LocalCluster, a failing case,
resumption after SIGKILL, the paper's grid."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sphflume import sweep

# dp = 5 mm, 0.2 s runs averaged over the last 0.1 s: a few seconds per run.
TINY = """
[sweep]
H = [0.05]
s = [0.002]
ks = [0.01, 0.002]
dp = [0.005]
mode = ["calibrate", "fixed"]
protocol = ["tiny"]
ghost_velocity = [-0.025]
"run.density_band" = [0.05, 0.0001]
# The calibrations run with the usual density check; one fixed run with a check so tight
# (|rho/rho0 - 1| <= 1e-4, where the hydrostatic start alone spans rho g H/c0^2 = 1 %)
# that it must fail.
filters = ["(mode == 'calibrate' and density_band > 0.01) or (mode == 'fixed' and density_band < 0.01 and ks > 0.005)"]
set = ["output.frames=false"]
max_runs = {max_runs}

[protocol.tiny]
end_time = 0.2
spinup = 0.1
"""


def _grid(tmp_path: Path, max_runs: int = 2) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY.format(max_runs=max_runs))
    return p


def test_grid_expansion_filters_and_names(tmp_path):
    grid = sweep.load_grid(_grid(tmp_path))
    specs = grid.cases()
    names = [s.name for s in specs]
    assert names == ["H50s2ks10(5)-calibrate-tiny-density_band=0.05",
                     "H50s2ks10(5)-fixed-tiny-ug-0.025-density_band=0.0001",
                     "H50s2ks2(5)-calibrate-tiny-density_band=0.05"]
    for s in specs:
        assert s.end_time == 0.2 and s.spinup == 0.1
        assert "run.threads=1" in s.overrides
        # every row records the CFL number of its runs: the flume's default, or the grid's
        assert sweep.base_row(s)["cfl"] == 0.4
    pinned = sweep.load_grid(Path(__file__).parents[1] / "cases/grids/paper_dp4_subcritical.toml")
    assert {sweep.base_row(s)["cfl"] for s in pinned.cases()} == {0.2}  # as its table was run


def test_paper_grid_counts(tmp_path):
    p = tmp_path / "paper.toml"
    p.write_text(sweep.paper_grid_text())
    specs = sweep.load_grid(p).cases()
    # physics.md §11: 108 cases; the condition 0.25 ks < dp removes ks = 10 mm at dp = 2 mm
    assert len(specs) == 108 - 9
    conditions = {(s.inputs["H"], s.inputs["s"], s.inputs["ks"]) for s in specs}
    assert len(conditions) == 36
    regimes = [sweep.base_row(s)["regime"] for s in specs]
    assert regimes.count("smooth") == 27 and regimes.count("transitional") == 39
    assert regimes.count("rough") == 42 - 9
    committed = Path(__file__).parents[1] / "cases" / "grids" / "paper_dp4.toml"
    dp4 = sweep.load_grid(committed).cases()
    assert len(dp4) == 36 and {s.inputs["dp"] for s in dp4} == {0.004}


def test_protocol_lags_lengthen_the_spinup():
    g = sweep.parse_grid({"sweep": {"H": 0.05, "s": 0.001, "ks": 0.00005, "dp": 0.004,
                                    "protocol": "steady"},
                          "protocol": {"steady": {"end_time": 8.0, "spinup": 6.0, "lags": 2.0}}})
    (spec,) = g.cases()
    T = sweep.dimensionless(0.05, 0.001, 0.00005, 0.004)["lag_time"]
    assert pytest.approx(0.447 / (2 * 9.81 * 0.001), rel=0.01) == T  # physics.md §11.1 U
    assert spec.spinup == pytest.approx(2 * T) and spec.end_time == pytest.approx(2 * T + 2)


@pytest.mark.parametrize("text, message", [
    ("[sweep]\nH = [0.05]\nfoo = [1]\n", "unknown key sweep.foo"),
    ("[sweep]\nH = [-0.05]\n", "positive"),
    ("[sweep]\nmode = ['guess']\n", "sweep.mode"),
    ("[sweep]\nprotocol = ['long']\n", "no [protocol.long]"),
    ("[sweep]\nfilters = ['__import__(\"os\")']\n", "not allowed"),
    ("[sweep]\nfilters = ['depth > 1']\n", "unknown name 'depth'"),
    ("[sweep]\ndp = [0.02]\n", "invalid"),
    ("[sweep]\n'numerics.bogus' = [1]\n", "no case key"),
    ("[sweep]\nformula = 'nope.json'\n", "no formula file"),
    ("[sweep]\n'run.end_time' = [2.0]\n", "from the protocol"),
])
def test_grid_errors(tmp_path, text, message):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(sweep.GridError, match=message.replace("[", r"\[").replace("(", r"\(")):
        sweep.load_grid(p).cases()


def test_tiny_sweep_on_a_local_cluster(tmp_path):
    """Three cases on a two-worker cluster: two calibrations and one run that fails a
    check; the table, the failure's message, the figures; a second sweep recomputes
    nothing."""
    import logging

    from distributed import LocalCluster

    grid = sweep.load_grid(_grid(tmp_path))
    out = tmp_path / "out"
    # An existing cluster, reached by its address as with --scheduler (the sweep's own
    # LocalCluster is the SIGKILL test's).
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, memory_limit="1GiB",
                      dashboard_address=":0", silence_logs=logging.ERROR) as cluster:
        rows = sweep.run_sweep(grid, out, scheduler=cluster.scheduler_address, quiet=True)
        assert len(cluster.workers) == 2  # the sweep leaves a cluster it did not start
    by_name = {r["name"]: r for r in rows}
    failed = by_name["H50s2ks10(5)-fixed-tiny-ug-0.025-density_band=0.0001"]
    assert failed["status"] == "failed"
    assert "RunFailed" in failed["error"] and "density" in failed["error"]
    for name in ("H50s2ks10(5)-calibrate-tiny-density_band=0.05",
                 "H50s2ks2(5)-calibrate-tiny-density_band=0.05"):
        r = by_name[name]
        assert r["status"] in ("done", "not_converged"), r["error"]
        assert r["runs"] == 2 and r["runs_reused"] == 0  # the run budget, all computed
        # a real run: the profile is close to the log law in the outer flow (the log-law
        # start, 0.2 s), the gauges hold the depth within 2 % (the paper's criterion)
        assert r["mre_main"] < 0.05 and r["max_gauge_error"] < 0.02
        assert r["u_g_over_u_star"] == pytest.approx(r["u_g"] / r["u_star"])
        assert Path(r["run_file"]).is_file()
        assert r["wall_seconds"] > 0 and r["particles"] > 0
    table = sweep.read_table(out / "results.csv")
    assert [t["name"] for t in table] == [r["name"] for r in rows]
    assert math.isclose(table[0]["Re_star"], 313.2, rel_tol=1e-3)  # physics.md §8
    assert table[0]["regime"] == "rough" and table[2]["regime"] == "transitional"
    # the ghost-velocity bed: turbulence.sps_form = auto resolves to the stress form
    assert {(t["bed"], t["sps_form"]) for t in table if t["status"] != "failed"} == {
        ("ghost_velocity", "stress")}
    assert (out / "mre_by_zone.png").stat().st_size > 0
    assert (out / "ug_vs_inputs.png").stat().st_size > 0
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("cases/*/run-*/run.h5")}
    assert len(stamps) == 4
    again = sweep.run_sweep(grid, out, quiet=True, figures=False)  # starts no cluster
    assert [r["status"] for r in again] == [r["status"] for r in rows]
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps


def _run_stamp(path: Path) -> tuple[str, float, int]:
    """When the run file was created, and its run's measured wall time and steps: a run
    made again differs (the file's mtime does not tell: the calibration's result is added
    to the reported run's file)."""
    import h5py

    with h5py.File(path, "r") as f:
        r = f["results"].attrs
        return str(f.attrs["created"]), float(r["wall_seconds"]), int(r["steps"])


def test_sweep_resumes_after_sigkill(tmp_path):
    """The sweep (a real process) is killed with SIGKILL while the second run of a
    calibration is in flight; the rerun reads the finished run, does not run it again, and
    completes the calibration."""
    # Runs of 0.4 s (the tiny protocol's 0.2 s at CFL 0.4 could end within the half second
    # the test waits before the kill).
    grid_text = TINY.format(max_runs=3).replace("ks = [0.01, 0.002]", "ks = [0.01]").replace(
        'mode = ["calibrate", "fixed"]', 'mode = ["calibrate"]').replace(
        "end_time = 0.2", "end_time = 0.4").replace("spinup = 0.1", "spinup = 0.2")
    grid = tmp_path / "one.toml"
    grid.write_text(grid_text)
    out = tmp_path / "out"
    case_dir = out / "cases" / "H50s2ks10(5)-calibrate-tiny-density_band=0.05"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "sphflume", "sweep", str(grid), "--workers", "1",
           "--memory-limit", "1GiB", "--out", str(out), "--quiet"]
    log = tmp_path / "sweep.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=fh,
                                stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while not (case_dir / "run-01").exists():
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "the second run never started"
            time.sleep(0.05)
        time.sleep(0.5)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        assert proc.returncode == -signal.SIGKILL
        assert not (case_dir / "result.json").exists()
        first = case_dir / "run-00" / "run.h5"
        stamp = _run_stamp(first)
        # The kill took the worker processes with it (they exit when their nanny's pipe
        # closes); had one lived on, the case lock would make the rerun wait for it.
        rerun = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
        assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    (row,) = sweep.read_table(out / "results.csv")
    assert row["status"] in ("done", "not_converged"), row["error"]
    assert _run_stamp(first) == stamp  # the finished run was read, not rerun
    assert row["runs_reused"] >= 1 and row["runs"] >= 2


def test_cli_paper_grid_and_estimate(tmp_path, capsys):
    from sphflume.cli import main

    p = tmp_path / "g.toml"
    assert main(["sweep", "--paper-grid", str(p), "--dp", "4"]) == 0
    assert "(36 cases)" in capsys.readouterr().out
    small = tmp_path / "small.toml"
    small.write_text("[sweep]\nH = [0.05]\ns = [0.002]\nks = [0.01]\ndp = [0.004]\n")
    assert main(["sweep", str(small), "--estimate"]) == 0
    out = capsys.readouterr().out
    # 4 runs x 750 particles x ~24,000 steps (CFL 0.4) x the measured cost (the default
    # case: 17982 steps of 750 particles in 13.5 s): about 1.2 minutes of a core
    minutes = float(out.split(": ")[1].split(" min")[0])
    assert 0.8 < minutes < 1.8
    assert main(["sweep", str(tmp_path / "missing.toml")]) == 2
