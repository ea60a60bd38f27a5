// Every precompiled pair-loop combination against the brute-force reference (reference.hpp),
// on ~150 randomly perturbed particles: a fluid block above 3 wall layers, random velocities
// (~0.1 m/s), densities 1000 +- 5, masses rho0 dp^2 +- 10 %, random wall (ghost) velocities.
#include <doctest/doctest.h>

#include "reference.hpp"

#include <sphflume/pipeline/dispatch.hpp>
#include <sphflume/simulation.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

using sphflume::Config;
using sphflume::Index;
using sphflume::Real;

namespace {

constexpr Real kDp = 0.01;
constexpr int kCols = 10, kFluidRows = 12, kWallLayers = 3;

ref::Input make_particles(std::uint32_t seed) {
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<Real> u(-1, 1);
  ref::Input in;
  auto add = [&](Real x, Real y, std::int64_t kind) {
    in.pos.push_back(x);
    in.pos.push_back(y);
    in.vel.push_back(0.1 * u(gen));  // walls too: the engine must ignore (zero) them
    in.vel.push_back(0.1 * u(gen));
    in.rho.push_back(1000 + 5 * u(gen));
    in.mass.push_back(1000 * kDp * kDp * (1 + 0.1 * u(gen)));
    in.wall_vel.push_back(0.05 * u(gen));  // fluid too: it must be ignored for fluid
    in.wall_vel.push_back(0.05 * u(gen));
    in.kind.push_back(kind);
  };
  // Interleave fluid and wall particles in the input so that the engine's sort really permutes.
  for (int j = kFluidRows - 1; j >= -kWallLayers; --j) {
    for (int i = kCols - 1; i >= 0; --i) {
      const bool wall = j < 0;
      const Real jit = wall ? 0.1 : 0.15;
      add((i + 0.5) * kDp + jit * kDp * u(gen), (j + 0.5) * kDp + jit * kDp * u(gen),
          wall ? 1 : 0);
    }
  }
  return in;
}

Config base_config() {
  Config c;
  c.dp = kDp;
  c.h = 1.5 * kDp;
  c.rho0 = 1000;
  c.c0 = 10;
  c.gamma = 7;
  // nu0 and alpha are raised above their physical values so that the laminar and artificial
  // terms are not lost under the pressure term at the comparison tolerance (checked below).
  c.nu0 = 1e-4;
  c.alpha = 0.1;
  c.gravity = {0.05, -9.81};  // an x component exercises gravity[0]
  c.delta = 0.1;
  c.cs = 0.12;
  c.ci = 0.0066;
  c.sps_dl = 0;  // default: dp
  c.kappa = 0.41;
  c.coles_pi = 0.2;
  // y_ref = bed_y - log_offset = 0.004 lies inside the bottom fluid row (y = 0.005 +- 0.0015),
  // so the gotoh min() takes both branches and clamps at y < y_ref; depth 0.08 puts the top
  // rows above the surface (xi clipped to 1, l_m = 0).
  c.bed_y = 0.005;
  c.log_offset = 0.001;
  c.depth = 0.08;
  c.x_min = 0;
  c.x_max = kCols * kDp;
  c.wall_force = true;  // registers wall_acceleration, compared too
  return c;
}

struct Parsed {
  Config cfg;
  bool sps = false;
};

// "kernel/diffusion/viscosity/pressure_form" back into a Config.
Parsed parse_combination(const std::string& name, Config c) {
  std::vector<std::string> parts;
  std::stringstream ss(name);
  std::string w;
  while (std::getline(ss, w, '/')) parts.push_back(w);
  REQUIRE(parts.size() == 4);
  sphflume::from_string("kernel", parts[0], c.kernel);
  sphflume::from_string("diffusion", parts[1], c.diffusion);
  sphflume::from_string("pressure_form", parts[3], c.pressure_form);
  Parsed p;
  if (parts[2] == "laminar_sps" || parts[2] == "laminar_eddy") {
    c.viscosity = sphflume::ViscosityKind::laminar;
    c.sps_form = parts[2] == "laminar_eddy" ? sphflume::SpsForm::eddy_laplacian
                                            : sphflume::SpsForm::stress;
    p.sps = true;
  } else {
    sphflume::from_string("viscosity", parts[2], c.viscosity);
    c.turbulence = sphflume::TurbulenceKind::none;
  }
  p.cfg = c;
  return p;
}

template <class V>  // std::vector<Real> or a field's BigVector<Real>
Real max_abs(const V& v) {
  Real m = 0;
  for (Real x : v) m = std::max(m, std::abs(x));
  return m;
}

struct Stats {
  int runs = 0;
};

// Builds the engine simulation, evaluates the rates once, compares with the reference.
void compare(const Config& c, const ref::Input& in, const std::string& label, Stats& stats) {
  CAPTURE(label);
  sphflume::ParticleInit init;
  init.position = in.pos;
  init.velocity = in.vel;
  init.density = in.rho;
  init.mass = in.mass;
  init.wall_velocity = in.wall_vel;
  init.kind = in.kind;
  sphflume::Simulation sim(c, init);
  sim.evaluate_rates_now();
  const ref::Output r = ref::rates(c, in);
  ++stats.runs;

  const std::size_t n = in.size();
  const auto& f = sim.particles().fields;
  const auto& id = f.integer("id").data;
  const auto& acc = f.real("acceleration").data;
  const auto& drho = f.real("density_rate").data;
  const auto& p = f.real("pressure").data;
  const auto& rho = f.real("density").data;
  const auto& vdt = f.real("visc_dt").data;
  REQUIRE(id.size() == n);

  // The sort must have permuted the particles (otherwise matching by id is untested).
  std::size_t moved = 0;
  for (std::size_t i = 0; i < n; ++i) moved += id[i] != static_cast<std::int64_t>(i);
  CHECK(moved > n / 2);

  // Tolerance: both sides add the same ~30 pair terms per particle in different orders and
  // with grad W formed as fac r_ab (engine) or (dW/dr / r) r_ab (reference), so they differ by
  // rounding, ~1e-15 of the largest term; terms are at most ~10x the largest total.
  // 1e-10 of the largest magnitude is far above rounding and far below any physics mismatch
  // (every term is checked to be >= 1e-4 of that magnitude below).
  const Real tol = 1e-10;
  const Real acc_scale = max_abs(r.acc), drho_scale = max_abs(r.drho);
  const Real p_scale = max_abs(r.p), vdt_scale = max_abs(r.visc_dt);
  Real e_acc = 0, e_drho = 0, e_p = 0, e_rho = 0, e_vdt = 0;
  std::vector<int> seen(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const auto o = static_cast<std::size_t>(id[i]);
    REQUIRE(o < n);
    ++seen[o];
    e_acc = std::max(e_acc, std::hypot(acc[2 * i] - r.acc[2 * o], acc[2 * i + 1] - r.acc[2 * o + 1]));
    e_drho = std::max(e_drho, std::abs(drho[i] - r.drho[o]));
    e_p = std::max(e_p, std::abs(p[i] - r.p[o]));
    e_rho = std::max(e_rho, std::abs(rho[i] - r.rho[o]) / r.rho[o]);
    if (c.symmetric_pairs) {
      // The symmetric loop keeps a pair's bound at its lower index only (pair_loop.hpp,
      // namespace own): a particle's value is the maximum over a subset of its pairs.
      e_vdt = std::max(e_vdt, vdt[i] - r.visc_dt[o]);
    } else {
      e_vdt = std::max(e_vdt, std::abs(vdt[i] - r.visc_dt[o]));
    }
  }
  // What the time step reads, the maximum over all particles, is every pair's either way.
  CHECK(std::abs(max_abs(vdt) - vdt_scale) <= tol * vdt_scale);
  CHECK(std::all_of(seen.begin(), seen.end(), [](int s) { return s == 1; }));
  CAPTURE(acc_scale);
  CAPTURE(drho_scale);
  CHECK(e_acc <= tol * acc_scale);
  CHECK(e_drho <= tol * drho_scale);
  CHECK(e_p <= tol * p_scale);
  CHECK(e_rho <= 1e-13);  // densities are copied (DBC) or one pow away from p (Adami)
  CHECK(e_vdt <= tol * vdt_scale);

  // Wall-force probe: the part of each fluid acceleration due to wall neighbours.
  const auto& wacc = f.real("wall_acceleration").data;
  Real e_wacc = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const auto o = static_cast<std::size_t>(id[i]);
    e_wacc = std::max(e_wacc, std::hypot(wacc[2 * i] - r.wall_acc[2 * o],
                                         wacc[2 * i + 1] - r.wall_acc[2 * o + 1]));
  }
  CHECK(max_abs(r.wall_acc) >= 1e-2 * acc_scale);
  CHECK(e_wacc <= tol * acc_scale);
  // Pair counts (neighbour completeness): fluid targets, plus fluid neighbours of DBC walls.
  const auto& counters = sim.counters().all();
  REQUIRE(counters.count("pair_forces") == 1);
  REQUIRE(counters.count("continuity") == 1);
  CHECK(counters.at("continuity").pairs == r.fluid_pairs);
  CHECK(counters.at("pair_forces").pairs == r.fluid_pairs + r.wall_pairs);

