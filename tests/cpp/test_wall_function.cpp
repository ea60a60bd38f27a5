// The wall function's parts (boundaries/wall_function.hpp): the law of the wall and its
// inversion, the bed fraction of the kernel support, the exact bed force, the time filter and the
// checkpoint state. Its force inside the rates is compared with the brute-force reference in
// test_reference.cpp.
#include <doctest/doctest.h>

#include "reference.hpp"

#include <sphflume/boundaries/wall_function.hpp>
#include <sphflume/core/particles.hpp>

#include <cmath>
#include <random>
#include <vector>

using sphflume::Config;
using sphflume::Index;
using sphflume::Real;
namespace wf = sphflume::boundaries;

namespace {

constexpr Real kDp = 0.004, kH = 0.05, kNu = 1e-6, kKappa = 0.41;

Config flume_config() {
  Config c;
  c.dp = kDp;
  c.h = 1.5 * kDp;
  c.c0 = 7;
  c.depth = kH;
  c.periodic_x = true;
  c.x_min = 0;
  c.x_max = 4 * kH;
  c.bed = sphflume::BedModel::wall_function;
  c.roughness = 0.01;
  c.wall_function_height = 0.5 * kH;
  c.wall_function_band = 0.3 * kH;
  c.wall_function_spacing = kH;
  c.wall_function_filter = 0.1;
  c.wall_function_offset = 0.0025;
  c.wall_function_form = sphflume::WallFunctionForm::force;
  return c;
}

// A disordered fluid layer 0 < y < H over 3 bed rows, periodic in x, with u = u0(y) + noise.
struct Block {
  std::vector<Real> pos, vel, rho, mass, wall_vel, wall_acc;
  std::vector<std::int64_t> kind;
  sphflume::ParticleView view() {
    sphflume::ParticleView v;
    v.n = static_cast<Index>(kind.size());
    v.pos = pos.data();
    v.vel = vel.data();
    v.rho = rho.data();
    v.mass = mass.data();
    v.kind = kind.data();
    wall_vel.resize(vel.size(), -0.025);
    wall_acc.resize(vel.size(), 0);
    v.wall_vel = wall_vel.data();
    v.wall_acc = wall_acc.data();
    return v;
  }
};

Block make_block(std::uint32_t seed, Real u_mean) {
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<Real> u(-1, 1);
  Block b;
  const int cols = static_cast<int>(std::round(4 * kH / kDp)), rows = static_cast<int>(kH / kDp);
  for (int j = -3; j < rows; ++j)
    for (int i = 0; i < cols; ++i) {
      const bool wall = j < 0;
      b.pos.push_back((i + 0.5) * kDp + (wall ? 0 : 0.2 * kDp * u(gen)));
      b.pos.push_back((j + 0.5) * kDp + (wall ? 0 : 0.2 * kDp * u(gen)));
      b.vel.push_back(wall ? 0 : u_mean + 0.02 * u(gen));
      b.vel.push_back(wall ? 0 : 0.01 * u(gen));
      b.rho.push_back(1000 + 3 * u(gen));
      b.mass.push_back(1000 * kDp * kDp * (1 + 0.05 * u(gen)));
      b.kind.push_back(wall ? 1 : 0);
    }
  return b;
}

}  // namespace

TEST_CASE("wall function: B(Re*) of the three regimes and the inverse law of the wall") {
  CHECK(wf::log_law_constant(1) == doctest::Approx(5.5).epsilon(1e-14));
  CHECK(wf::log_law_constant(100) == 8.5);
  CHECK(wf::log_law_constant(20) ==
        doctest::Approx(8.5 + (2.5 * std::log(20.0) - 3) *
                                  std::exp(-0.121 * std::pow(std::log(20.0), 2.42)))
            .epsilon(1e-14));
  // Smooth (ks = 0.05 mm, Re* ~ 1.5), transitional (1 mm, ~30), rough (10 mm, ~300), both signs.
  for (Real ks : {5e-5, 1e-3, 1e-2}) {
    for (Real u_tau : {0.01, 0.03, 0.06, -0.03}) {
      for (Real b : {0.0, 0.015}) {  // at y = 0.025 m, and over 0.01..0.04 m
        const Real y = 0.025, offset = 0.25 * ks;
        const Real u = u_tau * wf::log_law_ratio(y - b, y + b, offset, ks, kNu, kKappa, u_tau);
        CAPTURE(ks);
        CAPTURE(u_tau);
        CHECK(wf::friction_velocity(u, y - b, y + b, offset, ks, kNu, kKappa) ==
              doctest::Approx(u_tau).epsilon(1e-10));
      }
    }
  }
  CHECK(wf::friction_velocity(0, 0.01, 0.02, 0, 1e-3, kNu, kKappa) == 0);
  // The band mean is the mean of the law over the band (Simpson, 1000 intervals).
  const Real ks = 1e-3, off = 2.5e-4, lo = 0.01, hi = 0.04, u_tau = 0.03;
  Real mean = 0;
  for (int i = 0; i <= 1000; ++i) {
    const Real y = lo + (hi - lo) * i / 1000.0;
    mean += (i == 0 || i == 1000 ? 1 : (i % 2 ? 4 : 2)) *
            wf::log_law_ratio(y, y, off, ks, kNu, kKappa, u_tau);
  }
  mean /= 3000;
  CHECK(wf::log_law_ratio(lo, hi, off, ks, kNu, kKappa, u_tau) == doctest::Approx(mean).epsilon(1e-10));
}

