// Kernel tests (physics.md §2): normalisation, lattice moments, closed-form constants and the
// gradient factor fac(r) = (1/r) dW/dr, for WendlandC2 and CubicSpline.
#include <doctest/doctest.h>

#include <sphflume/kernels/cubic_spline.hpp>
#include <sphflume/kernels/wendland_c2.hpp>
#include <sphflume/physics/viscosity.hpp>

#include <algorithm>
#include <cmath>
#include <string>
#include <type_traits>

using sphflume::Real;
using sphflume::kernels::CubicSpline;
using sphflume::kernels::WendlandC2;

namespace {

struct LatticeSums {
  Real zeroth = 0;     // sum_b W_ab dp^2 (b = a included)
  Real first_x = 0;    // sum_b (r_a - r_b)_x W_ab dp^2
  Real first_y = 0;
  Real second_xx = 0;  // -sum_b fac_ab (x_ab)^2 dp^2  (the gradient moment M_xx, see test 2)
};

// Square lattice of spacing dp around a particle at an arbitrary origin (the sums are
// translation invariant; a non-zero origin makes the first moment a genuine cancellation).
template <class K>
LatticeSums lattice_sums(const K& k, Real dp) {
  LatticeSums s;
  const Real x0 = 0.3712, y0 = -1.234;
  const int n = static_cast<int>(std::ceil(k.support / dp)) + 1;
  for (int i = -n; i <= n; ++i) {
    for (int j = -n; j <= n; ++j) {
      const Real xb = x0 + i * dp, yb = y0 + j * dp;
      const Real rx = x0 - xb, ry = y0 - yb;
      const Real r = std::sqrt(rx * rx + ry * ry);
      const Real w = k.w(r);
      s.zeroth += w * dp * dp;
      s.first_x += rx * w * dp * dp;
      s.first_y += ry * w * dp * dp;
      s.second_xx += -k.fac(r) * rx * rx * dp * dp;
    }
  }
  return s;
}

// 2D midpoint rule on a fine Cartesian grid over [-2h, 2h]^2.
template <class K>
Real grid_integral(const K& k, int cells_per_h) {
  const Real dx = k.h / cells_per_h;
  const int n = 4 * cells_per_h;
  Real sum = 0;
  for (int i = 0; i < n; ++i) {
    const Real x = -2 * k.h + (i + 0.5) * dx;
    for (int j = 0; j < n; ++j) {
      const Real y = -2 * k.h + (j + 0.5) * dx;
      sum += k.w(std::sqrt(x * x + y * y));
    }
  }
  return sum * dx * dx;
}

// Radial composite Simpson of 2 pi r W(r) on [0, h] and [h, 2h] (the cubic spline changes
// polynomial at q = 1, so each piece is a polynomial and Simpson converges as (dr)^4).
template <class K>
Real radial_integral(const K& k, int n) {
  auto piece = [&](Real a, Real b) {
    const Real d = (b - a) / n;
    Real s = 0;
    for (int i = 0; i <= n; ++i) {
      const Real r = a + i * d;
      const Real wgt = (i == 0 || i == n) ? 1 : (i % 2 == 1 ? 4 : 2);
      s += wgt * 2 * sphflume::pi * r * k.w(r);
    }
    return s * d / 3;
  };
  return piece(0, k.h) + piece(k.h, 2 * k.h);
}

}  // namespace

TEST_CASE_TEMPLATE("kernels: closed-form constants of physics.md §2 and compact support", K,
                   WendlandC2, CubicSpline) {
  const Real h = 0.015;
  const K k(h);
  CHECK(k.support == doctest::Approx(2 * h).epsilon(1e-15));
  if constexpr (std::is_same_v<K, WendlandC2>) {
    // W(0) = alpha_D = 7/(4 pi h^2); fac(0) = -5 alpha_D/h^2 = -35/(4 pi h^4) = -2.7852/h^4.
    CHECK(k.w(0) == doctest::Approx(7 / (4 * sphflume::pi * h * h)).epsilon(1e-14));
    CHECK(k.fac(0) == doctest::Approx(-35 / (4 * sphflume::pi * h * h * h * h)).epsilon(1e-14));
    CHECK(k.fac(0) * h * h * h * h == doctest::Approx(-2.7852).epsilon(1e-4));  // 4 digits printed
    // DualSPHysics Awen(2D) = 0.557/h^2 (3 digits printed in the spec).
    CHECK(k.w(0) * h * h == doctest::Approx(0.557).epsilon(1e-3));
  } else {
    // W(0) = 10/(7 pi h^2), W(h) = alpha/4.
    CHECK(k.w(0) == doctest::Approx(10 / (7 * sphflume::pi * h * h)).epsilon(1e-14));
    CHECK(k.w(h) == doctest::Approx(2.5 / (7 * sphflume::pi * h * h)).epsilon(1e-14));
  }
  // Zero at and beyond the support, continuous towards it (W ~ (2-q)^3 or ^4 near q = 2).
  CHECK(k.w(2 * h) == 0.0);
  CHECK(k.fac(2 * h) == 0.0);
  CHECK(k.w(3 * h) == 0.0);
  CHECK(k.fac(2.5 * h) == 0.0);
  CHECK(k.w(2 * h * (1 - 1e-4)) < 1e-10 * k.w(0));
  // Monotone non-increasing on [0, 2h] with fac <= 0 (so r_ab . grad W <= 0, physics.md §1).
  Real prev = k.w(0);
  for (int i = 1; i <= 400; ++i) {
    const Real r = 2 * h * i / 400.0;
    CHECK(k.w(r) <= prev);
    CHECK(k.fac(r) <= 0.0);
    prev = k.w(r);
  }
}

