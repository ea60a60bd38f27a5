// What a pair term sees of one interacting pair (a = target, b = neighbour; physics.md §1).
#pragma once

#include <sphflume/core/real.hpp>

namespace sphflume::physics {

struct Pair {
  Vec2 r_ab;        // r_a - r_b (minimum image)
  Real r2;          // |r_ab|^2
  Vec2 grad_w_ab;   // grad_a W_ab = fac_ab r_ab
  Real rdotgrad;    // r_ab . grad_a W_ab  (<= 0)
  Real m_b, rho_a, rho_b, p_a, p_b;
  Vec2 u_ab;        // true relative velocity (continuity)
  Vec2 u_ab_shear;  // relative velocity seen by shear terms (wall b: its ghost velocity)
  bool b_is_fluid;
  const Real* sps_a;  // tau/rho^2 at a (xx, xy, yy) or null
  const Real* sps_b;
};

}  // namespace sphflume::physics
