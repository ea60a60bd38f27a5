#include <sphflume/boundaries/buffers.hpp>
#include <sphflume/boundaries/wall_particles.hpp>
#include <sphflume/kernels/cubic_spline.hpp>
#include <sphflume/kernels/wendland_c2.hpp>
#include <sphflume/physics/equation_of_state.hpp>
#include <sphflume/simulation.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace sphflume {
namespace {

void check_length(const std::vector<Real>& v, std::size_t expected, const char* name) {
  if (v.size() != expected) {
    throw std::invalid_argument(std::string(name) + " has " + std::to_string(v.size()) +
                                " values, expected " + std::to_string(expected));
  }
}

}  // namespace

namespace {
const Config& validated(const Config& c) {
  c.validate();  // before the grid, so that errors name the case key
  return c;
}
}  // namespace

Simulation::Simulation(const Config& config, const ParticleInit& init)
    : cfg_(validated(config)),
      grid_(GridSpec{2 * config.h, config.periodic_x, config.x_min, config.x_max}) {
  rates_fn_ = pipeline::find_rates(cfg_);
  sps_fn_ = pipeline::find_sps(cfg_);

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
    }
  }

  FieldRegistry& f = parts_.fields;
  f.add_real("position", 2, "m", true);
  f.add_real("velocity", 2, "m/s", true);
  f.add_real("density", 1, "kg/m^3", true);
  f.add_real("pressure", 1, "Pa", true);
  f.add_real("mass", 1, "kg", true);
  f.add_real("wall_velocity", 2, "m/s", true);
  f.add_real("acceleration", 2, "m/s^2", false);
  f.add_real("density_rate", 1, "kg/m^3/s", false);
  f.add_real("visc_dt", 1, "1/s", false);
  f.add_real("position_n", 2, "m", false);
  f.add_real("velocity_n", 2, "m/s", false);
  f.add_real("density_n", 1, "kg/m^3", false);
  f.add_int("kind", "", true);
  f.add_int("id", "", true);
  if (cfg_.wall_average_time > 0) f.add_real("wall_density_mean", 1, "kg/m^3", true);
  if (cfg_.wall_force) f.add_real("wall_acceleration", 2, "m/s^2", false);
  if (cfg_.no_slip == NoSlipKind::adami) f.add_real("shear_velocity", 2, "m/s", false);
  if (cfg_.turbulence != TurbulenceKind::none) {
    f.add_real("sps_stress", 3, "m^2/s^2/(kg/m^3)", false);
    f.add_real("eddy_viscosity", 1, "m^2/s", true);
  }
  f.resize(static_cast<Index>(n));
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
  // Walls do not move: their true velocity is zero, whatever was passed.
  ParticleView v = parts_.view();
  if (cfg_.wall_average_time > 0) {
    auto& mean = f.real("wall_density_mean").data;
    std::copy(init.density.begin(), init.density.end(), mean.begin());
  }
  for (Index i = 0; i < v.n; ++i) {
    if (v.kind[i] != 0) v.vel[2 * i] = v.vel[2 * i + 1] = 0;
  }
  build_stages();
}

