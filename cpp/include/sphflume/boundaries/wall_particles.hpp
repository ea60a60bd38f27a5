// Wall (bed) particles: pressure by Adami, Hu & Adams (2012) extrapolation, the velocity the
// shear terms see (physics.md §6.1-6.2), and the time averaging of the bed's DBC density.
//
// Adami wall pressure, Shepard-weighted over fluid neighbours f of wall particle w:
//   p_w = [ sum_f p_f W_wf + (g - a_w) . sum_f rho_f r_wf W_wf ] / sum_f W_wf,  r_wf = r_w - r_f
// with fixed walls (a_w = 0); rho_w from the inverse Tait equation.
// Adami no-slip: u_w = 2 u_g - u~_w, u~_w = sum_f u_f W_wf / sum_f W_wf, where u_g is the
// wall's prescribed (ghost) velocity; a wall with no fluid neighbour gets u_w = u_g.
// With DBC (Crespo et al. 2007) walls carry the continuity equation instead (pair_loop.hpp).
#pragma once

#include <sphflume/core/particles.hpp>
#include <sphflume/neighbours/neighbour_list.hpp>
#include <sphflume/physics/equation_of_state.hpp>
#include <sphflume/physics/pair.hpp>

#include <algorithm>
#include <cmath>

namespace sphflume::boundaries {

template <class K>
Index adami_walls(const K& kernel, const physics::Tait& eos, Real gx, Real gy, bool pressure,
                  bool no_slip, const ParticleView& v, physics::Prepared& pr,
                  const NeighbourList& nl, [[maybe_unused]] bool parallel) {
  const Real r2max = kernel.support * kernel.support;
  const Real* offsets = nl.image_offsets();
  Index pairs = 0;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(dynamic, 64) reduction(+ : pairs) if (parallel)
#endif
  for (Index w = 0; w < v.n; ++w) {
    if (v.kind[w] == static_cast<std::int64_t>(Kind::fluid)) continue;
    const Real xw = v.pos[2 * w], yw = v.pos[2 * w + 1];
    const NeighbourList::Entry* row = nl.row(w);
    const Index count = nl.count(w);  // fluid neighbours only
    Real sum_w = 0, sum_pw = 0, sum_rx = 0, sum_ry = 0, sum_ux = 0, sum_uy = 0;
    Index np = 0;
    for (Index j = 0; j < count; ++j) {
      const NeighbourList::Entry e = row[j];
      const Index f = NeighbourList::index(e);
      const Real rx = (xw - v.pos[2 * f]) + offsets[NeighbourList::image(e)];
      const Real ry = yw - v.pos[2 * f + 1];
      const Real r2 = rx * rx + ry * ry;
      if (r2 >= r2max) continue;
      const Real wwf = kernel.w(std::sqrt(r2));
      sum_w += wwf;
      sum_pw += v.p[f] * wwf;
      sum_rx += v.rho[f] * wwf * rx;
      sum_ry += v.rho[f] * wwf * ry;
      sum_ux += wwf * v.vel[2 * f];
      sum_uy += wwf * v.vel[2 * f + 1];
      ++np;
    }
    pairs += np;
    if (pressure) {
      const Real p_w = sum_w > 0 ? (sum_pw + gx * sum_rx + gy * sum_ry) / sum_w : 0;
      v.p[w] = p_w;
      v.rho[w] = eos.density(p_w);
      using C = physics::Prepared::Col;
      Real* r = pr.row(w);
      r[C::rho] = v.rho[w];
      r[C::inv_rho] = 1 / v.rho[w];
      r[C::vol] = v.mass[w] * r[C::inv_rho];
      r[C::p] = p_w;
      r[C::p_rho2] = p_w * r[C::inv_rho] * r[C::inv_rho];
    }
    if (no_slip) {
      const Real sum[2] = {sum_ux, sum_uy};
      for (int k = 0; k < 2; ++k) {
        const Real u_tilde = sum_w > 0 ? sum[k] / sum_w : v.wall_vel[2 * w + k];
        v.shear_vel[2 * w + k] = 2 * v.wall_vel[2 * w + k] - u_tilde;
        pr.row(w)[physics::Prepared::ushx + static_cast<std::size_t>(k)] = v.shear_vel[2 * w + k];
      }
    }
  }
  return pairs;
}

// Time averaging of the bed particles' DBC density (paper §3.3: near-bed turbulence makes it
// noisy): rho_mean <- rho_mean + (dt/T)(rho - rho_mean), then the wall carries the mean.
inline void average_wall_density(const ParticleView& v, Real* mean, Real dt, Real time_scale) {
  const Real w = std::min(Real(1), dt / time_scale);
  for (Index i = 0; i < v.n; ++i) {
    if (v.kind[i] == static_cast<std::int64_t>(Kind::fluid)) continue;
    mean[i] += w * (v.rho[i] - mean[i]);
    v.rho[i] = mean[i];
  }
}

}  // namespace sphflume::boundaries