  if (c.turbulence != sphflume::TurbulenceKind::none) {
    const auto& sps = f.real("sps_stress").data;
    const auto& nut = f.real("eddy_viscosity").data;
    const Real sps_scale = max_abs(r.sps), nut_scale = max_abs(r.nu_t);
    Real e_sps = 0, e_nut = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const auto o = static_cast<std::size_t>(id[i]);
      for (int k = 0; k < 3; ++k) e_sps = std::max(e_sps, std::abs(sps[3 * i + k] - r.sps[3 * o + k]));
      e_nut = std::max(e_nut, std::abs(nut[i] - r.nu_t[o]));
    }
    CHECK(sps_scale > 0);
    CHECK(nut_scale > 0);
    CHECK(e_sps <= tol * sps_scale);
    CHECK(e_nut <= tol * nut_scale);
    if (c.sps_lagged) {
      // The first evaluation's tau comes from the strain-rate pass (checked above, and the
      // accelerations use it); the force pass's own velocity gradient gives the tau the next
      // evaluation starts from, from the same state here, so it must match the same reference.
      const auto& next = f.real("sps_stress_next").data;
      Real e_next = 0;
      for (std::size_t i = 0; i < n; ++i) {
        const auto o = static_cast<std::size_t>(id[i]);
        for (int k = 0; k < 3; ++k)
          e_next = std::max(e_next, std::abs(next[3 * i + k] - r.sps[3 * o + k]));
      }
      CHECK(e_next <= tol * sps_scale);
      const auto names = sim.stage_names();
      CHECK(std::count(names.begin(), names.end(), "sps_strain_rate") == 0);
      CHECK(std::count(names.begin(), names.end(), "sps_start") == 2);
      // The force pass hands tau on itself (no copy stage; tests/test_sps_form.py).
      CHECK(std::count(names.begin(), names.end(), "sps_hand_on") == 0);
    }
  }
  if (c.no_slip == sphflume::NoSlipKind::adami) {
    const auto& sv = f.real("shear_velocity").data;
    Real e_sv = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const auto o = static_cast<std::size_t>(id[i]);
      if (in.kind[o] == 0) continue;
      for (int k = 0; k < 2; ++k) e_sv = std::max(e_sv, std::abs(sv[2 * i + k] - r.shear_vel[2 * o + k]));
    }
    CHECK(e_sv <= tol * 0.2);  // velocities ~0.1 m/s
  }

  // Sensitivity: every active contribution is large enough that a mistake in it would exceed
  // the tolerance by orders of magnitude.
  const Real sig = 1e-4;
  CHECK(r.max_pressure >= sig * acc_scale);
  CHECK(r.max_continuity >= sig * drho_scale);
  if (c.viscosity == sphflume::ViscosityKind::laminar) CHECK(r.max_laminar >= sig * acc_scale);
  if (c.viscosity == sphflume::ViscosityKind::artificial)
    CHECK(r.max_artificial >= sig * acc_scale);
  if (c.turbulence != sphflume::TurbulenceKind::none) CHECK(r.max_sps >= sig * acc_scale);
  if (c.diffusion != sphflume::DiffusionKind::none) CHECK(r.max_diffusion >= sig * drho_scale);
  if (c.diffusion == sphflume::DiffusionKind::fourtakas)
    CHECK(r.max_hydrostatic_correction >= sig * drho_scale);
}

