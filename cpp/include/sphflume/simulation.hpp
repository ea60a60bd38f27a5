// A simulation owns its particles, grid, chosen effects and stage lists; nothing is global,
// so several can live in one process.
//
// One step (both integrators evaluate the rates twice):
//   neighbour search (sort)  ->  rates at t^n  ->  time step  ->  predictor  ->  buffers
//   ->  rates at t^{n+1/2}  ->  corrector  ->  buffers  ->  periodic wrap / recycling
// where "rates" is the list: equation of state, wall pressure (Adami), SPS strain pass,
// pair forces; only the stages the case needs are in the lists.
#pragma once

#include <sphflume/core/config.hpp>
#include <sphflume/core/particles.hpp>
#include <sphflume/integrators/integrators.hpp>
#include <sphflume/neighbours/cell_grid.hpp>
#include <sphflume/pipeline/dispatch.hpp>
#include <sphflume/pipeline/stages.hpp>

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
  void set_clock(Real time, Index steps, Real dt0) { time_ = time; steps_ = steps; dt0_ = dt0; }
  const pipeline::Counters& counters() const { return counters_; }
  void reset_counters() { counters_.reset(); }
  std::vector<std::string> stage_names() const;
  std::string combination() const { return pipeline::combination_name(cfg_); }
  // Shear-flux probe (pipeline::shear_flux) at the current state; rates must be current.
  std::vector<Real> shear_flux(const std::vector<Real>& edges, Real x_lo, Real x_hi);
  // Time step the Monaghan & Kos criterion gives for the rates currently stored.
  Real stable_dt() const;
  // U_buf of the inflow/outflow buffers, changeable between steps (the gauge controller of
  // the calibration adjusts it during spin-up). Throws without buffers or for a non-finite
  // value.
  void set_buffer_velocity(Real u);

 private:
  void build_stages();
  void run_list(const std::vector<pipeline::Stage>& list);
  integrators::StateArrays state_arrays();
  bool parallel() const { return parts_.size() >= cfg_.min_parallel_particles; }

  Config cfg_;
  Particles parts_;
  CellGrid grid_;
  pipeline::RatesFn rates_fn_ = nullptr;
  pipeline::SpsFn sps_fn_ = nullptr;
  pipeline::Counters counters_;
  std::vector<Index> order_;
  std::vector<pipeline::Stage> search_, rates_, time_step_, predictor_, corrector_, after_update_,
      end_of_step_;
  Real time_ = 0, dt_ = 0, dt0_ = 0;
  Index steps_ = 0;
};

}  // namespace sphflume
