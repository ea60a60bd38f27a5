// The run-time thread count (core/thread_governor.hpp), driven by a simulated machine: each
// step costs a given wall time for the team it is given; this process uses `team` cores
// meanwhile and the other processes `others` cores. The governor must keep the maximum on a
// quiet machine without a single probe, move to fewer threads when they are faster, move back
// when the machine is quiet again, and probe ever more rarely while a probe does not pay.
#include <doctest/doctest.h>

#include <sphflume/core/thread_governor.hpp>

#include <functional>

using sphflume::GovernorClocks;
using sphflume::Index;
using sphflume::ThreadGovernor;

namespace {

struct Machine {
  GovernorClocks clock;
  bool proc_stat = true;
  // cost(team, t) [s per step] and others(t) [cores] at simulated time t
  std::function<double(int, double)> cost;
  std::function<double(double)> others = [](double) { return 0.0; };

  // Runs until simulated time t_end; returns the steps at each team size in [t_from, t_end).
  std::vector<Index> run(ThreadGovernor& g, int max_threads, double t_end, double t_from = 0) {
    std::vector<Index> at(static_cast<std::size_t>(max_threads) + 1, 0);
    clock.have_machine = proc_stat;
    while (clock.wall < t_end) {
      const int team = g.team(max_threads);
      REQUIRE(team >= 1);
      REQUIRE(team <= max_threads);
      const double dt = cost(team, clock.wall);
      if (clock.wall >= t_from) ++at[static_cast<std::size_t>(team)];
      clock.own_cpu += team * dt;
      clock.machine_busy += (team + others(clock.wall)) * dt;
      clock.wall += dt;
      if (g.stepped(dt)) g.close_window(clock);
    }
    return at;
  }
};

double share(const std::vector<Index>& at, int team) {
  Index all = 0;
  for (Index s : at) all += s;
  return static_cast<double>(at[static_cast<std::size_t>(team)]) / static_cast<double>(all);
}

}  // namespace

TEST_CASE("thread governor: a quiet machine keeps the maximum and never probes") {
  ThreadGovernor g;
  Machine m;
  m.cost = [](int team, double) { return team == 2 ? 4e-3 : 6.8e-3; };
  const auto at = m.run(g, 2, 120.0);
  CHECK(at[1] == 0);
  CHECK(g.probes() == 0);
  CHECK(g.switches() == 0);
}

TEST_CASE("thread governor: a busy core moves the run to one thread, a quiet one back") {
  // bench_step.md (e): with a spinning process on the other core, 2 threads ran at 0.82 of 1.
  ThreadGovernor g;
  Machine m;
  const double busy_from = 10, busy_to = 70;
  auto busy = [=](double t) { return t >= busy_from && t < busy_to; };
  m.others = [=](double t) { return busy(t) ? 1.0 : 0.0; };
  m.cost = [=](int team, double t) {
    if (busy(t)) return team == 2 ? 6.8e-3 / 0.82 : 6.8e-3;
    return team == 2 ? 4e-3 : 6.8e-3;
  };
  auto quiet = m.run(g, 2, busy_from);
  CHECK(quiet[1] == 0);
  CHECK(g.probes() == 0);
  // Busy: on one thread after at most 3 windows (two to confirm, one probe) of 0.25 s.
  m.run(g, 2, busy_from + 1.0);
  const auto busy_part = m.run(g, 2, busy_to, busy_from + 1.0);
  CHECK(share(busy_part, 1) > 0.97);
  // Probes back to 2 threads that do not pay: waits of 4, 8, 16, ... 64 s, a handful in 60 s.
  CHECK(g.probes() <= 8);
  // Quiet again: back on 2 threads within 1 s (one window to see it, one probe).
  m.run(g, 2, busy_to + 1.0);
  const Index switches = g.switches();
  const auto after = m.run(g, 2, busy_to + 30, busy_to + 1.0);
  CHECK(after[1] == 0);
  CHECK(g.switches() == switches);
  CHECK(g.switches() == 2);
}

TEST_CASE("thread governor: a busy core on which two threads still pay stays on two") {
  ThreadGovernor g;
  Machine m;
  m.others = [](double) { return 1.0; };
  m.cost = [](int team, double) { return team == 2 ? 5e-3 : 6.8e-3; };
  const auto at = m.run(g, 2, 60.0);
  CHECK(share(at, 2) > 0.97);
  CHECK(g.switches() == 0);
  CHECK(g.probes() <= 8);
  // Each probe to one thread lasts two windows of 37 steps (0.25 s at 6.8 ms), the last one
  // perhaps cut short by the end of the run.
  CHECK(at[1] <= g.probes() * 2 * 37);
  CHECK(at[1] > (g.probes() - 1) * 2 * 37);
}

TEST_CASE("thread governor: a busy core on which two threads are no faster goes to one") {
  // The comparable case with a spinning process on the other core: two threads within a few
  // percent of one (0.88-1.0 of it per run). A tie goes to one thread, which the other
  // process cannot slow; two threads a little faster (1 %) is a tie too.
  ThreadGovernor g;
  Machine m;
  m.others = [](double) { return 1.0; };
  m.cost = [](int team, double) { return team == 2 ? 0.99 * 5.3e-3 : 5.3e-3; };
  m.run(g, 2, 1.0);
  const auto at = m.run(g, 2, 60.0, 1.0);
  CHECK(share(at, 1) > 0.97);
  CHECK(g.switches() == 1);  // and the probes back to two threads do not pay
  CHECK(g.probes() <= 8);
}

