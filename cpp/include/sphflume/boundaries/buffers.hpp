// Inflow/outflow buffers with periodic recycling (physics.md §6.4; paper §2.3.1).
//
// The flume [x_min, x_max) is inflow buffer | internal fluid | outflow buffer, each buffer
// `width` wide (3 dp = 2h by default). Fluid particles in a buffer get u = (U_buf f(y), 0), f = 1
// unless a depth profile is given, and the
// hydrostatic state p = rho0 |g_y| (y_s - y), rho = rho0 (1 + p/B)^(1/gamma), y_s = bed_y + H
// (p clipped at 0 above the surface). The bed particles under the buffers and beyond the ends
// get the same hydrostatic state. Their continuity density would otherwise see fluid on one side
// only (the neighbour search does not cross the seam) and drift: measured on H50s2ks10(5), 50 H,
// the top bed row at the outflow end rose from 515 Pa to 1e5 Pa in 0.25 s and 8e5 Pa by 3 s,
// lifting the fluid off the bed there and damming the flow: a surge ran upstream at c - U,
// and the outer flow at 40 H was 14 % slow at u_g = -0.025 and +0.03 m/s alike (dp = 4 mm,
// 8 s; -2.5 % at -0.025 once the bed is held). The bed at the inflow end fell to 0 Pa. A particle leaving past x_max re-enters at x - L (and one
// drifting back past x_min at x + L), y unchanged, so the particle count and mass are constant.
// The neighbour search is not periodic in this mode: the outflow's kernel support does not
// reach across the seam.
//
// The depth profile (flume.buffer_profile = log_law: U_buf u_log(y)/U_log) departs from the
// paper's uniform plug, and is off by default. It exists because the plug fails at fine dp:
// at H/dp = 25 (H50s2ks10, dp = 2 mm, u_g = -0.025 m/s) the near-bed fluid just past the
// inflow buffer is almost at rest (u = -0.09..0.06 m/s at y < 2.5 mm), the plug is thrown
// upward over it (a particle at the corner moving at (0.42, 0.57) m/s), and the bed column
// under that corner compresses without bound (1071 kg/m^3 at 3.0 s, the run stopped on the
// density check at 3.24 s in 10 H and 3.31 s in 50 H). With the log-law shape the same 10 H
// case held that column at 1004 kg/m^3 at 4 s.
//
// Why the column compresses, and the bed hold (Config::buffer_bed_hold). The plug's bottom
// row leaves the buffer at U_buf and decelerates over the first columns of free bed, so the
// velocity field above the first unforced bed column converges (du/dx < 0) for as long as
// the run lasts. A DBC wall particle's continuity sum, sum_f m_f (u_w - u_f) . grad_w W,
// then grows without end: the wall cannot move to relieve it. Measured on H50s2ks10(2) in
// 10 H with the bed at the buffer's velocity in the shear terms under and past the buffer
// (flume.buffer_bed_ramp_H = 2): that column reached 1123 kg/m^3 at 3.64 s (the one next to
// it 1001-1007), its pressure emptied the first two fluid rows above it, and the fluid
// particle thrown up over it at (0.53, 0.60) m/s stopped the run at 1.06 rho0; the ramp
// only delayed the stop from 3.24 s. Held at the hydrostatic state over 1 H past the
// buffer (flume.buffer_bed_hold_H = 1), the same case ran to 4.5 s without a density
// excursion: the held bed still repels the fluid (its pressure is the hydrostatic one) but
// no longer accumulates the convergence, and the fluid's own pressure decelerates the plug.
#pragma once

#include <sphflume/core/config.hpp>
#include <sphflume/core/particles.hpp>
#include <sphflume/physics/equation_of_state.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace sphflume::boundaries {

struct Buffers {
  Real x_min = 0, x_max = 0, width = 0, velocity = 0, bed_hold = 0;
  Real bed_y = 0, surface_y = 0, g_y = 9.81;
  physics::Tait eos;
  // u = velocity * shape(y): samples at equally spaced heights over [bed_y, surface_y];
  // empty = uniform plug (the paper's buffers).
  std::vector<Real> profile;

  Buffers() = default;
  explicit Buffers(const Config& c)
      : x_min(c.x_min), x_max(c.x_max), width(c.buffer_width), velocity(c.buffer_velocity),
        bed_hold(c.buffer_bed_hold),
        bed_y(c.bed_y), surface_y(c.bed_y + c.depth), g_y(std::abs(c.gravity[1])),
        eos(c.rho0, c.c0, c.gamma), profile(c.buffer_profile) {}

  // U_buf can change between steps (the gauge controller of the calibration adjusts it during
  // spin-up); the case's Config keeps the value the run started with.
  void set_velocity(Real u) {
    if (!std::isfinite(u)) throw std::invalid_argument("U_buf must be finite");
    velocity = u;
  }

  bool in_buffer(Real x) const { return x < x_min + width || x >= x_max - width; }
  // Where the bed is held at the hydrostatic state: under the buffers, beyond the ends, and
  // bed_hold past the inflow buffer.
  bool bed_held(Real x) const { return x < x_min + width + bed_hold || x >= x_max - width; }

  Real shape(Real y) const {
    const std::size_t n = profile.size();
    if (n < 2) return 1;
    const Real s = (y - bed_y) / (surface_y - bed_y) * static_cast<Real>(n - 1);
    if (s <= 0) return profile.front();
    if (s >= static_cast<Real>(n - 1)) return profile.back();
    const auto k = static_cast<std::size_t>(s);
    const Real w = s - static_cast<Real>(k);
    return (1 - w) * profile[k] + w * profile[k + 1];
  }

  void apply(const ParticleView& v, [[maybe_unused]] bool parallel) const {
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) if (parallel)
#endif
    for (Index i = 0; i < v.n; ++i) {
      const bool fluid = v.kind[i] == static_cast<std::int64_t>(Kind::fluid);
      if (!(fluid ? in_buffer(v.pos[2 * i]) : bed_held(v.pos[2 * i]))) continue;
      const Real p = std::max(Real(0), eos.rho0 * g_y * (surface_y - v.pos[2 * i + 1]));
      v.p[i] = p;
      v.rho[i] = eos.density(p);
      if (!fluid) continue;  // bed: state only
      v.vel[2 * i] = velocity * shape(v.pos[2 * i + 1]);
      v.vel[2 * i + 1] = 0;
    }
  }
};

// Wraps fluid x into [x_min, x_max): periodic flume or buffer recycling.
inline void wrap_x(Real x_min, Real x_max, const ParticleView& v, [[maybe_unused]] bool parallel) {
  const Real L = x_max - x_min;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) if (parallel)
#endif
  for (Index i = 0; i < v.n; ++i) {
    if (v.kind[i] != static_cast<std::int64_t>(Kind::fluid)) continue;
    Real& x = v.pos[2 * i];
    if (x >= x_max) x -= L;
    else if (x < x_min) x += L;
  }
}

}  // namespace sphflume::boundaries
