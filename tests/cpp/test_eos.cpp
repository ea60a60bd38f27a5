// Tait equation of state (physics.md §4.3): p = B[(rho/rho0)^gamma - 1], B = c0^2 rho0/gamma,
// inverse rho = rho0 (1 + p/B)^(1/gamma).
#include <doctest/doctest.h>

#include <sphflume/core/config.hpp>
#include <sphflume/physics/equation_of_state.hpp>

#include <cmath>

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
