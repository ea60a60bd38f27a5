"""A busy second core, two engines side by side: 1 and 2 threads while another process spins.

The issue's target: a 2-thread run must never be slower than a 1-thread run when another job
takes a core. Each round runs, with a Python busy loop on one core, engine A at 1 and 2
threads, then engine B at 1 and 2 threads (the engine's default wait, which bench_step sets), on
the DualSPHysics-comparable case and on the flume's effect set at 1e5 particles; a quiet pass
(no spinner) of the same runs follows, so that the cost of a change on a quiet machine is
measured in the same sitting. Medians over the rounds; writes
benchmarks/results/busy_core_ab.md.

    python benchmarks/busy_core_ab.py --a OLD/bench_step --b NEW/bench_step [--label-a X]
        [--label-b Y] [--rounds 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from run_bench_step import (
    DUAL_EFFECTS,
    DUALSPH_TIMING,
    FULL_EFFECTS,
    SIZES,
    bench_cmd,
    engine_env,
    for_exe,
    known_flags,
)

HERE = Path(__file__).parent
CASES = [("DualSPHysics-comparable (dp = 4 mm)", 14_000, DUAL_EFFECTS, 1.414, DUALSPH_TIMING),
         ("flume effect set, 1e5 particles", 100_000, FULL_EFFECTS, 1.5, SIZES[100_000])]


def rate(exe: Path, n: int, threads: int, timing, effects, hdp) -> float:
    eff = for_exe(known_flags(exe), effects)
    # The engine's default wait (bench_step sets it when the caller sets none).
    out = subprocess.run(bench_cmd(exe, n, threads, timing, eff, hdp), env=engine_env(), check=True,
                         capture_output=True, text=True).stdout
    line = [ln for ln in out.splitlines() if ln.startswith("{")][-1]
    return float(json.loads(line)["particle_steps_per_second"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--a", type=Path, required=True)
    ap.add_argument("--b", type=Path, required=True)
    ap.add_argument("--label-a", default="A")
    ap.add_argument("--label-b", default="B")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "busy_core_ab.md")
    args = ap.parse_args()
    res: dict[tuple, list[float]] = {}
    for busy in (True, False):
        for r in range(args.rounds):
            spin = (subprocess.Popen([sys.executable, "-c", "while True: pass"])
                    if busy else None)
            try:
                for label, n, eff, hdp, t in CASES:
                    for eng, exe in (("a", args.a), ("b", args.b)):
                        for th in (1, 2):
                            v = rate(exe, n, th, t, eff, hdp)
                            res.setdefault((busy, label, eng, th), []).append(v)
                            print(f"round {r + 1} {'busy' if busy else 'quiet'} {label} "
                                  f"{eng} {th}T: {v / 1e6:.3f} M/s", flush=True)
            finally:
                if spin is not None:
                    spin.kill()
                    spin.wait()
    lines = ["# A busy second core: two engines side by side", "",
             f"A = {args.label_a}, B = {args.label_b}. Rounds: {args.rounds}, each A 1T, A 2T, "
             "B 1T, B 2T back to back; `busy`: a Python busy loop spins on one core during the "
             "round; `quiet`: nothing else runs. The engine's default wait. Medians in M "
             "particle-steps/s; 2 / 1 is the median of the per-round ratios.", "",
             "| machine | case | A 1T | A 2T | A 2 / 1 | B 1T | B 2T | B 2 / 1 | B / A at 2T |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for busy in (True, False):
        for label, *_ in CASES:
            g = {(e, th): res[(busy, label, e, th)] for e in "ab" for th in (1, 2)}
            med = {k: statistics.median(v) / 1e6 for k, v in g.items()}
            r21 = {e: statistics.median([x / y for x, y in zip(g[(e, 2)], g[(e, 1)])])
                   for e in "ab"}
            ba = statistics.median([x / y for x, y in zip(g[("b", 2)], g[("a", 2)])])
            lines.append(f"| {'busy' if busy else 'quiet'} | {label} | {med[('a', 1)]:.3f} | "
                         f"{med[('a', 2)]:.3f} | {r21['a']:.2f} | {med[('b', 1)]:.3f} | "
                         f"{med[('b', 2)]:.3f} | {r21['b']:.2f} | {ba:.2f} |")
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
