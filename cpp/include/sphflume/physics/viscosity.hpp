// Shear terms of the momentum equation (physics.md §4.2, §5.1).
//
// Laminar (Lo & Shao 2002; Morris et al. 1997), equal to nu0 lap(u):
//   sum_b m_b [4 (nu0 / kappa) (r_ab . grad_a W_ab) / ((rho_a + rho_b) r^2)] u_ab
// Two departures from the usual form, both measured on plane Poiseuille flow (30 particles
// across, h = 1.5 dp, Adami no-slip; tests/test_scenes_physics.py):
// - no eta^2 guard: r_ab . grad_a W_ab / r^2 is the kernel's fac(r) = W'(r)/r, which is regular
//   at r = 0 for both kernels, so the guard only biased the operator. With eta^2 = 0.01 h^2 it
//   weakened the laminar term by 1.25 % on the lattice (2.2 % for the nearest neighbours) and
//   made the whole profile 1.3 % of u_max too fast at every resolution (1.9 / 1.3 / 1.2 % at
//   15 / 30 / 60 across);
// - kappa, the operator's discrete second moment on the initial square lattice (below): the
//   lattice sum of the Laplacian of a quadratic is kappa times the exact one (0.99740 for
//   Wendland C2 at h = 1.5 dp, 1.00672 for the cubic spline), a resolution-independent error
//   of nu that dividing by kappa removes. With both, the Poiseuille error is 0.83 / 0.23 /
//   0.063 % at 15 / 30 / 60 across (second order: the Adami extrapolation ignores the
//   profile's curvature: a row model of this operator given the analytic ghost velocities
//   reproduces the parabola to rounding).
// Artificial (Monaghan 1992), only for approaching pairs (u_ab . r_ab < 0):
//   -sum_b m_b Pi_ab grad_a W_ab,  Pi_ab = -alpha c0 mu_ab / rho_bar,  mu_ab = h u_ab.r_ab/(r^2+eta^2)
// SPS stress (Dalrymple & Rogers 2006), tau stored as tau/rho^2, b part only for fluid b:
//   sum_b m_b (tau_a/rho_a^2 + tau_b/rho_b^2) . grad_a W_ab
// A wall neighbour enters with its shear velocity (the rough bed's ghost velocity u_g).
#pragma once

#include <sphflume/physics/pair.hpp>

#include <cmath>

namespace sphflume::viscosity {

// kappa = -(1/2) sum_{b != a} dp^2 r_ab . grad_a W_ab over the square lattice of spacing dp
// (2D): the second moment the laminar term sees; its continuous value is 1.
template <class K>
Real lattice_second_moment(const K& kernel, Real dp) {
  const int n = static_cast<int>(std::ceil(kernel.support / dp));
  Real s = 0;
  for (int i = -n; i <= n; ++i)
    for (int j = -n; j <= n; ++j) {
      if (i == 0 && j == 0) continue;
      const Real r2 = Real(i * i + j * j) * dp * dp;
      s += r2 * kernel.fac(std::sqrt(r2));
    }
  return -Real(0.5) * dp * dp * s;
}

struct None {
  static constexpr const char* name = "none";
  static constexpr bool active = false;
  static constexpr bool laminar = false, artificial = false, sps = false;
  Vec2 acc(const physics::Pair&) const { return Vec2::Zero(); }
};

struct Laminar {
  static constexpr const char* name = "laminar";
  static constexpr bool active = true;
  static constexpr bool laminar = true, artificial = false, sps = false;
  Real coef = 0;  // 4 nu0 / kappa
  Vec2 acc(const physics::Pair& q) const {
    const Real fac = q.r2 > 0 ? q.rdotgrad / q.r2 : Real(0);  // W'(r)/r; 0 for coincident pairs
    return q.m_b * coef * fac / (q.rho_a + q.rho_b) * q.u_ab_shear;
  }
};

struct Artificial {
  static constexpr const char* name = "artificial";
  static constexpr bool active = true;
  static constexpr bool laminar = false, artificial = true, sps = false;
  Real alpha = 0, c0 = 0, h = 0, eta2 = 0;
  Vec2 acc(const physics::Pair& q) const {
    const Real vr = q.u_ab_shear.dot(q.r_ab);
    if (vr >= 0) return Vec2::Zero();
    const Real mu = h * vr / (q.r2 + eta2);
    const Real pi_ab = -alpha * c0 * mu / (0.5 * (q.rho_a + q.rho_b));
    return -q.m_b * pi_ab * q.grad_w_ab;
  }
};

struct LaminarSps {
  static constexpr const char* name = "laminar_sps";
  static constexpr bool active = true;
  static constexpr bool laminar = true, artificial = false, sps = true;
  Laminar lam;
  Vec2 acc(const physics::Pair& q) const {
    Vec2 a = lam.acc(q);
    Real txx = q.sps_a[0], txy = q.sps_a[1], tyy = q.sps_a[2];
    if (q.b_is_fluid) {
      txx += q.sps_b[0];
      txy += q.sps_b[1];
      tyy += q.sps_b[2];
    }
    a[0] += q.m_b * (txx * q.grad_w_ab[0] + txy * q.grad_w_ab[1]);
    a[1] += q.m_b * (txy * q.grad_w_ab[0] + tyy * q.grad_w_ab[1]);
    return a;
  }
};

}  // namespace sphflume::viscosity
