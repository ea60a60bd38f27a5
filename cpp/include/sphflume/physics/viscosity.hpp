// Shear terms of the momentum equation (physics.md §4.2, §5.1).
//
// Laminar (Lo & Shao 2002; Morris et al. 1997), equal to nu0 lap(u):
//   sum_b m_b [4 nu0 (r_ab . grad_a W_ab) / ((rho_a + rho_b)(r^2 + eta^2))] u_ab
// Artificial (Monaghan 1992), only for approaching pairs (u_ab . r_ab < 0):
//   -sum_b m_b Pi_ab grad_a W_ab,  Pi_ab = -alpha c0 mu_ab / rho_bar,  mu_ab = h u_ab.r_ab/(r^2+eta^2)
// SPS stress (Dalrymple & Rogers 2006), tau stored as tau/rho^2, b part only for fluid b:
//   sum_b m_b (tau_a/rho_a^2 + tau_b/rho_b^2) . grad_a W_ab
// A wall neighbour enters with its shear velocity (the rough bed's ghost velocity u_g).
#pragma once

#include <sphflume/physics/pair.hpp>

namespace sphflume::viscosity {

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
  Real four_nu0 = 0;
  Real eta2 = 0;
  Vec2 acc(const physics::Pair& q) const {
    return q.m_b * four_nu0 * q.rdotgrad / ((q.rho_a + q.rho_b) * (q.r2 + eta2)) * q.u_ab_shear;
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