struct WallMode {
  sphflume::WallPressureKind pressure;
  sphflume::NoSlipKind no_slip;
  const char* name;
};

const WallMode kWallModes[] = {
    {sphflume::WallPressureKind::dbc, sphflume::NoSlipKind::prescribed, "dbc+prescribed"},
    {sphflume::WallPressureKind::adami, sphflume::NoSlipKind::adami, "adami+adami"},
    {sphflume::WallPressureKind::dbc, sphflume::NoSlipKind::adami, "dbc+adami_no_slip"},
    {sphflume::WallPressureKind::adami, sphflume::NoSlipKind::prescribed, "adami+prescribed"},
};

void run_all(const WallMode& mode, bool periodic, Stats& stats) {
  const std::vector<std::string> names = sphflume::pipeline::supported_combinations();
  const ref::Input in = make_particles(periodic ? 2024u : 31337u);
  for (const std::string& name : names) {
    Config c = base_config();
    c.wall_pressure = mode.pressure;
    c.no_slip = mode.no_slip;
    c.periodic_x = periodic;
    const Parsed parsed = parse_combination(name, c);
    std::vector<sphflume::TurbulenceKind> models = {sphflume::TurbulenceKind::none};
    if (parsed.sps)
      models = {sphflume::TurbulenceKind::smagorinsky, sphflume::TurbulenceKind::mixing_length,
                sphflume::TurbulenceKind::gotoh};
    for (auto model : models) {
      for (bool lagged : {false, true}) {
        if (lagged && model == sphflume::TurbulenceKind::none) continue;
        // Both force loops: the gather loop and the symmetric one (each pair once).
        for (bool symmetric : {false, true}) {
          Config cm = parsed.cfg;
          cm.turbulence = model;
          cm.sps_lagged = lagged;
          cm.symmetric_pairs = symmetric;
          CHECK(sphflume::pipeline::combination_name(cm) == name);
          compare(cm, in,
                  name + " turbulence=" + sphflume::to_string(model) + (lagged ? " lagged" : "") +
                      " walls=" + mode.name + (periodic ? " periodic" : "") +
                      (symmetric ? " symmetric" : ""),
                  stats);
        }
      }
    }
  }
}

}  // namespace

