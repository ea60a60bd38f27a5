// What a pair term sees of one interacting pair (a = target, b = neighbour; physics.md §1).
//
// Everything a term would divide by is prepared once: per particle (1/rho, V = m/rho,
// Prepared below) and once per pair (1/(r^2 + eta^2) and 1/(rho_a + rho_b), from a single
// division). The terms themselves only multiply, so the pair loop pays one division and one
// square root per pair (measured before: 6 divisions and a square root, with an errno branch,
// 22 % of all samples of the DualSPHysics-comparable case).
#pragma once

#include <sphflume/core/real.hpp>

#include <vector>

namespace sphflume::physics {

struct Pair {
  Real rx, ry;            // r_ab = r_a - r_b (minimum image)
  Real r2;                // |r_ab|^2
  Real gx, gy;            // grad_a W_ab = fac_ab r_ab
  Real rdotgrad;          // r_ab . grad_a W_ab  (<= 0)
  Real inv_r2eta;         // 1 / (r^2 + eta^2)
  Real inv_rho_sum;       // 1 / (rho_a + rho_b)
  Real m_b, vol_b;        // mass and volume m_b / rho_b
  Real rho_a, rho_b, inv_rho_a, p_a, p_b;
  Real p_rho2_a, p_rho2_b;  // p / rho^2
  Real uabx, uaby;          // true relative velocity u_a - u_b (continuity)
  Real usx, usy;            // relative velocity seen by the shear terms (wall b: its ghost velocity)
  Real fluid_b;             // 1 for a fluid neighbour, 0 for a wall (multiplies, so no branch)
  Real txx_a, txy_a, tyy_a;  // tau/rho^2 at a
  Real txx_b, txy_b, tyy_b;  // tau/rho^2 at b (0 for walls)
};

// Per-particle quantities every pair pass reads, refreshed after each change of density or
// pressure (equation of state, Adami walls). Vectors of n (n x 2 for ush).
struct Prepared {
  std::vector<Real> inv_rho;   // 1/rho
  std::vector<Real> vol;       // m/rho
  std::vector<Real> p_rho2;    // p/rho^2
  std::vector<Real> ush;       // velocity shown to the shear terms: fluid u, wall its ghost velocity
  std::vector<Real> fluid;     // 1.0 fluid, 0.0 wall
  void resize(std::size_t n) {
    inv_rho.resize(n);
    vol.resize(n);
    p_rho2.resize(n);
    ush.resize(2 * n);
    fluid.resize(n);
  }
};

}  // namespace sphflume::physics
