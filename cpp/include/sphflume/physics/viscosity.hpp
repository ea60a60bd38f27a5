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
// A coincident pair (r = 0) contributes nothing, as r_ab . grad_a W_ab = 0 makes it in the
// usual form.
// Artificial (Monaghan 1992), only for approaching pairs (u_ab . r_ab < 0):
//   -sum_b m_b Pi_ab grad_a W_ab,  Pi_ab = -alpha c0 mu_ab / rho_bar,  mu_ab = h u_ab.r_ab/(r^2+eta^2)
// SPS stress (Dalrymple & Rogers 2006), tau stored as tau/rho^2, b part only for fluid b
// (walls carry tau = 0):
//   sum_b m_b (tau_a/rho_a^2 + tau_b/rho_b^2) . grad_a W_ab
// A wall neighbour enters with its shear velocity (the rough bed's ghost velocity u_g), and with
// mass 0 (q.ms_b) when the wall function carries the bed shear instead.
// Each term adds its acceleration to (ax, ay); none branches, so the pair loop vectorises.
#pragma once

#include <sphflume/core/config.hpp>
#include <sphflume/physics/pair.hpp>

#include <sphflume/kernels/cubic_spline.hpp>
#include <sphflume/kernels/wendland_c2.hpp>

#include <algorithm>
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

// The same for the kernel a config names.
inline Real lattice_second_moment(const Config& c) {
  return c.kernel == KernelKind::wendland_c2
             ? lattice_second_moment(kernels::WendlandC2(c), c.dp)
             : lattice_second_moment(kernels::CubicSpline(c), c.dp);
}

// The pair-viscosity policy implied by (viscosity, turbulence): the SPS stress is added to the
// laminar term, so a turbulence model needs viscosity = laminar.
enum class Policy { none, laminar, artificial, laminar_sps, laminar_eddy };

struct None {
  static constexpr const char* name = "none";
  static constexpr Policy kind = Policy::none;
  static constexpr bool active = false;
  static constexpr bool laminar = false, artificial = false, sps = false;
  None() = default;
  explicit None(const Config&) {}
  SPHFLUME_INLINE void add(const physics::Pair&, Real&, Real&) const {}
};

struct Laminar {
  static constexpr const char* name = "laminar";
  static constexpr Policy kind = Policy::laminar;
  static constexpr bool active = true;
  static constexpr bool laminar = true, artificial = false, sps = false;
  Real coef = 0;  // 4 nu0 / kappa
  Laminar() = default;
  explicit Laminar(const Config& c) : coef(4 * c.nu0 / lattice_second_moment(c)) {}
  SPHFLUME_INLINE void add(const physics::Pair& q, Real& ax, Real& ay) const {
    const Real fac = q.r2 > 0 ? q.fac : Real(0);  // W'(r)/r; 0 for coincident pairs
    const Real s = q.ms_b * coef * fac * q.inv_rho_sum;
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
  SPHFLUME_INLINE void add(const physics::Pair& q, Real& ax, Real& ay) const {
    // -m_b Pi_ab grad, Pi_ab = -alpha c0 h vr / ((r^2 + eta^2) (rho_a + rho_b)/2), vr < 0 only
    const Real vr = std::min(Real(0), q.usx * q.rx + q.usy * q.ry);
    const Real s = 2 * q.ms_b * alpha_c0_h * vr * q.inv_r2eta * q.inv_rho_sum;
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
  SPHFLUME_INLINE void add(const physics::Pair& q, Real& ax, Real& ay) const {
    lam.add(q, ax, ay);
    const Real txx = q.txx_a + q.txx_b, txy = q.txy_a + q.txy_b, tyy = q.tyy_a + q.tyy_b;
    ax += q.ms_b * (txx * q.gx + txy * q.gy);
    ay += q.ms_b * (txy * q.gx + tyy * q.gy);
  }
};

// The SPS model's momentum term in the laminar term's compact form (turbulence.sps_form =
// "eddy_laplacian"): the eddy viscosity nu_t (of the previous evaluation with the lagged
// stress, as tau is in LaminarSps) enters the Morris operator beside nu0,
//   sum_b m_b [4 (nu_t,ab / kappa) (r_ab . grad_a W_ab) / ((rho_a + rho_b) r^2)] u_ab,
//   nu_t,ab = (nu_t,a + nu_t,b) / 2 (nu_t = 0 for walls, as tau = 0 for walls in LaminarSps),
// which is div(nu_t grad u) with the flux between two particles carried by their velocity
// difference, as a finite-volume face flux with the mean of the two viscosities. For the mean
// shear flow of the flume it equals the stress form's div(nu_t (grad u + grad u^T)) (the second
// part is du_j/dx_i d(nu_t)/dx_j = 0 when u = u(y), and div u = 0 otherwise); the isotropic
// part -(2/3) C_I dl^2 |S|^2 is left out (a pressure: about 1e-4 of p/rho at the bed of
// H50s2ks10 at dp = 4 mm). The Prepared columns carry nu_t in txy (txx, tyy = 0).
// Why: the stress form forms the velocity gradient with the SPH first derivative and then
// takes its divergence with it again, a stencil two rows wide that is blind to a row-to-row
// zigzag (the gradient of u_k = (-1)^k at row k is sum over rows k +- 1 of opposite terms:
// zero). Only nu0 damps that mode. Measured on H50s2ks10(4), periodic, 8 s (README, Wall
// function): the first particle row ran at 2.26 times the log law and the second at 0.85
// with the stress form, 1.38 and 1.06 with this one; main / near-surface MRE 2.84 / 1.80 %
// against 1.00 / 0.69 % with the wall function's bed.
struct LaminarEddy {
  static constexpr const char* name = "laminar_eddy";
  static constexpr Policy kind = Policy::laminar_eddy;
  static constexpr bool active = true;
  static constexpr bool laminar = true, artificial = false, sps = true;
  Laminar lam;
  Real coef_per_nu = 0;  // 4 / kappa, halved for the mean nu_t,ab = (nu_t,a + nu_t,b) / 2
  LaminarEddy() = default;
  explicit LaminarEddy(const Config& c)
      : lam(c), coef_per_nu(2 / lattice_second_moment(c)) {}
  SPHFLUME_INLINE void add(const physics::Pair& q, Real& ax, Real& ay) const {
    const Real fac = q.r2 > 0 ? q.fac : Real(0);
    // laminar and eddy parts together: (4 nu0 + 2 (nu_t,a + nu_t,b)) / kappa
    const Real s = q.ms_b * (lam.coef + coef_per_nu * (q.txy_a + q.txy_b)) * fac * q.inv_rho_sum;
    ax += s * q.usx;
    ay += s * q.usy;
  }
};

inline const char* to_string(Policy p) {
  switch (p) {
    case Policy::none: return None::name;
    case Policy::laminar: return Laminar::name;
    case Policy::artificial: return Artificial::name;
    case Policy::laminar_sps: return LaminarSps::name;
    case Policy::laminar_eddy: return LaminarEddy::name;
  }
  return "?";
}

}  // namespace sphflume::viscosity
