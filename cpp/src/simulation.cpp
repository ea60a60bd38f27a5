#include <sphflume/boundaries/buffers.hpp>
#include <sphflume/boundaries/wall_particles.hpp>
#include <sphflume/integrators/time_step.hpp>
#include <sphflume/simulation.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#if defined(SPHFLUME_HAVE_OPENMP)
#include <omp.h>
#endif

namespace sphflume {
namespace {

void check_length(const std::vector<Real>& v, std::size_t expected, const char* name) {
  if (v.size() != expected) {
    throw std::invalid_argument(std::string(name) + " has " + std::to_string(v.size()) +
                                " values, expected " + std::to_string(expected));
  }
}

const Config& validated(const Config& c) {
  c.validate();  // before the grid, so that errors name the case key
  return c;
}

// The neighbour list's skin (neighbour_list.hpp): Config::list_skin h, 0.1 h by default. A
// fluid particle moves |u| dt <= cfl h |u| / c0 in a step, about 0.01-0.025 h in the flumes
// (cfl 0.2-0.4, |u| about c0 / 15), so a kept list lasts a few steps there, and many more
// where the flow is slow. Its pairs beyond 2h contribute exact zeros; in the symmetric loop
// most of them fill lanes that a row's padding to whole vectors computed anyway.
// A periodic box must still hold 3 cells of the list radius.
Real list_skin(const Config& c) {
  const Real support = c.support();
  Real skin = c.list_skin * c.h;
  if (c.periodic_x) skin = std::min(skin, (c.x_max - c.x_min) / 3 * (1 - Real(1e-9)) - support);
  return std::max(Real(0), skin);
}

GridSpec grid_spec(const Config& c) {
  return GridSpec{c.support() + list_skin(c), c.periodic_x, c.x_min, c.x_max};
}

}  // namespace

Simulation::Simulation(const Config& config, const ParticleInit& init)
    : cfg_(validated(config)),
      grid_(grid_spec(cfg_)),
      refresh_grid_(grid_spec(cfg_)),
      whole_grid_(grid_spec(cfg_)),
      skin_(list_skin(cfg_)),
      eos_(cfg_.rho0, cfg_.c0, cfg_.gamma),
      passes_(pipeline::find(cfg_)) {
  nlist_.symmetric = cfg_.symmetric_pairs;
  // Half rows unless a pass gathers over whole fluid rows at every evaluation (the SPS stress
  // from the current strain rate).
  nlist_.half = !(cfg_.turbulence != TurbulenceKind::none && !cfg_.sps_lagged);
  const std::size_t n = init.kind.size();
  if (n == 0) throw std::invalid_argument("a simulation needs at least one particle");
  check_length(init.position, 2 * n, "position");
  check_length(init.velocity, 2 * n, "velocity");
  check_length(init.density, n, "density");
  check_length(init.mass, n, "mass");
  if (!init.wall_velocity.empty()) check_length(init.wall_velocity, 2 * n, "wall_velocity");
  for (std::size_t i = 0; i < n; ++i) {
    if (init.kind[i] != 0 && init.kind[i] != 1)
      throw std::invalid_argument("kind must be 0 (fluid) or 1 (wall), got " +
                                  std::to_string(init.kind[i]) + " at index " + std::to_string(i));
    if (!(init.density[i] > 0) || !std::isfinite(init.density[i]))
      throw std::invalid_argument("density must be positive and finite, got " +
                                  std::to_string(init.density[i]) + " at index " +
                                  std::to_string(i));
    if (!(init.mass[i] > 0) || !std::isfinite(init.mass[i]))
      throw std::invalid_argument("mass must be positive and finite at index " + std::to_string(i));
    for (int k = 0; k < 2; ++k) {
      if (!std::isfinite(init.position[2 * i + k]) || !std::isfinite(init.velocity[2 * i + k]))
        throw std::invalid_argument("position and velocity must be finite at index " +
                                    std::to_string(i));
      if (!init.wall_velocity.empty() && !std::isfinite(init.wall_velocity[2 * i + k]))
        throw std::invalid_argument("wall_velocity must be finite at index " + std::to_string(i));
    }
  }

  // State fields carry the run from step to step; the others each step recomputes before it
  // reads them, so the sort does not permute them.
  FieldRegistry& f = parts_.fields;
  f.add_real("position", 2, "m", true);
  f.add_real("velocity", 2, "m/s", true);
  f.add_real("density", 1, "kg/m^3", true);
  f.add_real("pressure", 1, "Pa", true);
  f.add_real("mass", 1, "kg", true);
  f.add_real("wall_velocity", 2, "m/s", true);
  f.add_real("acceleration", 2, "m/s^2", false, false);
  f.add_real("density_rate", 1, "kg/m^3/s", false, false);
  f.add_real("visc_dt", 1, "1/s", false, false);
  f.add_real("position_n", 2, "m", false, false);
  f.add_real("velocity_n", 2, "m/s", false, false);
  f.add_real("density_n", 1, "kg/m^3", false, false);
  f.add_int("kind", "", true);
  f.add_int("id", "", true);
  if (cfg_.list_reuse) {
    // The kept neighbour list's origin (Simulation::search): state, so that a restored run
    // keeps (rebuilds from it) the very list the interrupted one kept.
    f.add_real("list_origin", 2, "m", false);
    f.add_real("list_wrap", 1, "m", false);
  }
  if (cfg_.wall_average_time > 0) f.add_real("wall_density_mean", 1, "kg/m^3", true);
  const bool wf_ghost = cfg_.bed == BedModel::wall_function &&
                        cfg_.wall_function_form == WallFunctionForm::ghost_velocity;
  // The wall function's ghost form measures the stress the bed transmits from this field.
  if (cfg_.wall_force || wf_ghost)
    f.add_real("wall_acceleration", 2, "m/s^2", false, false);
  if (cfg_.no_slip == NoSlipKind::adami) f.add_real("shear_velocity", 2, "m/s", false, false);
  if (cfg_.turbulence != TurbulenceKind::none) {
    // Lagged (Config::sps_lagged): tau is carried from one evaluation to the next, so it is
    // state; the force pass writes the next one beside it.
    f.add_real("sps_stress", 3, "m^2/s^2/(kg/m^3)", false, cfg_.sps_lagged);
    f.add_real("eddy_viscosity", 1, "m^2/s", true, false);
    // The eddy-Laplacian form with the lagged stress carries nu_t from one evaluation to the
    // next, as the stress form carries tau (viscosity.hpp, LaminarEddy): state.
    if (cfg_.sps_lagged && cfg_.sps_form == SpsForm::eddy_laplacian)
      f.add_real("eddy_viscosity_lagged", 1, "m^2/s", false, true);
    if (cfg_.sps_lagged) f.add_real("sps_stress_next", 3, "m^2/s^2/(kg/m^3)", false, false);
  }
  f.resize(static_cast<Index>(n));
  view_ = parts_.view();
  if (cfg_.list_reuse) {
    origin_ = f.real("list_origin").data.data();
    wrap_ = f.real("list_wrap").data.data();
    // No list yet: a NaN origin makes the first search a full one.
    std::fill(origin_, origin_ + 2 * n, std::numeric_limits<Real>::quiet_NaN());
    wrapped_.assign(n, 0);
  }
  prepared_.resize(n);
  std::copy(init.position.begin(), init.position.end(), f.real("position").data.begin());
  std::copy(init.velocity.begin(), init.velocity.end(), f.real("velocity").data.begin());
  std::copy(init.density.begin(), init.density.end(), f.real("density").data.begin());
  std::copy(init.mass.begin(), init.mass.end(), f.real("mass").data.begin());
  if (!init.wall_velocity.empty())
    std::copy(init.wall_velocity.begin(), init.wall_velocity.end(),
              f.real("wall_velocity").data.begin());
  std::copy(init.kind.begin(), init.kind.end(), f.integer("kind").data.begin());
  auto& id = f.integer("id").data;
  for (std::size_t i = 0; i < n; ++i) id[i] = static_cast<std::int64_t>(i);
  if (cfg_.wall_average_time > 0) {
    auto& mean = f.real("wall_density_mean").data;
    std::copy(init.density.begin(), init.density.end(), mean.begin());
  }
  // Walls do not move: their true velocity is zero, whatever was passed.
  for (Index i = 0; i < view_.n; ++i) {
    if (view_.kind[i] != 0) view_.vel[2 * i] = view_.vel[2 * i + 1] = 0;
  }
  if (cfg_.buffers) buffers_.emplace(cfg_);
  if (cfg_.bed == BedModel::wall_function) {
    wall_function_.emplace(cfg_);
    wall_function_->start(view_);  // the filter at the initial velocities, u_g at the bed's
  }
  build_plan();
}

integrators::StateArrays Simulation::state_arrays() {
  const ParticleView& v = view_;
  integrators::StateArrays s;
  s.n = v.n;
  s.pos = v.pos;
  s.vel = v.vel;
  s.rho = v.rho;
  s.pos_n = v.pos_n;
  s.vel_n = v.vel_n;
  s.rho_n = v.rho_n;
  s.acc = v.acc;
  s.drho = v.drho;
  s.kind = v.kind;
  s.wall_density = cfg_.wall_pressure == WallPressureKind::dbc;
  s.clamp_wall_density = s.wall_density && cfg_.clamp_wall_density;
  s.rho0 = cfg_.rho0;
  s.parallel = parallel();
  return s;
}

// Sort, permute, build: the particles in cell order and the list of the current positions.
void Simulation::full_search() {
  grid_.build(view_.pos, view_.n, order_, parallel());
  parts_.fields.permute(order_, parallel());
  nlist_.build(grid_, view_.pos, view_.kind, view_.n, cfg_.support() + skin_, parallel());
  ++list_builds_;
  if (!cfg_.list_reuse) return;
  std::copy(view_.pos, view_.pos + 2 * view_.n, origin_);
  std::fill(wrap_, wrap_ + view_.n, Real(0));
  list_built_ = true;
  list_drift_ = 0;
}

// The kept list of a restored state (or after invalidate_list): built again from the
// positions it was built from, in their order (the particles have kept theirs since), then
// the images of the pairs that crossed the periodic seam since. The build is the same
// function of the same positions and order as the original, so the list is the same, entry
// for entry (tested: a restored run is bitwise the uninterrupted one).
void Simulation::restore_list() {
  refresh_grid_.build(origin_, view_.n, order_, parallel());
  nlist_.build(refresh_grid_, origin_, view_.kind, view_.n, cfg_.support() + skin_, parallel(),
               order_.data());
  if (cfg_.periodic_x) {
    const Real L = cfg_.x_max - cfg_.x_min;
    bool any = false;
    for (Index i = 0; i < view_.n; ++i) {
      wrapped_[static_cast<std::size_t>(i)] = static_cast<signed char>(std::lround(wrap_[i] / L));
      any = any || wrapped_[static_cast<std::size_t>(i)] != 0;
    }
    if (any)
      nlist_.shift_images(wrapped_.data(), view_.pos, cfg_.x_min, cfg_.x_max,
                          2 * nlist_.radius(), parallel());
    std::fill(wrapped_.begin(), wrapped_.end(), 0);
  }
  list_built_ = true;
}

// With Config::list_reuse the list of the last search is kept while it covers both
// evaluations of the next step: every particle has moved D at most since its build
// (x - list_wrap - list_origin), and the predictor moves it by u^n dt / 2 before the second
// one, with dt <= cfl h / c0 (time_step.hpp). So if 2 (D + |u|max cfl h / (2 c0)) < skin, no
// pair outside the list comes within the support in the step (neighbour_list.hpp,
// Validity); the half-step check (refresh_list_if_needed) guards it with the step's own dt
// (a fixed_dt larger than the bound). The decision reads the state only (positions, origin,
// velocities), so a restored run takes the same ones.
void Simulation::search() {
  if (!cfg_.list_reuse) {
    full_search();
    return;
  }
  const Index n = view_.n;
  const Real* pos = view_.pos;
  const Real* vel = view_.vel;
  const Real* origin = origin_;
  const Real* wrap = wrap_;
  Real d2 = 0, v2 = 0;
  Index lost = 0;  // particles without an origin (a new run, a recycled particle)
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) reduction(max : d2, v2) reduction(+ : lost) \
    if (parallel())
#endif
  for (Index i = 0; i < n; ++i) {
    const Real dx = (pos[2 * i] - wrap[i]) - origin[2 * i];
    const Real dy = pos[2 * i + 1] - origin[2 * i + 1];
    const Real r2 = dx * dx + dy * dy;
    if (!(r2 < std::numeric_limits<Real>::infinity())) ++lost;
    else d2 = std::max(d2, r2);
    v2 = std::max(v2, vel[2 * i] * vel[2 * i] + vel[2 * i + 1] * vel[2 * i + 1]);
  }
  const Real dt_bound = cfg_.fixed_dt > 0 ? cfg_.fixed_dt : cfg_.cfl * cfg_.h / cfg_.c0;
  const Real drift = std::sqrt(d2);
  if (lost == 0 && 2 * (drift + std::sqrt(v2) * dt_bound / 2) < skin_ * (1 - Real(1e-9))) {
    if (!list_built_) restore_list();
    list_drift_ = drift;
    return;
  }
  full_search();
}

