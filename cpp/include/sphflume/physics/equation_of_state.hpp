// Tait equation of state (physics.md §4.3; paper eq. 10; Monaghan 1994).
//
//   p = B [ (rho/rho0)^gamma - 1 ],  B = c0^2 rho0 / gamma,   rho = rho0 (1 + p/B)^(1/gamma)
//
// Units: Pa, kg/m^3, m/s. gamma = 7 for water.
#pragma once

#include <sphflume/core/particles.hpp>
#include <sphflume/core/real.hpp>
#include <sphflume/physics/pair.hpp>

#include <cmath>

namespace sphflume::physics {

struct Tait {
  Real rho0 = 1000, b = 0, gamma = 7, inv_gamma = 1.0 / 7;
  Tait() = default;
  Tait(Real rho0_, Real c0, Real gamma_)
      : rho0(rho0_), b(c0 * c0 * rho0_ / gamma_), gamma(gamma_), inv_gamma(1 / gamma_) {}
  Real pressure(Real rho) const {
    const Real x = rho / rho0;
    if (gamma == 7) {  // the water default: a multiply chain instead of pow (measured: the
      const Real x2 = x * x;  // EOS stage fell from 3-10 % of a step to under 1 %)
      return b * (x2 * x2 * x2 * x - 1);
    }
    return b * (std::pow(x, gamma) - 1);
  }
  Real density(Real p) const { return rho0 * std::pow(1 + p / b, inv_gamma); }
};

// The equation-of-state stage: pressure from density (fluid, and walls with DBC), then the
// per-particle quantities the pair passes read (pair.hpp): position, 1/rho, V = m/rho,
// p/rho^2 and the velocity each particle shows the shear terms (a wall its ghost velocity).
// Runs before every rates evaluation, and at the end of a step for output. With
// `carried_sps` (Config::sps_lagged) it also copies each fluid particle's SPS stress, carried
// from the previous evaluation; otherwise the strain-rate pass writes it after this stage.
// With `eddy_form` (turbulence.sps_form = "eddy_laplacian") the pair terms read the carried
// eddy viscosity (ParticleView::nu_t_lagged) instead, in the txy column (viscosity.hpp,
// LaminarEddy).
// With `pack` false only the pressure is computed: the end of a step, whose packed rows the
// next step's search makes stale before any pass reads them (every pass runs after a search
// and this stage with `pack`).
// The pressure of particle i from its density (fluid, and walls with DBC).
inline void pressure_of(const Tait& eos, bool wall_pressure, const ParticleView& v, Index i) {
  const bool fluid = v.kind[i] == static_cast<std::int64_t>(Kind::fluid);
  if (fluid || wall_pressure) v.p[i] = eos.pressure(v.rho[i]);
}

inline void update_pressure(const Tait& eos, bool wall_pressure, const ParticleView& v,
                            Prepared& pr, [[maybe_unused]] bool parallel,
                            bool carried_sps = false, bool eddy_form = false, bool pack = true) {
  using C = Prepared::Col;
  if (!pack) {
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) if (parallel)
#endif
    for (Index i = 0; i < v.n; ++i) pressure_of(eos, wall_pressure, v, i);
    return;
  }
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) if (parallel)
#endif
  for (Index i = 0; i < v.n; ++i) {
    Real* r = pr.row(i);
    const bool fluid = v.kind[i] == static_cast<std::int64_t>(Kind::fluid);
    pressure_of(eos, wall_pressure, v, i);
    const Real inv_rho = 1 / v.rho[i];
    r[C::x] = v.pos[2 * i];
    r[C::y] = v.pos[2 * i + 1];
    const Real* u = fluid ? v.vel + 2 * i : v.shear_vel + 2 * i;
    r[C::ushx] = u[0];
    r[C::ushy] = u[1];
    r[C::m] = v.mass[i];
    r[C::rho] = v.rho[i];
    r[C::vol] = v.mass[i] * inv_rho;
    r[C::p] = v.p[i];
    r[C::p_rho2] = v.p[i] * inv_rho * inv_rho;
    r[C::fluid] = fluid ? 1 : 0;
    r[C::inv_rho] = inv_rho;
    r[C::ux] = v.vel[2 * i];
    r[C::uy] = v.vel[2 * i + 1];
    if (v.sps == nullptr || !fluid) {
      r[C::txx] = r[C::txy] = r[C::tyy] = 0;
    } else if (carried_sps && eddy_form) {
      r[C::txx] = r[C::tyy] = 0;
      r[C::txy] = v.nu_t_lagged[i];
    } else if (carried_sps) {
      r[C::txx] = v.sps[3 * i];
      r[C::txy] = v.sps[3 * i + 1];
      r[C::tyy] = v.sps[3 * i + 2];
    }
  }
}

}  // namespace sphflume::physics
