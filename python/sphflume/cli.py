"""The ``sphflume`` command line.

Exit codes: 0 success, 1 the run failed a diagnostic check (a last frame is written), its
results are undefined, or a calibration did not converge, 2 bad input (case, option, file or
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
    print(f"OpenMP: {'yes' if _core.openmp else 'no'}, threads: {_core.max_threads()}")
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
    return p


_COMMANDS = {"info": _cmd_info, "run": _cmd_run, "calibrate": _cmd_calibrate,
             "check": _cmd_check, "init": _cmd_init, "plot": _cmd_plot}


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
    parser = build_parser()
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
