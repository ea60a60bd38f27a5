// Density diffusion added to the continuity equation (physics.md §4.1).
//
// Molteni & Colagrossi (2009), sign correct for r_ab = r_a - r_b:
//   D_a = 2 delta h c0 sum_b (rho_a - rho_b) [r_ab . grad_a W_ab / (r^2 + eta^2)] V_b
// (The paper's eq. 11 writes (rho_b - rho_a) with r_ab, which is anti-diffusive.)
//
// Fourtakas et al. (2019), hydrostatic part removed, fluid neighbours only:
//   D_a = 2 delta h c0 sum_b [(rho_a - rho_b) + rho^H_ba] [r_ab . grad_a W_ab/(r^2 + eta^2)] V_b
//   rho^H_ba = rho0 [ (1 + x)^(1/gamma) - 1 ],  x = rho0 |g_y| (y_a - y_b) / B  (~ rho^H_b - rho^H_a)
// so a hydrostatic column at rest gives D_a = 0. Units: kg/m^3/s.
//
// (1 + x)^a - 1 is summed as its binomial series sum_k C(a, k) x^k (Horner, a fixed 16 terms so
// that the pair loop keeps no inner loop and vectorises; the coefficients past the ones needed
// are 0). The terms kept bring the truncation below round-off for the largest |x| of a pair,
// rho0 |g_y| 2h / B (about 0.02 in the flumes: 9 terms). The per-pair pow it replaces made the
// flume's effect set 51 % slower than with Molteni (bench_step, 1e5 particles). Where 16 terms
// would not do (|x| > 0.09, a very small c0) the exact pow is kept.
#pragma once

#include <sphflume/core/config.hpp>
#include <sphflume/physics/pair.hpp>

#include <cmath>

namespace sphflume::density_diffusion {

struct None {
  static constexpr const char* name = "none";
  static constexpr DiffusionKind kind = DiffusionKind::none;
  static constexpr bool active = false;
  None() = default;
  explicit None(const Config&) {}
  int form() const { return 0; }
  template <int Form = 0>
  SPHFLUME_INLINE Real term(const physics::Pair&) const { return 0; }
  template <int Form = 0>
  SPHFLUME_INLINE void both(const physics::Pair&, Real& da, Real& db) const { da = db = 0; }
};

struct Molteni2009 {
  static constexpr const char* name = "molteni";
  static constexpr DiffusionKind kind = DiffusionKind::molteni;
  static constexpr bool active = true;
  Real coef = 0;  // 2 delta h c0
  Molteni2009() = default;
  explicit Molteni2009(const Config& c) : coef(2 * c.delta * c.h * c.c0) {}
  int form() const { return 0; }
  template <int Form = 0>
  SPHFLUME_INLINE Real term(const physics::Pair& q) const {
    return coef * (q.rho_a - q.rho_b) * q.rdotgrad * q.inv_r2eta * q.vol_b;
  }
  // The pair's terms for both particles per unit volume of the other one (the symmetric pair
  // loop): D_a = da V_b, D_b = db V_a (r_ba . grad_b W = r_ab . grad_a W).
  template <int Form = 0>
  SPHFLUME_INLINE void both(const physics::Pair& q, Real& da, Real& db) const {
    da = coef * (q.rho_a - q.rho_b) * q.rdotgrad * q.inv_r2eta;
    db = -da;
  }
};

struct Fourtakas2019 {
  static constexpr const char* name = "fourtakas";
  static constexpr DiffusionKind kind = DiffusionKind::fourtakas;
  static constexpr bool active = true;
  static constexpr int kMaxTerms = 16;
  Real coef = 0;  // 2 delta h c0
  Real rho0 = 1000;
  Real g_over_b = 0;  // rho0 |g_y| / B  [1/m]
  Real inv_gamma = 1.0 / 7;
  int terms = 0;                // series length; 0: use pow
  Real series[kMaxTerms] = {};  // C(1/gamma, k), k = 1..terms, then 0