void Simulation::refresh_list_if_needed() {
  // Pairs outside the list were at least support + skin apart at its build; each particle
  // has since moved at most list_drift_ up to this step and max|u^n| dt/2 in it (the
  // predictor's half step; walls are fixed).
  const Real moved = list_drift_ + max_speed_ * dt_ / 2;
  if (2 * moved < skin_ * (1 - Real(1e-9))) return;
  // The fields keep their order (the corrector needs the integrator's copies where they are):
  // a second grid sorts indices only.
  refresh_grid_.build(view_.pos, view_.n, order_, parallel());
  nlist_.build(refresh_grid_, view_.pos, view_.kind, view_.n, cfg_.support() + skin_,
               parallel(), order_.data());
  ++refreshes_;
  if (cfg_.list_reuse) {
    std::copy(view_.pos, view_.pos + 2 * view_.n, origin_);
    std::fill(wrap_, wrap_ + view_.n, Real(0));
    list_drift_ = 0;
  }
}

// Fluid x into [x_min, x_max) (boundaries::wrap_x). With a kept list, a particle that crossed
// the periodic seam keeps its pairs: its list_wrap records the shift and the pairs' images
// follow it (NeighbourList::shift_images). A particle the buffers recycle is a new particle
// at the inlet: its origin is cleared, so that the next search builds a new list.
void Simulation::wrap() {
  if (!cfg_.list_reuse) {
    boundaries::wrap_x(cfg_.x_min, cfg_.x_max, view_, parallel());
    return;
  }
  const Real x_min = cfg_.x_min, x_max = cfg_.x_max, L = x_max - x_min;
  const bool periodic = cfg_.periodic_x && !cfg_.buffers;
  signed char* wrapped = wrapped_.data();
  Index crossed = 0;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) reduction(+ : crossed) if (parallel())
