#!/usr/bin/env python3
"""Scaling in interleaved rounds: the thread speed-up and the cost per particle-step against
the problem size, each ratio measured within one round.

Section (a) of run_bench_step.py runs each size and thread count once, minutes apart. On this
shared host the other tenants change the memory system's speed from minute to minute (a
1e5-particle two-thread run measured 3.6 M particle-steps/s in one sitting and 4.5 M in the
next), so a ratio of two such runs measures the host as much as the engine. Here every round
runs all six (size, threads) pairs back to back, in an order rotated from round to round, and
forms its ratios from its own runs:

  speed-up(N)  = t(N, 1 thread) / t(N, 2 threads)            (issue 12, item 4: >= 1.85)
  growth(N, T) = cost(N, T) / cost(1e4, T) - 1, cost = time per particle-step
                                                             (item 4: within 10 % to 1e6)

The report quotes the median over rounds of each ratio, with every round's value. The scene,
effects and timing are section (a)'s (run_bench_step.SIZES, DEFAULT_EFFECTS).

Usage:
  python3 benchmarks/scaling_rounds.py --exe build/cpp/bench_step [--rounds 8]
      [--out benchmarks/results/scaling_rounds] [--label TEXT] [--resume]
      [--add OTHER.jsonl ...]   (pool another sitting's rounds of the same engine;
                                 --rounds 0 with --add writes the report alone)
      [--probe build/cpp/core_to_core | --probe none]
                                (before each round: whether the two cores share a cache,
                                 which a virtual machine's host changes; the report splits
                                 the rounds by it when both kinds occur)

Writes OUT.jsonl after every round (a run that dies keeps its finished rounds; --resume goes
on from them) and OUT.md at the end. Standard library only.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run_bench_step as rb

ROOT = Path(__file__).resolve().parent.parent
SIZES = list(rb.SIZES)  # 1e4, 1e5, 1e6
PAIRS = [(n, t) for n in SIZES for t in (1, 2)]


def run_round(exe: Path, k: int, probe: Path | None = None) -> list[dict]:
    """All (size, threads) pairs once, the order rotated by k; with a probe, the cores'
    placement recorded first (run_bench_step.placement)."""
    order = PAIRS[k % len(PAIRS):] + PAIRS[:k % len(PAIRS)]
    recs = []
    where = rb.placement(probe, k + 1)
    for n, threads in order:
        rec = rb._run_cmd(rb.bench_cmd(exe, n, threads, rb.SIZES[n], rb.DEFAULT_EFFECTS))
        rec["round"] = k + 1
        rec["placement"] = where
        rec["utc"] = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M")
        rb.log(f"  round {k + 1}: N={rec['particles']:>8d} T={threads} "
               f"{rec['ns_per_particle_step']:6.0f} ns per particle-step, "
               f"bg CPU {rb.bg(rec)}")
        recs.append(rec)
    return recs


def cost(rec: dict, metric: str) -> float:
    """ns per particle-step: `median` of the run's timed blocks (the suite's figure) or its
    `fastest` block (the one the host disturbed least)."""
    if metric == "fastest":
        return rec["min_seconds_per_step"] * 1e9 / rec["particles"]
    return rec["ns_per_particle_step"]


def by_round(records: list[dict]) -> dict[int, dict[tuple[int, int], dict]]:
    """The runs of each round by (nominal size, threads); the scene's N is near the size."""
    out: dict[int, dict[tuple[int, int], dict]] = {}
    for r in records:
        n = min(SIZES, key=lambda s: abs(s - r["particles"]))
        out.setdefault(r["round"], {})[(n, r["threads"])] = r
    return out


def ratios(records: list[dict], metric: str = "median") -> dict:
    """Per-round speed-ups and cost growths, keyed by name, in round order."""
    rounds = by_round(records)
    out: dict[str, list[float]] = {}
    for k in sorted(rounds):
        runs = rounds[k]
        if len(runs) != len(PAIRS):
            continue  # an unfinished round
        ns = {key: cost(rec, metric) for key, rec in runs.items()}
        for n in SIZES:
            out.setdefault(f"speed-up {n:.0e}", []).append(ns[(n, 1)] / ns[(n, 2)])
        for t in (1, 2):
            for n in SIZES[1:]:
                out.setdefault(f"growth {n:.0e} T{t}", []).append(ns[(n, t)] / ns[(SIZES[0], t)] - 1)
    return out


def tables(records: list[dict], metric: str) -> list[str]:
    r = ratios(records, metric)
    med = {key: statistics.median(v) for key, v in r.items()}
    lines = ["### Speed-up from 1 to 2 threads (target ≥ 1.85)\n",
             "| particles | median | per round |",
             "|---:|---:|---|"]
    for n in SIZES:
        v = r.get(f"speed-up {n:.0e}", [])
        if v:
            lines.append(f"| {n:,} | {med[f'speed-up {n:.0e}']:.2f} | "
                         + ", ".join(f"{x:.2f}" for x in v) + " |")
    lines += ["", "### Cost per particle-step against 1e4 particles (target: within 10 %)\n",
              "| particles | threads | median growth | per round |", "|---:|---:|---:|---|"]
    for t in (1, 2):
        for n in SIZES[1:]:
            v = r.get(f"growth {n:.0e} T{t}", [])
            if v:
                lines.append(f"| {n:,} | {t} | {100 * med[f'growth {n:.0e} T{t}']:+.1f} % | "
                             + ", ".join(f"{100 * x:+.0f} %" for x in v) + " |")
    lines.append("")
    return lines


