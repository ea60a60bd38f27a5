// Wendland C2 kernel in 2D (Wendland 1995), physics.md §2.
//
//   W(r, h) = alpha_D (1 - q/2)^4 (2q + 1),  q = r/h in [0, 2],  alpha_D = 7 / (4 pi h^2)
//   dW/dr   = -(5 alpha_D / h) q (1 - q/2)^3
//
// fac(r) = (1/r) dW/dr = -(5 alpha_D / h^2)(1 - q/2)^3 is regular at r = 0, so
// grad_a W_ab = fac(r) r_ab with no division by r. Both functions are written without a branch
// (t = max(0, 1 - q/2) is exactly 0 beyond the support), so that the pair loops, which also
// visit the neighbour list's skin, vectorise: a pair beyond 2h contributes an exact zero.
#pragma once

#include <sphflume/core/config.hpp>
#include <sphflume/core/real.hpp>

#include <algorithm>

namespace sphflume::kernels {

struct WendlandC2 {
  static constexpr const char* name = "wendland_c2";
  static constexpr KernelKind kind = KernelKind::wendland_c2;
  static constexpr Real support_factor = 2;  // support radius = 2h

  Real h = 1;
  Real half_inv_h = 0.5;  // 1 / (2h)
  Real alpha = 0;         // 7 / (4 pi h^2)
  Real grad_pref = 0;     // 5 alpha / h^2
  Real support = 2;

  WendlandC2() = default;
  explicit WendlandC2(Real h_)
      : h(h_), half_inv_h(1 / (2 * h_)), alpha(7 / (4 * pi * h_ * h_)),
        grad_pref(5 * alpha / (h_ * h_)), support(support_factor * h_) {}
  explicit WendlandC2(const Config& c) : WendlandC2(c.h) {}

  Real w(Real r) const {
    const Real t = std::max(Real(0), 1 - r * half_inv_h);
    const Real t2 = t * t;
    return alpha * t2 * t2 * (4 * r * half_inv_h + 1);
  }
  SPHFLUME_INLINE Real fac(Real r) const {
    const Real t = std::max(Real(0), 1 - r * half_inv_h);
    return -grad_pref * t * t * t;
  }
};

}  // namespace sphflume::kernels