TEST_CASE("thread governor: a run started beside a busy job leaves two threads after one window") {
  // The comparable case (busy_core_rounds.md): 2 threads at 0.82 of one with a busy core.
  // The first step opens the first window; a window is 0.25 s (31 steps of 8.3 ms). With a
  // whole core taken the first window starts the probe; with half a core (above busy_cores,
  // below start_busy_cores) the second does, as for contention that comes later in a run.
  auto steps_on_two = [](double others) {
    ThreadGovernor g;
    Machine m;
    m.others = [=](double) { return others; };
    m.cost = [](int team, double) { return team == 2 ? 6.8e-3 / 0.82 : 6.8e-3; };
    const auto at = m.run(g, 2, 2.0);
    CHECK(g.switches() == 1);
    return at[2];
  };
  const Index busy = steps_on_two(1.0);
  const Index half = steps_on_two(0.5);
  CAPTURE(busy);
  CAPTURE(half);
  CHECK(busy == 1 + 31);
  CHECK(half == 1 + 2 * 31);
}

TEST_CASE("thread governor: a busy first window alone costs one probe, not the run") {
  // Another job busy during the run's first window only (the launcher finishing, say): one
  // probe to one thread, not kept (one thread is 1.7 times slower on the quiet machine),
  // then the maximum for the rest of the run.
  ThreadGovernor g;
  Machine m;
  m.others = [](double t) { return t < 0.2 ? 1.0 : 0.0; };
  m.cost = [](int team, double) { return team == 2 ? 4e-3 : 6.8e-3; };
  const auto at = m.run(g, 2, 60.0);
  CHECK(g.probes() == 1);
  CHECK(g.switches() == 0);
  CHECK(at[1] <= 2 * 37);  // the probe's two windows of 0.25 s at 6.8 ms
  CHECK(share(at, 2) > 0.99);
}

TEST_CASE("thread governor: a probe to fewer threads is judged on the faster of two windows") {
  // A busy core, one thread 4 % faster than two, but the first window after each switch to
  // one thread 12 % slower (the host's swings, or the scheduler settling): judged on that
  // window alone the probe fails and the run stays on two threads until the next one.
  ThreadGovernor g;
  Machine m;
  m.others = [](double) { return 1.0; };
  int last = 2;
  double since = 0;
  m.cost = [&](int team, double t) {
    if (team != last) since = t;
    last = team;
    if (team == 2) return 5.0e-3;
    return t - since < 0.25 ? 5.6e-3 : 4.8e-3;
  };
  m.run(g, 2, 2.0);
  const auto at = m.run(g, 2, 60.0, 2.0);
  CHECK(share(at, 1) > 0.97);
  CHECK(g.switches() == 1);
}

TEST_CASE("thread governor: a slowdown /proc/stat does not show starts the probes") {
  // A host's other guests on the same cores: both threads slower, no other process visible.
  ThreadGovernor g;
  Machine m;
  m.cost = [](int team, double t) {
    if (t < 20) return team == 2 ? 4e-3 : 6.8e-3;
    return team == 2 ? 9e-3 : 7.0e-3;
  };
  m.run(g, 2, 21.0);
  const auto slow = m.run(g, 2, 60.0, 21.0);
  CHECK(share(slow, 1) > 0.95);
}

TEST_CASE("thread governor: without /proc/stat it probes on the doubling schedule alone") {
  ThreadGovernor g;
  Machine m;
  m.proc_stat = false;
  m.cost = [](int team, double) { return team == 2 ? 4e-3 : 6.8e-3; };
  const auto at = m.run(g, 2, 120.0);
  CHECK(share(at, 2) > 0.99);
  CHECK(g.probes() >= 1);
  CHECK(g.probes() <= 6);  // 1 + waits of 8, 16, 32, 64 s within 120 s
  CHECK(g.switches() == 0);
}

TEST_CASE("thread governor: without /proc/stat a tie keeps the threads") {
  // Without /proc/stat every window counts as contended; a quiet machine on which one thread
  // is within 1 % of two must not lose its second thread to the tie rule (a probe back would
  // need a 3 % gain).
  ThreadGovernor g;
  Machine m;
  m.proc_stat = false;
  m.cost = [](int team, double) { return team == 2 ? 5.0e-3 : 5.05e-3; };
  const auto at = m.run(g, 2, 120.0);
  CHECK(share(at, 2) > 0.97);
  CHECK(g.switches() == 0);
}

TEST_CASE("thread governor: a new maximum restarts it there; one thread never probes") {
  ThreadGovernor g;
  Machine m;
  m.others = [](double) { return 1.0; };
  m.cost = [](int, double) { return 5e-3; };
  const auto one = m.run(g, 1, 30.0);
  CHECK(one[1] > 0);
  CHECK(g.probes() == 0);
  CHECK(g.team(4) == 4);
}