integrators::StateArrays Simulation::state_arrays() {
  ParticleView v = parts_.view();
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

void Simulation::build_stages() {
  using pipeline::Stage;
  const physics::Tait eos(cfg_.rho0, cfg_.c0, cfg_.gamma);
  const Vec2 g(cfg_.gravity[0], cfg_.gravity[1]);

  search_.push_back(Stage{"neighbour_search", [this] {
                            grid_.build(parts_.view().pos, parts_.size(), order_);
                            parts_.fields.permute(order_);
                            return Index(0);
                          }});

  const bool dbc = cfg_.wall_pressure == WallPressureKind::dbc;
  rates_.push_back(Stage{"equation_of_state", [this, eos, dbc] {
                           ParticleView v = parts_.view();
                           [[maybe_unused]] const bool parallel = v.n >= cfg_.min_parallel_particles;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) if (parallel)
#endif
                           for (Index i = 0; i < v.n; ++i) {
                             if (v.kind[i] == 0 || dbc) v.p[i] = eos.pressure(v.rho[i]);
                           }
                           return Index(0);
                         }});
  const bool adami_p = cfg_.wall_pressure == WallPressureKind::adami;
  const bool adami_u = cfg_.no_slip == NoSlipKind::adami;
  if (adami_p || adami_u) {
    rates_.push_back(Stage{"wall_adami", [this, eos, g, adami_p, adami_u] {
                             const ParticleView v = parts_.view();
                             if (cfg_.kernel == KernelKind::wendland_c2)
                               return boundaries::adami_walls(kernels::WendlandC2(cfg_.h), eos, g,
                                                              adami_p, adami_u, v, grid_, parallel());
                             return boundaries::adami_walls(kernels::CubicSpline(cfg_.h), eos, g,
                                                            adami_p, adami_u, v, grid_, parallel());
                           }});
  }
  if (sps_fn_ != nullptr) {
    rates_.push_back(Stage{"sps_strain_rate", [this] {
                             return sps_fn_(cfg_, parts_.view(), grid_);
                           }});
  }
  const bool diffusion = cfg_.diffusion != DiffusionKind::none;
  const bool laminar = cfg_.viscosity == ViscosityKind::laminar;
  const bool artificial = cfg_.viscosity == ViscosityKind::artificial;
  const bool sps = cfg_.turbulence != TurbulenceKind::none;
  rates_.push_back(Stage{"pair_forces", [this, diffusion, laminar, artificial, sps] {
                           const pipeline::RatesResult r = rates_fn_(cfg_, parts_.view(), grid_);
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
                         }});

  time_step_.push_back(Stage{"time_step", [this] {
                               dt_ = cfg_.fixed_dt > 0 ? cfg_.fixed_dt : stable_dt();
                               if (steps_ == 0 && dt0_ == 0) dt0_ = dt_;
                               return Index(0);
                             }});
  predictor_.push_back(Stage{"predictor", [this] {
                               integrators::predict(state_arrays(), dt_);
                               return Index(0);
                             }});
  const bool symplectic = cfg_.integrator == IntegratorKind::symplectic;
  corrector_.push_back(Stage{"corrector", [this, symplectic] {
                               if (symplectic) integrators::correct_symplectic(state_arrays(), dt_);
                               else integrators::correct_predictor_corrector(state_arrays(), dt_);
                               return Index(0);
                             }});
  if (cfg_.buffers) {
    boundaries::Buffers buf;
    buf.x_min = cfg_.x_min;
    buf.x_max = cfg_.x_max;
    buf.width = cfg_.buffer_width;
    buf.bed_y = cfg_.bed_y;
    buf.surface_y = cfg_.bed_y + cfg_.depth;
    buf.profile = cfg_.buffer_profile;
    buf.g_y = std::abs(cfg_.gravity[1]);
    buf.eos = eos;
    after_update_.push_back(Stage{"buffers", [this, buf]() mutable {
                                    buf.velocity = cfg_.buffer_velocity;  // set_buffer_velocity
                                    buf.apply(parts_.view(), parallel());
                                    return Index(0);
                                  }});
  }
  if (cfg_.wall_average_time > 0) {
    // rho_mean <- rho_mean + (dt/T)(rho - rho_mean), then the wall carries the mean. The mean
    // starts at the initial density (set in the constructor).
    end_of_step_.push_back(Stage{"wall_time_average", [this] {
                                   ParticleView v = parts_.view();
                                   Real* mean = parts_.fields.real("wall_density_mean").data.data();
                                   const Real w = std::min(Real(1), dt_ / cfg_.wall_average_time);
                                   for (Index i = 0; i < v.n; ++i) {
                                     if (v.kind[i] == 0) continue;
                                     mean[i] += w * (v.rho[i] - mean[i]);
                                     v.rho[i] = mean[i];
                                   }
                                   return Index(0);
                                 }});
  }
  // Pressure consistent with the new density for output and probes (the pair loop itself
  // recomputes it at the start of the next step).
  end_of_step_.push_back(rates_.front());
  if (cfg_.periodic_x || cfg_.buffers) {
    end_of_step_.push_back(Stage{cfg_.buffers ? "buffer_recycling" : "periodic_wrap", [this] {
                                   boundaries::wrap_x(cfg_.x_min, cfg_.x_max, parts_.view(), parallel());
                                   return Index(0);
                                 }});
  }
}