TEST_CASE_TEMPLATE("kernels: integral of W over the disk of radius 2h is 1", K, WendlandC2,
                   CubicSpline) {
  for (Real h : {0.015, 1.0, 3.7e-3}) {
    const K k(h);
    CAPTURE(h);
    // Simpson on polynomial pieces: the error is (dr)^4 W''''-sized, ~1e-15 for n = 2000.
    CHECK(std::abs(radial_integral(k, 2000) - 1) <= 1e-12);
    // Midpoint rule on a 2D grid of spacing h/100 (160 000 points): for a kernel that is C^2
    // (cubic spline) or C^3 at r = 2h (Wendland) the lattice error is far below 1e-6; a wrong
    // normalisation constant (e.g. 3D alpha or a missing pi) would be off by O(1).
    CHECK(std::abs(grid_integral(k, 100) - 1) <= 1e-6);
  }
}

TEST_CASE_TEMPLATE("kernels: lattice moments for h = 1.5 dp and h = 1.2 dp", K, WendlandC2,
                   CubicSpline) {
  const Real dp = 0.01;
  struct Row {
    Real h_over_dp;
    Real zeroth;    // sum_b W dp^2, computed independently in Python from the physics.md formulas
    Real second;    // -sum_b fac x^2 dp^2 (lattice gradient moment), same origin
    Real zeroth_tol;  // |sum - 1| bound that states how good the quadrature is
  };
  // The lattice sum is not 1 to 1e-3 at these h/dp: the quadrature error is 5.1e-3 (Wendland,
  // 1.5) and 1.8e-2 (Wendland, 1.2), 3.4e-3 and 2.4e-4 for the cubic spline. We assert the
  // exact value (regression to 1e-12, catches any change of constant or shape) and the bound.
  const bool wendland = std::is_same_v<K, WendlandC2>;
  const Row rows[] = {
      wendland ? Row{1.5, 1.0051423407773563, 0.997399268443895, 6e-3}
               : Row{1.5, 1.0034403964801626, 1.006724514752872, 4e-3},
      wendland ? Row{1.2, 1.0179517432723386, 0.963849799009984, 2e-2}
               : Row{1.2, 0.999757306732231, 0.9907930613688712, 3e-4},
      wendland ? Row{2.0, 1.0012057963402385, 0.9991992788388481, 1.5e-3}
               : Row{2.0, 0.9999576128739696, 0.999100206588479, 1e-4},
  };
  for (const Row& row : rows) {
    const K k(row.h_over_dp * dp);
    const LatticeSums s = lattice_sums(k, dp);
    CAPTURE(row.h_over_dp);
    CHECK(std::abs(s.zeroth - 1) <= row.zeroth_tol);
    // Independent double-precision evaluation of the same sum: agreement to rounding.
    CHECK(std::abs(s.zeroth - row.zeroth) <= 1e-12);
    CHECK(std::abs(s.second_xx - row.second) <= 1e-12);
    // The laminar term's kappa (viscosity.hpp) is the same moment: -(1/2) sum fac r^2 dp^2.
    CHECK(std::abs(sphflume::viscosity::lattice_second_moment(k, dp) - row.second) <= 1e-12);
    // First moment vanishes by the lattice's point symmetry; each term is <= 2h W(0) dp^2 ~ 1e-2
    // times h, and the cancellation leaves rounding only (~1e-17 m), so 1e-12 * h is generous.
    CHECK(std::abs(s.first_x) <= 1e-12 * k.h);
    CHECK(std::abs(s.first_y) <= 1e-12 * k.h);
  }
}

TEST_CASE_TEMPLATE("kernels: fac(r) equals the finite-difference dW/dr divided by r", K,
                   WendlandC2, CubicSpline) {
  for (Real h : {0.015, 1.0}) {
    const K k(h);
    const Real scale = std::abs(k.fac(0));  // largest |fac| (at r = 0 for both kernels)
    Real worst = 0;
    for (int i = 1; i < 200; ++i) {
      const Real r = 2 * h * i / 200.0;  // q in (0, 2), never exactly at the support end
      const Real e = 1e-5 * h;
      const Real dwdr = (k.w(r + e) - k.w(r - e)) / (2 * e);
      worst = std::max(worst, std::abs(dwdr / r - k.fac(r)));
    }
    CAPTURE(h);
    // Central difference: truncation e^2 W'''/6 ~ 1e-10 relative, round-off 1e-16/1e-5 ~ 1e-11
    // relative (W'' jumps at q = 1 for the cubic spline only in W''', still O(e^2)); 1e-7 of
    // max |fac| is safe, while a wrong power or factor in fac is off by O(1).
    CHECK(worst <= 1e-7 * scale);
  }
}
