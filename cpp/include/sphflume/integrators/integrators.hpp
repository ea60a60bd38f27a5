// Time integrators (physics.md §9). They update arrays only, so the same code advances the SPH
// particles and, in the unit tests, a harmonic oscillator.
//
// Predictor-corrector (paper eqs. 14-15; Monaghan 1989), for phi in {r, u, rho}:
//   predictor  phi^{n+1/2} = phi^n + dt/2 F^n
//   corrector  phi^{n+1}   = 2 (phi^n + dt/2 F^{n+1/2}) - phi^n = phi^n + dt F^{n+1/2}
// Symplectic (DualSPHysics ComputeSymplecticPre/Corr):
//   predictor  r^{n+1/2} = r^n + dt/2 u^n,  u^{n+1/2} = u^n + dt/2 F^n,  rho^{n+1/2} = rho^n + dt/2 D^n
//   corrector  u^{n+1} = u^n + dt F^{n+1/2},  r^{n+1} = r^n + dt (u^{n+1} + u^n)/2,
//              rho^{n+1} = rho^n (2 - eps)/(2 + eps),  eps = -(D^{n+1/2}/rho^{n+1/2}) dt
// Walls keep their position and velocity; their density is integrated only with DBC.
#pragma once

#include <sphflume/core/real.hpp>

namespace sphflume::integrators {

struct StateArrays {
  Index n = 0;
  Real* pos = nullptr;
  Real* vel = nullptr;
  Real* rho = nullptr;
  Real* pos_n = nullptr;
  Real* vel_n = nullptr;
  Real* rho_n = nullptr;
  const Real* acc = nullptr;
  const Real* drho = nullptr;
  const std::int64_t* kind = nullptr;  // null: all particles move (0 = fluid)
  bool wall_density = false;           // integrate wall density (DBC)
  bool clamp_wall_density = false;     // DBC: wall density >= rho0
  Real rho0 = 1000;
  bool parallel = true;                // run the loops on all OpenMP threads
};

inline bool moves(const StateArrays& s, Index i) { return s.kind == nullptr || s.kind[i] == 0; }

inline void clamp_wall(const StateArrays& s, Index i) {
  if (s.clamp_wall_density && s.rho[i] < s.rho0) s.rho[i] = s.rho0;
}

// Both predictors are the same half step from t^n with the rates at t^n.
// The state at t^n is saved in the same loop (one parallel region per predictor: every
// region costs the threads a wake-up).
inline void predict(const StateArrays& s, Real dt) {
  const Real hdt = dt / 2;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) if (s.parallel)
#endif
  for (Index i = 0; i < s.n; ++i) {
    s.pos_n[2 * i] = s.pos[2 * i];
    s.pos_n[2 * i + 1] = s.pos[2 * i + 1];
    s.vel_n[2 * i] = s.vel[2 * i];
    s.vel_n[2 * i + 1] = s.vel[2 * i + 1];
    s.rho_n[i] = s.rho[i];
    if (moves(s, i)) {
      for (int k = 0; k < 2; ++k) {
        s.pos[2 * i + k] = s.pos_n[2 * i + k] + hdt * s.vel_n[2 * i + k];
        s.vel[2 * i + k] = s.vel_n[2 * i + k] + hdt * s.acc[2 * i + k];
      }
      s.rho[i] = s.rho_n[i] + hdt * s.drho[i];
    } else if (s.wall_density) {
      s.rho[i] = s.rho_n[i] + hdt * s.drho[i];
      clamp_wall(s, i);
    }
  }
}

inline void correct_predictor_corrector(const StateArrays& s, Real dt) {
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) if (s.parallel)
#endif
  for (Index i = 0; i < s.n; ++i) {
    if (moves(s, i)) {
      for (int k = 0; k < 2; ++k) {
        // s.vel holds u^{n+1/2}, the rate of r at the half step.
        const Real u_half = s.vel[2 * i + k];
        s.vel[2 * i + k] = s.vel_n[2 * i + k] + dt * s.acc[2 * i + k];
        s.pos[2 * i + k] = s.pos_n[2 * i + k] + dt * u_half;
      }
      s.rho[i] = s.rho_n[i] + dt * s.drho[i];
    } else if (s.wall_density) {
      s.rho[i] = s.rho_n[i] + dt * s.drho[i];
      clamp_wall(s, i);
    }
  }
}

inline void correct_symplectic(const StateArrays& s, Real dt) {
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) if (s.parallel)
#endif
  for (Index i = 0; i < s.n; ++i) {
    if (moves(s, i) || s.wall_density) {
      const Real eps = -(s.drho[i] / s.rho[i]) * dt;
      s.rho[i] = s.rho_n[i] * (2 - eps) / (2 + eps);
    }
    if (moves(s, i)) {
      for (int k = 0; k < 2; ++k) {
        s.vel[2 * i + k] = s.vel_n[2 * i + k] + dt * s.acc[2 * i + k];
        s.pos[2 * i + k] = s.pos_n[2 * i + k] + dt * (s.vel[2 * i + k] + s.vel_n[2 * i + k]) / 2;
      }
    } else if (s.wall_density) {
      clamp_wall(s, i);
    }
  }
}

}  // namespace sphflume::integrators
