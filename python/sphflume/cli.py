"""The ``sphflume`` command line.

Exit codes: 0 success, 1 the run failed a diagnostic check (a last frame is written),
2 bad input (case, option or file), 3 stopped by SIGINT/SIGTERM after writing a checkpoint
(continue with ``--resume``), 130 interrupted outside a run.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numpy as np

from sphflume import _core, __version__

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_STOPPED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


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
    from sphflume.scenes import poiseuille_profile

    builders = {"still_tank": sphflume.still_tank, "poiseuille_channel": sphflume.poiseuille_channel}
    scene = builders[args.scene]()
    print(scene.summary())
    sim = sphflume.Simulation.from_scene(scene, threads=args.threads)
    print(f"pair loop: {sim.combination}")
    print(f"stages: {', '.join(sim.stages)}")
    t_end = args.time if args.time is not None else 1.0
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
    else:
        speed = np.hypot(*sim.field("velocity")[f].T).max()
        print(f"max fluid speed {speed:.4g} m/s")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    if args.scene:
        return _run_scene(args)
    from sphflume import runner

    return runner.run_command(args)


def _cmd_check(args: argparse.Namespace) -> int:
    from sphflume import case as case_mod
    from sphflume.runner import DEFAULT_CASE_OVERRIDES, describe, gauge_positions, scene_from_case, x_window
    from sphflume.simulation import Simulation

    overrides = (DEFAULT_CASE_OVERRIDES if args.case is None else []) + list(args.set)
    case = case_mod.load(args.case, overrides)
    scene = scene_from_case(case)
    sim = Simulation.from_scene(scene)
    print("\n".join(describe(case, scene, sim)))
    H = case["flow"]["H"]
    xw = x_window(case)
    print(f"  profile x-window: {xw[0] / H:.1f}-{xw[1] / H:.1f} H; gauges at "
          + ", ".join(f"{x / H:.1f} H" for x in gauge_positions(case)))
    from sphflume.ghost_formula import check_lines

    f = case["flow"]
    print("\n".join(check_lines(f["H"], f["s"], f["ks"], case["numerics"]["dp"], f["g"], f["nu"])))
    r = case["run"]
    print(f"  run: {r['end_time']} s, averaging after {r['spinup']} s, initial dt = "
          f"{sim.dt if sim.dt > 0 else sim._sim.stable_dt():.3e} s "
          f"(about {r['end_time'] / sim._sim.stable_dt():.0f} steps)")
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
    r.add_argument("--scene", choices=["still_tank", "poiseuille_channel"],
                   help="run a basic scene instead of a flume case")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a case key (repeatable), e.g. --set run.end_time=2")
    r.add_argument("--out", help="output folder (default: runs/<case name>)")
    r.add_argument("--time", type=float, help="simulated end time [s] (overrides run.end_time)")
    r.add_argument("--threads", type=int, help="OpenMP threads (default: all)")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.add_argument("--resume", metavar="RUN", help="continue the run in folder RUN from its newest checkpoint")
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
    cal.add_argument("--method", choices=["brent", "secant", "controller"], default="brent",
                     help="brent: bounded minimisation of the main/near-surface MRE over full "
                          "runs (default); secant: root of the signed outer-flow error over "
                          "runs; controller: one run with u_g adjusted during spin-up, then frozen")
    cal.add_argument("--max-runs", type=int, default=6, help="run budget of secant/brent")
    cal.add_argument("--x1", type=float, default=None, metavar="U_G",
                     help="second starting u_g [m/s] of secant/brent (the first is the case's "
                          "flume.ghost_velocity; default: the first minus u*/2)")
    cal.add_argument("--ug-flume", choices=["periodic", "buffers"], default="periodic",
                     help="buffers mode only: calibrate u_g in the periodic 4 H twin of the case "
                          "(default, ~10x cheaper) or in the buffered flume itself (the paper's "
                          "protocol; needs --method secant or brent)")
    cal.add_argument("--gain", type=float, default=0.4,
                     help="controller gain: u_g step per 0.5 s interval, in units of U times "
                          "the signed outer-flow relative error (default 0.4)")
    cal.add_argument("--out", help="folder for the runs (default: runs/<case>-calibration)")
    cal.add_argument("--write-case", metavar="PATH", help="write the case with the calibrated u_g")
    cal.add_argument("--quiet", action="store_true")
    i = sub.add_parser("init", help="write a commented template case file")
    i.add_argument("path", nargs="?", help="file to write (default: print)")
    i.add_argument("--force", action="store_true", help="overwrite an existing file")
    pl = sub.add_parser("plot", help="PNG figures of a run (profiles, stresses, gauges)")
    pl.add_argument("run", help="run folder or its run.h5")
    pl.add_argument("--out", help="folder for the PNG files (default: beside the run)")
    from sphflume.sweep_cli import add_subcommands

    add_subcommands(sub)  # sweep, fit-ghost-velocity
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "info":
            return _cmd_info(args)
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "calibrate":
            from sphflume.flume_calibration import calibrate_command

            return calibrate_command(args)
        if args.command == "check":
            return _cmd_check(args)
        if args.command == "init":
            return _cmd_init(args)
        if args.command == "plot":
            return _cmd_plot(args)
        if hasattr(args, "handler"):
            return int(args.handler(args))
    except ValueError as err:
        print(f"sphflume: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as err:
        print(f"sphflume: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("sphflume: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    parser.error(f"unknown command {args.command}")
    return EXIT_BAD_INPUT
