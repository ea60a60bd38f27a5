// Wall (bed) particles: pressure by Adami, Hu & Adams (2012) extrapolation, and the velocity
// the shear terms see (physics.md §6.1-6.2).
//
// Adami wall pressure, Shepard-weighted over fluid neighbours f of wall particle w:
//   p_w = [ sum_f p_f W_wf + (g - a_w) . sum_f rho_f r_wf W_wf ] / sum_f W_wf,  r_wf = r_w - r_f
// with fixed walls (a_w = 0); rho_w from the inverse Tait equation.
// Adami no-slip: u_w = 2 u_g - u~_w, u~_w = sum_f u_f W_wf / sum_f W_wf, where u_g is the
// wall's prescribed (ghost) velocity; a wall with no fluid neighbour gets u_w = u_g.
// With DBC (Crespo et al. 2007) walls carry the continuity equation instead (pair_loop.hpp).
#pragma once

#include <sphflume/core/particles.hpp>
#include <sphflume/neighbours/cell_grid.hpp>
#include <sphflume/physics/equation_of_state.hpp>

namespace sphflume::boundaries {

template <class K>
Index adami_walls(const K& kernel, const physics::Tait& eos, const Vec2& g, bool pressure,
                  bool no_slip, const ParticleView& v, const CellGrid& grid,
                  [[maybe_unused]] bool parallel) {
  Index pairs = 0;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) reduction(+ : pairs) if (parallel)
#endif
  for (Index w = 0; w < v.n; ++w) {
    if (v.kind[w] == static_cast<std::int64_t>(Kind::fluid)) continue;
    Real sum_w = 0, sum_pw = 0;
    Vec2 sum_rho_r = Vec2::Zero(), sum_u = Vec2::Zero();
    Index np = 0;
    grid.for_each_neighbour(v.pos, w, kernel.support, [&](Index f, const Vec2& r_wf, Real r2) {
      if (v.kind[f] != static_cast<std::int64_t>(Kind::fluid)) return;
      const Real wwf = kernel.w(std::sqrt(r2));
      sum_w += wwf;
      sum_pw += v.p[f] * wwf;
      sum_rho_r += v.rho[f] * wwf * r_wf;
      sum_u += wwf * Vec2(v.vel[2 * f], v.vel[2 * f + 1]);
      ++np;
    });
    pairs += np;
    if (pressure) {
      const Real p_w = sum_w > 0 ? (sum_pw + g.dot(sum_rho_r)) / sum_w : 0;
      v.p[w] = p_w;
      v.rho[w] = eos.density(p_w);
    }
    if (no_slip) {
      for (int k = 0; k < 2; ++k) {
        const Real u_tilde = sum_w > 0 ? sum_u[k] / sum_w : v.wall_vel[2 * w + k];
        v.shear_vel[2 * w + k] = 2 * v.wall_vel[2 * w + k] - u_tilde;
      }
    }
  }
  return pairs;
}

}  // namespace sphflume::boundaries