void Simulation::set_buffer_velocity(Real u) {
  if (!cfg_.buffers) throw std::invalid_argument("set_buffer_velocity: this simulation has no buffers");
  if (!std::isfinite(u)) throw std::invalid_argument("set_buffer_velocity: U_buf must be finite");
  cfg_.buffer_velocity = u;
}

std::vector<std::string> Simulation::stage_names() const {
  std::vector<std::string> out;
  // The order step() runs them in (the rates list runs twice).
  for (const auto* list : {&search_, &rates_, &time_step_, &predictor_, &after_update_, &rates_,
                           &corrector_, &after_update_, &end_of_step_})
    for (const auto& s : *list) out.push_back(s.name);
  return out;
}

void Simulation::run_list(const std::vector<pipeline::Stage>& list) {
  for (const auto& s : list) pipeline::run_stage(s, counters_);
}

Real Simulation::stable_dt() const {
  const ParticleView v = const_cast<Particles&>(parts_).view();
  Real acc_max = 0, visc_max = 0;
  for (Index i = 0; i < v.n; ++i) {
    if (v.kind[i] != 0) continue;
    acc_max = std::max(acc_max, std::hypot(v.acc[2 * i], v.acc[2 * i + 1]));
    visc_max = std::max(visc_max, v.visc_dt[i]);
  }
  const Real h = cfg_.h;
  const Real dt_f = acc_max > 0 ? std::sqrt(h / acc_max) : std::numeric_limits<Real>::infinity();
  const Real dt_cv = h / (cfg_.c0 + h * visc_max);
  Real dt = cfg_.cfl * std::min(dt_f, dt_cv);
  // Viscous diffusion limit dt <= 0.125 h^2 / nu (Morris, Fox & Zhu 1997). Monaghan & Kos
  // (physics.md §9.3) omit it; it binds only in slow viscous flows such as Poiseuille's.
  if (cfg_.viscosity == ViscosityKind::laminar) {
    Real nu_max = cfg_.nu0;
    if (v.nu_t != nullptr)
      for (Index i = 0; i < v.n; ++i) nu_max = std::max(nu_max, cfg_.nu0 + v.nu_t[i]);
    if (nu_max > 0) dt = std::min(dt, Real(0.125) * h * h / nu_max);
  }
  return dt;
}

std::vector<Real> Simulation::shear_flux(const std::vector<Real>& edges, Real x_lo, Real x_hi) {
  for (std::size_t k = 1; k < edges.size(); ++k)
    if (!(edges[k] > edges[k - 1])) throw std::invalid_argument("edges must be increasing");
  // Same state the next step starts from: sorted, pressure and wall/SPS fields current.
  run_list(search_);
  for (const auto& s : rates_)
    if (s.name != "pair_forces") pipeline::run_stage(s, counters_);
  std::vector<Real> out;
  pipeline::find_flux(cfg_)(cfg_, parts_.view(), grid_, edges, x_lo, x_hi, out);
  return out;
}

void Simulation::evaluate_rates_now() {
  run_list(search_);
  run_list(rates_);
}

void Simulation::step() {
  run_list(search_);
  run_list(rates_);  // rates at t^n
  run_list(time_step_);
  run_list(predictor_);
  run_list(after_update_);
  run_list(rates_);  // rates at t^{n+1/2}
  run_list(corrector_);
  run_list(after_update_);
  run_list(end_of_step_);
  time_ += dt_;
  ++steps_;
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
