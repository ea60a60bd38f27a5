// The neighbour list kept across steps (Config::list_reuse, Simulation::search): it must hold
// every pair within the support at every evaluation, follow the particles across the periodic
// seam, give the same flow as a list built at every step (to round-off: the sums run over
// more exact zeros, in other lanes), and be restored exactly from a saved state.
#include <doctest/doctest.h>

#include <sphflume/simulation.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <random>
#include <string>
#include <vector>

using sphflume::Config;
using sphflume::Index;
using sphflume::Real;

namespace {

constexpr Real kDp = 0.005;
constexpr int kNx = 30, kNy = 20;

// A periodic channel: a perturbed fluid lattice on 3 bed layers, streaming at `u` m/s, so
// that particles cross the seam while a list is kept.
sphflume::ParticleInit make_channel(Real u, std::uint32_t seed) {
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<Real> r(-1, 1);
  sphflume::ParticleInit init;
  auto add = [&](Real x, Real y, bool wall) {
    init.position.push_back(x);
    init.position.push_back(y);
    init.velocity.push_back(wall ? 0 : u * (1 + 0.2 * r(gen)));
    init.velocity.push_back(wall ? 0 : 0.05 * u * r(gen));
    init.density.push_back(1000 + 2 * r(gen));
    init.mass.push_back(1000 * kDp * kDp);
    init.wall_velocity.push_back(0);
    init.wall_velocity.push_back(0);
    init.kind.push_back(wall ? 1 : 0);
  };
  for (int j = 0; j < kNy; ++j)
    for (int i = 0; i < kNx; ++i)
      add((i + 0.5) * kDp + 0.1 * kDp * r(gen), (j + 0.5) * kDp + 0.1 * kDp * r(gen), false);
  for (int k = 0; k < 3; ++k)
    for (int i = 0; i < kNx; ++i) add((i + 0.5) * kDp, -(k + 0.5) * kDp, true);
  return init;
}

Config make_config(bool reuse, bool lagged) {
  Config c;
  c.dp = kDp;
  c.h = 1.5 * kDp;
  c.c0 = 10;
  c.periodic_x = true;
  c.x_min = 0;
  c.x_max = kNx * kDp;
  c.gravity = {0.05, -9.81};
  c.diffusion = sphflume::DiffusionKind::fourtakas;
  c.viscosity = sphflume::ViscosityKind::laminar;
  c.turbulence = sphflume::TurbulenceKind::mixing_length;
  c.sps_lagged = lagged;
  c.depth = kNy * kDp;
  c.list_reuse = reuse;
  return c;
}

// Each fluid particle's position by id.
std::map<std::int64_t, std::array<Real, 2>> positions(sphflume::Simulation& s) {
  const sphflume::ParticleView v = s.particles().view();
  std::map<std::int64_t, std::array<Real, 2>> out;
  for (Index i = 0; i < v.n; ++i) out[v.id[i]] = {v.pos[2 * i], v.pos[2 * i + 1]};
  return out;
}

}  // namespace

TEST_CASE("list reuse: the kept list holds every pair within the support across the seam") {
  // 0.5 m/s: 0.01 h per step, so a list lasts a few steps and ~20 particles cross the seam.
  sphflume::Simulation sim(make_config(true, true), make_channel(0.5, 3));
  const auto start = positions(sim);
  Index checked = 0, crossed = 0;
  for (int k = 0; k < 80; ++k) {
    sim.step();
    sim.evaluate_rates_now();  // a search: the list the next step starts from
    CHECK(sim.missing_pairs() == 0);
    ++checked;
  }
  for (const auto& [id, p] : positions(sim))
    if (p[0] < start.at(id)[0]) ++crossed;  // moved downstream, so it wrapped
  CHECK(crossed >= 10);
  // Kept: far fewer builds than steps (each evaluate_rates_now search counts too).
  MESSAGE("list builds: " << sim.list_builds() << " over " << checked << " steps, "
                          << crossed << " particles crossed the seam");
  CHECK(sim.list_builds() < checked / 2);
  CHECK(sim.list_builds() > 1);
  CHECK(sim.list_refreshes() == 0);
}