namespace {

// Number of names with an SPS pair viscosity, either form (each runs with 3 eddy models, with
// the SPS stress current and lagged).
std::size_t sps_entries(const std::vector<std::string>& names) {
  return static_cast<std::size_t>(std::count_if(names.begin(), names.end(), [](const std::string& n) {
    return n.find("/laminar_sps/") != std::string::npos ||
           n.find("/laminar_eddy/") != std::string::npos;
  }));
}

}  // namespace

TEST_CASE("reference: the supported combinations are the full product and parse back") {
  const std::vector<std::string> names = sphflume::pipeline::supported_combinations();
  // The table is the full product of its axes (kernel x diffusion x viscosity policy x pressure
  // form): count the distinct words of each axis in the engine's own list.
  std::set<std::string> axis[4];
  for (const auto& name : names) {
    std::size_t start = 0;
    for (int k = 0; k < 4; ++k) {
      const std::size_t end = name.find('/', start);
      axis[k].insert(name.substr(start, end == std::string::npos ? std::string::npos : end - start));
      start = end + 1;
    }
  }
  CHECK(axis[0].size() == 2);  // both kernels of config.hpp
  CHECK(axis[1].size() == 3);  // every DiffusionKind
  CHECK(axis[2].size() == 5);  // none, laminar, artificial, laminar_sps, laminar_eddy
  CHECK(axis[3].size() == 2);  // both pressure forms
  CHECK(names.size() == axis[0].size() * axis[1].size() * axis[2].size() * axis[3].size());
  CHECK(std::set<std::string>(names.begin(), names.end()).size() == names.size());
  for (const auto& name : names) {
    const Parsed p = parse_combination(name, base_config());
    Config c = p.cfg;
    if (p.sps) c.turbulence = sphflume::TurbulenceKind::smagorinsky;
    CHECK_NOTHROW(c.validate());
    const auto& passes = sphflume::pipeline::find(c);
    CHECK(static_cast<bool>(passes.rates));
    CHECK(static_cast<bool>(passes.sps));
    CHECK(static_cast<bool>(passes.adami));
    CHECK(static_cast<bool>(passes.flux));
    CHECK(sphflume::pipeline::combination_name(c) == name);
  }
}

