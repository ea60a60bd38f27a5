// Cubic B-spline kernel in 2D (Monaghan & Lattanzio 1985).
//
//   W = alpha [1 - 3/2 q^2 + 3/4 q^3]  for 0 <= q < 1
//   W = alpha 1/4 (2 - q)^3            for 1 <= q < 2,   alpha = 10 / (7 pi h^2)
//
// fac(r) = (1/r) dW/dr:  alpha/h^2 (-3 + 9/4 q) for q < 1,  -3/4 alpha (2 - q)^2 / (h^2 q) else.
// Written with selects rather than early returns, so that the pair loops vectorise; beyond the
// support both are exactly 0.
#pragma once

#include <sphflume/core/config.hpp>
#include <sphflume/core/real.hpp>

#include <algorithm>

namespace sphflume::kernels {

struct CubicSpline {
  static constexpr const char* name = "cubic_spline";
  static constexpr KernelKind kind = KernelKind::cubic_spline;
  static constexpr Real support_factor = 2;

  Real h = 1;
  Real inv_h = 1;
  Real alpha = 0;  // 10 / (7 pi h^2)
  Real support = 2;

  CubicSpline() = default;
  explicit CubicSpline(Real h_)
      : h(h_), inv_h(1 / h_), alpha(10 / (7 * pi * h_ * h_)), support(support_factor * h_) {}
  explicit CubicSpline(const Config& c) : CubicSpline(c.h) {}

  Real w(Real r) const {
    const Real q = r * inv_h;
    const Real t = std::max(Real(0), 2 - q);
    const Real inner = alpha * (1 - Real(1.5) * q * q + Real(0.75) * q * q * q);
    const Real outer = alpha * Real(0.25) * t * t * t;
    return q < 1 ? inner : outer;
  }
  SPHFLUME_INLINE Real fac(Real r) const {
    const Real q = r * inv_h;
    const Real t = std::max(Real(0), 2 - q);
    const Real inner = alpha * inv_h * inv_h * (-3 + Real(2.25) * q);
    const Real outer = -Real(0.75) * alpha * inv_h * inv_h * t * t / std::max(q, Real(1));
    return q < 1 ? inner : outer;
  }
};

}  // namespace sphflume::kernels
