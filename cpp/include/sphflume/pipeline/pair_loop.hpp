// The one generic neighbour loop of the engine, and the strain-rate pass of the SPS model.
//
// Gather only: each particle a sums over its own neighbours b and writes only its own
// entries, with a static OpenMP schedule, so results are bitwise identical for any number of
// threads. Options are template policies; a disabled option is an empty type removed by
// `if constexpr` (design.md §3).
//
// Fluid a:  drho_a/dt = sum_b m_b u_ab . grad_a W_ab + D_a           (physics.md §4.1)
//           du_a/dt  = pressure + shear terms + g                     (physics.md §4.2)
// Wall a (DBC only): drho_a/dt = sum_{b fluid} m_b u_ab . grad_a W_ab, the wall's true
//           velocity in u_ab, so the bed never leaks mass.
#pragma once

#include <sphflume/core/particles.hpp>
#include <sphflume/neighbours/cell_grid.hpp>
#include <sphflume/physics/pair.hpp>
#include <sphflume/physics/turbulence_sps.hpp>

#include <algorithm>
#include <cmath>

namespace sphflume::pipeline {

struct RatesResult {
  Index fluid_pairs = 0;  // pair evaluations with a fluid target
  Index wall_pairs = 0;   // pair evaluations with a wall target (DBC continuity)
};

template <class K, class D, class V, class P>
struct PairTerms {
  K kernel;
  D diffusion;
  V viscosity;
  P pressure;
  Vec2 gravity = Vec2::Zero();
  Real eta2 = 0;                // singularity guard in the time-step estimate
  bool wall_continuity = true;  // DBC: walls carry the continuity equation
  bool parallel = true;         // run the loop on all OpenMP threads
};

// The neighbour part of a pair (the target's part, rho_a, p_a, sps_a, is set once per a).
// Shared by the rates loop and the stress-flux probe, so both see exactly the same pair.
template <class V, class K>
inline void fill_pair(physics::Pair& q, const K& kernel, const ParticleView& v, const Vec2& u_a,
                      Index b, const Vec2& r_ab, Real r2) {
  q.r_ab = r_ab;
  q.r2 = r2;
  q.grad_w_ab = kernel.fac(std::sqrt(r2)) * r_ab;
  q.rdotgrad = r_ab.dot(q.grad_w_ab);
  q.m_b = v.mass[b];
  q.rho_b = v.rho[b];
  q.p_b = v.p[b];
  q.b_is_fluid = v.kind[b] == static_cast<std::int64_t>(Kind::fluid);
  q.u_ab = u_a - Vec2(v.vel[2 * b], v.vel[2 * b + 1]);
  // A wall neighbour shows the shear terms its ghost (shear) velocity.
  q.u_ab_shear = q.b_is_fluid ? q.u_ab : Vec2(u_a - Vec2(v.shear_vel[2 * b], v.shear_vel[2 * b + 1]));
  if constexpr (V::sps) q.sps_b = v.sps + 3 * b;
}

template <class K, class D, class V, class P>
RatesResult compute_rates(const PairTerms<K, D, V, P>& t, const ParticleView& v,
                          const CellGrid& grid) {
  const Index n = v.n;
  const Real radius = t.kernel.support;
  Index fluid_pairs = 0, wall_pairs = 0;
  [[maybe_unused]] const bool parallel = t.parallel;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) reduction(+ : fluid_pairs, wall_pairs) if (parallel)
#endif
  for (Index a = 0; a < n; ++a) {
    const bool a_fluid = v.kind[a] == static_cast<std::int64_t>(Kind::fluid);
    const Vec2 u_a(v.vel[2 * a], v.vel[2 * a + 1]);
    const Real rho_a = v.rho[a];
    if (!a_fluid) {
      v.acc[2 * a] = 0;
      v.acc[2 * a + 1] = 0;
      if (v.wall_acc != nullptr) v.wall_acc[2 * a] = v.wall_acc[2 * a + 1] = 0;
      v.visc_dt[a] = 0;
      Real drho = 0;
      if (t.wall_continuity) {
        Index np = 0;
        grid.for_each_neighbour(v.pos, a, radius, [&](Index b, const Vec2& r_ab, Real r2) {
          if (v.kind[b] != static_cast<std::int64_t>(Kind::fluid)) return;
          const Real r = std::sqrt(r2);
          const Vec2 grad = t.kernel.fac(r) * r_ab;
          const Vec2 u_ab = u_a - Vec2(v.vel[2 * b], v.vel[2 * b + 1]);
          drho += v.mass[b] * u_ab.dot(grad);
          ++np;
        });
        wall_pairs += np;
      }
      v.drho[a] = drho;
      continue;
    }
    physics::Pair q;
    q.rho_a = rho_a;
    q.p_a = v.p[a];
    if constexpr (V::sps) q.sps_a = v.sps + 3 * a;
    Vec2 acc = t.gravity;
    Vec2 acc_wall = Vec2::Zero();  // part of acc due to wall neighbours (bed force probe)
    Real drho = 0, diff = 0, visc_dt = 0;
    Index np = 0;
    grid.for_each_neighbour(v.pos, a, radius, [&](Index b, const Vec2& r_ab, Real r2) {
      fill_pair<V>(q, t.kernel, v, u_a, b, r_ab, r2);
      drho += q.m_b * q.u_ab.dot(q.grad_w_ab);
      if constexpr (D::active) diff += t.diffusion.term(q);
      Vec2 da = t.pressure.acc(q);
      if constexpr (V::active) da += t.viscosity.acc(q);
      acc += da;
      if (!q.b_is_fluid) acc_wall += da;
      const Real vr = std::abs(q.u_ab.dot(r_ab)) / (r2 + t.eta2);
      visc_dt = std::max(visc_dt, vr);
      ++np;
    });
    fluid_pairs += np;
    v.acc[2 * a] = acc[0];
    v.acc[2 * a + 1] = acc[1];
    if (v.wall_acc != nullptr) {
      v.wall_acc[2 * a] = acc_wall[0];
      v.wall_acc[2 * a + 1] = acc_wall[1];
    }
    v.drho[a] = drho + diff;
    v.visc_dt[a] = visc_dt;
  }
  return {fluid_pairs, wall_pairs};
}