TEST_CASE("reference: every combination matches the brute-force reference (DBC walls, u_g)") {
  const auto names = sphflume::pipeline::supported_combinations();
  Stats s;
  run_all(kWallModes[0], false, s);
  CHECK(s.runs == 2 * (names.size() + 5 * sps_entries(names)));
}

TEST_CASE("reference: every combination matches the reference with Adami walls (physics.md §6.2)") {
  const auto names = sphflume::pipeline::supported_combinations();
  Stats s;
  for (int m = 1; m < 4; ++m) run_all(kWallModes[m], false, s);
  CHECK(s.runs == 2 * 3 * (names.size() + 5 * sps_entries(names)));
}

TEST_CASE("reference: every combination matches the reference, periodic in x") {
  const auto names = sphflume::pipeline::supported_combinations();
  Stats s;
  for (const auto& mode : kWallModes) run_all(mode, true, s);
  CHECK(s.runs == 2 * 4 * (names.size() + 5 * sps_entries(names)));
}

TEST_CASE("reference: the wall function's force form (no wall shear terms, the law-of-the-wall force)") {
  // The flume's combination and its pair-loop neighbours, periodic (the wall function needs the
  // flume's extent). Two nodes over the 0.1 m period; the reference band 3 +- 1.5 dp above the
  // bed holds the third to sixth rows.
  ref::Input in = make_particles(777u);
  for (std::size_t i = 0; i < in.size(); ++i)
    if (in.kind[i] == 0) in.vel[2 * i] += 0.3;  // a mean flow, so that the bed stress matters
  Stats s;
  for (const char* name : {"wendland_c2/fourtakas/laminar_sps/over_rho_product",
                           "cubic_spline/molteni/laminar/over_rho_squared",
                           "wendland_c2/none/artificial/over_rho_product"}) {
    Parsed p = parse_combination(name, base_config());
    Config c = p.cfg;
    if (p.sps) c.turbulence = sphflume::TurbulenceKind::mixing_length;
    c.periodic_x = true;
    c.bed = sphflume::BedModel::wall_function;
    c.wall_function_form = sphflume::WallFunctionForm::force;
    c.roughness = 0.002;
    c.wall_function_height = 3 * kDp;
    c.wall_function_band = 1.5 * kDp;
    c.wall_function_spacing = 0.05;
    c.wall_function_offset = 0.0005;
    compare(c, in, std::string(name) + " bed=wall_function", s);
    c.symmetric_pairs = true;
    compare(c, in, std::string(name) + " bed=wall_function symmetric", s);
    c.symmetric_pairs = false;
    // Sensitivity: the bed force is far above the comparison's tolerance (1e-10 of acc).
    const std::vector<Real> ax = ref::wall_function_acceleration(c, in);
    CHECK(max_abs(ax) >= 1e-3 * max_abs(ref::rates(c, in).acc));
  }
  CHECK(s.runs == 6);
}
