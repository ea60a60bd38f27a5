"""The paper's validation run, timed: H50s2ks10(2) in the 50 H buffered flume, 8 s.

dp = 2 mm, 35,018 particles, the log-law buffer shape (flume.buffer_profile = log_law, the
setting that runs the full 8 s with the paper's u_g = -0.025 m/s and U_buf), averaged over
6-8 s, at the flume's default CFL number unless --cfl is given. It is the run the README's
reproduction and accuracy-cost sections quote for the wall time of the paper's case; the
reference errors are those of the same run before the engine work of issue 12 (MRE main /
near-surface 5.17 / 2.80 %, 83 min on two threads at CFL 0.2). Run it alone on the machine:
the wall time is the figure. A finished run in --runs is read back, not rerun.
Writes benchmarks/results/validation_run.md.

    python benchmarks/validation_run.py [--threads 2] [--cfl 0.4] [--runs DIR]
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
from pathlib import Path

from sphflume import case as case_mod
from sphflume import theory
from sphflume.flume_calibration import run_or_reuse

RESULTS = Path(__file__).parent / "results"
REFERENCE = {"mre_main": 5.17, "mre_surface": 2.80, "wall_min": 83.0, "cfl": 0.2}
TOLERANCE_POINTS = 0.3  # issue 12: the errors within 0.3 percentage points of the reference


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cfl", type=float, default=None, help="default: the flume's (numerics.cfl)")
    ap.add_argument("--runs", type=Path, default=Path("runs/validation"))
    ap.add_argument("--out", type=Path, default=RESULTS / "validation_run.md")
    args = ap.parse_args()
    overrides = ["flume.mode='buffers'", "flume.length_H=50", "flume.buffer_profile='log_law'",
                 "flume.ghost_velocity=-0.025", "run.end_time=8", "run.spinup=6",
                 "run.sample_interval=0.02", "output.frames=false",
                 f"run.threads={args.threads}"]
    if args.cfl is not None:
        overrides.append(f"numerics.cfl={args.cfl}")
    case = case_mod.load("H50s2ks10", ["numerics.dp=0.002", *overrides])
    print(f"validation run: dp = {case.numerics.dp * 1000:g} mm, CFL {case.numerics.cfl}, "
          f"{args.threads} threads, folder {args.runs}", flush=True)
    res = run_or_reuse(case, args.runs / f"H50s2ks10-2-loglaw-cfl{case.numerics.cfl:g}")
    f = case.flow
    u_log = theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu)
    main_pct, surf_pct = 100 * res.errors["main"], 100 * res.errors["surface"]
    d_main, d_surf = main_pct - REFERENCE["mre_main"], surf_pct - REFERENCE["mre_surface"]
    ok = abs(d_main) <= TOLERANCE_POINTS and abs(d_surf) <= TOLERANCE_POINTS
    gauges = ", ".join(f"{100 * (d / f.H - 1):+.2f} %" for d in res.gauges_mean)
    cpu = os.popen("grep -m1 'model name' /proc/cpuinfo").read().split(":")[-1].strip()
    text = f"""# The paper's validation run, timed

- date: {_dt.datetime.now(_dt.timezone.utc):%Y-%m-%d %H:%M} UTC; machine: `nproc` = {os.cpu_count()}, CPU: {cpu or 'unknown'}
- `python benchmarks/validation_run.py --threads {args.threads}{'' if args.cfl is None else f' --cfl {args.cfl:g}'}`: H50s2ks10(2), 50 H buffered flume, log-law buffer shape, u_g = -0.025 m/s, U_buf = the log law's depth mean, 8 s averaged over 6-8 s, CFL {case.numerics.cfl}, {args.threads} threads, run alone on the machine

| | this engine | reference (before issue 12) | change |
|---|---:|---:|---:|
| wall time | {res.wall_seconds / 60:.1f} min ({res.wall_seconds:.0f} s) | {REFERENCE['wall_min']:.0f} min (CFL {REFERENCE['cfl']}, a sixth of it shared with another run) | {REFERENCE['wall_min'] * 60 / res.wall_seconds:.1f} times faster |
| steps | {res.steps} | 96,521 | |
| wall time per step | {1000 * res.wall_seconds / res.steps:.1f} ms | 51.5 ms | {51.5e-3 * res.steps / res.wall_seconds:.1f} times faster |
| particles | {res.particles} | 35,018 | |
| MRE main | {main_pct:.2f} % | {REFERENCE['mre_main']:.2f} % | {d_main:+.2f} points |
| MRE near-surface | {surf_pct:.2f} % | {REFERENCE['mre_surface']:.2f} % | {d_surf:+.2f} points |
| MRE inner | {100 * res.errors['inner']:.2f} % | 33.70 % | |
| depth-mean error | {100 * (res.depth_mean_u / u_log - 1):+.2f} % | -2.84 % | |
| gauges (25 / 30 / 35 / 40 H) | {gauges} | max 1.49 % | |

The wall time gains twice: from the engine (per step) and from the CFL number (0.4, the
flume's default since 2026-12-18, takes half the steps of 0.2; README, What accuracy costs).

Errors within {TOLERANCE_POINTS} points of the reference in both zones: **{'yes' if ok else 'no'}**.
"""
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
