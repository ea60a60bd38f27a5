#include <sphflume/core/thread_governor.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>

#if defined(__unix__)
#include <unistd.h>
#endif

namespace sphflume {

GovernorClocks GovernorClocks::now() {
  GovernorClocks c;
  c.wall = std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
               .count();
#if defined(__unix__)
  timespec ts{};
  if (clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts) == 0)
    c.own_cpu = static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
  // First line of /proc/stat: cpu user nice system idle iowait irq softirq steal ... (ticks).
  if (std::FILE* f = std::fopen("/proc/stat", "r")) {
    unsigned long long v[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    const int got = std::fscanf(f, "cpu %llu %llu %llu %llu %llu %llu %llu %llu", &v[0], &v[1],
                                &v[2], &v[3], &v[4], &v[5], &v[6], &v[7]);
    std::fclose(f);
    const long tick = sysconf(_SC_CLK_TCK);
    if (got >= 4 && tick > 0) {
      const unsigned long long busy = v[0] + v[1] + v[2] + v[5] + v[6] + v[7];
      c.machine_busy = static_cast<double>(busy) / static_cast<double>(tick);
      c.have_machine = true;
    }
  }
#endif
  return c;
}

int ThreadGovernor::team(int max_threads) {
  max_threads = std::max(1, max_threads);
  if (max_threads != max_) {  // first step, or the caller changed the maximum
    max_ = cur_ = max_threads;
    best_cost_.assign(static_cast<std::size_t>(max_threads) + 1, 0);
    opened_ = probing_ = contended_ = signaled_ = false;
    first_ = true;
    wait_ = set_.first_wait;
    next_probe_ = 0;
  }
  const int t = probing_ ? probe_team_ : cur_;
  const auto slot = static_cast<std::size_t>(t);
  if (steps_at_.size() <= slot) steps_at_.resize(slot + 1, 0);
  ++steps_at_[slot];
  return t;
}

void ThreadGovernor::open(const GovernorClocks& now) {
  t0_ = now;
  window_steps_ = 0;
  window_busy_ = 0;
  opened_ = true;
}

bool ThreadGovernor::stepped(double step_seconds) {
  if (!opened_) return true;  // the first step of a run or of a new maximum: not measured
  ++window_steps_;
  window_busy_ += step_seconds;
  return window_busy_ >= set_.window && window_steps_ >= set_.window_steps;
}

void ThreadGovernor::close_window(const GovernorClocks& now) {
  if (!opened_ || window_steps_ == 0) {
    open(now);
    return;
  }
  const double cost = window_busy_ / static_cast<double>(window_steps_);
  const double span = std::max(now.wall - t0_.wall, window_busy_);
  const bool measured = now.have_machine && t0_.have_machine;
  others_ = measured ? std::max(0.0, ((now.machine_busy - t0_.machine_busy) -
                                      (now.own_cpu - t0_.own_cpu)) / span)
                     : -1;
  auto& best = best_cost_[static_cast<std::size_t>(probing_ ? probe_team_ : cur_)];
  const bool first = first_;
  first_ = false;
  best = best > 0 ? std::min(best * (1 + set_.forget), cost) : cost;
  if (probing_) {
    const bool fewer = probe_fewer_;
    probe_cost_ = probe_windows_ > 0 ? std::min(probe_cost_, cost) : cost;
    ++probe_windows_;
    if (fewer && probe_windows_ < set_.fewer_windows) {  // judged on its faster window
      open(now);
      return;
    }
    probing_ = false;
    const double c = probe_cost_;
    if (fewer ? c <= ref_cost_ * (1 + set_.keep_fewer) : c < ref_cost_ * (1 - set_.gain)) {
      cur_ = probe_team_;
      ++switches_;
      ref_cost_ = c;
      last_cost_ = 0;
      wait_ = set_.first_wait;
    } else {
      wait_ = std::min(2 * wait_, set_.longest_wait);
    }
    next_probe_ = now.wall + wait_;
  } else {
    // Contention: other processes' load, or (what /proc/stat does not show: a host's other
    // guests on the same cores) steps markedly slower than the best recent window at cur_.
    const bool signal = !measured || others_ > set_.busy_cores ||
                        cost > set_.slow * best_cost_[static_cast<std::size_t>(cur_)];
    // Two windows in a row, so that one disturbance (the run's first window, a short job)
    // does not cost a probe; but a first window in which /proc/stat measured most of a core
    // taken by others is a run started beside a busy job, and goes at once.
    const bool contended =
        signal && (signaled_ || !measured || (first && others_ >= set_.start_busy_cores));
    signaled_ = signal;
    if (contended != contended_) {  // the machine changed: look at once, against this window
      wait_ = set_.first_wait;
      next_probe_ = now.wall;
      last_cost_ = 0;
    }
    contended_ = contended;
    ref_cost_ = last_cost_ > 0 ? (last_cost_ + cost) / 2 : cost;
    last_cost_ = cost;
    int target = 0;
    if (contended) target = cur_ > 1 ? cur_ - 1 : (cur_ < max_ ? cur_ + 1 : 0);
    else if (cur_ < max_) target = cur_ + 1;
    if (target > 0 && now.wall >= next_probe_) {
      probing_ = true;
      probe_team_ = target;
      probe_windows_ = 0;
      // The tie rule and the second window need contention that was measured: without
      // /proc/stat every window counts as contended, and on a quiet machine a tie would
      // then take threads away one at a time (a probe back must be `gain` faster).
      probe_fewer_ = contended && measured && target < cur_;
      ++probes_;
    }
  }
  open(now);
}

}  // namespace sphflume
