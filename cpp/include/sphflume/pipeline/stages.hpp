// Run-time stages: the per-step work of a simulation as an ordered list built once from the
// case (design.md §3). Each stage counts its calls, wall time and pair evaluations; the term
// counters (density_diffusion, laminar_viscosity, ...) record the pair evaluations of each
// per-pair effect, and exist only when that effect is compiled into the chosen pair loop.
#pragma once

#include <sphflume/core/real.hpp>

#include <chrono>
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace sphflume::pipeline {

struct Counter {
  Index calls = 0;
  Index pairs = 0;
  double seconds = 0;
};

class Counters {
 public:
  Counter& operator[](const std::string& name) { return c_[name]; }
  const std::map<std::string, Counter>& all() const { return c_; }
  void reset() { c_.clear(); }

 private:
  std::map<std::string, Counter> c_;
};

struct Stage {
  std::string name;
  std::function<Index()> run;  // returns pair evaluations (0 for per-particle stages)
};

inline void run_stage(const Stage& s, Counters& counters) {
  const auto t0 = std::chrono::steady_clock::now();
  const Index pairs = s.run();
  const auto t1 = std::chrono::steady_clock::now();
  Counter& c = counters[s.name];
  c.calls += 1;
  c.pairs += pairs;
  c.seconds += std::chrono::duration<double>(t1 - t0).count();
}

}  // namespace sphflume::pipeline
