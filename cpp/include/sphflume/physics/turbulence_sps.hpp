// Sub-particle-scale (SPS) turbulence stress (physics.md §5; Gotoh et al. 2001; Dalrymple &
// Rogers 2006).
//
//   tau_ij/rho = nu_t (2 S_ij - 2/3 S_kk delta_ij) - 2/3 C_I dl^2 |S|^2 delta_ij
//   S_ij = (du_i/dx_j + du_j/dx_i)/2,  |S| = sqrt(2 S_ij S_ij)
//   du_i/dx_j|_a = sum_b V_b (u_b,i - u_a,i) dW_ab/dx_a,j
//
// Eddy viscosity, chosen by the case:
//   smagorinsky:    nu_t = (C_s dl)^2 |S|
//   mixing_length:  nu_t = l_m^2 |S|, l_m/H = kappa xi sqrt(1 - xi) / (1 + pi Pi xi sin(pi xi))
//                   (Nezu & Nakagawa 1993; paper eqs. 7-9), xi = y/H clipped to [0, 1], with y
//                   measured from the log-law origin (reference bed) y_ref = bed_y - Delta y.
//   gotoh:          nu_t = [min(C_s dl, kappa y)]^2 |S| (near-wall damped Smagorinsky).
// The stress is stored as tau/rho^2, which the momentum sum uses directly. Units: m^2/s.
#pragma once

#include <sphflume/core/config.hpp>

#include <algorithm>
#include <cmath>

namespace sphflume::turbulence {

struct EddyViscosity {
  TurbulenceKind kind = TurbulenceKind::none;
  Real cs_dl = 0;   // C_s dl
  Real kappa = 0.41;
  Real depth = 0;   // H
  Real coles_pi = 0;
  Real y_ref = 0;   // log-law origin

  EddyViscosity() = default;
  explicit EddyViscosity(const Config& c)
      : kind(c.turbulence), cs_dl(c.cs * c.sps_filter()), kappa(c.kappa), depth(c.depth),
        coles_pi(c.coles_pi), y_ref(c.bed_y - c.log_offset) {}

  Real mixing_length(Real y) const {
    const Real xi = std::clamp((y - y_ref) / depth, Real(0), Real(1));
    return depth * kappa * xi * std::sqrt(1 - xi) / (1 + pi * coles_pi * xi * std::sin(pi * xi));
  }

  Real nu_t(Real s_abs, Real y) const {
    switch (kind) {
      case TurbulenceKind::smagorinsky: return cs_dl * cs_dl * s_abs;
      case TurbulenceKind::mixing_length: {
        const Real lm = mixing_length(y);
        return lm * lm * s_abs;
      }
      case TurbulenceKind::gotoh: {
        const Real l = std::min(cs_dl, kappa * std::max(y - y_ref, Real(0)));
        return l * l * s_abs;
      }
      case TurbulenceKind::none: break;
    }
    return 0;
  }
};

// tau/rho^2 (xx, xy, yy) from the velocity gradient (dudx, dudy, dvdx, dvdy).
inline void sps_stress(Real dudx, Real dudy, Real dvdx, Real dvdy, Real rho, Real nu_t,
                       Real ci_dl2, Real* out) {
  const Real sxx = dudx, syy = dvdy, two_sxy = dudy + dvdx;
  const Real s2 = 2 * (sxx * sxx + syy * syy) + two_sxy * two_sxy;  // |S|^2
  const Real skk = sxx + syy;
  const Real iso = -(Real(2) / 3) * ci_dl2 * s2;
  const Real inv_rho = 1 / rho;
  out[0] = (nu_t * (2 * sxx - (Real(2) / 3) * skk) + iso) * inv_rho;
  out[1] = (nu_t * two_sxy) * inv_rho;
  out[2] = (nu_t * (2 * syy - (Real(2) / 3) * skk) + iso) * inv_rho;
}

}  // namespace sphflume::turbulence
