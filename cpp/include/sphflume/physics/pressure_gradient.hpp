// Pressure term of the momentum equation (physics.md §4.2), both symmetric, conservative forms:
//   over_rho_squared:  -sum_b m_b (p_a/rho_a^2 + p_b/rho_b^2) grad_a W_ab   (Monaghan 1992)
//   over_rho_product:  -sum_b m_b (p_a + p_b)/(rho_a rho_b) grad_a W_ab    (DualSPHysics v4+)
//                    = -sum_b V_b (p_a + p_b)/rho_a grad_a W_ab,  V_b = m_b/rho_b
// Units: m/s^2.
#pragma once

#include <sphflume/core/config.hpp>
#include <sphflume/physics/pair.hpp>

namespace sphflume::pressure_gradient {

struct OverRhoSquared {
  static constexpr const char* name = "over_rho_squared";
  static constexpr PressureForm kind = PressureForm::over_rho_squared;
  OverRhoSquared() = default;
  explicit OverRhoSquared(const Config&) {}
  // Scalar s with acc = s grad_a W_ab.
  SPHFLUME_INLINE Real coef(const physics::Pair& q) const { return -q.m_b * (q.p_rho2_a + q.p_rho2_b); }
};

struct OverRhoProduct {
  static constexpr const char* name = "over_rho_product";
  static constexpr PressureForm kind = PressureForm::over_rho_product;
  OverRhoProduct() = default;
  explicit OverRhoProduct(const Config&) {}
  SPHFLUME_INLINE Real coef(const physics::Pair& q) const { return -(q.p_a + q.p_b) * q.inv_rho_a * q.vol_b; }
};

}  // namespace sphflume::pressure_gradient