TEST_CASE("wall function: the bed fraction of the kernel support") {
  for (auto kernel : {sphflume::KernelKind::wendland_c2, sphflume::KernelKind::cubic_spline}) {
    Config c = flume_config();
    c.kernel = kernel;
    const wf::WallFunction w(c);
    CHECK(w.bed_fraction(0) == doctest::Approx(0.5).epsilon(1e-12));
    CHECK(w.bed_fraction(2 * c.h) == 0);
    CHECK(w.bed_fraction(3 * c.h) == 0);
    Real last = 1;
    for (int k = 0; k <= 40; ++k) {
      const Real d = 2 * c.h * k / 40.0 * 0.999;
      const Real g = w.bed_fraction(d);
      CAPTURE(d);
      CHECK(g <= last);
      // An independent quadrature (polar area integral of the reference).
      CHECK(std::abs(g - ref::bed_fraction(c, d)) <= 1e-11);
      last = g;
    }
  }
}

TEST_CASE("wall function: the bed force is the law-of-the-wall stress, exactly, on disorder") {
  const Config c = flume_config();
  for (Real u_mean : {0.3, -0.2}) {
    Block b = make_block(11u, u_mean);
    sphflume::ParticleView v = b.view();
    wf::WallFunction w(c);
    w.start(v);
    REQUIRE(w.nodes() == 4);
    std::vector<Real> ax;
    w.accelerations(v, ax);
    Real force = 0, stress = 0, ax_max = 0;
    for (Index i = 0; i < v.n; ++i) {
      force += v.mass[i] * ax[i];
      if (v.kind[i] != 0) CHECK(ax[i] == 0);
      if (v.kind[i] == 0 && v.pos[2 * i + 1] >= 2 * c.h) CHECK(ax[i] == 0);  // beyond the reach
      ax_max = std::max(ax_max, std::abs(ax[i]));
    }
    for (Index k = 0; k < w.nodes(); ++k) {
      stress += w.node_stress()[k];
      // Each node's stress is the law of the wall at its own reference velocity ...
      const Real u_tau = w.node_friction_velocity()[k];
      CHECK(w.node_stress()[k] == doctest::Approx(1000 * u_tau * std::abs(u_tau)).epsilon(1e-14));
      CHECK(u_tau == doctest::Approx(wf::friction_velocity(w.node_velocity()[k], 0.2 * kH,
                                                           0.8 * kH, 0.0025, 0.01, kNu, kKappa))
                         .epsilon(1e-14));
      // ... which is the mean u of the band (|u - u_mean| <= 0.02 per particle).
      CHECK(std::abs(w.node_velocity()[k] - u_mean) < 0.01);
      CHECK(u_tau * u_mean > 0);
    }
    // The force on the fluid is minus the sum of tau_k D, to rounding.
    CHECK(force == doctest::Approx(-stress * w.spacing()).epsilon(1e-12));
    CHECK(ax_max > 0);
  }
}

TEST_CASE("wall function: the reference velocity's exponential filter and its state") {
  const Config c = flume_config();
  Block b = make_block(5u, 0.3);
  sphflume::ParticleView v = b.view();
  wf::WallFunction w(c);
  w.start(v);  // starts at the instantaneous means
  const std::vector<Real> u1 = w.node_velocity();
  for (Index i = 0; i < v.n; ++i)
    if (v.kind[i] == 0) v.vel[2 * i] += 0.1;  // a step of +0.1 m/s everywhere
  const Real dt = 0.02;
  w.update(v, dt);
  const Real a = 1 - std::exp(-dt / c.wall_function_filter);
  for (Index k = 0; k < w.nodes(); ++k)
    CHECK(w.node_velocity()[k] == doctest::Approx(u1[k] + a * 0.1).epsilon(1e-13));
  // The state restores the filter exactly in a fresh wall function (a restart).
  wf::WallFunction w2(c);
  w2.start(v);
  w2.set_state(w.state());
  CHECK(w2.node_velocity() == w.node_velocity());
  CHECK(w2.node_stress() == w.node_stress());
  w.update(v, dt);
  w2.update(v, dt);
  CHECK(w2.node_velocity() == w.node_velocity());
  std::vector<Real> bad = w.state();
  bad.pop_back();
  CHECK_THROWS_AS(w2.set_state(bad), std::invalid_argument);
}

