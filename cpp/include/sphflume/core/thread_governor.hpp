// The run-time thread count (issue 12, a busy second core).
//
// A step runs on the OpenMP maximum unless fewer threads have been measured to be faster.
// That happens when other processes hold a core: every barrier of a step then waits for a
// descheduled thread, and a 2-thread run fell to 0.82 of a 1-thread run with passive waits
// (0.39 with spinning ones; benchmarks/results/bench_step.md (e)). Results do not depend on
// the thread count (bitwise the same for any count, tests/cpp/test_determinism.cpp), so the
// count can change between any two steps: only the speed changes.
//
// The governor times the steps in windows of at least `window` seconds of stepping (the time
// between steps, such as a run's probes and output, is left out). It watches the CPU time that
// other processes (and, in a virtual machine, its host: steal time) take from the machine: the
// busy time of all CPUs (Linux /proc/stat) minus this process's own CPU time. While they take
// more than `busy_cores` (two windows in a row), it probes one thread fewer (one more when on
// a single thread). A probe to more threads lasts one window and is kept when its time per
// step is at least `gain` below the mean of the two windows before it (the one window before
// it, right after the machine changed: then the first probe is judged against a single
// window). A probe to fewer threads lasts `fewer_windows` windows and is kept unless the
// faster one's time is more than `keep_fewer` above that mean: a tie goes to fewer threads,
// whose speed the other processes cannot take, and which leave a core to them. The tie and the
// second window need contention that /proc/stat measured; without it every window counts as
// contended, and a probe to fewer threads is kept only when `gain` faster, on one window. The
// run's first window needs no second one when /proc/stat shows most of a core taken
// (`start_busy_cores`): a run started beside a busy job leaves two threads half a window
// sooner. A
// window `slow` times slower than the best recent one on the same count starts the probes too:
// on a virtual machine the host's other guests can slow both threads without showing in
// /proc/stat (measured here: 2-thread steps at 4.1 ms, then 8.1 ms, with this process alone
// using 1.8 cores). A probe that does not pay doubles the wait before the next one (from
// `first_wait` up to `longest_wait`). When the others leave, it probes one thread more at
// once. On a quiet machine it never probes; it then costs two clock reads per step and one
// read of /proc/stat per window. Without /proc/stat it probes on the doubling schedule alone.
//
// Tried before in another form and dropped (README, Step cost): probes on a fixed schedule
// (1 s windows after 30, 60, 120 ... s) cost a quiet run 6 % and gained nothing on a busy
// core, where two threads then ran as fast as one. The probes here come only with
// contention; with ties to fewer threads and two-window probes the busy-core A/B rounds of
// benchmarks/results/bench_step_ab_governor_tie.md find two threads at 0.93-1.06 of one
// (median 1.00 on both cases).
#pragma once

#include <sphflume/core/real.hpp>

#include <vector>

namespace sphflume {

// Cumulative clock readings [s].
struct GovernorClocks {
  double wall = 0;         // monotonic wall clock
  double own_cpu = 0;      // CPU time of this process, all threads
  double machine_busy = 0; // busy time of all CPUs of the machine (steal included)
  bool have_machine = false;

  static GovernorClocks now();  // reads the clocks (thread_governor.cpp)
};

class ThreadGovernor {
 public:
  struct Settings {
    double window = 0.25;       // [s] of stepping per measurement window, and
    Index window_steps = 8;     // at least this many steps (a window of 3-4 steps of a
                                // busy 1e5-particle run was noise enough to keep a probe
                                // that did not pay)
    double busy_cores = 0.3;    // other processes' load that starts the probes [cores]
    double start_busy_cores = 0.7;  // in the first window of a run (or of a new maximum)
                                // this much other load starts them at once, without the
                                // second window: a busy core is 1.0, and the second window
                                // kept the comparable case on two threads for another 40
                                // steps, 1 % of a 10 s busy run (busy_core_rounds.md)
    double gain = 0.03;         // a probe to more threads is kept when this much faster
                                // per step (so is any probe without /proc/stat)
    double keep_fewer = 0.03;   // under measured contention a probe to fewer threads is kept
                                // unless it is this much slower per step: a tie goes to
                                // fewer threads (with a 3 % gain asked of them too, the
                                // comparable case stayed on two threads in 2 of 6 busy-core
                                // runs, at 0.90 and 0.99 of a one-thread run;
                                // benchmarks/results/bench_step_ab_governor_tie.md)
    Index fewer_windows = 2;    // such a probe lasts this many windows and is judged on the
                                // faster of them (one window of 0.25 s, 5 % noisier than the
                                // 3 % asked, left the comparable case on two threads at 0.77
                                // of one in the suite's busy-core run of 2026-12-23)
    double first_wait = 4.0;    // [s] after a probe that did not pay, doubled each time
                                // (with 1 s, the probes of a busy 1e5-particle run cost it
                                // 6-10 % in bench_step's 15-30 s runs)
    double longest_wait = 64.0; // [s]
    double slow = 1.25;         // a window this much slower than the best recent one at the
                                // same count is contention too
    double forget = 0.01;       // the best recent window's time per step rises by this
                                // fraction per window (the flow's own cost drifts)
  };

  ThreadGovernor() = default;
  explicit ThreadGovernor(Settings s) : set_(s) {}

  // The team for the next step, at most max_threads (the OpenMP maximum; a new maximum
  // restarts the governor at it).
  int team(int max_threads);
  // After the step, with its wall time [s]. True when a window is complete (or, at the first
  // step, none is open): then close_window wants the clocks.
  bool stepped(double step_seconds);
  void close_window(const GovernorClocks& now);

  // Steps run at each team size (index = threads), probes made and switches kept.
  const std::vector<Index>& steps_at() const { return steps_at_; }
  Index probes() const { return probes_; }
  Index switches() const { return switches_; }
  // Other processes' load measured over the last window [cores], -1 without /proc/stat.
  double others() const { return others_; }

 private:
  void open(const GovernorClocks& now);

  Settings set_;
  int max_ = 0, cur_ = 0;
  bool opened_ = false;
  GovernorClocks t0_;
  Index window_steps_ = 0;
  double window_busy_ = 0;  // wall time inside the window's steps [s]
  bool probing_ = false;
  int probe_team_ = 0;
  bool probe_fewer_ = false;  // the probe is to fewer threads under measured contention
  Index probe_windows_ = 0;  // windows of the probe so far
  double probe_cost_ = 0;    // the probe's fastest window so far [s per step]
  double ref_cost_ = 0;   // mean time per step of the last two windows at cur_ [s]
  double last_cost_ = 0;  // of the last window at cur_ [s]; 0 after a switch
  bool contended_ = false;
  bool signaled_ = false;  // the last window showed contention
  bool first_ = true;      // the next closed window is the first of the run (or maximum)
  double wait_ = 0, next_probe_ = 0;
  double others_ = -1;
  std::vector<double> best_cost_;  // per team size [s per step]
  std::vector<Index> steps_at_;
  Index probes_ = 0, switches_ = 0;
};

}  // namespace sphflume
