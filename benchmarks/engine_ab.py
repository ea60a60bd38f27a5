#!/usr/bin/env python3
"""Two engines side by side: bench_step of A and of B run A B A B on the suite's cases, in
rounds, each ratio formed within its round.

On this shared host the other tenants change the speed of the memory system from minute to
minute (10-30 %), so an engine change of a few per cent shows only in ratios of runs seconds
apart. Each round runs every case once on A and once on B, back to back (A first in odd
rounds, B first in even ones); the metric is each run's fastest timed block
(`min_seconds_per_step`, the least disturbed by the host) or, with --metric median, the
suite's figure (the median block). The report gives, per case, the medians of A and B over
the rounds and the median of the per-round ratios B / A in particle-steps per second, with
every round's ratio.

Cases (flags as run_bench_step.py's sections (a), (b) and (c)):
  s4, s5, s6        scaling, 1e4 / 1e5 / 1e6 particles, 1 thread (default effects)
  s4t2, s5t2, s6t2  the same on 2 threads
  dual1, dual2      the DualSPHysics-comparable case (dp = 4 mm), 1 and 2 threads
  flume1, flume2    the flume's effect set at 1e5 particles, 1 and 2 threads

Usage:
  python3 benchmarks/engine_ab.py --a OLD/bench_step --b build/cpp/bench_step
      [--label-a TEXT] [--label-b TEXT] [--rounds 8] [--cases s4t2,dual2,...]
      [--metric min|median] [--out benchmarks/results/bench_step_ab_NAME] [--title TEXT]
      [--resume] [--probe build/cpp/core_to_core | --probe none]

Before each round the probe (benchmarks/core_to_core.cpp, built with the benchmarks) records
whether the two cores share a cache at that moment (a virtual machine's host moves them); the
report then gives the ratios of each kind of round apart as well.

Writes OUT.jsonl after every round (a run that dies keeps its finished rounds; --resume goes
on from them) and OUT.md at the end. Standard library only.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run_bench_step as rb

ROOT = Path(__file__).resolve().parent.parent

# name: (label, particles, threads, effects, h / dp, timing)
CASES: dict[str, tuple[str, int, int, dict[str, str], float, tuple[int, int, int]]] = {
    "s4": ("scaling, 1e4 particles", 10_000, 1, rb.DEFAULT_EFFECTS, 1.5, rb.SIZES[10_000]),
    "s5": ("scaling, 1e5 particles", 100_000, 1, rb.DEFAULT_EFFECTS, 1.5, rb.SIZES[100_000]),
    "s6": ("scaling, 1e6 particles", 1_000_000, 1, rb.DEFAULT_EFFECTS, 1.5,
           rb.SIZES[1_000_000]),
    "s4t2": ("scaling, 1e4 particles", 10_000, 2, rb.DEFAULT_EFFECTS, 1.5, rb.SIZES[10_000]),
    "s5t2": ("scaling, 1e5 particles", 100_000, 2, rb.DEFAULT_EFFECTS, 1.5, rb.SIZES[100_000]),
    "s6t2": ("scaling, 1e6 particles", 1_000_000, 2, rb.DEFAULT_EFFECTS, 1.5,
             rb.SIZES[1_000_000]),
    "dual1": ("DualSPHysics-comparable (dp = 4 mm)", 14_000, 1, rb.DUAL_EFFECTS, 1.414,
              rb.DUALSPH_TIMING),
    "dual2": ("DualSPHysics-comparable (dp = 4 mm)", 14_000, 2, rb.DUAL_EFFECTS, 1.414,
              rb.DUALSPH_TIMING),
    "flume1": ("flume effect set, 1e5 particles", 100_000, 1, rb.FULL_EFFECTS, 1.5,
               rb.SIZES[100_000]),
    "flume2": ("flume effect set, 1e5 particles", 100_000, 2, rb.FULL_EFFECTS, 1.5,
               rb.SIZES[100_000]),
}


def ns(rec: dict, metric: str) -> float:
    """Nanoseconds per particle-step of one run, by the chosen metric."""
    if metric == "min":
        return rec["min_seconds_per_step"] * 1e9 / rec["particles"]
    return rec["ns_per_particle_step"]


def run_round(exes: dict[str, Path], usage: dict[str, str], cases: list[str],
              k: int, probe: Path | None) -> list[dict]:
    recs = []
    where = rb.placement(probe, k + 1)
    for case in cases:
        _label, n, threads, effects, hdp, timing = CASES[case]
        for side in ("A", "B") if k % 2 == 0 else ("B", "A"):
            cmd = rb.bench_cmd(exes[side], n, threads, timing, rb.for_exe(usage[side], effects),
                               hdp)
            rec = rb._run_cmd(cmd)
            rec.update(case=case, side=side, round=k + 1, placement=where,
                       utc=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M"))
            rb.log(f"  round {k + 1} {case:6s} {side}: {rec['ns_per_particle_step']:6.1f} ns "
                   f"(fastest block {ns(rec, 'min'):6.1f}), bg CPU {rb.bg(rec)}")
            recs.append(rec)
    return recs


def report(recs: list[dict], cases: list[str], metric: str, title: str, labels: dict[str, str],
           note: str) -> str:
    by: dict[tuple[str, int], dict[str, dict]] = {}
    for r in recs:
        by.setdefault((r["case"], r["round"]), {})[r["side"]] = r
    rounds = sorted({r["round"] for r in recs})
    bgs = [r["background_cpu_fraction"] for r in recs if r.get("background_cpu_fraction") is not None]
    utcs = sorted(r["utc"] for r in recs)
    what = ("the fastest timed block of each run (`min_seconds_per_step`, the least disturbed "
            "by the host)" if metric == "min" else "each run's median timed block (the suite's "
            "figure)")
    lines = [f"# {title}", ""]
    if note:
        lines += [note, ""]
    lines += [
        f"- {utcs[0]} - {utcs[-1]} UTC; machine: `nproc` = {rb.nproc()}, CPU: {rb.cpu_model()}",
        f"- A = {labels['A']}; B = {labels['B']}",
        f"- {len(rounds)} rounds, runs A B A B (A first in odd rounds, B first in even ones), "
        "bench_step with the suite's flags per case (`run_bench_step.bench_cmd`); "
        f"the metric: {what}; ratios B / A in particle-steps per second, medians of the "
        "per-round ratios",
    ]
    if bgs:
        lines.append(f"- other jobs' share of the CPUs during the runs (bg CPU): median "
                     f"{100 * statistics.median(bgs):.0f} %, at most {100 * max(bgs):.0f} %")
    shared = {r["round"]: rb.shared_cache(r["placement"]) for r in recs if r.get("placement")}
    if shared:
        lines.append("- the cores shared a cache (probe: benchmarks/core_to_core.cpp) in rounds "
                     + (", ".join(str(k) for k in rounds if shared.get(k)) or "none")
                     + "; not in rounds "
                     + (", ".join(str(k) for k in rounds if shared.get(k) is False) or "none"))

    def table(keep: set[int]) -> list[str]:
        out = ["", "| case | threads | A [ns per particle-step] | B [ns] | B / A | per round |",
               "|---|---:|---:|---:|---:|---|"]
        for case in cases:
            pairs = [by[(case, k)] for k in rounds
                     if k in keep and len(by.get((case, k), {})) == 2]
            if not pairs:
                continue
            a = [ns(p["A"], metric) for p in pairs]
            b = [ns(p["B"], metric) for p in pairs]
            ratios = [x / y for x, y in zip(a, b)]
            label, _, threads, *_ = CASES[case]
            out.append(f"| {label} | {threads} | {statistics.median(a):.1f} | "
                       f"{statistics.median(b):.1f} | {statistics.median(ratios):.2f} | "
                       + ", ".join(f"{x:.2f}" for x in ratios) + " |")
        return out

    lines += table(set(rounds))
    if len(set(shared.values())) == 2:
        for kind, name in ((True, "sharing a cache"), (False, "not sharing a cache")):
            lines += ["", f"Rounds with the cores {name}:", *table(
                {k for k, v in shared.items() if v == kind})]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--a", type=Path, required=True, help="bench_step of engine A (the old)")
    ap.add_argument("--b", type=Path, required=True, help="bench_step of engine B (the new)")
    ap.add_argument("--label-a", default="the engine before")
    ap.add_argument("--label-b", default="this engine")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--cases", default="s4t2,s5t2,s6t2,dual2,flume2,s4,dual1",
                    help=f"comma-separated, of: {', '.join(CASES)}")
    ap.add_argument("--metric", choices=("min", "median"), default="min")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/bench_step_ab")
    ap.add_argument("--title", default="Two engines side by side")
    ap.add_argument("--note", default="", help="a paragraph put under the title")
    ap.add_argument("--resume", action="store_true", help="go on from OUT.jsonl's rounds")
    ap.add_argument("--probe", default=str(ROOT / "build/cpp/core_to_core"),
                    help="core_to_core, run before each round ('none': no probe)")
    args = ap.parse_args()
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        ap.error(f"unknown cases {unknown}; known: {', '.join(CASES)}")
    exes = {"A": args.a, "B": args.b}
    for side, exe in exes.items():
        if not exe.is_file():
            ap.error(f"engine {side}: no such file {exe}")
    usage = {side: rb.known_flags(exe) for side, exe in exes.items()}
    probe = rb.probe_path(args.probe, "engine_ab")
    recs = rb.resumable_rounds(
        args.out.with_suffix(".jsonl"), args.rounds, args.resume,
        lambda k: run_round(exes, usage, cases, k, probe),
        f"engine_ab: {args.rounds} rounds of {', '.join(cases)}, metric {args.metric}")
    if not recs:
        ap.error("no rounds to report")
    md = report(recs, cases, args.metric, args.title,
                {"A": args.label_a, "B": args.label_b}, args.note)
    args.out.with_suffix(".md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
