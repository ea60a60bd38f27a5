// Pressure term of the momentum equation (physics.md §4.2), both symmetric, conservative forms:
//   over_rho_squared:  -sum_b m_b (p_a/rho_a^2 + p_b/rho_b^2) grad_a W_ab   (Monaghan 1992)
//   over_rho_product:  -sum_b m_b (p_a + p_b)/(rho_a rho_b) grad_a W_ab    (DualSPHysics v4+)
// Units: m/s^2.
#pragma once

#include <sphflume/physics/pair.hpp>

namespace sphflume::pressure_gradient {

struct OverRhoSquared {
  static constexpr const char* name = "over_rho_squared";
  Vec2 acc(const physics::Pair& q) const {
    return -q.m_b * (q.p_a / (q.rho_a * q.rho_a) + q.p_b / (q.rho_b * q.rho_b)) * q.grad_w_ab;
  }
};

struct OverRhoProduct {
  static constexpr const char* name = "over_rho_product";
  Vec2 acc(const physics::Pair& q) const {
    return -q.m_b * (q.p_a + q.p_b) / (q.rho_a * q.rho_b) * q.grad_w_ab;
  }
};

}  // namespace sphflume::pressure_gradient