#endif
  for (Index i = 0; i < view_.n; ++i) {
    if (view_.kind[i] != static_cast<std::int64_t>(Kind::fluid)) continue;
    Real& x = view_.pos[2 * i];
    int k = 0;
    if (x >= x_max) {
      x -= L;
      k = -1;
    } else if (x < x_min) {
      x += L;
      k = 1;
    }
    if (k == 0) continue;
    ++crossed;
    if (periodic) {
      wrap_[i] += k * L;
      wrapped[i] = static_cast<signed char>(k);
    } else {
      origin_[2 * i] = std::numeric_limits<Real>::quiet_NaN();
    }
  }
  if (crossed == 0 || !periodic) return;
  if (list_built_)
    nlist_.shift_images(wrapped, view_.pos, x_min, x_max, 2 * nlist_.radius(), parallel());
  std::fill(wrapped_.begin(), wrapped_.end(), 0);
}

Index Simulation::missing_pairs() const {
  const Real r2max = cfg_.support() * cfg_.support();
  const Real L = cfg_.periodic_x ? cfg_.x_max - cfg_.x_min : 0;
  const Real* off = nlist_.image_offsets();
  const Index n = view_.n;
  Index missing = 0;
  for (Index a = 0; a < n; ++a) {
    for (Index b = 0; b < n; ++b) {
      if (a == b || (view_.kind[a] != 0 && view_.kind[b] != 0)) continue;  // no wall pairs
      // A half list holds a fluid pair in the row of its lower index only.
      if (nlist_.is_half() && view_.kind[a] == 0 && view_.kind[b] == 0 && b < a) continue;
      for (int k = -1; k <= 1; ++k) {
        if (L == 0 && k != 0) continue;
        const Real rx = view_.pos[2 * a] - view_.pos[2 * b] + k * L;
        const Real ry = view_.pos[2 * a + 1] - view_.pos[2 * b + 1];
        if (rx * rx + ry * ry >= r2max) continue;
        bool found = false;
        const NeighbourList::Entry* row = nlist_.row(a);
        for (Index j = 0; j < nlist_.count(a) && !found; ++j)
          found = NeighbourList::index(row[j]) == b &&
                  off[NeighbourList::image(row[j])] == k * L;
        if (!found) ++missing;
      }
    }
  }
  return missing;
}

