// Shear terms of the momentum equation (physics.md §4.2, §5.1).
//
// Laminar (Lo & Shao 2002; Morris et al. 1997), equal to nu0 lap(u):
//   sum_b m_b [4 nu0 (r_ab . grad_a W_ab) / ((rho_a + rho_b)(r^2 + eta^2))] u_ab
// Artificial (Monaghan 1992), only for approaching pairs (u_ab . r_ab < 0):
//   -sum_b m_b Pi_ab grad_a W_ab,  Pi_ab = -alpha c0 mu_ab / rho_bar,  mu_ab = h u_ab.r_ab/(r^2+eta^2)
// SPS stress (Dalrymple & Rogers 2006), tau stored as tau/rho^2, b part only for fluid b
// (walls carry tau = 0):
//   sum_b m_b (tau_a/rho_a^2 + tau_b/rho_b^2) . grad_a W_ab
// A wall neighbour enters with its shear velocity (the rough bed's ghost velocity u_g).
// Each term adds its acceleration to (ax, ay); none branches, so the pair loop vectorises.
#pragma once

#include <sphflume/core/config.hpp>
#include <sphflume/physics/pair.hpp>

#include <algorithm>

namespace sphflume::viscosity {

// The pair-viscosity policy implied by (viscosity, turbulence): the SPS stress is added to the
// laminar term, so a turbulence model needs viscosity = laminar.
enum class Policy { none, laminar, artificial, laminar_sps };

struct None {
  static constexpr const char* name = "none";
  static constexpr Policy kind = Policy::none;
  static constexpr bool active = false;
  static constexpr bool laminar = false, artificial = false, sps = false;
  None() = default;
  explicit None(const Config&) {}
  void add(const physics::Pair&, Real&, Real&) const {}
};

struct Laminar {
  static constexpr const char* name = "laminar";
  static constexpr Policy kind = Policy::laminar;
  static constexpr bool active = true;
  static constexpr bool laminar = true, artificial = false, sps = false;
  Real four_nu0 = 0;
  Laminar() = default;
  explicit Laminar(const Config& c) : four_nu0(4 * c.nu0) {}
  void add(const physics::Pair& q, Real& ax, Real& ay) const {
    const Real s = q.m_b * four_nu0 * q.rdotgrad * q.inv_rho_sum * q.inv_r2eta;
    ax += s * q.usx;
    ay += s * q.usy;
  }
};

struct Artificial {
  static constexpr const char* name = "artificial";
  static constexpr Policy kind = Policy::artificial;
  static constexpr bool active = true;
  static constexpr bool laminar = false, artificial = true, sps = false;
  Real alpha_c0_h = 0;  // alpha c0 h
  Artificial() = default;
  explicit Artificial(const Config& c) : alpha_c0_h(c.alpha * c.c0 * c.h) {}
  void add(const physics::Pair& q, Real& ax, Real& ay) const {
    // -m_b Pi_ab grad, Pi_ab = -alpha c0 h vr / ((r^2 + eta^2) (rho_a + rho_b)/2), vr < 0 only
    const Real vr = std::min(Real(0), q.usx * q.rx + q.usy * q.ry);
    const Real s = 2 * q.m_b * alpha_c0_h * vr * q.inv_r2eta * q.inv_rho_sum;
    ax += s * q.gx;
    ay += s * q.gy;
  }
};

struct LaminarSps {
  static constexpr const char* name = "laminar_sps";
  static constexpr Policy kind = Policy::laminar_sps;
  static constexpr bool active = true;
  static constexpr bool laminar = true, artificial = false, sps = true;
  Laminar lam;
  LaminarSps() = default;
  explicit LaminarSps(const Config& c) : lam(c) {}
  void add(const physics::Pair& q, Real& ax, Real& ay) const {
    lam.add(q, ax, ay);
    const Real txx = q.txx_a + q.txx_b, txy = q.txy_a + q.txy_b, tyy = q.tyy_a + q.tyy_b;
    ax += q.m_b * (txx * q.gx + txy * q.gy);
    ay += q.m_b * (txy * q.gx + tyy * q.gy);
  }
};

inline const char* to_string(Policy p) {
  switch (p) {
    case Policy::none: return None::name;
    case Policy::laminar: return Laminar::name;
    case Policy::artificial: return Artificial::name;
    case Policy::laminar_sps: return LaminarSps::name;
  }
  return "?";
}

}  // namespace sphflume::viscosity