  Fourtakas2019() = default;
  explicit Fourtakas2019(const Config& c)
      : coef(2 * c.delta * c.h * c.c0), rho0(c.rho0),
        g_over_b(c.rho0 * std::abs(c.gravity[1]) / c.tait_b()), inv_gamma(1 / c.gamma) {
    // |x| of a pair within the support (the list's skin pairs have fac = 0 and do not count).
    const Real x = g_over_b * 2 * c.h * Real(1.05);
    if (!(x < 0.5)) return;
    Real ck = 1, xk = 1;
    for (int k = 1; k <= kMaxTerms; ++k) {
      ck *= (inv_gamma - (k - 1)) / k;  // C(a, k)
      series[k - 1] = ck;
      xk *= x;
      // Remainder after k terms <= |C(a, k+1)| x^(k+1) / (1 - x) with |C(a, k+1)| <= |C(a, k)|.
      if (std::abs(ck) * xk * x / (1 - x) <= Real(1e-17) * inv_gamma * x) {
        terms = k;
        for (int j = k; j < kMaxTerms; ++j) series[j] = 0;
        return;
      }
    }
    for (Real& ck_ : series) ck_ = 0;  // not enough terms: exact pow
  }

  // The pair loop is instantiated for each form and chooses outside the loop (so that the
  // loop itself has no branch): the series of 10 terms where they suffice (the flumes: about
  // 9), of 16 where those do, pow beyond. The short form starts the Horner chains at the
  // 10th term instead of the 16th: the terms it leaves out are exact zeros (series[k] = 0
  // past `terms`), and each of their steps (0 + y 0) gave an exact zero, so both forms give
  // the same bits (tested); 6 multiply-adds a pair fewer.
  enum : int { kShort = 0, kLong = 1, kPow = 2 };
  static constexpr int kShortTerms = 10;
  int form() const { return terms == 0 ? kPow : (terms <= kShortTerms ? kShort : kLong); }

  // rho^H_ba / rho0 = (1 + x)^(1/gamma) - 1.
  // H(x) and H(-x) from the odd and even parts of the series, N terms each in x^2 (N = 5 or 8):
  //   H(+-x) = +-x sum_j C(a, 2j+1) x^2j + x^2 sum_j C(a, 2j+2) x^2j,
  // two Horner chains half as long as the whole series', and both signs from them.
  template <int Form>
  SPHFLUME_INLINE void hydrostatic_pm(Real x, Real& hp, Real& hm) const {
    if constexpr (Form == kPow) {
      hp = std::pow(1 + x, inv_gamma) - 1;
      hm = std::pow(1 - x, inv_gamma) - 1;
    } else {
      static_assert(kMaxTerms % 2 == 0 && kShortTerms % 2 == 0,
                    "odd and even parts of equal length");
      constexpr int kLen = (Form == kShort ? kShortTerms : kMaxTerms) / 2;
      const Real y = x * x;
      Real od = series[2 * kLen - 2], ev = series[2 * kLen - 1];
      for (int j = kLen - 2; j >= 0; --j) {
        od = series[2 * j] + y * od;       // C(a, 2j+1)
        ev = series[2 * j + 1] + y * ev;   // C(a, 2j+2)
      }
      const Real xo = x * od, ye = y * ev;
      hp = ye + xo;
      hm = ye - xo;
    }
  }

  template <int Form>
  SPHFLUME_INLINE Real hydrostatic(Real x) const {
    if constexpr (Form == kPow) {
      return std::pow(1 + x, inv_gamma) - 1;
    } else {
      Real hp, hm;
      hydrostatic_pm<Form>(x, hp, hm);
      return hp;
    }
  }

  template <int Form = 0>
  SPHFLUME_INLINE Real term(const physics::Pair& q) const {
    const Real rho_h_ba = rho0 * hydrostatic<Form>(g_over_b * q.ry);
    return q.fluid_b * coef * ((q.rho_a - q.rho_b) + rho_h_ba) * q.rdotgrad * q.inv_r2eta * q.vol_b;
  }
  // As Molteni2009::both, for a fluid pair; the hydrostatic part of b's term is taken at
  // y_b - y_a (the series is not odd: H(-x) from the same two parts).
  template <int Form = 0>
  SPHFLUME_INLINE void both(const physics::Pair& q, Real& da, Real& db) const {
    const Real x = g_over_b * q.ry;
    const Real c = coef * q.rdotgrad * q.inv_r2eta;
    Real hp, hm;
    hydrostatic_pm<Form>(x, hp, hm);
    da = c * ((q.rho_a - q.rho_b) + rho0 * hp);
    db = c * ((q.rho_b - q.rho_a) + rho0 * hm);
  }
};

}  // namespace sphflume::density_diffusion
