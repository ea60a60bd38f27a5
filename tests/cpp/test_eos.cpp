// Tait equation of state (physics.md §4.3): p = B[(rho/rho0)^gamma - 1], B = c0^2 rho0/gamma,
// inverse rho = rho0 (1 + p/B)^(1/gamma).
#include <doctest/doctest.h>

#include <sphflume/core/config.hpp>
#include <sphflume/physics/density_diffusion.hpp>
#include <sphflume/physics/equation_of_state.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>

using sphflume::Real;

TEST_CASE("eos: B = c0^2 rho0 / gamma and Config::tait_b agree") {
  const sphflume::physics::Tait eos(1000, 10, 7);
  // 100 * 1000 / 7 rounded once or twice: a few ulps of 14285.714...
  CHECK(std::abs(eos.b - 100.0 * 1000.0 / 7.0) <= 1e-14 * eos.b);
  CHECK(std::abs(eos.b - 14285.714285714286) <= 1e-12 * eos.b);
  sphflume::Config c;
  c.c0 = 10;
  CHECK(std::abs(c.tait_b() - eos.b) <= 1e-14 * eos.b);
  const sphflume::physics::Tait eos2(998.2, 7.3, 7);
  CHECK(std::abs(eos2.b - 7.3 * 7.3 * 998.2 / 7) <= 1e-14 * eos2.b);
}

TEST_CASE("eos: pressure(rho0) == 0 and density(0) == rho0 exactly") {
  for (Real c0 : {1.0, 7.0, 10.0, 40.0}) {
    const sphflume::physics::Tait eos(1000, c0, 7);
    // pow(1, 7) == 1 exactly (IEEE), so no tolerance is needed.
    CHECK(eos.pressure(1000) == 0.0);
    CHECK(eos.density(0) == 1000.0);
  }
}

TEST_CASE("eos: values against the closed form, and monotone") {
  const sphflume::physics::Tait eos(1000, 10, 7);
  const Real b = 100.0 * 1000.0 / 7.0;
  // 1.01^7 - 1 = 0.0721353521... (binomial series, exact to the digits written).
  CHECK(std::abs(eos.pressure(1010) - b * 0.07213535210701) <= 1e-10 * b);
  CHECK(eos.pressure(990) < 0);
  Real prev = -1e300;
  for (int i = 0; i <= 100; ++i) {
    const Real p = eos.pressure(950 + i);
    CHECK(p > prev);
    prev = p;
  }
}

TEST_CASE("eos: round trip density(pressure(rho)) == rho to 1e-12 over [950, 1050]") {
  for (Real c0 : {5.0, 10.0, 30.0}) {
    const sphflume::physics::Tait eos(1000, c0, 7);
    Real worst = 0;
    for (int i = 0; i <= 1000; ++i) {
      const Real rho = 950 + 0.1 * i;
      const Real back = eos.density(eos.pressure(rho));
      worst = std::max(worst, std::abs(back - rho) / rho);
    }
    // pow, the subtraction of 1 and its inverse each lose at most a few ulps; the
    // cancellation in (rho/rho0)^7 - 1 is at most 1/0.3 for |rho - rho0| <= 5 %, so the round
    // trip is good to ~1e-15; 1e-12 leaves a wide margin yet catches any wrong exponent.
    CAPTURE(c0);
    CHECK(worst <= 1e-12);
  }
}

TEST_CASE("Fourtakas diffusion: the hydrostatic series at +x and -x equals pow to round-off") {
  // The flume's values: H = 5 cm, c0 = 10 sqrt(g H), h = 1.5 dp with dp = 2 mm. Within the
  // support, |x| = rho0 g |y_ab| / B <= rho0 g 2h / B.
  sphflume::Config c;
  c.h = 0.003;
  c.c0 = 10 * std::sqrt(9.81 * 0.05);
  c.gravity = {0.0, -9.81};
  c.diffusion = sphflume::DiffusionKind::fourtakas;
  const sphflume::density_diffusion::Fourtakas2019 f(c);
  using F = sphflume::density_diffusion::Fourtakas2019;
  REQUIRE(f.form() == F::kShort);  // the short series is used
  const Real x_max = c.rho0 * 9.81 * 2 * c.h / c.tait_b();
  Real worst = 0;
  for (int i = -50; i <= 50; ++i) {
    const Real x = x_max * i / 50.0;
    Real hp = 0, hm = 0;
    f.hydrostatic_pm<F::kShort>(x, hp, hm);
    // The short form leaves out exact zeros only: bitwise the 16-term chains.
    Real lp = 0, lm = 0;
    f.hydrostatic_pm<F::kLong>(x, lp, lm);
    CHECK(std::memcmp(&hp, &lp, sizeof hp) == 0);
    CHECK(std::memcmp(&hm, &lm, sizeof hm) == 0);
    // (1 + x)^a - 1 without the cancellation of pow(1 + x, a) - 1.
    const Real ep = std::expm1(f.inv_gamma * std::log1p(x));
    const Real em = std::expm1(f.inv_gamma * std::log1p(-x));
    // Relative to |x| / gamma, the size of H: 2e-15 is a few ulps of the sum.
    const Real scale = std::max(std::abs(x) * f.inv_gamma, Real(1e-300));
    worst = std::max({worst, std::abs(hp - ep) / scale, std::abs(hm - em) / scale});
  }
  CHECK(worst < 2e-15);
  // The one-sided form is the same series.
  Real hp = 0, hm = 0;
  f.hydrostatic_pm<F::kShort>(0.7 * x_max, hp, hm);
  CHECK(f.hydrostatic<F::kShort>(0.7 * x_max) == hp);
  CHECK(f.hydrostatic<F::kShort>(-0.7 * x_max) == hm);
  // A coarse case (H = 4 h) needs more than 10 terms: the long form, still a series.
  sphflume::Config coarse = c;
  coarse.c0 = 10 * std::sqrt(9.81 * 4 * c.h);
  const F g(coarse);
  CHECK(g.form() == F::kLong);
}
