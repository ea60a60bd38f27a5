// Time integrators (physics.md §9; integrators.hpp) on known ODEs: the harmonic oscillator
// x'' = -omega^2 x in the position/velocity channels and rho' = -lambda rho in the density
// channel. Both schemes are second order, so halving dt must divide the error at a fixed final
// time by 4.
#include <doctest/doctest.h>

#include <sphflume/integrators/integrators.hpp>

#include <cmath>
#include <cstdint>
#include <vector>

using sphflume::Index;
using sphflume::Real;
namespace integ = sphflume::integrators;

namespace {

constexpr Real omega = 2.0, lambda = 0.5, t_end = 1.7;
constexpr Real x0[2] = {1.0, 0.2}, v0[2] = {0.3, -0.8}, rho_init = 1000;

struct Errors {
  Real pos, vel, rho;
};

integ::StateArrays make_state(Index n, Real* pos, Real* vel, Real* rho, Real* pos_n, Real* vel_n,
                              Real* rho_n, const Real* acc, const Real* drho) {
  integ::StateArrays s;
  s.n = n;
  s.pos = pos;
  s.vel = vel;
  s.rho = rho;
  s.pos_n = pos_n;
  s.vel_n = vel_n;
  s.rho_n = rho_n;
  s.acc = acc;
  s.drho = drho;
  s.kind = nullptr;
  return s;
}

enum class Scheme { predictor_corrector, symplectic };

Errors run(Scheme scheme, int steps) {
  Real pos[2] = {x0[0], x0[1]}, vel[2] = {v0[0], v0[1]}, rho[1] = {rho_init};
  Real pos_n[2], vel_n[2], rho_n[1], acc[2], drho[1];
  const integ::StateArrays s = make_state(1, pos, vel, rho, pos_n, vel_n, rho_n, acc, drho);
  auto rates = [&] {
    for (int k = 0; k < 2; ++k) acc[k] = -omega * omega * pos[k];
    drho[0] = -lambda * rho[0];
  };
  const Real dt = t_end / steps;
  for (int i = 0; i < steps; ++i) {
    rates();  // F^n
    integ::predict(s, dt);
    rates();  // F^{n+1/2}
    if (scheme == Scheme::symplectic) integ::correct_symplectic(s, dt);
    else integ::correct_predictor_corrector(s, dt);
  }
  Errors e{0, 0, 0};
  const Real c = std::cos(omega * t_end), sn = std::sin(omega * t_end);
  for (int k = 0; k < 2; ++k) {
    const Real x = x0[k] * c + v0[k] / omega * sn;
    const Real v = -x0[k] * omega * sn + v0[k] * c;
    e.pos += (pos[k] - x) * (pos[k] - x);
    e.vel += (vel[k] - v) * (vel[k] - v);
  }
  e.pos = std::sqrt(e.pos);
  e.vel = std::sqrt(e.vel);
  e.rho = std::abs(rho[0] - rho_init * std::exp(-lambda * t_end));
  return e;
}

void check_order(Scheme scheme) {
  const Errors e1 = run(scheme, 40), e2 = run(scheme, 80), e3 = run(scheme, 160);
  const Real p_pos[2] = {std::log2(e1.pos / e2.pos), std::log2(e2.pos / e3.pos)};
  const Real p_vel[2] = {std::log2(e1.vel / e2.vel), std::log2(e2.vel / e3.vel)};
  const Real p_rho[2] = {std::log2(e1.rho / e2.rho), std::log2(e2.rho / e3.rho)};
  for (int i = 0; i < 2; ++i) {
    CAPTURE(i);
    CAPTURE(e1.pos);
    CAPTURE(e1.vel);
    CAPTURE(e1.rho);
    // Second order: the error ratio per halving is 4 up to O(dt) corrections; omega dt <= 0.085
    // here, so the observed order lies within 0.2 of 2. A first-order scheme gives 1, and a
    // wrong half-step rate (e.g. F^n in the corrector) also drops to 1.
    CHECK(p_pos[i] >= 1.8);
    CHECK(p_pos[i] <= 2.2);
    CHECK(p_vel[i] >= 1.8);
    CHECK(p_vel[i] <= 2.2);
    CHECK(p_rho[i] >= 1.8);
    CHECK(p_rho[i] <= 2.2);
  }
  // And the error is that of a consistent scheme: the leading term of both schemes is
  // O((omega dt)^2 omega t) ~ 1e-2 of the amplitude at 40 steps (not O(1)).
  CHECK(e1.pos <= 3e-2);
  CHECK(e1.vel <= 6e-2);
  CHECK(e1.rho <= 1e-2 * rho_init);
}

}  // namespace

TEST_CASE("integrators: predictor-corrector is second order (position, velocity, density)") {
  check_order(Scheme::predictor_corrector);
}

TEST_CASE("integrators: symplectic is second order (position, velocity, density)") {
  check_order(Scheme::symplectic);
}

