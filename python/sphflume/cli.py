"""The ``sphflume`` command line.

Exit codes: 0 success, 1 the run failed a check, 2 bad input (case, option or file),
130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numpy as np

from sphflume import _core, __version__

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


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
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "info":
            return _cmd_info(args)
        if args.command == "run":
            return _cmd_run(args)
    except ValueError as err:
        print(f"sphflume: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("sphflume: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    parser.error(f"unknown command {args.command}")
    return EXIT_BAD_INPUT
