// Particle container: the field registry plus typed raw views for the hot loops.
#pragma once

#include <sphflume/core/fields.hpp>

namespace sphflume {

enum class Kind : std::int64_t { fluid = 0, wall = 1 };

// Raw pointers into the registry, rebuilt by Particles::view(). Optional fields are null
// when no chosen effect registered them.
struct ParticleView {
  Index n = 0;
  Real* pos = nullptr;       // (n, 2) m
  Real* vel = nullptr;       // (n, 2) m/s, for walls the true wall velocity (continuity)
  Real* rho = nullptr;       // kg/m^3
  Real* p = nullptr;         // Pa
  Real* mass = nullptr;      // kg (per unit width in 2D)
  Real* wall_vel = nullptr;  // (n, 2) m/s, prescribed (ghost) velocity of walls in shear terms
  Real* shear_vel = nullptr; // (n, 2) velocity of walls seen by shear terms (may alias wall_vel)
  Real* acc = nullptr;       // (n, 2) m/s^2
  Real* wall_acc = nullptr;  // (n, 2) m/s^2, part of acc from wall neighbours (optional)
  Real* drho = nullptr;      // kg/m^3/s
  Real* visc_dt = nullptr;   // 1/s, max_b |u_ab.r_ab|/(r^2+eta^2) for the time step
  Real* pos_n = nullptr;     // integrator copies of the state at t^n
  Real* vel_n = nullptr;
  Real* rho_n = nullptr;
  Real* sps = nullptr;       // (n, 3) tau/rho^2 (xx, xy, yy), only with a turbulence model
  Real* nu_t = nullptr;      // m^2/s eddy viscosity, only with a turbulence model
  // The eddy viscosity carried to the next evaluation (lagged stress with the eddy-Laplacian
  // form, viscosity.hpp LaminarEddy): handed on from nu_t after each step's force pass, as
  // sps_next is to sps.
  Real* nu_t_lagged = nullptr;
  Real* sps_next = nullptr;  // (n, 3) tau/rho^2 for the next evaluation (Config::sps_lagged)
  // Where a force pass also writes the nu_t it computes (null: nowhere). A step's
  // evaluations hand tau and nu_t on in the pass itself: they run on a view whose sps_next is
  // sps and whose nu_t_next is nu_t_lagged (Simulation::build_plan).
  Real* nu_t_next = nullptr;
  std::int64_t* kind = nullptr;
  std::int64_t* id = nullptr;
};

class Particles {
 public:
  FieldRegistry fields;
  ParticleView view();
  Index size() const { return fields.size(); }
};

}  // namespace sphflume