const NeighbourList& Simulation::whole_list() {
  if (!nlist_.is_half()) return nlist_;
  whole_grid_.build(view_.pos, view_.n, whole_order_, parallel());
  whole_nlist_.build(whole_grid_, view_.pos, view_.kind, view_.n, cfg_.support() + skin_,
                     parallel(), whole_order_.data());
  return whole_nlist_;
}

void Simulation::build_plan() {
  using pipeline::Stage;
  const bool dbc = cfg_.wall_pressure == WallPressureKind::dbc;
  const bool adami_p = cfg_.wall_pressure == WallPressureKind::adami;
  const bool adami_u = cfg_.no_slip == NoSlipKind::adami;

  const Stage search_stage{"neighbour_search", [this] {
                             search();
                             return Index(0);
                           }};
  const bool lagged = cfg_.turbulence != TurbulenceKind::none && cfg_.sps_lagged;
  const bool eddy = cfg_.sps_form == SpsForm::eddy_laplacian;
  const Stage eos_stage{"equation_of_state", [this, dbc, lagged, eddy] {
                          physics::update_pressure(eos_, dbc, view_, prepared_, parallel(),
                                                   lagged, eddy);
                          return Index(0);
                        }};
  std::vector<Stage> rates{eos_stage};
  if (adami_p || adami_u) {
    rates.push_back(Stage{"wall_adami", [this] {
                            return passes_.adami(cfg_, eos_, view_, prepared_, nlist_, parallel());
                          }});
  }
  if (cfg_.turbulence != TurbulenceKind::none && !lagged) {
    rates.push_back(Stage{"sps_strain_rate", [this] {
                            return passes_.sps(cfg_, view_, prepared_, whole_list(), parallel());
                          }});
  }
  if (lagged) {
    // Lagged SPS stress: the force pass gives each particle the tau of the next evaluation.
    // The very first evaluation of a run has no previous one: the strain-rate pass makes its
    // tau from the initial state, once (a restored run carries tau in its state).
    rates.push_back(Stage{"sps_start", [this] {
                            if (sps_started_ || steps_ > 0) return Index(0);
                            sps_started_ = true;
                            return passes_.sps(cfg_, view_, prepared_, whole_list(), parallel());
                          }});
  }
  const bool diffusion = cfg_.diffusion != DiffusionKind::none;
  const bool laminar = cfg_.viscosity == ViscosityKind::laminar;
  const bool artificial = cfg_.viscosity == ViscosityKind::artificial;
  const bool sps = cfg_.turbulence != TurbulenceKind::none;
  // `hand_on`: a step's evaluation, which hands its tau (and the eddy form's nu_t) on to the
  // next one in the pass itself: the pass runs on a view whose sps_next is sps, and whose
  // nu_t_next is nu_t_lagged. Nothing reads sps or nu_t_lagged during a pass (the pair terms
  // read the copies the equation-of-state stage packed), every particle's are written by it,
  // and the values are those the separate copy after the pass wrote (the same state bit for
  // bit, tested), without that serial pass over 3-4 reals per particle. evaluate_rates_now
  // (rates_plan_) writes sps_next and leaves the carried tau as it is, so that it changes no
  // state.
  auto pair_stage_of = [this, diffusion, laminar, artificial, sps, lagged](bool hand_on) {
    return Stage{"pair_forces", [this, diffusion, laminar, artificial, sps, lagged, hand_on] {
                          ParticleView v = view_;
                          if (hand_on && lagged) {
                            v.sps_next = view_.sps;
                            v.nu_t_next = view_.nu_t_lagged;
                          }
                          const pipeline::RatesResult r =
                              passes_.rates(cfg_, v, prepared_, nlist_, parallel());
                          // Per-pair effects are inside the pair loop; count their evaluations
                          // only where the chosen instantiation contains them.
                          auto add = [&](const char* name) {
                            pipeline::Counter& c = counters_[name];
                            c.calls += 1;
                            c.pairs += r.fluid_pairs;
                          };
                          add("continuity");
                          add("pressure_gradient");
                          if (diffusion) add("density_diffusion");
                          if (laminar) add("laminar_viscosity");
                          if (artificial) add("artificial_viscosity");
                          if (sps) add("sps_stress");
                          return r.fluid_pairs + r.wall_pairs;
                        }};
  };
  const std::size_t pair_at = rates.size();
  rates.push_back(pair_stage_of(false));
  if (wall_function_ && !wall_function_->ghost_form()) {
    rates.push_back(Stage{"bed_shear", [this] {
                            wall_function_->apply(view_, parallel());
                            return Index(0);
                          }});
  }
  rates_plan_ = rates;
  // A step's evaluations hand their tau on to the next one (pair_stage_of above).
  std::vector<Stage> step_rates = rates;
  step_rates[pair_at] = pair_stage_of(true);

  std::vector<Stage> buffers;
  if (buffers_) {
    buffers.push_back(Stage{"buffers", [this] {
                              buffers_->apply(view_, parallel());
                              return Index(0);
                            }});
  }
  const bool symplectic = cfg_.integrator == IntegratorKind::symplectic;

  plan_.clear();
  plan_.push_back(search_stage);
  plan_.insert(plan_.end(), step_rates.begin(), step_rates.end());  // rates at t^n
  plan_.push_back(Stage{"time_step", [this, laminar] {
                          const integrators::StepBound b = integrators::stable_step(
                              view_, cfg_.h, cfg_.c0, cfg_.cfl, cfg_.nu0, laminar, parallel());
                          dt_ = cfg_.fixed_dt > 0 ? cfg_.fixed_dt : b.dt;
                          max_speed_ = b.max_speed;
                          if (steps_ == 0 && dt0_ == 0) dt0_ = dt_;
                          return Index(0);
                        }});
  plan_.push_back(Stage{"predictor", [this] {
                          integrators::predict(state_arrays(), dt_);
                          return Index(0);
                        }});
  plan_.insert(plan_.end(), buffers.begin(), buffers.end());
  plan_.push_back(Stage{"neighbour_check", [this] {
                          refresh_list_if_needed();
                          return Index(0);
                        }});
  plan_.insert(plan_.end(), step_rates.begin(), step_rates.end());  // rates at t^{n+1/2}
  plan_.push_back(Stage{"corrector", [this, symplectic] {
                          if (symplectic) integrators::correct_symplectic(state_arrays(), dt_);
                          else integrators::correct_predictor_corrector(state_arrays(), dt_);
                          return Index(0);
                        }});
  plan_.insert(plan_.end(), buffers.begin(), buffers.end());
  if (cfg_.wall_average_time > 0) {
    plan_.push_back(Stage{"wall_time_average", [this] {
                            boundaries::average_wall_density(
                                view_, parts_.fields.real("wall_density_mean").data.data(), dt_,
                                cfg_.wall_average_time);
                            return Index(0);
                          }});
  }
  // Pressure consistent with the new density for output and probes; the packed rows wait for
  // the next search (which reorders the particles) and its equation-of-state stage.
  plan_.push_back(Stage{"equation_of_state", [this, dbc] {
                          physics::update_pressure(eos_, dbc, view_, prepared_, parallel(),
                                                   false, false, /*pack=*/false);
                          return Index(0);
                        }});
  if (cfg_.periodic_x || cfg_.buffers) {
    plan_.push_back(Stage{cfg_.buffers ? "buffer_recycling" : "periodic_wrap", [this] {
                            wrap();
                            return Index(0);
                          }});
  }
  if (wall_function_) {
    plan_.push_back(Stage{"wall_function", [this] {
                            wall_function_->update(view_, dt_);
                            return Index(0);
                          }});
  }
  // The search that opens rates_plan_ callers (evaluate_rates_now, shear_flux).
  rates_plan_.insert(rates_plan_.begin(), search_stage);
}

