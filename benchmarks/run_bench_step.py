#!/usr/bin/env python3
"""Run the bench_step suite and write benchmarks/results/bench_step.{jsonl,md}.

Tables:
  (a) scaling: 1e4, 1e5, 1e6 particles x 1 and 2 threads, default effects
      (symplectic, Wendland C2 h = 1.5 dp, laminar viscosity, Fourtakas delta = 0.1, DBC);
  (b) effect cost at 1e5 particles, 2 threads: the full set (laminar + mixing-length SPS +
      Fourtakas + DBC), each effect switched off (or replaced) in turn, and Molteni instead
      of Fourtakas;
  (c) the DualSPHysics-comparable case: 14,000 particles, 1 and 2 threads, symplectic,
      Wendland h = 1.414 dp, laminar + SPS (Smagorinsky), Molteni delta = 0.1, DBC, at
      dp = 4 mm (0.1 m deep, 2 m long) and at DualSPHysics' own geometry (dp = 2 mm, 5 cm
      deep, 1 m long);
  (d) with --baseline-exe: the previous engine built side by side, run A B A B on the
      DualSPHysics-comparable case (1 and 2 threads) and the flume's effect set (1e5, 2
      threads): medians and per-round ratios;
  (e) a busy second core: 1 and 2 threads while another process spins on one core;
  (f) the neighbour list kept across steps (--list-reuse on, the engine's default) against a
      list built at every step, back to back, at the scene's slow flow and at a flume's
      displacement per step (CFL 0.4, 0.5 m/s at the surface).

Usage:
  python3 benchmarks/run_bench_step.py [--exe PATH] [--build-dir DIR] [--results-dir DIR]
                                       [--baseline-exe PATH] [--rounds R] [--quick]

Without --exe the script configures and builds the `bench_step` target in build/bench.
Standard library only.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DUALSPH_REFERENCE = 1.51e6  # DualSPHysics 5.4 on this machine, 2 threads, particle-steps/s
DUALSPH_REFERENCE_1T = 0.86e6  # the same, 1 thread

# Timing parameters per size: (steps per timed block, warm-up steps, repeats).
SIZES = {
    10_000: (100, 10, 5),
    100_000: (20, 3, 5),
    1_000_000: (3, 1, 3),
}
DUALSPH_TIMING = (150, 20, 5)

DEFAULT_EFFECTS = {
    "integrator": "symplectic",
    "diffusion": "fourtakas",
    "viscosity": "laminar",
    "turbulence": "none",
    "wall-pressure": "dbc",
    "no-slip": "prescribed",
}
# The SPS stress lagged by one evaluation, as the flume runs it (turbulence.stress_update)
# and as DualSPHysics computes it: one pair pass per force evaluation.
FULL_EFFECTS = dict(DEFAULT_EFFECTS, turbulence="mixing_length", **{"sps-update": "lagged"})

# (label, overrides of FULL_EFFECTS, kind) - kind "off" removes an effect, "alt" replaces one.
EFFECT_ROWS = [
    ("full set (laminar + mixing-length SPS + Fourtakas + DBC)", {}, "full"),
    ("density diffusion off (diffusion none)", {"diffusion": "none"}, "off"),
    ("viscosity off (viscosity none, turbulence none)",
     {"viscosity": "none", "turbulence": "none"}, "off"),
    ("SPS turbulence off (turbulence none)", {"turbulence": "none"}, "off"),
    ("wall pressure Adami instead of DBC", {"wall-pressure": "adami"}, "alt"),
    ("no-slip Adami instead of prescribed", {"no-slip": "adami"}, "alt"),
    ("Molteni instead of Fourtakas", {"diffusion": "molteni"}, "alt"),
    ("SPS stress current instead of lagged (a strain-rate pass per evaluation)",
     {"sps-update": "current"}, "alt"),
    ("SPS term eddy-Laplacian instead of the divergence of tau (the wall function's)",
     {"sps-form": "eddy_laplacian"}, "alt"),
]


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def build(build_dir: Path) -> Path:
    cmake = shutil.which("cmake")
    if cmake is None:
        sys.exit("run_bench_step: cmake not found; pass --exe")
    gen = ["-G", "Ninja"] if shutil.which("ninja") else []
    log(f"configuring {build_dir}")
    subprocess.run([cmake, "-S", str(ROOT), "-B", str(build_dir), *gen,
                    "-DSPHFLUME_BUILD_TESTS=OFF", "-DSPHFLUME_BUILD_BENCHMARKS=ON"],
                   check=True, stdout=subprocess.DEVNULL)
    log("building bench_step")
    subprocess.run([cmake, "--build", str(build_dir), "--target", "bench_step"], check=True,
                   stdout=subprocess.DEVNULL)
    exe = build_dir / "bench_step"
    if not exe.exists():
        sys.exit(f"run_bench_step: {exe} was not produced")
    return exe


def loadavg() -> float | None:
    try:
        return float(Path("/proc/loadavg").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def cpu_ticks() -> tuple[int, int] | None:
    """(busy, total) jiffies of all CPUs from /proc/stat."""
    try:
        f = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    except (OSError, ValueError, IndexError):
        return None
    idle = f[3] + (f[4] if len(f) > 4 else 0)
    total = sum(f[:8])
    return total - idle, total


def busy_fraction(seconds: float) -> float | None:
    """Fraction of all CPUs busy over the next `seconds` (we are idle meanwhile)."""
    a = cpu_ticks()
    time.sleep(seconds)
    b = cpu_ticks()
    if a is None or b is None or b[1] == a[1]:
        return None
    return (b[0] - a[0]) / (b[1] - a[1])


class QuietWaiter:
    """Waits before a run until the other jobs on the shared machine leave the CPUs mostly
    idle, within a per-run and a total time budget."""

    def __init__(self, threshold: float, per_run: float, total: float) -> None:
        self.threshold, self.per_run, self.budget = threshold, per_run, total
        self.waited = 0.0

    def wait(self) -> float | None:
        t0 = time.monotonic()
        frac = busy_fraction(0.5)
        while (frac is not None and frac > self.threshold
               and time.monotonic() - t0 < self.per_run
               and self.waited + time.monotonic() - t0 < self.budget):
            time.sleep(1.5)
            frac = busy_fraction(0.5)
        self.waited += time.monotonic() - t0
        return frac


WAITER = QuietWaiter(0.25, 0.0, 0.0)  # replaced in main()
RETRY_BACKGROUND = 0.25  # re-run when other jobs used more than this share of the CPUs
MAX_ATTEMPTS = 2
RETRY_DEADLINE = 330.0  # no re-runs once the suite has taken this long [s]
SUITE_START = time.monotonic()


def bench_cmd(exe: Path, particles: int, threads: int, timing: tuple[int, int, int],
              effects: dict[str, str], h_over_dp: float = 1.5, delta: float = 0.1,
              dp: float | None = None) -> list[str]:
    steps, warmup, repeats = timing
    cmd = [str(exe), "--particles", str(particles), "--threads", str(threads),
           "--steps", str(steps), "--warmup", str(warmup), "--repeats", str(repeats),
           "--h-over-dp", repr(h_over_dp), "--delta", repr(delta)]
    if dp is not None:
        cmd += ["--dp", repr(dp)]
    for key, value in effects.items():
        cmd += [f"--{key}", value]
    return cmd


def run_one(exe: Path, suite: str, label: str, particles: int, threads: int,
            timing: tuple[int, int, int], effects: dict[str, str],
            h_over_dp: float = 1.5, delta: float = 0.1, dp: float | None = None) -> dict:
    cmd = bench_cmd(exe, particles, threads, timing, effects, h_over_dp, delta, dp)
    best: dict | None = None
    for attempt in range(MAX_ATTEMPTS):
        rec = _run_cmd(cmd)
        rec["suite"] = suite
        rec["label"] = label
        rec["attempt"] = attempt + 1
        bg = rec.get("background_cpu_fraction")
        log(f"  {suite:8s} {label:55s} N={rec['particles']:>8d} T={rec['threads']} "
            f"{rec['particle_steps_per_second'] / 1e6:7.3f} M particle-steps/s "
            f"({rec['ns_per_particle_step']:.0f} ns) [{rec['run_wall_seconds']:.1f} s, "
            f"background CPU {'?' if bg is None else f'{100 * bg:.0f}%'}]")
        if best is None or (bg is not None and best.get("background_cpu_fraction") is not None
                            and bg < best["background_cpu_fraction"]):
            best = rec
        if bg is None or bg <= RETRY_BACKGROUND:
            break
        if attempt + 1 >= MAX_ATTEMPTS:
            break
        if time.monotonic() - SUITE_START > RETRY_DEADLINE:
            log("    busy machine, but the suite is out of time for re-runs")
            break
        # A re-run only helps if the other jobs were a burst: skip it under steady load.
        now = WAITER.wait()
        if now is not None and now > WAITER.threshold:
            log(f"    busy machine (other jobs still use {100 * now:.0f}% of the CPUs): "
                "keeping this run")
            break
        log("    the machine was busy during the run: running it again")
    assert best is not None
    return best


WAIT_VARS = ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")


def engine_env(policy: str | None = None) -> dict[str, str]:
    """The environment for a bench_step run: the caller's, but with the OpenMP wait left to
    bench_step (which sets the engine's default, OMP_WAIT_POLICY = PASSIVE after
    GOMP_SPINCOUNT = 3000 spins, as the package does), or with OMP_WAIT_POLICY = `policy`."""
    env = {k: v for k, v in os.environ.items() if k not in WAIT_VARS}
    if policy is not None:
        env["OMP_WAIT_POLICY"] = policy
    return env


def _run_cmd(cmd: list[str], wait: bool = True, env: dict[str, str] | None = None) -> dict:
    idle_before = WAITER.wait() if wait else None
    load = loadavg()
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    c0 = cpu_ticks()
    t0 = time.monotonic()
    # No wait policy set here unless `env` sets one: bench_step sets the engine's default
    # itself unless the caller set either variable.
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900,
                          env=dict(os.environ) if env is None else env)
    wall = time.monotonic() - t0
    c1 = cpu_ticks()
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    background = None
    if c0 is not None and c1 is not None and c1[1] > c0[1]:
        tick = os.sysconf("SC_CLK_TCK")
        ours = (ru1.ru_utime + ru1.ru_stime - ru0.ru_utime - ru0.ru_stime) * tick
        background = max(0.0, ((c1[0] - c0[0]) - ours) / (c1[1] - c0[1]))
    if proc.returncode != 0:
        log(proc.stderr)
        raise RuntimeError(f"bench_step failed ({proc.returncode}): {' '.join(cmd)}")
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    if len(lines) != 1:
        raise RuntimeError(f"expected one JSON line, got {len(lines)}: {proc.stdout!r}")
    rec = json.loads(lines[0])
    rec["loadavg_1min_before"] = load
    rec["busy_cpu_fraction_before"] = None if idle_before is None else round(idle_before, 3)
    # Share of all CPUs used by other jobs during the run (system busy time minus ours).
    rec["background_cpu_fraction"] = None if background is None else round(background, 3)
    rec["run_wall_seconds"] = round(wall, 3)
    return rec


def resumable_rounds(jsonl: Path, rounds: int, resume: bool,
                     run_round: Callable[[int], list[dict]], what: str) -> list[dict]:
    """Rounds 1 .. `rounds` of records (each with its "round"), round k + 1 made by
    run_round(k), `jsonl` rewritten after every round, so that it holds whole rounds only; with
    `resume` the rounds already in `jsonl` are kept and not run again. `what` opens the log."""
    recs: list[dict] = []
    if resume and jsonl.exists():
        recs = [json.loads(x) for x in jsonl.read_text().splitlines() if x.strip()]
    done = max((r["round"] for r in recs), default=0)
    log(what + (f"; {done} rounds kept from {jsonl}" if done else ""))
    jsonl.parent.mkdir(parents=True, exist_ok=True)
    for k in range(done, rounds):
        recs += run_round(k)
        jsonl.write_text("".join(json.dumps(r) + "\n" for r in recs))
    return recs


SHARED_BELOW = 1.5  # core_to_core's read ratio below which the two cores share a cache


def probe_path(arg: str, who: str) -> Path | None:
    """The placement probe of a script's --probe argument: None for 'none' or a missing
    file (said once: the rounds then go without the cores' placement)."""
    if arg == "none":
        return None
    probe = Path(arg)
    if not probe.is_file():
        log(f"{who}: no probe at {probe} (build the core_to_core target): rounds without the "
            "cores' placement")
        return None
    return probe


def placement(probe: Path | None, round_no: int | None = None) -> dict | None:
    """Where the two cores sit at this moment (a virtual machine's host moves them):
    `core_to_core --json` (benchmarks/core_to_core.cpp), the flag round trip between them and
    the ratio of reading 768 KB the other core wrote to reading the core's own; None without
    the probe. Seen on this host: a ratio of 0.96-1.17 with a round trip of 97-133 ns (a
    shared cache), or 2.0-2.6 with 429-507 ns (none); a sample between the two straddles a
    move."""
    if probe is None or not probe.exists():
        return None
    proc = subprocess.run([str(probe), "--json"], capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        log(f"placement probe failed ({proc.returncode}): {proc.stderr.strip()}")
        return None
    rec: dict = json.loads(proc.stdout.strip().splitlines()[-1])
    if round_no is not None:
        log(f"  round {round_no}: cores {'share' if shared_cache(rec) else 'do not share'} a "
            f"cache (read ratio {rec['read_ratio']:.2f}, round trip "
            f"{rec['round_trip_ns']:.0f} ns)")
    return rec


def shared_cache(where: dict) -> bool:
    """Whether a placement record (placement()) shows the two cores sharing a cache."""
    return float(where["read_ratio"]) < SHARED_BELOW


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def nproc() -> str:
    exe = shutil.which("nproc")
    if exe:
        try:
            return subprocess.run([exe], capture_output=True, text=True,
                                  check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            pass
    return str(len(os.sched_getaffinity(0)))


def top_stages(rec: dict, k: int = 3) -> str:
    fr = rec.get("stage_seconds_fraction", {})
    best = sorted(fr.items(), key=lambda kv: -kv[1])[:k]
    return ", ".join(f"{name} {100 * f:.1f}%" for name, f in best)


def bg(rec: dict) -> str:
    b = rec.get("background_cpu_fraction")
    return "?" if b is None else f"{100 * b:.0f} %"


def markdown(scaling: list[dict], effects: list[tuple[str, str, dict]], dual: list[dict],
             total_seconds: float, versus: dict | None = None,
             busy: list[dict] | None = None, reuse: list[dict] | None = None) -> str:
    out: list[str] = []
    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    out.append("# bench_step results\n")
    out.append(f"- date: {now}")
    out.append(f"- machine: `nproc` = {nproc()}, CPU: {cpu_model()}")
    out.append("- the machine is shared and noisy: every figure is the median of R timed "
               "blocks (R in the JSON lines, `repeats`), each block several full steps; "
               "run-to-run differences of 10-20 % are normal. Before each run the script "
               "waits (briefly) for other jobs to leave the CPUs idle, measures the share of "
               "the CPUs other jobs used during the run (`bg CPU`, "
               "`background_cpu_fraction` in bench_step.jsonl) and re-runs it once "
               "when it exceeds 25 % and the machine has become quiet again (time "
               "permitting), keeping the quieter run. Two-thread figures with a high bg CPU "
               "are unreliable: every OpenMP region then waits for a descheduled thread")
    out.append("- scene: periodic free-surface channel, fluid depth H = 25 dp on 3 layers of "
               "wall particles, dp = 0.004 m, slope s = 0.002, hydrostatic density, "
               "c0 = 10 sqrt(gH), small 1/7-power initial velocity; the length sets N")
    out.append("- a step = `Simulation::step()`: neighbour search + sort, 2 force evaluations "
               "(symplectic), integrator, periodic wrap; double precision")
    out.append(f"- whole suite: {total_seconds:.0f} s")
    every = scaling + [r for _l, _k, r in effects] + dual
    noisy = [r for r in every if (r.get("background_cpu_fraction") or 0) > RETRY_BACKGROUND]
    if noisy:
        out.append(f"- **warning: {len(noisy)} of {len(every)} runs had other jobs using more "
                   f"than {100 * RETRY_BACKGROUND:.0f} % of the CPUs (bg CPU column); their "
                   "figures understate the engine's speed, the two-thread ones most**")
    out.append("")

    out.append("## (a) Scaling (symplectic, Wendland h = 1.5 dp, laminar, Fourtakas "
               "δ = 0.1, DBC)\n")
    out.append("| particles | threads | neighbours/particle | ns per particle-step | "
               "M particle-steps/s | speed-up vs 1 thread | bg CPU | largest stages |")
    out.append("|---:|---:|---:|---:|---:|---:|---:|---|")
    one = {r["particles"]: r for r in scaling if r["threads"] == 1}
    for r in scaling:
        base = one.get(r["particles"])
        sp = (base["median_seconds_per_step"] / r["median_seconds_per_step"]) if base else None
        out.append(f"| {r['particles']:,} | {r['threads']} | "
                   f"{r['neighbours_per_particle']:.1f} | {r['ns_per_particle_step']:.0f} | "
                   f"{r['particle_steps_per_second'] / 1e6:.3f} | "
                   f"{'' if sp is None else f'{sp:.2f}'} | {bg(r)} | {top_stages(r)} |")
    out.append("")

    out.append("## (b) Effect cost (1e5 particles, 2 threads, symplectic, Wendland h = 1.5 dp; "
               "the SPS stress lagged, as the flume runs it)\n")
    out.append("Relative cost = time per step / time per step of the full set. "
               "For a switched-off effect, 1 − relative cost is that effect's share of the "
               "full step; for a replacement it is the extra (or saved) cost of the "
               "alternative.\n")
    out.append("| effect | combination | M particle-steps/s | relative cost | "
               "Δ step time vs full | bg CPU | largest stages |")
    out.append("|---|---|---:|---:|---:|---:|---|")
    full = next(r for _, kind, r in effects if kind == "full")
    tf = full["median_seconds_per_step"]
    for label, _kind, r in effects:
        rel = r["median_seconds_per_step"] / tf
        out.append(f"| {label} | `{r['combination']}` | "
                   f"{r['particle_steps_per_second'] / 1e6:.3f} | {rel:.2f} | "
                   f"{100 * (rel - 1):+.0f} % | {bg(r)} | {top_stages(r)} |")
    out.append("")

    out.append("## (c) DualSPHysics-comparable configuration\n")
    out.append("14,000 particles, symplectic, Wendland h = 1.414 dp, laminar + SPS "
               "(Smagorinsky, the stress lagged by one evaluation as DualSPHysics computes "
               "it), Molteni δ = 0.1, DBC. DualSPHysics 5.4 on this machine: "
               f"{DUALSPH_REFERENCE / 1e6:.2f} M particle-steps/s on 2 threads, "
               f"{DUALSPH_REFERENCE_1T / 1e6:.3f} M on 1 thread (single precision; sphflume "
               "computes in double).\n")
    out.append("| geometry | threads | M particle-steps/s | ns per particle-step | "
               "neighbours/particle | × DualSPHysics | steps per list build | bg CPU | "
               "largest stages |")
    out.append("|---|---:|---:|---:|---:|---:|---:|---:|---|")
    for r in dual:
        ref = DUALSPH_REFERENCE if r["threads"] >= 2 else DUALSPH_REFERENCE_1T
        geom = (f"dp = {r['dp'] * 1e3:g} mm, {r['depth'] * 100:g} cm deep, "
                f"{r['length']:g} m long")
        out.append(f"| {geom} | {r['threads']} | {r['particle_steps_per_second'] / 1e6:.3f} | "
                   f"{r['ns_per_particle_step']:.0f} | {r['neighbours_per_particle']:.1f} | "
                   f"{r['particle_steps_per_second'] / ref:.2f} | "
                   f"{r.get('steps_per_list_build', 1):.0f} | {bg(r)} | {top_stages(r)} |")
    out.append("")
    if versus:
        out.append("## (d) Against the previous engine, built side by side\n")
        out.append(f"Runs A B A B (A = previous engine `{versus['baseline']}`, B = this one), "
                   f"{versus['rounds']} rounds each; the ratio of every round is B/A in "
                   "particle-steps/s, measured back to back. Each engine runs the case with the "
                   "flags it knows (an engine without `--sps-update` computes the SPS stress "
                   "from the current strain rate).\n")
        out.append("| case | threads | previous [M/s] | this [M/s] | median ratio | "
                   "per-round ratios |")
        out.append("|---|---:|---:|---:|---:|---|")
        for row in versus["rows"]:
            out.append(f"| {row['label']} | {row['threads']} | {row['a_median'] / 1e6:.3f} | "
                       f"{row['b_median'] / 1e6:.3f} | {row['ratio_median']:.2f} | "
                       + ", ".join(f"{x:.2f}" for x in row["ratios"]) + " |")
        out.append("")
    if busy:
        out.append("## (e) A busy second core\n")
        out.append("Another process spins on one core during each run (a Python busy loop). "
                   "The engine as it runs: OpenMP threads spin briefly, then sleep "
                   "(`default`: OMP_WAIT_POLICY=PASSIVE with GOMP_SPINCOUNT=3000, the "
                   "engine's default) and the run-time thread count (thread_governor.hpp, "
                   "`--adaptive-threads on`, the default) runs a step on fewer threads while "
                   "that is measured to be faster. For comparison the fixed thread count "
                   "(`--adaptive-threads off`), with the default, purely passive (PASSIVE, "
                   "no spin) and spinning (ACTIVE) waits. `steps at 1 / 2 threads`: the "
                   "2-thread run's steps, warm-up included.\n")
        out.append("| case | wait policy | run-time thread count | 1 thread [M/s] | "
                   "2 threads [M/s] | 2 / 1 | steps at 1 / 2 threads |")
        out.append("|---|---|---|---:|---:|---:|---|")
        for row in busy:
            at = row.get("two_steps_at_threads") or []
            at_text = " / ".join(str(x) for x in at) if len(at) > 1 else "–"
            out.append(f"| {row['label']} | {row['policy']} | {row.get('adaptive', 'off')} | "
                       f"{row['one'] / 1e6:.3f} | {row['two'] / 1e6:.3f} | "
                       f"{row['two'] / row['one']:.2f} | {at_text} |")
        out.append("")

    if reuse:
        out.append("## (f) The neighbour list kept across steps\n")
        out.append("The engine keeps the list while no particle can have moved half its skin "
                   "(0.1 h) by the end of the next step (`--list-reuse on`, the default; README, "
                   "Step cost), against a list sorted and built at every step "
                   "(`--list-reuse off`), run back to back in each round. The scene's flow is "
                   "slow (0.05 m/s at the surface, CFL 0.2: 0.001 h per step); a flume's "
                   "particles move about 0.02 h per step (the validation flume: 0.36 m/s, "
                   "c0 = 7 m/s, CFL 0.4), which the scene reaches at CFL 0.4 and 0.5 m/s. "
                   "`steps per build`: timed steps per list build of the kept list.\n")
        out.append("| case | threads | motion | built every step [M/s] | kept [M/s] | median "
                   "ratio | per-round ratios | steps per build |")
        out.append("|---|---:|---|---:|---:|---:|---|---:|")
        for row in reuse:
            out.append(f"| {row['label']} | {row['threads']} | {row['motion']} | "
                       f"{row['a_median'] / 1e6:.3f} | {row['b_median'] / 1e6:.3f} | "
                       f"{row['ratio_median']:.2f} | "
                       + ", ".join(f"{x:.2f}" for x in row["ratios"])
                       + f" | {row['steps_per_build']:.1f} |")
        out.append("")

    out.append("## Stage fractions of the step time\n")
    out.append("| run | " + " | ".join(STAGE_COLUMNS) + " |")
    out.append("|---|" + "---:|" * len(STAGE_COLUMNS))
    rows = [(f"scaling {r['particles']:,} × {r['threads']}", r) for r in scaling]
    rows += [(f"effects: {label}", r) for label, _k, r in effects]
    rows += [(f"DualSPHysics-comparable dp = {r['dp'] * 1e3:g} mm × {r['threads']}", r)
             for r in dual]
    for name, r in rows:
        fr = r.get("stage_seconds_fraction", {})
        cells = [f"{100 * fr[s]:.1f}" if s in fr else "–" for s in STAGE_COLUMNS]
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    out.append("\n(percent of the timed wall time; `other` is time outside the timed stages)\n")
    return "\n".join(out) + "\n"


STAGE_COLUMNS = ["neighbour_search", "equation_of_state", "wall_adami", "sps_strain_rate",
                 # sps_hand_on: an engine before 2026-12-23 (the copy after the force pass)
                 "sps_start", "pair_forces", "sps_hand_on", "time_step", "predictor", "neighbour_check", "corrector",
                 "periodic_wrap", "other"]

DUAL_EFFECTS = dict(DEFAULT_EFFECTS, diffusion="molteni", turbulence="smagorinsky",
                    **{"sps-update": "lagged"})


def known_flags(exe: Path) -> str:
    """bench_step's usage text (an engine built from an older checkout knows fewer flags)."""
    proc = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    return proc.stdout + proc.stderr


def for_exe(usage: str, effects: dict[str, str]) -> dict[str, str]:
    """The effects an engine of that usage text accepts: a flag it does not know is left out,
    so that it runs its only form (an engine without --sps-update computes the SPS stress
    from the current strain rate)."""
    return {k: v for k, v in effects.items() if f"--{k}" in usage}


def ab_rounds(base: Path, exe: Path, rounds: int, timing) -> dict:
    """The previous engine (A) against this one (B), back to back, `rounds` times."""
    cases = [("DualSPHysics-comparable (dp = 4 mm)", 14_000, 1, DUAL_EFFECTS, 1.414, DUALSPH_TIMING),
             ("DualSPHysics-comparable (dp = 4 mm)", 14_000, 2, DUAL_EFFECTS, 1.414, DUALSPH_TIMING),
             ("flume effect set, 1e5 particles", 100_000, 2, FULL_EFFECTS, 1.5, SIZES[100_000])]
    rows = []
    base_usage = known_flags(base)
    for label, n, threads, eff, hdp, t in cases:
        a_runs, b_runs, ratios = [], [], []
        for _ in range(rounds):
            ra = _run_cmd(bench_cmd(base, n, threads, timing(t), for_exe(base_usage, eff), hdp),
                          wait=False)
            rb = _run_cmd(bench_cmd(exe, n, threads, timing(t), eff, hdp), wait=False)
            a_runs.append(ra["particle_steps_per_second"])
            b_runs.append(rb["particle_steps_per_second"])
            ratios.append(b_runs[-1] / a_runs[-1])
        log(f"  A/B {label} T={threads}: {statistics.median(a_runs) / 1e6:.3f} -> "
            f"{statistics.median(b_runs) / 1e6:.3f} M/s, ratio {statistics.median(ratios):.2f}")
        rows.append({"label": label, "threads": threads, "a_median": statistics.median(a_runs),
                     "b_median": statistics.median(b_runs),
                     "ratio_median": statistics.median(ratios), "ratios": ratios})
    return {"baseline": str(base), "rounds": rounds, "rows": rows}


# A flume's motion per step: the validation flume moves a particle about 0.02 h per step
# (|u| 0.36 m/s, c0 7 m/s, CFL 0.4); the bench scene (c0 9.9 m/s) does at CFL 0.4 and 0.5 m/s.
FLUME_MOTION = {"cfl": "0.4", "surface-velocity": "0.5"}


def list_reuse(exe: Path, rounds: int, timing) -> list[dict]:
    """The kept list (B, the default) against a list built at every step (A), back to back."""
    cases = [("DualSPHysics-comparable (dp = 4 mm)", 14_000, 1, DUAL_EFFECTS, 1.414, DUALSPH_TIMING),
             ("DualSPHysics-comparable (dp = 4 mm)", 14_000, 2, DUAL_EFFECTS, 1.414, DUALSPH_TIMING),
             ("flume effect set, 1e5 particles", 100_000, 2, FULL_EFFECTS, 1.5, SIZES[100_000])]
    rows = []
    for motion, extra in (("the scene's (CFL 0.2, 0.05 m/s)", {}), ("a flume's (CFL 0.4, 0.5 m/s)",
                                                                    FLUME_MOTION)):
        for label, n, threads, eff, hdp, t in cases:
            e = dict(eff, **extra)
            a_runs, b_runs, ratios, per_build = [], [], [], []
            for _ in range(rounds):
                ra = _run_cmd(bench_cmd(exe, n, threads, timing(t), dict(e, **{"list-reuse": "off"}),
                                        hdp), wait=False)
                rb = _run_cmd(bench_cmd(exe, n, threads, timing(t), e, hdp), wait=False)
                a_runs.append(ra["particle_steps_per_second"])
                b_runs.append(rb["particle_steps_per_second"])
                ratios.append(b_runs[-1] / a_runs[-1])
                per_build.append(rb["steps_per_list_build"])
            log(f"  list reuse {label} T={threads}, motion {motion}: "
                f"{statistics.median(a_runs) / 1e6:.3f} -> {statistics.median(b_runs) / 1e6:.3f}"
                f" M/s, ratio {statistics.median(ratios):.2f}, steps per build "
                f"{statistics.median(per_build):.1f}")
            rows.append({"label": label, "threads": threads, "motion": motion,
                         "a_median": statistics.median(a_runs),
                         "b_median": statistics.median(b_runs),
                         "ratio_median": statistics.median(ratios), "ratios": ratios,
                         "steps_per_build": statistics.median(per_build)})
    return rows


def busy_core(exe: Path, timing) -> list[dict]:
    """1 and 2 threads while a second process keeps one core busy."""
    spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    out = []
    try:
        for label, n, eff, hdp, t in [
                ("DualSPHysics-comparable (dp = 4 mm)", 14_000, DUAL_EFFECTS, 1.414, DUALSPH_TIMING),
                ("flume effect set, 1e5 particles", 100_000, FULL_EFFECTS, 1.5, SIZES[100_000])]:
            # The engine as it runs (its default wait, the run-time thread count), then with a
            # fixed thread count: the default wait, purely passive and spinning, for comparison.
            for policy, adaptive in (("default", "on"), ("default", "off"), ("PASSIVE", "off"),
                                     ("ACTIVE", "off")):
                env = engine_env(None if policy == "default" else policy)
                e = dict(eff, **{"adaptive-threads": adaptive})
                one = _run_cmd(bench_cmd(exe, n, 1, timing(t), e, hdp), wait=False, env=env)
                two = _run_cmd(bench_cmd(exe, n, 2, timing(t), e, hdp), wait=False, env=env)
                at = two.get("steps_at_threads", [])
                out.append({"label": label, "policy": policy, "adaptive": adaptive,
                            "one": one["particle_steps_per_second"],
                            "two": two["particle_steps_per_second"],
                            "two_steps_at_threads": at})
                log(f"  busy core {label} {policy} adaptive {adaptive}: 1 thread "
                    f"{out[-1]['one'] / 1e6:.3f}, 2 threads {out[-1]['two'] / 1e6:.3f} M/s "
                    f"(steps at 1 / 2 threads: {at})")
    finally:
        spin.kill()
        spin.wait()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--exe", type=Path, help="bench_step executable (default: build it)")
    ap.add_argument("--build-dir", type=Path, default=ROOT / "build" / "bench")
    ap.add_argument("--results-dir", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--quick", action="store_true",
                    help="smoke test: 1 repeat of few steps (results not representative)")
    ap.add_argument("--max-wait", type=float, default=20.0,
                    help="seconds to wait per run for other jobs to leave the CPUs idle")
    ap.add_argument("--max-total-wait", type=float, default=90.0,
                    help="total budget of such waits [s]")
    ap.add_argument("--baseline-exe", type=Path,
                    help="bench_step of the previous engine, for the A/B section (d)")
    ap.add_argument("--baseline-label", default=None,
                    help="how section (d) names the previous engine (default: its path)")
    ap.add_argument("--rounds", type=int, default=5, help="A/B rounds of section (d)")
    ap.add_argument("--no-busy", action="store_true", help="skip section (e), the busy core")
    ap.add_argument("--no-reuse", action="store_true",
                    help="skip section (f), the kept neighbour list against one built per step")
    args = ap.parse_args()
    global WAITER
    WAITER = QuietWaiter(0.25, args.max_wait, args.max_total_wait)

    global SUITE_START
    SUITE_START = t_start = time.monotonic()
    exe = args.exe.resolve() if args.exe else build(args.build_dir)
    if not exe.exists():
        sys.exit(f"run_bench_step: {exe} does not exist")

    def timing(t: tuple[int, int, int]) -> tuple[int, int, int]:
        return (max(1, t[0] // 10), min(t[1], 1), 1) if args.quick else t

    records: list[dict] = []
    log("(a) scaling")
    scaling = []
    for n, t in SIZES.items():
        for threads in (1, 2):
            r = run_one(exe, "scaling", "default effects", n, threads, timing(t),
                        DEFAULT_EFFECTS)
            scaling.append(r)
            records.append(r)

    log("(b) effect cost")
    effects = []
    for label, over, kind in EFFECT_ROWS:
        r = run_one(exe, "effects", label, 100_000, 2, timing(SIZES[100_000]),
                    dict(FULL_EFFECTS, **over))
        effects.append((label, kind, r))
        records.append(r)

    log("(c) DualSPHysics-comparable")
    dual = []
    for dp in (0.004, 0.002):
        for threads in (1, 2):
            r = run_one(exe, "dualsph", f"DualSPHysics-comparable dp = {dp * 1e3:g} mm", 14_000,
                        threads, timing(DUALSPH_TIMING), DUAL_EFFECTS, h_over_dp=1.414,
                        delta=0.1, dp=dp)
            dual.append(r)
            records.append(r)

    versus = None
    if args.baseline_exe is not None:
        log("(d) against the previous engine")
        versus = ab_rounds(args.baseline_exe.resolve(), exe, 1 if args.quick else args.rounds,
                           timing)
        if args.baseline_label:
            versus["baseline"] = args.baseline_label
    busy = None
    if not args.no_busy:
        log("(e) a busy second core")
        busy = busy_core(exe, timing)
    reuse = None
    if not args.no_reuse and "--list-reuse" in known_flags(exe):
        log("(f) the neighbour list kept across steps")
        reuse = list_reuse(exe, 1 if args.quick else 3, timing)
    total = time.monotonic() - t_start
    args.results_dir.mkdir(parents=True, exist_ok=True)
    jsonl = args.results_dir / "bench_step.jsonl"
    md = args.results_dir / "bench_step.md"
    jsonl.write_text("".join(json.dumps(r) + "\n" for r in records))
    md.write_text(markdown(scaling, effects, dual, total, versus, busy, reuse))
    log(f"wrote {jsonl} and {md} (suite {total:.0f} s)")
    for r in dual:
        ref = DUALSPH_REFERENCE if r["threads"] >= 2 else DUALSPH_REFERENCE_1T
        log(f"DualSPHysics-comparable dp = {r['dp'] * 1e3:g} mm, {r['threads']} thread(s): "
            f"{r['particle_steps_per_second'] / 1e6:.3f} M particle-steps/s, "
            f"{r['particle_steps_per_second'] / ref:.2f} x DualSPHysics 5.4")
    med = statistics.median(r["ns_per_particle_step"] for r in scaling if r["threads"] == 1)
    log(f"median single-thread cost over sizes: {med:.0f} ns per particle-step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
