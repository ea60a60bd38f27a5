"""The ``sphflume`` command line.

Exit codes: 0 success, 1 the run failed a diagnostic check (a last frame is written), its
results are undefined, a calibration did not converge, or a case of a sweep failed, 2 bad input (case, option, file or
a folder in use), 3 stopped by SIGINT/SIGTERM after writing a checkpoint (continue with
``--resume``), 4 writing the output failed (disk full, file-size limit), 130 interrupted
before a run started.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from sphflume import __version__, _core

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_STOPPED, EXIT_WRITE, EXIT_INTERRUPTED = 0, 1, 2, 3, 4, 130


def _cmd_info(args: argparse.Namespace) -> int:
    print(f"sphflume {__version__}")
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}")
    from sphflume.runner import wait_policy

    print(f"OpenMP: {'yes' if _core.openmp else 'no'}, threads: {_core.max_threads()}, "
          f"waits: {wait_policy()}")
    combos = _core.supported_combinations()
    print(f"compiled effect combinations ({len(combos)}, kernel/diffusion/viscosity/pressure_form):")
    for c in combos:
        print(f"  {c}")
    return EXIT_OK


def _run_scene(args: argparse.Namespace) -> int:
    import sphflume
    from sphflume.scenes import couette_profile, poiseuille_profile

    t_end = args.time if args.time is not None else 1.0
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"--time {args.time}: the simulated time must be positive [s]")
    given = [flag for flag, value in (("a case", args.case), ("--set", args.set),
                                      ("--out", args.out), ("--resume", args.resume),
                                      ("--overwrite", args.overwrite)) if value]
    if given:
        raise ValueError(f"--scene runs a basic scene; {', '.join(given)} cannot be given with it")
    builders: dict[str, Callable[[], sphflume.Scene]] = {
        "still_tank": sphflume.still_tank, "poiseuille_channel": sphflume.poiseuille_channel,
        "couette_channel": sphflume.couette_channel}
    scene = builders[args.scene]()
    print(scene.summary())
    sphflume.set_threads(args.threads or 0)
    sim = sphflume.Simulation.from_scene(scene)
    print(f"pair loop: {sim.combination}")
    print(f"stages: {', '.join(sim.stages)}")
    t0 = time.perf_counter()
    sim.advance(t_end)
    wall = time.perf_counter() - t0
    f = sim.is_fluid
    print(f"t = {sim.time:.4f} s after {sim.step_count} steps in {wall:.1f} s "
          f"({sim.size * sim.step_count / max(wall, 1e-9) / 1e6:.2f} M particle-steps/s)")
    if args.scene == "poiseuille_channel":
        m = scene.meta
        y = sim.field("position")[f][:, 1]
        u = sim.field("velocity")[f][:, 0]
        err = np.sqrt(np.mean((u - poiseuille_profile(y, m["width"], m["body_force"], m["nu"])) ** 2))
        print(f"L2 error against the Poiseuille parabola: {err / m['u_max']:.4f} of u_max")
    elif args.scene == "couette_channel":
        m = scene.meta
        y = sim.field("position")[f][:, 1]
        u = sim.field("velocity")[f][:, 0]
        ref = couette_profile(y, m["width"], m["wall_speed"], m["nu"], t=sim.time)
        err = np.sqrt(np.mean((u - ref) ** 2))
        print(f"L2 error against the Couette solution at t: {err / m['wall_speed']:.4f} of U0")
    else:
        speed = np.hypot(*sim.field("velocity")[f].T).max()
        print(f"max fluid speed {speed:.4g} m/s")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    if args.scene:
        return _run_scene(args)
    from sphflume import case as case_mod
    from sphflume.runner import DEFAULT_CASE_OVERRIDES, run_case

    if args.threads is not None and args.threads < 0:
        raise ValueError(f"--threads {args.threads}: must be an integer >= 0 (0 = all cores)")
    if args.resume:
        given = [flag for flag, value in (("a case", args.case), ("--set", args.set),
                                          ("--time", args.time), ("--out", args.out),
                                          ("--overwrite", args.overwrite)) if value]
        if given:
            raise ValueError("--resume continues a run with its own case and folder; "
                             f"{', '.join(given)} cannot be given with it (--threads can)")
        run_case(None, args.resume, quiet=args.quiet, resume=True, threads=args.threads)
        return EXIT_OK
    overrides = (DEFAULT_CASE_OVERRIDES if args.case is None else []) + list(args.set)
    if args.time is not None:
        overrides.append(f"run.end_time={args.time}")
    if args.threads is not None:
        overrides.append(f"run.threads={args.threads}")
    run_case(case_mod.load(args.case, overrides), args.out, quiet=args.quiet,
             overwrite=args.overwrite)
    return EXIT_OK


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sphflume import case as case_mod
    from sphflume.flume_calibration import calibrate, write_case

    case = case_mod.load(args.case, list(args.set))
    out = Path(args.out or Path("runs") / (case.name + "-calibration"))
    method = {"brent": "bounded-brent"}.get(args.method, args.method)
    if method != "controller" and args.max_runs < 2:
        raise ValueError(f"--max-runs {args.max_runs}: a search over runs needs at least 2 runs")
    if not (math.isfinite(args.gain) and args.gain > 0):
        raise ValueError(f"--gain {args.gain}: must be a positive number")
    cal = calibrate(case, out, method=method, max_runs=args.max_runs, gain=args.gain,
                    x1=args.x1, ug_flume=args.ug_flume, quiet=args.quiet,
                    overwrite=args.overwrite)
    print("\n".join(cal.lines))
    if args.write_case:
        print(f"wrote {write_case(case, cal.ghost_velocity, args.write_case, cal.buffer_velocity)}")
    return EXIT_OK if cal.converged else EXIT_FAILED


def _cmd_check(args: argparse.Namespace) -> int:
    from sphflume import case as case_mod
    from sphflume.flume import gauge_positions, scene_from_case, x_window
    from sphflume.ghost_formula import check_lines
    from sphflume.runner import DEFAULT_CASE_OVERRIDES, describe
    from sphflume.simulation import Simulation

    overrides = (DEFAULT_CASE_OVERRIDES if args.case is None else []) + list(args.set)
    case = case_mod.load(args.case, overrides)
    scene = scene_from_case(case)
    sim = Simulation.from_scene(scene)
    print("\n".join(describe(case, scene, sim)))
    H = case.flow.H
    xw = x_window(case)
    print(f"  profile x-window: {xw[0] / H:.1f}-{xw[1] / H:.1f} H; gauges at "
          + ", ".join(f"{x / H:.1f} H" for x in gauge_positions(case)))
    f = case.flow
    print("\n".join(check_lines(f.H, f.s, f.ks, case.numerics.dp, f.g, f.nu,
                                 case_mod.resolved_sps_form(case))))
    r = case.run
    stable = sim.stable_dt()
    print(f"  run: {r.end_time} s, averaging after {r.spinup} s, initial dt = "
          f"{sim.dt if sim.dt > 0 else stable:.3e} s (about {r.end_time / stable:.0f} steps)")
    return EXIT_OK


def _cmd_init(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sphflume import case as case_mod

    text = case_mod.template()
    if args.path in (None, "-"):
        print(text)
        return EXIT_OK
    path = Path(args.path)
    if path.exists() and not args.force:
        raise ValueError(f"{path} exists; use --force to overwrite")
    path.write_text(text)
    print(f"wrote {path}")
    return EXIT_OK


def _cmd_plot(args: argparse.Namespace) -> int:
    from sphflume.plots import plot_run

    for p in plot_run(args.run, args.out):
        print(f"wrote {p}")
    return EXIT_OK


def _cmd_buffer_shape(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sphflume.flume import shape_from_run
    from sphflume.output.hdf5 import read_run

    path = Path(args.run)
    shape = shape_from_run(path, args.samples)
    run = path / "run.h5" if path.is_dir() else path
    U = float(read_run(run)["results"].get("depth_mean_u", float("nan")))
    print(f"# the averaged profile of {path} as the buffers' velocity shape (depth mean 1, "
          f"{len(shape)} heights equally spaced from the bed to H), and its depth mean as U_buf")
    print('buffer_profile = "measured"')
    print("buffer_shape = [" + ", ".join(f"{v:.5f}" for v in shape) + "]")
    print(f"buffer_velocity = {U:.5f}")
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sphflume import sweep

    if args.paper_grid:
        if args.grid:
            raise ValueError("--paper-grid writes the paper's grid; a grid file cannot be "
                             "given with it")
        if not all(math.isfinite(d) and d > 0 for d in args.dp):
            raise ValueError(f"--dp {' '.join(map(str, args.dp))}: particle spacings [mm] "
                             "must be positive")
        p = Path(args.paper_grid)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(sweep.paper_grid_text(tuple(args.dp)))
        print(f"wrote {p} ({len(sweep.load_grid(p).cases())} cases)")
        return EXIT_OK
    if not args.grid:
        raise ValueError("give a grid file, or --paper-grid PATH to write the paper's grid")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers {args.workers}: must be an integer >= 1")
    if args.workers is not None and args.scheduler:
        raise ValueError("--workers sets the size of the local cluster; with --scheduler the "
                         "cluster is the one at that address")
    grid = sweep.load_grid(args.grid)
    if args.estimate:
        specs = grid.cases()
        total = 0.0
        for spec in specs:
            c = sweep.estimate_cost(spec)
            total += c
            print(f"{spec.name}: {c / 60:.1f} min of one core")
        print(f"total: {total / 3600:.1f} core-hours ({len(specs)} cases)")
        return EXIT_OK
    out = Path(args.out) if args.out else Path("runs") / f"sweep-{Path(args.grid).stem}"
    rows = sweep.run_sweep(grid, out, scheduler=args.scheduler, workers=args.workers,
                           retry_failed=args.retry_failed, quiet=args.quiet,
                           memory_limit=args.memory_limit)
    failed = [r for r in rows if r["status"] == "failed"]
    print(f"sweep: {len(rows) - len(failed)} of {len(rows)} cases finished, {len(failed)} "
          f"failed; table {out / 'results.csv'}")
    return EXIT_FAILED if failed else EXIT_OK


def _cmd_fit_ghost_velocity(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sphflume import ghost_formula, sweep

    for flag, value in (("--generations", args.generations), ("--population", args.population)):
        if value < 1:
            raise ValueError(f"{flag} {value}: must be an integer >= 1")
    for table in args.table:
        if not Path(table).is_file():
            raise ValueError(f"results table {table!r} does not exist")
    rows = sweep.read_tables(args.table)
    data = ghost_formula.fit_table(rows, solver=args.solver, generations=args.generations,
                                   pop_size=args.population, seed=args.seed,
                                   source=" + ".join(Path(t).name for t in args.table))
    print("\n".join(ghost_formula.report_lines(data)))
    print(f"wrote {ghost_formula.write_data(data, args.out)}")
    return EXIT_OK


def _add_sweep_parsers(sub: Any) -> None:
    sw = sub.add_parser(
        "sweep", help="run every case of a grid file as Dask tasks (resumable); results table",
        description="Runs every case of GRID.toml as one Dask task each (a calibration over "
                    "runs, or one run at a fixed or formula u_g), by default on a "
                    "LocalCluster of single-threaded worker processes, one per core. Resumes: "
                    "finished cases and finished runs are never recomputed. Writes "
                    "OUT/results.csv, OUT/mre_by_zone.png and OUT/ug_vs_inputs.png. Exit 1 "
                    "when a case failed (its row holds the message).")
    sw.add_argument("grid", nargs="?", help="grid file (TOML, see README: Sweeps)")
    sw.add_argument("--scheduler", metavar="ADDRESS",
                    help="submit to an existing Dask scheduler (e.g. tcp://host:8786); OUT must "
                         "then be on a filesystem the workers share")
    sw.add_argument("--workers", type=int, metavar="N",
                    help="workers of the local cluster (default: one per core)")
    sw.add_argument("--memory-limit", default="auto", metavar="BYTES",
                    help="memory limit per local worker, e.g. 2GiB (default: auto, RAM/workers)")
    sw.add_argument("--out", help="output folder (default: runs/sweep-<grid file stem>)")
    sw.add_argument("--retry-failed", action="store_true",
                    help="run again the cases recorded as failed (default: keep their record)")
    sw.add_argument("--estimate", action="store_true",
                    help="print the cases and their expected single-core cost; run nothing")
    sw.add_argument("--paper-grid", metavar="PATH",
                    help="write the paper's case grid (4 ks x 3 H x 3 s x dp, filter "
                         "0.25 ks < dp) to PATH and exit")
    sw.add_argument("--dp", type=float, nargs="+", metavar="MM", default=[2.0, 3.0, 4.0],
                    help="dp values [mm] of --paper-grid (default: 2 3 4)")
    sw.add_argument("--quiet", action="store_true", help="no progress output")
    fit = sub.add_parser(
        "fit-ghost-velocity",
        help="fit sphflume's ghost-velocity formula to a sweep's results table (EPR, NSGA-II)",
        description="Evolutionary polynomial regression of u_g/u* per regime (smooth, "
                    "transitional, rough) over the candidate inputs H/dp, ks/dp, s, H/ks, h*, "
                    "d*p, k*s: pymoo's NSGA-II over term structures (at most 4 terms, ln as "
                    "inner function), coefficients by least squares; objectives fit error and "
                    "number of terms. Prints the Pareto fronts and the chosen formulas with "
                    "R^2 and leave-one-condition-out error, and writes the formula file. The "
                    "rows must share one SPS form (turbulence.sps_form): the two forms need "
                    "different u_g for one flow.")
    fit.add_argument("table", nargs="+",
                     help="results table(s) of sweeps (CSV); a case (H, s, ks, dp) in several "
                          "tables counts once, with the row of the first")
    fit.add_argument("--out", metavar="PATH",
                     help="formula file to write (default: the one shipped in the package "
                          "for the SPS form the table's rows ran, its sps_form column: "
                          "sphflume/data/ghost_velocity_formula.json for the stress form, "
                          "ghost_velocity_formula_eddy.json for the eddy-Laplacian form)")
    fit.add_argument("--solver", choices=["lstsq", "nnls"], default="lstsq",
                     help="coefficients by least squares (default) or non-negative least "
                          "squares with a free constant (the paper's)")
    fit.add_argument("--generations", type=int, default=150, help="NSGA-II generations (150)")
    fit.add_argument("--population", type=int, default=100, help="NSGA-II population (100)")
    fit.add_argument("--seed", type=int, default=1, help="random seed (1)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sphflume", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"sphflume {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="version, OpenMP threads, compiled effect combinations")
    r = sub.add_parser("run", help="run a case file (or the embedded default case) or a scene")
    r.add_argument("case", nargs="?", help="TOML case file or paper-style name (e.g. H50s2ks10(4))")
    r.add_argument("--scene", choices=["still_tank", "poiseuille_channel", "couette_channel"],
                   help="run a basic scene instead of a flume case")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a case key (repeatable), e.g. --set run.end_time=2")
    r.add_argument("--out", help="output folder (default: runs/<case name>)")
    r.add_argument("--time", type=float, help="simulated end time [s] (overrides run.end_time)")
    r.add_argument("--threads", type=int, help="OpenMP threads (default: all)")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.add_argument("--resume", metavar="RUN", help="continue the run in folder RUN from its newest checkpoint")
    r.add_argument("--overwrite", action="store_true",
                   help="replace the run an output folder holds (refused without it)")
    c = sub.add_parser("check", help="derived quantities, particle counts, effects, warnings")
    c.add_argument("case", nargs="?", help="TOML case file or paper-style name")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    cal = sub.add_parser(
        "calibrate", help="find the ghost velocity u_g that matches the log law (and, in buffers "
                          "mode, the buffer velocity U_buf that holds the gauges at H)",
        description="Periodic mode: calibrates u_g. Buffers mode: calibrates u_g by --method in "
                    "the periodic 4 H flume of the same case (or, with --ug-flume buffers, in "
                    "the buffered flume itself), then U_buf in the buffered flume from the "
                    "gauges (one run, U_buf adjusted in spin-up and frozen).")
    cal.add_argument("case", nargs="?", help="TOML case file or paper-style name")
    cal.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    cal.add_argument("--method", choices=["bounded-brent", "secant", "controller", "brent"],
                     default="bounded-brent",
                     help="bounded-brent: bounded Brent minimisation of the main/near-surface "
                          "MRE over full runs (default; 'brent' is an alias); secant: secant "
                          "root of the signed outer-flow error over runs; controller: one run "
                          "with u_g adjusted during spin-up, then frozen")
    cal.add_argument("--max-runs", type=int, default=6, help="run budget of secant/bounded-brent")
    cal.add_argument("--x1", type=float, default=None, metavar="U_G",
                     help="second starting u_g [m/s] of secant/bounded-brent (the first is the case's "
                          "flume.ghost_velocity; default: the first minus u*/2)")
    cal.add_argument("--ug-flume", choices=["periodic", "buffers"], default="periodic",
                     help="buffers mode only: calibrate u_g in the periodic 4 H twin of the case "
                          "(default, ~10x cheaper) or in the buffered flume itself (the paper's "
                          "protocol; needs --method secant or bounded-brent)")
    cal.add_argument("--gain", type=float, default=0.4,
                     help="controller gain: u_g step per 0.5 s interval, in units of U times "
                          "the signed outer-flow relative error (default 0.4)")
    cal.add_argument("--out", help="folder for the runs (default: runs/<case>-calibration)")
    cal.add_argument("--write-case", metavar="PATH", help="write the case with the calibrated u_g")
    cal.add_argument("--overwrite", action="store_true",
                     help="replace the runs the output folder holds (refused without it)")
    cal.add_argument("--quiet", action="store_true")
    i = sub.add_parser("init", help="write a commented template case file")
    i.add_argument("path", nargs="?", help="file to write (default: print)")
    i.add_argument("--force", action="store_true", help="overwrite an existing file")
    pl = sub.add_parser("plot", help="PNG figures of a run (profiles, stresses, gauges)")
    pl.add_argument("run", help="run folder or its run.h5")
    pl.add_argument("--out", help="folder for the PNG files (default: beside the run)")
    bs = sub.add_parser(
        "buffer-shape", help="print a run's averaged velocity profile as flume.buffer_shape "
                             "(the [flume] lines of a case with buffer_profile = measured)")
    bs.add_argument("run", help="run folder or its run.h5 (typically the periodic flume of the "
                                "same case, bed and dp)")
    bs.add_argument("--samples", type=int, default=None,
                    help="heights from the bed to H (default: one per profile bin, plus one)")
    _add_sweep_parsers(sub)
    return p


_COMMANDS = {"info": _cmd_info, "run": _cmd_run, "calibrate": _cmd_calibrate,
             "check": _cmd_check, "init": _cmd_init, "plot": _cmd_plot, "sweep": _cmd_sweep,
             "fit-ghost-velocity": _cmd_fit_ghost_velocity, "buffer-shape": _cmd_buffer_shape}


def exit_code(err: BaseException) -> int:
    """The exit code of an error that ended a command (the one mapping of the package's
    exceptions to exit codes)."""
    from sphflume.output import OutputError
    from sphflume.runner import RunFailed, RunInterrupted

    if isinstance(err, OutputError):
        return EXIT_WRITE
    if isinstance(err, RunFailed):
        return EXIT_FAILED
    if isinstance(err, RunInterrupted):
        return EXIT_STOPPED
    if isinstance(err, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(err, (ValueError, OSError)):
        return EXIT_BAD_INPUT
    raise err


def _interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    # Before any work: SIGINT and SIGTERM end the command with exit 130 until a run installs
    # its own handler (which finishes the step, writes a checkpoint and exits 3), and a
    # file-size limit makes a write fail with an error (exit 4) instead of killing the process.
    import threading

    old: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, _interrupt)
        if hasattr(signal, "SIGXFSZ"):
            old[signal.SIGXFSZ] = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        return _main(argv)
    finally:
        for signum, handler in old.items():
            signal.signal(signum, handler)


def _main(argv: Sequence[str] | None) -> int:
    try:
        # A signal may land while the parser is built (it imports the case schema and the
        # engine's word lists): one line and exit 130, as anywhere else before a run.
        parser = build_parser()
    except KeyboardInterrupt:
        print("sphflume: interrupted", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    args = parser.parse_args(argv)
    try:
        return _COMMANDS[args.command](args)
    except (ValueError, OSError, RuntimeError, KeyboardInterrupt) as err:
        code = exit_code(err)
        text = "interrupted" if code == EXIT_INTERRUPTED else str(err)
        prefix = "sphflume: error: " if code == EXIT_BAD_INPUT else "sphflume: "
        print(prefix + " ".join(text.split()), file=sys.stderr, flush=True)
        if getattr(err, "broken", False) and _is_entry_point():
            # HDF5 failed inside a write: closing its files at exit can crash the process;
            # what was flushed before is on disk, so leave at once with the code.
            sys.stdout.flush()
            os._exit(code)
        return code


def _is_entry_point() -> bool:
    """True when this process is the ``sphflume`` command (not a caller of main())."""
    return os.path.basename(sys.argv[0]) in ("sphflume", "__main__.py")