void Simulation::set_buffer_velocity(Real u) {
  if (!buffers_) throw std::invalid_argument("set_buffer_velocity: this simulation has no buffers");
  if (!std::isfinite(u)) throw std::invalid_argument("set_buffer_velocity: U_buf must be finite");
  buffers_->set_velocity(u);
}

Real Simulation::buffer_velocity() const {
  if (!buffers_) throw std::invalid_argument("buffer_velocity: this simulation has no buffers");
  return buffers_->velocity;
}

std::vector<std::string> Simulation::stage_names() const {
  std::vector<std::string> out;
  for (const auto& s : plan_) out.push_back(s.name);
  return out;
}

Real Simulation::stable_dt() const {
  return integrators::stable_step(view_, cfg_.h, cfg_.c0, cfg_.cfl, cfg_.nu0,
                                  cfg_.viscosity == ViscosityKind::laminar, parallel())
      .dt;
}

std::vector<Real> Simulation::shear_flux(const std::vector<Real>& edges, Real x_lo, Real x_hi) {
  for (std::size_t k = 1; k < edges.size(); ++k)
    if (!(edges[k] > edges[k - 1])) throw std::invalid_argument("edges must be increasing");
  // Same state the next step starts from: sorted, pressure and wall/SPS fields current.
  for (const auto& s : rates_plan_)
    if (s.name != "pair_forces" && s.name != "bed_shear") pipeline::run_stage(s, counters_);
  std::vector<Real> out;
  passes_.flux(cfg_, view_, prepared_, whole_list(), edges, x_lo, x_hi, out);
  if (wall_function_ && !wall_function_->ghost_form()) {
    // The bed's force on a fluid particle crosses every plane between the bed and it.
    wall_function_->accelerations(view_, bed_ax_);
    for (Index a = 0; a < view_.n; ++a) {
      const Real xa = view_.pos[2 * a], ya = view_.pos[2 * a + 1];
      if (bed_ax_[a] == 0 || xa < x_lo || xa >= x_hi) continue;
      for (std::size_t k = 0; k < edges.size(); ++k)
        if (edges[k] > cfg_.bed_y && edges[k] <= ya) out[k] -= view_.mass[a] * bed_ax_[a];
    }
  }
  return out;
}