// Shear stress as the momentum flux of the pair forces across horizontal planes: for each
// edge y_k, the streamwise force that particles above the plane exert on particles below it
// (fluid a above, any b below), summed over pairs whose upper particle a lies in
// [x_lo, x_hi). Divided by the window length this is the stress the discrete momentum
// equation transmits (Irving & Kirkwood 1950, configurational part); with the advective part
// -<u'v'> it must balance the driving force, u*^2 (1 - y/H) in uniform open-channel flow.
// Serial: it is a probe, called at sampling times only. Units: N/m per unit width.
template <class K, class D, class V, class P>
void shear_flux(const PairTerms<K, D, V, P>& t, const ParticleView& v, const CellGrid& grid,
                const std::vector<Real>& edges, Real x_lo, Real x_hi, std::vector<Real>& flux) {
  flux.assign(edges.size(), Real(0));
  const Real radius = t.kernel.support;
  for (Index a = 0; a < v.n; ++a) {
    if (v.kind[a] != static_cast<std::int64_t>(Kind::fluid)) continue;
    const Real xa = v.pos[2 * a], ya = v.pos[2 * a + 1];
    if (xa < x_lo || xa >= x_hi) continue;
    physics::Pair q;
    q.rho_a = v.rho[a];
    q.p_a = v.p[a];
    if constexpr (V::sps) q.sps_a = v.sps + 3 * a;
    const Vec2 u_a(v.vel[2 * a], v.vel[2 * a + 1]);
    grid.for_each_neighbour(v.pos, a, radius, [&](Index b, const Vec2& r_ab, Real r2) {
      const Real yb = ya - r_ab[1];
      if (!(yb < ya)) return;
      fill_pair<V>(q, t.kernel, v, u_a, b, r_ab, r2);
      Vec2 da = t.pressure.acc(q);
      if constexpr (V::active) da += t.viscosity.acc(q);
      // The force on a from b crosses every plane between them: b below pushes on a above,
      // so the stress below -> above is minus the force on the upper particle.
      const Real f = -v.mass[a] * da[0];
      auto k0 = std::upper_bound(edges.begin(), edges.end(), yb) - edges.begin();
      for (auto k = static_cast<std::size_t>(k0); k < edges.size() && edges[k] <= ya; ++k)
        flux[k] += f;
    });
  }
}

// Velocity gradient and SPS stress of every fluid particle (physics.md §5.1). Wall neighbours
// enter with their shear velocity; walls themselves carry no stress.
template <class K>
Index compute_sps_stress(const K& kernel, const turbulence::EddyViscosity& eddy, Real ci_dl2,
                         const ParticleView& v, const CellGrid& grid, [[maybe_unused]] bool parallel) {
  const Index n = v.n;
  Index pairs = 0;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) reduction(+ : pairs) if (parallel)
#endif
  for (Index a = 0; a < n; ++a) {
    Real* out = v.sps + 3 * a;
    if (v.kind[a] != static_cast<std::int64_t>(Kind::fluid)) {
      out[0] = out[1] = out[2] = 0;
      v.nu_t[a] = 0;
      continue;
    }
    const Real ua = v.vel[2 * a], va = v.vel[2 * a + 1];
    Real dudx = 0, dudy = 0, dvdx = 0, dvdy = 0;
    Index np = 0;
    grid.for_each_neighbour(v.pos, a, kernel.support, [&](Index b, const Vec2& r_ab, Real r2) {
      const bool b_fluid = v.kind[b] == static_cast<std::int64_t>(Kind::fluid);
      const Real* ub = b_fluid ? v.vel + 2 * b : v.shear_vel + 2 * b;
      const Real f = kernel.fac(std::sqrt(r2)) * v.mass[b] / v.rho[b];
      const Real gx = f * r_ab[0], gy = f * r_ab[1];
      const Real du = ub[0] - ua, dv = ub[1] - va;
      dudx += du * gx;
      dudy += du * gy;
      dvdx += dv * gx;
      dvdy += dv * gy;
      ++np;
    });
    pairs += np;
    const Real sxx = dudx, syy = dvdy, two_sxy = dudy + dvdx;
    const Real s_abs = std::sqrt(2 * (sxx * sxx + syy * syy) + two_sxy * two_sxy);
    const Real nu_t = eddy.nu_t(s_abs, v.pos[2 * a + 1]);
    v.nu_t[a] = nu_t;
    turbulence::sps_stress(dudx, dudy, dvdx, dvdy, v.rho[a], nu_t, ci_dl2, out);
  }
  return pairs;
}

}  // namespace sphflume::pipeline