def markdown(records: list[dict], engine: str, seconds: float) -> str:
    rounds = len(next(iter(ratios(records).values()), []))
    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    bgs = [float(b) for x in records if (b := x.get("background_cpu_fraction")) is not None]
    lines = [
        "# Scaling in interleaved rounds\n",
        f"- date: {now}; machine: `nproc` = {rb.nproc()}, CPU: {rb.cpu_model()}"
        + (f"; runs from {min(t)} to {max(t)} UTC"
           if (t := [x["utc"] for x in records if "utc" in x]) else ""),
        f"- engine: {engine}; {rounds} rounds"
        + (" (pooled: " + ", ".join(sorted({x["pooled_from"] for x in records
                                             if "pooled_from" in x})) + ")"
           if any("pooled_from" in x for x in records) else "")
        + f"; this run {seconds / 60:.1f} min",
        "- each round runs the six (size, threads) pairs of run_bench_step.py section (a) back "
        "to back (the same scene, effects and timing), in an order rotated from round to "
        "round, and forms its ratios from its own runs: ratios of runs minutes apart measure "
        "the shared host as much as the engine",
        f"- other jobs' share of the CPUs during the runs (bg CPU): median "
        f"{100 * statistics.median(bgs):.0f} %, at most {100 * max(bgs):.0f} %" if bgs else
        "- bg CPU not measured",
        "",
    ]
    lines += ["## Each run's median block (the suite's figure)\n", *tables(records, "median")]
    lines += ["## Each run's fastest block (the least disturbed by the host)\n",
              *tables(records, "fastest")]
    # The rounds by the cores' placement (a virtual machine's host moves them; the probe,
    # benchmarks/core_to_core.cpp, tells whether they shared a cache when the round began).
    shared = {x["round"]: rb.shared_cache(x["placement"]) for x in records if x.get("placement")}
    if len(set(shared.values())) == 2:
        for kind, name in ((True, "sharing"), (False, "not sharing")):
            keep = [x for x in records if shared.get(x["round"]) is kind]
            lines += [f"## Rounds with the cores {name} a cache (median blocks; rounds "
                      + ", ".join(str(k) for k in sorted(shared) if shared[k] is kind) + ")\n",
                      *tables(keep, "median")]
    lines += ["## Runs (ns per particle-step; median of each run's timed blocks)\n",
              "| round | " + " | ".join(f"{n:.0e} × {t}" for n, t in PAIRS)
              + " | cores' round trip, read ratio |",
              "|---:|" + "---:|" * (len(PAIRS) + 1)]
    runs = by_round(records)
    for k in sorted(runs):
        where = next((x["placement"] for x in runs[k].values() if x.get("placement")), None)
        lines.append(f"| {k} | " + " | ".join(
            f"{runs[k][p]['ns_per_particle_step']:.0f}" if p in runs[k] else "–"
            for p in PAIRS) + (f" | {where['round_trip_ns']:.0f} ns, {where['read_ratio']:.2f} |"
                             if where else " | – |"))
    lines.append("")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--exe", type=Path, default=ROOT / "build" / "cpp" / "bench_step")
    ap.add_argument("--rounds", type=int, default=8,
                    help="rounds to run (with --resume: in all; with --add: after the pooled)")
    ap.add_argument("--label", default="",
                    help="what the engine is (a commit), printed in the report")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "scaling_rounds",
                    help="output stem: OUT.jsonl and OUT.md")
    ap.add_argument("--resume", action="store_true",
                    help="keep the finished rounds of OUT.jsonl and run the rest")
    ap.add_argument("--probe", default=str(ROOT / "build" / "cpp" / "core_to_core"),
                    help="core_to_core (benchmarks/core_to_core.cpp), run before each round to "
                         "record whether the cores share a cache ('none': no probe)")
    ap.add_argument("--add", type=Path, action="append", default=[],
                    help="pool the rounds of another run's JSONL (the same engine) before "
                         "these, renumbered; may be given more than once")
    args = ap.parse_args()
    exe = args.exe.resolve()
    if not exe.exists():
        sys.exit(f"scaling_rounds: {exe} does not exist (build the bench_step target)")
    if args.rounds < 0 or (args.rounds == 0 and not args.add):
        sys.exit("scaling_rounds: --rounds must be at least 1 (0 only with --add: a report "
                 "of the pooled rounds)")
    rb.WAITER = rb.QuietWaiter(0.25, 20.0, 300.0)
    probe = rb.probe_path(args.probe, "scaling_rounds")
    jsonl = args.out.with_suffix(".jsonl")
    records: list[dict] = []
    if args.resume and jsonl.exists():
        records = [json.loads(x) for x in jsonl.read_text().splitlines() if x.strip()]
        done = {x["round"] for x in records}
        full = {k for k in done if sum(x["round"] == k for x in records) == len(PAIRS)}
        records = [x for x in records if x["round"] in full]
        rb.log(f"resuming after {len(full)} finished rounds")
    for extra in args.add:
        got = [json.loads(x) for x in extra.read_text().splitlines() if x.strip()]
        shift = max((x["round"] for x in records), default=0)
        records += [dict(x, round=x["round"] + shift, pooled_from=extra.name) for x in got]
        rb.log(f"pooled {len({x['round'] for x in got})} rounds of {extra}")
    jsonl.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    start = 1 + max((x["round"] for x in records), default=0)
    target = args.rounds if args.resume else start - 1 + args.rounds
    for k in range(start - 1, target):
        records += run_round(exe, k, probe)
        jsonl.write_text("".join(json.dumps(x) + "\n" for x in records))
    jsonl.write_text("".join(json.dumps(x) + "\n" for x in records))
    md = args.out.with_suffix(".md")
    md.write_text(markdown(records, args.label or exe.name, time.monotonic() - t0))
    rb.log(f"wrote {jsonl} and {md}")
    print(md.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
