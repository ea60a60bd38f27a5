"""The ``sweep`` and ``fit-ghost-velocity`` subcommands (argparse wiring and handlers).

``cli.py`` calls :func:`add_subcommands` on its subparsers; each subcommand sets
``handler`` to the function that runs it and returns the exit code.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_subcommands(sub: Any) -> None:
    sw = sub.add_parser(
        "sweep", help="run every case of a grid file as Dask tasks (resumable); results table",
        description="Runs every case of GRID.toml as one Dask task each (calibration by the "
                    "secant over runs, or one run at a fixed or formula u_g), by default on a "
                    "LocalCluster of single-threaded worker processes, one per core. Resumes: "
                    "finished cases and finished runs are never recomputed. Writes "
                    "OUT/results.csv, OUT/mre_by_zone.png and OUT/ug_vs_inputs.png.")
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
    sw.set_defaults(handler=sweep_command)
    fit = sub.add_parser(
        "fit-ghost-velocity",
        help="fit sphflume's ghost-velocity formula to a sweep's results table (EPR, NSGA-II)",
        description="Evolutionary polynomial regression of u_g/u* per regime (smooth, "
                    "transitional, rough) over the candidate inputs H/dp, ks/dp, s, H/ks, h*, "
                    "d*p, k*s: pymoo's NSGA-II over term structures (at most 4 terms, ln as "
                    "inner function), coefficients by least squares; objectives fit error and "
                    "number of terms. Prints the Pareto fronts and the chosen formulas with "
                    "R^2 and leave-one-condition-out error, and writes the formula file.")
    fit.add_argument("table", help="results table of a sweep (CSV)")
    fit.add_argument("--out", metavar="PATH",
                     help="formula file to write (default: the one shipped in the package, "
                          "sphflume/data/ghost_velocity_formula.json)")
    fit.add_argument("--solver", choices=["lstsq", "nnls"], default="lstsq",
                     help="coefficients by least squares (default) or non-negative least "
                          "squares with a free constant (the paper's)")
    fit.add_argument("--generations", type=int, default=150, help="NSGA-II generations (150)")
    fit.add_argument("--population", type=int, default=100, help="NSGA-II population (100)")
    fit.add_argument("--seed", type=int, default=1, help="random seed (1)")
    fit.set_defaults(handler=fit_command)


def sweep_command(args: argparse.Namespace) -> int:
    from sphflume import sweep

    if args.paper_grid:
        p = Path(args.paper_grid)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(sweep.paper_grid_text(tuple(args.dp)))
        n = len(sweep.load_grid(p).cases())
        print(f"wrote {p} ({n} cases)")
        return 0
    if not args.grid:
        raise ValueError("give a grid file, or --paper-grid PATH to write the paper's grid")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers {args.workers}: must be >= 1")
    grid = sweep.load_grid(args.grid)
    if args.estimate:
        total = 0.0
        for spec in grid.cases():
            c = sweep.estimate_cost(spec)
            total += c
            print(f"{spec.name}: {c / 60:.1f} min of one core")
        print(f"total: {total / 3600:.1f} core-hours ({len(grid.cases())} cases)")
        return 0
    out = Path(args.out) if args.out else Path("runs") / f"sweep-{Path(args.grid).stem}"
    rows = sweep.run_sweep(grid, out, scheduler=args.scheduler, workers=args.workers,
                           retry_failed=args.retry_failed, quiet=args.quiet,
                           memory_limit=args.memory_limit)
    failed = [r for r in rows if r["status"] == "failed"]
    print(f"sweep: {len(rows) - len(failed)} of {len(rows)} cases finished, {len(failed)} "
          f"failed; table {out / 'results.csv'}")
    return 1 if failed else 0


def fit_command(args: argparse.Namespace) -> int:
    from sphflume import ghost_formula, sweep

    rows = sweep.read_table(args.table)
    data = ghost_formula.fit_table(rows, solver=args.solver, generations=args.generations,
                                   pop_size=args.population, seed=args.seed,
                                   source=Path(args.table).name)
    print("\n".join(ghost_formula.report_lines(data)))
    print(f"wrote {ghost_formula.write_data(data, args.out)}")
    return 0
