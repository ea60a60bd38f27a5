#!/usr/bin/env python3
"""A busy second core, one engine: 1 and 2 threads in interleaved rounds, for whole runs.

Issue 12's target: a 2-thread run must never be slower than a 1-thread run when another job
takes a core. The engine's answer is the run-time thread count (thread_governor.hpp): a
2-thread run measures that it is slower than one thread would be and runs on one. Its cost is
in the run's first windows, spent on two threads before the governor has seen the contention,
and in its later probes back to two; the suite's section (e) quotes the median timed block of
a 4-second run, which leaves out the first and does not see the second. This script measures
what a user sees, the wall time of the whole run (warm-up included), in two scenes:

  busy   a Python busy loop spins on one core for the whole run;
  comes  the busy loop starts --on seconds after the run and stops --off seconds after it
         (another job that comes and goes: the governor has to leave two threads and come
         back to them).

Each round runs both cases (the DualSPHysics-comparable case and the flume's effect set at
1e5 particles) on 1 thread and on 2 threads (the engine's defaults: the governor on, its wait
policy) and 2 threads with the governor off, the order alternating by round. The report gives per case and scene the medians of the per-round ratios of the
run times (1-thread run time / 2-thread run time: above 1, two threads are faster) for the
whole run and for the median timed block, and the steps that the 2-thread runs took at each
thread count.

    python3 benchmarks/busy_core_rounds.py [--exe build/cpp/bench_step] [--rounds 6]
        [--scenes busy,comes] [--on 4] [--off 12] [--seconds 10]
        [--out benchmarks/results/busy_core_rounds] [--resume]

Writes OUT.jsonl after every round (--resume goes on from its rounds) and OUT.md at the end.
Standard library only.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run_bench_step as rb

ROOT = Path(__file__).resolve().parent.parent

# name: (label, particles, effects, h / dp, one-thread seconds per step on this machine, to
# size the runs)
CASES = {
    "dual": ("DualSPHysics-comparable (dp = 4 mm)", 14_000, rb.DUAL_EFFECTS, 1.414, 5e-3),
    "flume": ("flume effect set, 1e5 particles", 100_000, rb.FULL_EFFECTS, 1.5, 6e-2),
}
BLOCKS = 20  # timed blocks per run


class Spinner:
    """A Python busy loop on one core, started and stopped on a schedule (seconds from now)."""

    def __init__(self, on: float | None, off: float | None) -> None:
        self.proc: subprocess.Popen | None = None
        self.timers = []
        if on is not None:
            self.timers.append(threading.Timer(on, self.start))
        if off is not None:
            self.timers.append(threading.Timer(off, self.stop))
        self.lock = threading.Lock()
        self.stopped = False

    def start(self) -> None:
        with self.lock:
            if not self.stopped and self.proc is None:
                self.proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])

    def stop(self) -> None:
        with self.lock:
            self.stopped = True
            if self.proc is not None:
                self.proc.kill()
                self.proc.wait()

    def __enter__(self) -> Spinner:
        for t in self.timers:
            t.start()
        return self

    def __exit__(self, *exc) -> None:
        for t in self.timers:
            t.cancel()
        self.stop()


def run(exe: Path, case: str, threads: int, adaptive: str, seconds: float,
        on: float | None, off: float | None) -> dict:
    _label, n, effects, hdp, busy_step = CASES[case]
    steps = max(1, round(seconds / busy_step / BLOCKS))
    warmup = max(1, steps // 5)
    cmd = rb.bench_cmd(exe, n, threads, (steps, warmup, BLOCKS),
                       dict(effects, **{"adaptive-threads": adaptive}), hdp)
    with Spinner(on, off):
        t0 = time.monotonic()
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, timeout=900,
                             env=rb.engine_env()).stdout
        wall = time.monotonic() - t0
    rec = json.loads([ln for ln in out.splitlines() if ln.startswith("{")][-1])
    rec["process_wall_seconds"] = round(wall, 3)
    return rec


def run_round(exe: Path, scenes: list[str], k: int, args) -> list[dict]:
    recs = []
    for scene in scenes:
        on, off = (0.0, None) if scene == "busy" else (args.on, args.off)
        seconds = args.seconds if scene == "busy" else args.off + args.seconds
        for case in CASES:
            variants = [(1, "on"), (2, "on"), (2, "off")]
            if k % 2:
                variants.reverse()
            for threads, adaptive in variants:
                rec = run(exe, case, threads, adaptive, seconds, on, off)
                rec.update(scene=scene, case=case, round=k + 1, variant=f"{threads}{adaptive}",
                           utc=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M"))
                rb.log(f"  round {k + 1} {scene:5s} {case:5s} {threads} threads, governor "
                       f"{adaptive:3s}: run {rec['run_seconds']:6.2f} s, median block "
                       f"{rec['median_seconds_per_step'] * 1e3:7.3f} ms/step, steps at 1 / 2 "
                       f"threads {rec['steps_at_threads']}")
                recs.append(rec)
    return recs


def report(recs: list[dict], args) -> str:
    by: dict[tuple, dict] = {}
    for r in recs:
        by[(r["scene"], r["case"], r["round"], r["variant"])] = r
    rounds = sorted({r["round"] for r in recs})
    utcs = sorted(r["utc"] for r in recs)
    lines = [
        "# A busy second core: whole runs on 1 and 2 threads", "",
        f"- {utcs[0]} - {utcs[-1]} UTC; machine: `nproc` = {rb.nproc()}, CPU: {rb.cpu_model()}",
        f"- {len(rounds)} rounds (`python3 benchmarks/busy_core_rounds.py --rounds "
        f"{args.rounds} --on {args.on:g} --off {args.off:g} --seconds {args.seconds:g}`); "
        "in each, per case, 1 thread, 2 threads and 2 fixed threads back to back, the order "
        "reversed every other round; the engine's defaults (the run-time thread count on, its "
        "wait policy)",
        "- `busy`: a Python busy loop on one core for the whole run (about "
        f"{args.seconds:g} s on one thread); `comes`: the loop starts {args.on:g} s after the "
        f"run and stops {args.off:g} s after it (runs of about {args.off + args.seconds:g} s "
        "on one thread); `2 fixed`: 2 threads with the governor off",
        "- ratios: the 1-thread run's time over the other's (above 1: faster than one "
        "thread), medians of the per-round ratios; `whole run`: the wall time of all steps, "
        "warm-up included (setup left out); `median block`: the suite's figure, the median "
        f"of {BLOCKS} timed blocks",
        "",
        "| scene | case | 1 thread, whole run [s] | 2 threads / 1, whole run | per round "
        "| 2 / 1, median block | 2 fixed / 1, whole run | steps of the 2-thread run at 1 / 2 "
        "threads (median) |",
        "|---|---|---:|---:|---|---:|---:|---|",
    ]
    for scene in [s for s in ("busy", "comes") if any(r["scene"] == s for r in recs)]:
        for case in CASES:
            def pair(v: str, key: str, scene: str = scene, case: str = case) -> list[float]:
                """Per-round ratios, 1-thread run over variant v, of the figure `key`."""
                out = []
                for k in rounds:
                    a, b = by.get((scene, case, k, "1on")), by.get((scene, case, k, v))
                    if a and b:
                        out.append(a[key] / b[key])
                return out

            whole = pair("2on", "run_seconds")
            if not whole:
                continue
            block = pair("2on", "median_seconds_per_step")
            fixed = pair("2off", "run_seconds")
            one = [by[(scene, case, k, "1on")]["run_seconds"] for k in rounds
                   if (scene, case, k, "1on") in by]
            at = [by[(scene, case, k, "2on")]["steps_at_threads"] for k in rounds
                  if (scene, case, k, "2on") in by]
            at1 = statistics.median(a[0] for a in at)
            at2 = statistics.median(a[1] if len(a) > 1 else 0 for a in at)
            lines.append(
                f"| {scene} | {CASES[case][0]} | {statistics.median(one):.2f} | "
                f"{statistics.median(whole):.3f} | {', '.join(f'{x:.2f}' for x in whole)} | "
                f"{statistics.median(block):.3f} | "
                + (f"{statistics.median(fixed):.3f}" if fixed else "–")
                + f" | {at1:.0f} / {at2:.0f} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--exe", type=Path, default=ROOT / "build/cpp/bench_step")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--scenes", default="busy,comes", help="comma-separated, of: busy, comes")
    ap.add_argument("--seconds", type=float, default=10.0,
                    help="length of a busy run on one thread; comes: after --off [s]")
    ap.add_argument("--on", type=float, default=4.0, help="comes: the busy loop starts [s]")
    ap.add_argument("--off", type=float, default=12.0, help="comes: the busy loop stops [s]")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/busy_core_rounds")
    ap.add_argument("--resume", action="store_true", help="go on from OUT.jsonl's rounds")
    args = ap.parse_args()
    scenes = [s.strip() for s in args.scenes.split(",") if s.strip()]
    if not scenes or any(s not in ("busy", "comes") for s in scenes):
        ap.error(f"--scenes: of busy, comes; got {args.scenes!r}")
    if not 0 <= args.on < args.off:
        ap.error("--on must be at least 0 and below --off")
    if not args.exe.is_file():
        ap.error(f"no bench_step at {args.exe} (build the benchmarks)")
    recs = rb.resumable_rounds(
        args.out.with_suffix(".jsonl"), args.rounds, args.resume,
        lambda k: run_round(args.exe, scenes, k, args),
        f"busy_core_rounds: {args.rounds} rounds of {', '.join(scenes)}")
    if not recs:
        ap.error("no rounds to report")
    md = report(recs, args)
    args.out.with_suffix(".md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