TEST_CASE("list reuse: the flow is that of a list built at every step, to round-off") {
  for (int variant = 0; variant < 3; ++variant) {
    const bool lagged = variant == 1;
    CAPTURE(variant);
    Config on = make_config(true, lagged), off = make_config(false, lagged);
    if (variant == 2) {  // Adami walls (their own pass over the list) and the other integrator
      for (Config* c : {&on, &off}) {
        c->wall_pressure = sphflume::WallPressureKind::adami;
        c->no_slip = sphflume::NoSlipKind::adami;
        c->integrator = sphflume::IntegratorKind::predictor_corrector;
      }
    }
    sphflume::Simulation kept(on, make_channel(0.5, 5));
    sphflume::Simulation fresh(off, make_channel(0.5, 5));
    for (int k = 0; k < 60; ++k) {
      kept.step();
      fresh.step();
    }
    CHECK(fresh.list_builds() == 60);
    CHECK(kept.list_builds() < 30);
    const auto a = positions(kept), b = positions(fresh);
    Real worst = 0;
    for (const auto& [id, p] : a) {
      Real dx = std::abs(p[0] - b.at(id)[0]);
      dx = std::min(dx, std::abs(dx - kNx * kDp));  // across the seam
      worst = std::max({worst, dx, std::abs(p[1] - b.at(id)[1])});
    }
    // Round-off (1e-16 relative) grown over 60 steps of a stable flow: far below the 1e-3 dp
    // a missing pair would move a particle by.
    MESSAGE("largest position difference / dp: " << worst / kDp);
    CHECK(worst < 1e-9 * kDp);
  }
}

TEST_CASE("list reuse: a state restored mid-list steps on bitwise as the uninterrupted run") {
  const Config cfg = make_config(true, true);
  sphflume::Simulation whole(cfg, make_channel(0.5, 7));
  sphflume::Simulation first(cfg, make_channel(0.5, 7));
  constexpr int kSteps = 80;
  // Restore where the list was kept over the last step and is kept over the next one, and a
  // particle has crossed the seam since its build (its pairs' images shifted): the restored
  // run must rebuild that very list from list_origin and shift its images again.
  auto shifted = [](sphflume::Simulation& s) {
    const auto& wrap = s.particles().fields.real("list_wrap").data;
    return std::any_of(wrap.begin(), wrap.end(), [](Real w) { return w != 0; });
  };
  std::vector<Index> builds{whole.list_builds()};
  std::vector<bool> crossed{false};
  for (int k = 0; k < kSteps; ++k) {
    whole.step();
    builds.push_back(whole.list_builds());
    crossed.push_back(shifted(whole));
  }
  int done = 0;
  for (int k = 10; k + 1 < kSteps && done == 0; ++k)
    if (builds[k] == builds[k - 1] && builds[k + 1] == builds[k] && crossed[k]) done = k;
  REQUIRE(done > 0);
  for (int k = 0; k < done; ++k) first.step();
  REQUIRE(shifted(first));
  // A restart: a new simulation of the same case, every state field written back.
  sphflume::Simulation resumed(cfg, make_channel(0.5, 7));
  auto& from = first.particles().fields;
  auto& to = resumed.particles().fields;
  for (const char* name : {"position", "velocity", "density", "pressure", "mass", "wall_velocity",
                           "sps_stress", "list_origin", "list_wrap"})
    to.real(name).data = from.real(name).data;
  for (const char* name : {"kind", "id"}) to.integer(name).data = from.integer(name).data;
  resumed.set_clock(first.time(), first.step_count(), first.initial_dt());
  resumed.evaluate_rates_now();
  const Index before = resumed.list_builds();
  resumed.step();  // on the restored list, not a new one
  CHECK(resumed.list_builds() == before);
  for (int k = done + 1; k < kSteps; ++k) resumed.step();
  for (const char* name : {"position", "velocity", "density", "list_origin", "list_wrap"}) {
    CAPTURE(name);
    const auto& x = whole.particles().fields.real(name).data;
    const auto& y = resumed.particles().fields.real(name).data;
    REQUIRE(x.size() == y.size());
    CHECK(std::memcmp(x.data(), y.data(), x.size() * sizeof(Real)) == 0);
  }
  CHECK(whole.particles().fields.integer("id").data == resumed.particles().fields.integer("id").data);
}

TEST_CASE("list reuse: a recycled buffer particle makes the next search build a new list") {
  // Covered through the origin: a particle without one forces a full search.
  sphflume::Simulation sim(make_config(true, false), make_channel(0.05, 9));
  sim.step();
  sim.step();
  const Index before = sim.list_builds();
  sim.particles().fields.real("list_origin").data[0] = std::nan("");
  sim.step();
  CHECK(sim.list_builds() == before + 1);
  sim.step();
  CHECK(sim.list_builds() == before + 1);  // slow flow: kept again
}
