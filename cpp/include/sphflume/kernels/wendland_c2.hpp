// Wendland C2 kernel in 2D (Wendland 1995), physics.md §2.
//
//   W(r, h) = alpha_D (1 - q/2)^4 (2q + 1),  q = r/h in [0, 2],  alpha_D = 7 / (4 pi h^2)
//   dW/dr   = -(5 alpha_D / h) q (1 - q/2)^3
//
// fac(r) = (1/r) dW/dr = -(5 alpha_D / h^2)(1 - q/2)^3 is regular at r = 0, so
// grad_a W_ab = fac(r) r_ab with no division by r.
#pragma once

#include <sphflume/core/real.hpp>

namespace sphflume::kernels {

struct WendlandC2 {
  static constexpr const char* name = "wendland_c2";
  static constexpr Real support_factor = 2;  // support radius = 2h

  Real h = 1;
  Real alpha = 0;     // 7 / (4 pi h^2)
  Real grad_pref = 0; // 5 alpha / h^2
  Real support = 2;

  WendlandC2() = default;
  explicit WendlandC2(Real h_) : h(h_), alpha(7 / (4 * pi * h_ * h_)),
                                 grad_pref(5 * alpha / (h_ * h_)), support(support_factor * h_) {}

  Real w(Real r) const {
    const Real q = r / h;
    if (q >= 2) return 0;
    const Real t = 1 - q / 2;
    return alpha * t * t * t * t * (2 * q + 1);
  }
  Real fac(Real r) const {
    const Real q = r / h;
    if (q >= 2) return 0;
    const Real t = 1 - q / 2;
    return -grad_pref * t * t * t;
  }
};

}  // namespace sphflume::kernels
