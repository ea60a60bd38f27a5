// A simulation owns its particles, grid, neighbour list, chosen effects and its step plan;
// nothing is global, so several can live in one process.
//
// One step (both integrators evaluate the rates twice), as the plan lists it:
//   neighbour search (sort, list)  ->  rates at t^n  ->  time step  ->  predictor
//   ->  buffers  ->  [list refresh]  ->  rates at t^{n+1/2}  ->  corrector  ->  buffers
//   ->  bed time average  ->  equation of state  ->  periodic wrap / recycling
//   ->  [wall function: reference velocity and bed stress for the next step]
// where "rates" is: equation of state, wall pressure (Adami), SPS strain pass, pair forces,
// [the wall function's bed shear].
// Only the stages the case needs are in the plan; step() and stage_names() both read it.
#pragma once

#include <sphflume/boundaries/buffers.hpp>
#include <sphflume/boundaries/wall_function.hpp>
#include <sphflume/core/config.hpp>
#include <sphflume/core/particles.hpp>
#include <sphflume/core/thread_governor.hpp>
#include <sphflume/integrators/integrators.hpp>
#include <sphflume/neighbours/cell_grid.hpp>
#include <sphflume/neighbours/neighbour_list.hpp>
#include <sphflume/physics/equation_of_state.hpp>
#include <sphflume/physics/pair.hpp>
#include <sphflume/pipeline/dispatch.hpp>
#include <sphflume/pipeline/stages.hpp>

#include <optional>
#include <string>
#include <vector>

namespace sphflume {

// Initial particle data, all of length n (vectors n x 2 row-major).
struct ParticleInit {
  std::vector<Real> position, velocity, density, mass, wall_velocity;
  std::vector<std::int64_t> kind;
};

class Simulation {
 public:
  Simulation(const Config& config, const ParticleInit& init);

  void step();
  // Steps until time >= until or max_steps were taken (max_steps < 0: no limit).
  Index advance(Real until, Index max_steps = -1);
  // Neighbour search and one rates evaluation at the current state, no time advance.
  void evaluate_rates_now();

  const Config& config() const { return cfg_; }
  Particles& particles() { return parts_; }
  const Particles& particles() const { return parts_; }
  Real time() const { return time_; }
  Real dt() const { return dt_; }
  Real initial_dt() const { return dt0_; }
  Index step_count() const { return steps_; }
  // Restoring a state (Python's set_state) sets the clock last: the kept neighbour list is
  // then rebuilt from the state's list_origin (search), as if it had been kept.
  void set_clock(Real time, Index steps, Real dt0) {
    time_ = time;
    steps_ = steps;
    dt0_ = dt0;
    list_built_ = false;
  }
  // After writing fields through particles() (kinds, or a whole state): the next search
  // rebuilds the kept list from list_origin instead of trusting it. Positions need not call
  // it: a kept list is checked against every particle's displacement before each step.
  void invalidate_list() { list_built_ = false; }
  const pipeline::Counters& counters() const { return counters_; }
  void reset_counters() { counters_.reset(); }
  std::vector<std::string> stage_names() const;
  std::string combination() const { return pipeline::combination_name(cfg_); }
  // Shear-flux probe (pipeline::shear_flux) at the current state.
  std::vector<Real> shear_flux(const std::vector<Real>& edges, Real x_lo, Real x_hi);
  // Time step the Monaghan & Kos criterion gives for the rates currently stored.
  Real stable_dt() const;
  // U_buf of the inflow/outflow buffers, changeable between steps. Throws without buffers or
  // for a non-finite value.
  void set_buffer_velocity(Real u);
  Real buffer_velocity() const;  // throws without buffers
  bool has_buffers() const { return buffers_.has_value(); }
  // The wall function (flume.bed = "wall_function"); throws without one.
  const boundaries::WallFunction& wall_function() const;
  std::vector<Real> wall_function_state() const;
  void set_wall_function_state(const std::vector<Real>& s);
  bool has_wall_function() const { return wall_function_.has_value(); }
  // Neighbour-list rebuilds before a half step (the skin bound failed); 0 in normal runs.
  Index list_refreshes() const { return refreshes_; }
  // Searches that sorted the particles and built the list (every step without
  // Config::list_reuse; with it, only when the kept list's skin no longer covers a step).
  Index list_builds() const { return list_builds_; }
  // Pairs within the support that the step's list lacks, by brute force over all pairs
  // (O(n^2); tests): 0 whenever the list is valid.
  Index missing_pairs() const;
  // The run-time thread count (core/thread_governor.hpp): on by default; a step then runs on
  // at most the OpenMP maximum, on fewer while that is measured to be faster (a busy core).
  // Off, every step runs on the maximum. Results are the same either way.
  void set_adaptive_threads(bool on) { adaptive_threads_ = on; }
  bool adaptive_threads() const { return adaptive_threads_; }
  const ThreadGovernor& thread_governor() const { return governor_; }
  // A governor with other settings (tests: one that changes the team at every step).
  void set_thread_governor(const ThreadGovernor::Settings& s) { governor_ = ThreadGovernor(s); }

 private:
  void build_plan();
  void search();
  void full_search();
  void restore_list();
  void wrap();
  void refresh_list_if_needed();
  // The step's list when its fluid rows are whole, else a whole list built for the current
  // positions (NeighbourList::half: for the passes that gather over whole rows, which then run
  // once, at the first evaluation or at sampling times).
  const NeighbourList& whole_list();
  integrators::StateArrays state_arrays();
  bool parallel() const { return parts_.size() >= cfg_.min_parallel_particles; }

  const Config cfg_;
  Particles parts_;
  ParticleView view_;  // the registry's storage never moves, so one view serves the whole run
  CellGrid grid_;
  CellGrid refresh_grid_;
  NeighbourList nlist_;
  CellGrid whole_grid_;         // whole_list()
  NeighbourList whole_nlist_;
  std::vector<Index> whole_order_;
  Real skin_ = 0;  // list radius - support
  physics::Prepared prepared_;
  physics::Tait eos_;
  const pipeline::PairPasses& passes_;
  std::optional<boundaries::Buffers> buffers_;
  std::optional<boundaries::WallFunction> wall_function_;
  std::vector<Real> bed_ax_;  // scratch: the wall function's acceleration, for shear_flux
  pipeline::Counters counters_;
  std::vector<Index> order_;
  std::vector<pipeline::Stage> plan_;        // one step, in order
  std::vector<pipeline::Stage> rates_plan_;  // one rates evaluation (for probes and restarts)
  Real time_ = 0, dt_ = 0, dt0_ = 0;
  Real max_speed_ = 0;  // of the fluid at t^n, from the time-step stage
  Index steps_ = 0;
  Index refreshes_ = 0;
  Index list_builds_ = 0;
  // The kept list (Config::list_reuse): built in this process (else the next search rebuilds
  // it from list_origin or searches), the largest displacement since its build at the last
  // search [m], the state fields list_origin (positions at the build) and list_wrap (the x
  // the periodic wrap added since, so that x - list_wrap - origin is the true displacement),
  // and the wrap's per-particle scratch (-1, 0, +1 periods).
  bool list_built_ = false;
  Real list_drift_ = 0;
  Real* origin_ = nullptr;
  Real* wrap_ = nullptr;
  std::vector<signed char> wrapped_;
  bool sps_started_ = false;  // Config::sps_lagged: the first tau has been computed
  bool adaptive_threads_ = true;
  ThreadGovernor governor_;  // the run-time thread count (not state: results do not see it)
};

}  // namespace sphflume
