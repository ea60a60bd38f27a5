// Tait equation of state (physics.md §4.3; paper eq. 10; Monaghan 1994).
//
//   p = B [ (rho/rho0)^gamma - 1 ],  B = c0^2 rho0 / gamma,   rho = rho0 (1 + p/B)^(1/gamma)
//
// Units: Pa, kg/m^3, m/s. gamma = 7 for water.
#pragma once

#include <sphflume/core/real.hpp>

#include <cmath>

namespace sphflume::physics {

struct Tait {
  Real rho0 = 1000, b = 0, gamma = 7, inv_gamma = 1.0 / 7;
  Tait() = default;
  Tait(Real rho0_, Real c0, Real gamma_)
      : rho0(rho0_), b(c0 * c0 * rho0_ / gamma_), gamma(gamma_), inv_gamma(1 / gamma_) {}
  Real pressure(Real rho) const {
    const Real x = rho / rho0;
    if (gamma == 7) {  // the water default: a multiply chain instead of pow (measured: the
      const Real x2 = x * x;  // EOS stage fell from 3-10 % of a step to under 1 %)
      return b * (x2 * x2 * x2 * x - 1);
    }
    return b * (std::pow(x, gamma) - 1);
  }
  Real density(Real p) const { return rho0 * std::pow(1 + p / b, inv_gamma); }
};

}  // namespace sphflume::physics
