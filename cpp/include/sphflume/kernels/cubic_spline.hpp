// Cubic B-spline kernel in 2D (Monaghan & Lattanzio 1985).
//
//   W = alpha [1 - 3/2 q^2 + 3/4 q^3]  for 0 <= q < 1
//   W = alpha 1/4 (2 - q)^3            for 1 <= q < 2,   alpha = 10 / (7 pi h^2)
//
// fac(r) = (1/r) dW/dr:  alpha/h^2 (-3 + 9/4 q) for q < 1,  -3/4 alpha (2 - q)^2 / (h^2 q) else.
#pragma once

#include <sphflume/core/real.hpp>

namespace sphflume::kernels {

struct CubicSpline {
  static constexpr const char* name = "cubic_spline";
  static constexpr Real support_factor = 2;

  Real h = 1;
  Real alpha = 0;  // 10 / (7 pi h^2)
  Real support = 2;

  CubicSpline() = default;
  explicit CubicSpline(Real h_) : h(h_), alpha(10 / (7 * pi * h_ * h_)), support(support_factor * h_) {}

  Real w(Real r) const {
    const Real q = r / h;
    if (q >= 2) return 0;
    if (q < 1) return alpha * (1 - Real(1.5) * q * q + Real(0.75) * q * q * q);
    const Real t = 2 - q;
    return alpha * Real(0.25) * t * t * t;
  }
  Real fac(Real r) const {
    const Real q = r / h;
    if (q >= 2) return 0;
    if (q < 1) return alpha / (h * h) * (-3 + Real(2.25) * q);
    const Real t = 2 - q;
    return -Real(0.75) * alpha * t * t / (h * h * q);
  }
};

}  // namespace sphflume::kernels