const boundaries::WallFunction& Simulation::wall_function() const {
  if (!wall_function_)
    throw std::invalid_argument("this simulation has no wall function (bed = 'ghost_velocity')");
  return *wall_function_;
}

std::vector<Real> Simulation::wall_function_state() const { return wall_function().state(); }

void Simulation::set_wall_function_state(const std::vector<Real>& s) {
  if (!wall_function_)
    throw std::invalid_argument("this simulation has no wall function (bed = 'ghost_velocity')");
  wall_function_->set_state(s);
}

void Simulation::evaluate_rates_now() {
  for (const auto& s : rates_plan_) pipeline::run_stage(s, counters_);
}

void Simulation::step() {
#if defined(SPHFLUME_HAVE_OPENMP)
  // The governor's team for this step; the OpenMP maximum is restored after it (also when a
  // stage throws), so that the caller's setting stays the caller's.
  struct Team {
    int saved = 0;
    ~Team() {
      if (saved > 0) omp_set_num_threads(saved);
    }
  } team;
  const bool govern = adaptive_threads_ && parallel();
  std::chrono::steady_clock::time_point t0;
  if (govern) {
    team.saved = omp_get_max_threads();
    omp_set_num_threads(governor_.team(team.saved));
    t0 = std::chrono::steady_clock::now();
  }
#endif
  for (const auto& s : plan_) pipeline::run_stage(s, counters_);
  time_ += dt_;
  ++steps_;
#if defined(SPHFLUME_HAVE_OPENMP)
  if (govern &&
      governor_.stepped(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()))
    governor_.close_window(GovernorClocks::now());
#endif
}

Index Simulation::advance(Real until, Index max_steps) {
  Index done = 0;
  while (time_ < until && (max_steps < 0 || done < max_steps)) {
    step();
    ++done;
  }
  return done;
}

}  // namespace sphflume
