// Variable time step (physics.md §9.3; Monaghan & Kos 1999), with Morris et al.'s viscous
// limit:
//   dt = cfl min( min_a sqrt(h / |a_a|),  min_a h / (c0 + h max_b |u_ab . r_ab| / (r^2 + eta^2)) )
//   dt <= 0.125 h^2 / (nu0 + max nu_t)   (laminar viscosity; Morris, Fox & Zhu 1997)
// Monaghan & Kos omit the viscous limit; it binds only in slow viscous flows such as
// Poiseuille's. Over fluid particles; walls do not move.
#pragma once

#include <sphflume/core/particles.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

namespace sphflume::integrators {

struct StepBound {
  Real dt = 0;
  Real max_speed = 0;  // max |u| of a fluid particle: bounds the motion within the step
};

inline StepBound stable_step(const ParticleView& v, Real h, Real c0, Real cfl, Real nu0,
                             bool laminar, [[maybe_unused]] bool parallel) {
  Real acc2_max = 0, visc_max = 0, nu_t_max = 0, u2_max = 0;
  const bool eddy = laminar && v.nu_t != nullptr;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) reduction(max : acc2_max, visc_max, nu_t_max, u2_max) if (parallel)
#endif
  for (Index i = 0; i < v.n; ++i) {
    if (v.kind[i] != static_cast<std::int64_t>(Kind::fluid)) continue;
    const Real ax = v.acc[2 * i], ay = v.acc[2 * i + 1];
    const Real ux = v.vel[2 * i], uy = v.vel[2 * i + 1];
    acc2_max = std::max(acc2_max, ax * ax + ay * ay);
    u2_max = std::max(u2_max, ux * ux + uy * uy);
    visc_max = std::max(visc_max, v.visc_dt[i]);
    if (eddy) nu_t_max = std::max(nu_t_max, v.nu_t[i]);
  }
  // max sqrt(x) = sqrt(max x): the square root is monotonic and correctly rounded.
  const Real acc_max = std::sqrt(acc2_max);
  const Real dt_f = acc_max > 0 ? std::sqrt(h / acc_max) : std::numeric_limits<Real>::infinity();
  const Real dt_cv = h / (c0 + h * visc_max);
  Real dt = cfl * std::min(dt_f, dt_cv);
  if (laminar) {
    const Real nu_max = nu0 + nu_t_max;
    if (nu_max > 0) dt = std::min(dt, Real(0.125) * h * h / nu_max);
  }
  return {dt, std::sqrt(u2_max)};
}

}  // namespace sphflume::integrators
