// Density diffusion added to the continuity equation (physics.md §4.1).
//
// Molteni & Colagrossi (2009), sign correct for r_ab = r_a - r_b:
//   D_a = 2 delta h c0 sum_b (rho_a - rho_b) [r_ab . grad_a W_ab / (r^2 + eta^2)] V_b
// (The paper's eq. 11 writes (rho_b - rho_a) with r_ab, which is anti-diffusive.)
//
// Fourtakas et al. (2019), hydrostatic part removed, fluid neighbours only:
//   D_a = 2 delta h c0 sum_b [(rho_a - rho_b) + rho^H_ba] [r_ab . grad_a W_ab/(r^2 + eta^2)] V_b
//   rho^H_ba = rho0 [ (1 + rho0 |g_y| (y_a - y_b) / B)^(1/gamma) - 1 ]  (~ rho^H_b - rho^H_a)
// so a hydrostatic column at rest gives D_a = 0. Units: kg/m^3/s.
#pragma once

#include <sphflume/physics/pair.hpp>

#include <cmath>

namespace sphflume::density_diffusion {

struct None {
  static constexpr const char* name = "none";
  static constexpr bool active = false;
  Real term(const physics::Pair&) const { return 0; }
};

struct Molteni2009 {
  static constexpr const char* name = "molteni";
  static constexpr bool active = true;
  Real coef = 0;  // 2 delta h c0
  Real eta2 = 0;
  Real term(const physics::Pair& q) const {
    return coef * (q.rho_a - q.rho_b) * q.rdotgrad / (q.r2 + eta2) * (q.m_b / q.rho_b);
  }
};

struct Fourtakas2019 {
  static constexpr const char* name = "fourtakas";
  static constexpr bool active = true;
  Real coef = 0;  // 2 delta h c0
  Real eta2 = 0;
  Real rho0 = 1000;
  Real g_over_b = 0;  // rho0 |g_y| / B  [1/m]
  Real inv_gamma = 1.0 / 7;
  Real term(const physics::Pair& q) const {
    if (!q.b_is_fluid) return 0;
    const Real rho_h_ba = rho0 * (std::pow(1 + g_over_b * q.r_ab[1], inv_gamma) - 1);
    return coef * ((q.rho_a - q.rho_b) + rho_h_ba) * q.rdotgrad / (q.r2 + eta2) *
           (q.m_b / q.rho_b);
  }
};

}  // namespace sphflume::density_diffusion