TEST_CASE("wall function: configuration errors name the key") {
  Config c = flume_config();
  c.roughness = 0;
  CHECK_THROWS_WITH_AS(c.validate(), doctest::Contains("roughness"), std::invalid_argument);
  c = flume_config();
  c.wall_function_height = 2 * kH;
  CHECK_THROWS_WITH_AS(c.validate(), doctest::Contains("wall_function_height"), std::invalid_argument);
  c = flume_config();
  c.wall_function_band = 0.55 * kH;  // below the bed
  CHECK_THROWS_WITH_AS(c.validate(), doctest::Contains("wall_function_band"), std::invalid_argument);
  c = flume_config();
  c.wall_function_height = 0.8 * kH;  // above the surface
  CHECK_THROWS_WITH_AS(c.validate(), doctest::Contains("wall_function_band"), std::invalid_argument);
  c = flume_config();
  c.periodic_x = false;
  CHECK_THROWS_WITH_AS(c.validate(), doctest::Contains("bed"), std::invalid_argument);
  c = flume_config();
  c.no_slip = sphflume::NoSlipKind::adami;
  CHECK_THROWS_WITH_AS(c.validate(), doctest::Contains("bed"), std::invalid_argument);
}

TEST_CASE("wall function: the ghost form drives the nodes' u_g toward the law-of-the-wall stress") {
  Config c = flume_config();
  c.wall_function_form = sphflume::WallFunctionForm::ghost_velocity;
  c.wall_function_response = 0.2;
  Block b = make_block(3u, 0.3);
  sphflume::ParticleView v = b.view();
  wf::WallFunction w(c);
  REQUIRE(w.ghost_form());
  w.start(v);  // u_g of the nodes from the bed particles' -0.025 m/s
  for (Index k = 0; k < w.nodes(); ++k) CHECK(w.node_ghost_velocity()[k] == doctest::Approx(-0.025));
  // Let the bed transmit exactly tau_k of each node (uniform in x here): u_g stays.
  const Real L = 4 * kH;
  Real fluid_mass = 0;
  for (Index i = 0; i < v.n; ++i) fluid_mass += v.kind[i] == 0 ? v.mass[i] : 0;
  auto transmit = [&](Real stress) {  // every fluid particle the same share of stress * L
    for (Index i = 0; i < v.n; ++i)
      v.wall_acc[2 * i] = v.kind[i] == 0 ? -stress * L / fluid_mass : 0;
  };
  Real tau_mean = 0;
  for (Real t : w.node_stress()) tau_mean += t / static_cast<Real>(w.nodes());
  REQUIRE(tau_mean > 0);
  transmit(tau_mean);
  w.update(v, 0.001);  // the first control call starts the stress filter (and moves no u_g)
  const std::vector<Real> ug0 = w.node_ghost_velocity(), t0 = w.node_transmitted_stress();
  for (Index k = 0; k < w.nodes(); ++k) {
    CHECK(ug0[k] == doctest::Approx(-0.025));
    CHECK(t0[k] == doctest::Approx(tau_mean).epsilon(0.02));  // the node's mass share of it
  }
  // Now the bed transmits nothing: u_g must fall (a more negative u_g raises the bed stress),
  // at the rate dt / T_c (tau - T) / (rho0 G), G = kappa u_tau / 2, T filtered over T_f.
  transmit(0);
  const Real dt = 0.001;
  w.update(v, dt);
  const Real a = 1 - std::exp(-dt / c.wall_function_filter);
  for (Index k = 0; k < w.nodes(); ++k) {
    const Real tbar = w.node_transmitted_stress()[k];
    CHECK(tbar == doctest::Approx((1 - a) * t0[k]).epsilon(1e-12));
    const Real g = 0.41 / 2 * std::abs(w.node_friction_velocity()[k]);
    CHECK(w.node_ghost_velocity()[k] - ug0[k] ==
          doctest::Approx(dt / 0.2 * (tbar - w.node_stress()[k]) / (1000 * g)).epsilon(1e-9));
    CHECK(w.node_ghost_velocity()[k] < ug0[k]);
  }
  // The bed particles carry the nodes' u_g, interpolated linearly in x.
  for (Index i = 0; i < v.n; ++i) {
    if (v.kind[i] == 0) continue;
    const Real s = v.pos[2 * i] / kH - 0.5;
    const auto k0 = static_cast<Index>(std::floor(s));
    const Real f = s - std::floor(s);
    const Index i0 = (k0 % 4 + 4) % 4, i1 = (i0 + 1) % 4;
    CHECK(v.wall_vel[2 * i] == doctest::Approx((1 - f) * w.node_ghost_velocity()[i0] +
                                               f * w.node_ghost_velocity()[i1]).epsilon(1e-12));
  }
  // Its state (u_g, the filters, the flags) restarts it exactly.
  wf::WallFunction w2(c);
  w2.start(v);
  w2.set_state(w.state());
  w.update(v, dt);
  w2.update(v, dt);
  CHECK(w2.node_ghost_velocity() == w.node_ghost_velocity());
}