TEST_CASE("integrators: one step against the formulas of physics.md §9") {
  // A single step with hand-computed values (both schemes), dt = 0.1.
  const Real dt = 0.1;
  for (Scheme scheme : {Scheme::predictor_corrector, Scheme::symplectic}) {
    Real pos[2] = {1.0, -0.5}, vel[2] = {0.3, 0.1}, rho[1] = {1000};
    Real pos_n[2], vel_n[2], rho_n[1], acc[2], drho[1];
    const integ::StateArrays s = make_state(1, pos, vel, rho, pos_n, vel_n, rho_n, acc, drho);
    for (int k = 0; k < 2; ++k) acc[k] = -omega * omega * pos[k];
    drho[0] = -lambda * rho[0];
    integ::predict(s, dt);
    // Predictor: phi^{n+1/2} = phi^n + dt/2 F^n.
    CHECK(pos[0] == doctest::Approx(1.0 + 0.05 * 0.3).epsilon(1e-15));
    CHECK(vel[0] == doctest::Approx(0.3 + 0.05 * (-4.0)).epsilon(1e-15));
    CHECK(rho[0] == doctest::Approx(1000 - 0.05 * 500).epsilon(1e-15));
    const Real xh[2] = {pos[0], pos[1]}, uh[2] = {vel[0], vel[1]}, rh = rho[0];
    for (int k = 0; k < 2; ++k) acc[k] = -omega * omega * pos[k];
    drho[0] = -lambda * rho[0];
    const Real p0[2] = {1.0, -0.5}, u0[2] = {0.3, 0.1};
    if (scheme == Scheme::predictor_corrector) {
      integ::correct_predictor_corrector(s, dt);
      for (int k = 0; k < 2; ++k) {
        CHECK(pos[k] == doctest::Approx(p0[k] + dt * uh[k]).epsilon(1e-15));
        CHECK(vel[k] == doctest::Approx(u0[k] - dt * omega * omega * xh[k]).epsilon(1e-15));
      }
      CHECK(rho[0] == doctest::Approx(1000 - dt * lambda * rh).epsilon(1e-15));
    } else {
      integ::correct_symplectic(s, dt);
      for (int k = 0; k < 2; ++k) {
        const Real u1 = u0[k] - dt * omega * omega * xh[k];
        CHECK(vel[k] == doctest::Approx(u1).epsilon(1e-15));
        CHECK(pos[k] == doctest::Approx(p0[k] + dt * (u1 + u0[k]) / 2).epsilon(1e-15));
      }
      const Real eps = lambda * dt;  // -(D/rho) dt
      CHECK(rho[0] == doctest::Approx(1000 * (2 - eps) / (2 + eps)).epsilon(1e-15));
    }
  }
}

TEST_CASE("integrators: walls keep position and velocity; DBC wall density integrated and clamped") {
  // Particle 0 fluid, 1 and 2 walls. Wall 1 is compressed (drho > 0), wall 2 expands
  // (drho < 0) to 1000.5 - 0.01 * 100 = 999.5 and must be clamped at rho0.
  for (Scheme scheme : {Scheme::predictor_corrector, Scheme::symplectic}) {
    for (bool wall_density : {false, true}) {
      std::vector<Real> pos = {0, 0, 1, 1, 2, 2}, vel = {1, 1, 0, 0, 0, 0},
                        rho = {1000, 1000, 1000.5};
      std::vector<Real> pos_n(6), vel_n(6), rho_n(3), acc = {1, 2, 3, 4, 5, 6},
                        drho = {10, 20, -100};
      std::vector<std::int64_t> kind = {0, 1, 1};
      integ::StateArrays s = make_state(3, pos.data(), vel.data(), rho.data(), pos_n.data(),
                                        vel_n.data(), rho_n.data(), acc.data(), drho.data());
      s.kind = kind.data();
      s.wall_density = wall_density;
      s.clamp_wall_density = wall_density;
      s.rho0 = 1000;
      const Real dt = 0.01;
      integ::predict(s, dt);
      if (scheme == Scheme::symplectic) integ::correct_symplectic(s, dt);
      else integ::correct_predictor_corrector(s, dt);
      CAPTURE(wall_density);
      CHECK(pos[2] == 1.0);
      CHECK(pos[5] == 2.0);
      CHECK(vel[2] == 0.0);
      CHECK(vel[5] == 0.0);
      CHECK(pos[0] != 0.0);  // the fluid particle moved
      if (wall_density) {
        // rho^{n+1} = 1000 + 0.01 * 20 (PC) or 1000 (2 + 0.0002)/(2 - 0.0002) (symplectic,
        // eps = -(20/1000.1) 0.01): both 1000.2 to 1e-6 relative (O(eps^2) difference).
        CHECK(rho[1] == doctest::Approx(1000.2).epsilon(1e-6));
        CHECK(rho[2] == 1000.0);  // clamped
      } else {
        CHECK(rho[1] == 1000.0);
        CHECK(rho[2] == 1000.5);
      }
    }
  }
}
