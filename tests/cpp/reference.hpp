// Deliberately simple reference implementation of the rates of sphflume (design.md §3):
// brute-force O(N^2) neighbours, runtime branches on the Config, no templates, written from
// physics.md (§2 kernel, §4.1 continuity + diffusion, §4.2 momentum, §4.3 EOS, §5 SPS stress and
// eddy viscosity, §6.1 ghost velocity, §6.2 Adami walls) and the physics/*.hpp headers, without
// calling any engine pair term. The engine's precompiled pair loops are compared with it.
//
// Conventions (physics.md §1): a = target, b = neighbour, r_ab = r_a - r_b,
// grad_a W_ab = (dW/dr) r_ab / r, u_ab = u_a - u_b. Particles are in their original (id) order.
#pragma once

#include <sphflume/boundaries/wall_function.hpp>
#include <sphflume/core/config.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

namespace ref {

using sphflume::Config;
using sphflume::Real;

struct Input {
  std::vector<Real> pos, vel, rho, mass, wall_vel;  // vel of walls is ignored (walls are fixed)
  std::vector<std::int64_t> kind;                    // 0 fluid, 1 wall
  std::size_t size() const { return kind.size(); }
};

struct Output {
  std::vector<Real> acc, drho, p, rho, shear_vel, sps, nu_t, visc_dt;
  std::vector<Real> wall_acc;  // part of acc from wall neighbours (fluid targets)
  long fluid_pairs = 0, wall_pairs = 0;  // pairs within the support (fluid / DBC wall target)
  // Largest magnitude of each separate contribution, over all particles (to check that the
  // comparison with the engine is sensitive to every term).
  Real max_pressure = 0, max_laminar = 0, max_artificial = 0, max_sps = 0;
  Real max_continuity = 0, max_diffusion = 0, max_hydrostatic_correction = 0;
};

constexpr Real kPi = 3.14159265358979323846;

// W(r) and dW/dr of physics.md §2 (Wendland C2) and of the cubic B-spline (Monaghan 1992).
inline Real kernel_w(const Config& c, Real r) {
  const Real h = c.h, q = r / h;
  if (q >= 2) return 0;
  if (c.kernel == sphflume::KernelKind::wendland_c2) {
    const Real alpha = 7.0 / (4.0 * kPi * h * h);
    return alpha * std::pow(1 - q / 2, 4) * (2 * q + 1);
  }
  const Real alpha = 10.0 / (7.0 * kPi * h * h);
  if (q < 1) return alpha * (1 - 1.5 * q * q + 0.75 * q * q * q);
  return alpha * 0.25 * std::pow(2 - q, 3);
}

inline Real kernel_dwdr(const Config& c, Real r) {
  const Real h = c.h, q = r / h;
  if (q >= 2) return 0;
  if (c.kernel == sphflume::KernelKind::wendland_c2) {
    const Real alpha = 7.0 / (4.0 * kPi * h * h);
    return -(5 * alpha / h) * q * std::pow(1 - q / 2, 3);
  }
  const Real alpha = 10.0 / (7.0 * kPi * h * h);
  if (q < 1) return alpha / h * (-3 * q + 2.25 * q * q);
  return -0.75 * alpha / h * std::pow(2 - q, 2);
}

// Second moment of the laminar term on the square lattice of spacing dp (viscosity.hpp):
// kappa = -(1/2) sum_{b != a} dp^2 r dW/dr; the laminar term uses nu0 / kappa.
inline Real laminar_kappa(const Config& c) {
  const int n = static_cast<int>(std::ceil(2 * c.h / c.dp));
  Real s = 0;
  for (int i = -n; i <= n; ++i)
    for (int j = -n; j <= n; ++j) {
      if (i == 0 && j == 0) continue;
      const Real r = c.dp * std::sqrt(Real(i * i + j * j));
      s += r * kernel_dwdr(c, r);
    }
  return -0.5 * c.dp * c.dp * s;
}

inline Real tait_pressure(const Config& c, Real rho) {
  const Real b = c.c0 * c.c0 * c.rho0 / c.gamma;
  return b * (std::pow(rho / c.rho0, c.gamma) - 1);
}
inline Real tait_density(const Config& c, Real p) {
  const Real b = c.c0 * c.c0 * c.rho0 / c.gamma;
  return c.rho0 * std::pow(1 + p / b, 1 / c.gamma);
}

// Eddy viscosity of physics.md §5.2 at height y.
inline Real eddy_viscosity(const Config& c, Real s_abs, Real y) {
  const Real dl = c.sps_dl > 0 ? c.sps_dl : c.dp;
  const Real y_ref = c.bed_y - c.log_offset;
  switch (c.turbulence) {
    case sphflume::TurbulenceKind::smagorinsky: return std::pow(c.cs * dl, 2) * s_abs;
    case sphflume::TurbulenceKind::mixing_length: {
      Real xi = (y - y_ref) / c.depth;
      if (xi < 0) xi = 0;
      if (xi > 1) xi = 1;
      // The "equivalent" form of paper eq. 8: l_m = H kappa sqrt(1 - xi) [1/xi + pi Pi sin(pi xi)]^-1.
      const Real lm =
          xi > 0 ? c.depth * c.kappa * std::sqrt(1 - xi) / (1 / xi + kPi * c.coles_pi * std::sin(kPi * xi))
                 : 0;
      return lm * lm * s_abs;
    }
    case sphflume::TurbulenceKind::gotoh: {
      const Real d_wall = y > y_ref ? y - y_ref : 0;
      const Real l = std::min(c.cs * dl, c.kappa * d_wall);
      return l * l * s_abs;
    }
    case sphflume::TurbulenceKind::none: return 0;
  }
  return 0;
}

// Wall function (boundaries/wall_function.hpp): the fraction of the kernel support below a flat
// bed at distance d, as an area integral in polar form, gamma(d) = int_d^2h W(r) 2 r acos(d/r) dr,
// by Simpson's rule in s with r = d + (2h - d) s^2 (which removes acos' square-root start).
inline Real bed_fraction(const Config& c, Real d) {
  const Real R = 2 * c.h;
  if (d >= R) return 0;
  d = std::max(Real(0), d);
  const int n = 4000;
  auto f = [&](Real s) {
    const Real r = d + (R - d) * s * s;
    if (r <= 0) return Real(0);
    return kernel_w(c, r) * 2 * r * std::acos(std::min(Real(1), d / r)) * 2 * (R - d) * s;
  };
  Real sum = f(0) + f(1);
  for (int i = 1; i < n; ++i) sum += (i % 2 ? 4 : 2) * f(Real(i) / n);
  return sum / (3 * n);
}

// The wall function's streamwise acceleration of every particle, at the reference velocity of
// the input (a filter that starts there), brute force over its definition.
inline std::vector<Real> wall_function_acceleration(const Config& c, const Input& in) {
  const std::size_t n = in.size();
  const Real L = c.x_max - c.x_min;
  const auto nodes = static_cast<long>(std::max<Real>(1, std::round(L / c.wall_function_spacing)));
  const Real D = L / static_cast<Real>(nodes);
  const Real band = c.wall_function_band > 0 ? c.wall_function_band : c.dp;
  // Hat weight of particle i on node k (periodic).
  auto weight = [&](std::size_t i, long k) {
    Real dx = in.pos[2 * i] - (c.x_min + (static_cast<Real>(k) + Real(0.5)) * D);
    if (c.periodic_x) dx -= L * std::round(dx / L);
    return std::max(Real(0), 1 - std::abs(dx) / D);
  };
  std::vector<Real> tau(nodes), norm(nodes, 0);
  for (long k = 0; k < nodes; ++k) {
    Real num = 0, den = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (in.kind[i] != 0) continue;
      const Real psi =
          std::abs(in.pos[2 * i + 1] - c.bed_y - c.wall_function_height) < band ? 1 : 0;
      num += weight(i, k) * psi * in.vel[2 * i];
      den += weight(i, k) * psi;
    }
    const Real u_tau = sphflume::boundaries::friction_velocity(
        den > 0 ? num / den : 0, c.wall_function_height - band, c.wall_function_height + band,
        c.wall_function_offset, c.roughness, c.nu0, c.kappa);
    tau[k] = c.rho0 * u_tau * std::abs(u_tau);
    for (std::size_t i = 0; i < n; ++i)
      if (in.kind[i] == 0)
        norm[k] += weight(i, k) * in.mass[i] / in.rho[i] * bed_fraction(c, in.pos[2 * i + 1] - c.bed_y);
  }
  std::vector<Real> ax(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (in.kind[i] != 0) continue;
    Real f = 0;
    for (long k = 0; k < nodes; ++k)
      if (norm[k] > 0) f += weight(i, k) * tau[k] / norm[k];
    ax[i] = -f * D * bed_fraction(c, in.pos[2 * i + 1] - c.bed_y) / in.rho[i];
  }
  return ax;
}

inline Output rates(const Config& c, const Input& in) {
  using sphflume::DiffusionKind;
  using sphflume::ViscosityKind;
  const std::size_t n = in.size();
  const Real h = c.h, eta2 = c.eta2_factor * h * h, kappa = laminar_kappa(c);
  const Real gx = c.gravity[0], gy = c.gravity[1];
  const bool dbc = c.wall_pressure == sphflume::WallPressureKind::dbc;
  auto fluid = [&](std::size_t i) { return in.kind[i] == 0; };
  auto sep = [&](std::size_t a, std::size_t b, Real& rx, Real& ry) {
    rx = in.pos[2 * a] - in.pos[2 * b];
    ry = in.pos[2 * a + 1] - in.pos[2 * b + 1];
    if (c.periodic_x) {
      const Real L = c.x_max - c.x_min;
      rx -= L * std::round(rx / L);
    }
  };

  Output o;
  o.acc.assign(2 * n, 0);
  o.drho.assign(n, 0);
  o.p.assign(n, 0);
  o.rho = in.rho;
  o.shear_vel.assign(2 * n, 0);
  o.sps.assign(3 * n, 0);
  o.nu_t.assign(n, 0);
  o.visc_dt.assign(n, 0);
  o.wall_acc.assign(2 * n, 0);
  std::vector<Real> u(2 * n, 0);  // true velocity: walls are at rest
  for (std::size_t i = 0; i < n; ++i)
    if (fluid(i)) u[2 * i] = in.vel[2 * i], u[2 * i + 1] = in.vel[2 * i + 1];

  // Equation of state (§4.3): fluid always, walls with DBC (§6.1).
  for (std::size_t i = 0; i < n; ++i)
    if (fluid(i) || dbc) o.p[i] = tait_pressure(c, in.rho[i]);
  // Velocity the shear terms see for a wall: the prescribed ghost velocity u_g (§6.1) ...
  for (std::size_t i = 0; i < n; ++i)
    if (!fluid(i)) o.shear_vel[2 * i] = in.wall_vel[2 * i], o.shear_vel[2 * i + 1] = in.wall_vel[2 * i + 1];
  // ... or Adami's extrapolation (§6.2), Shepard sums over fluid neighbours.
  const bool adami_p = c.wall_pressure == sphflume::WallPressureKind::adami;
  const bool adami_u = c.no_slip == sphflume::NoSlipKind::adami;
  if (adami_p || adami_u) {
    for (std::size_t w = 0; w < n; ++w) {
      if (fluid(w)) continue;
      Real sw = 0, spw = 0, srx = 0, sry = 0, sux = 0, suy = 0;
      for (std::size_t f = 0; f < n; ++f) {
        if (!fluid(f)) continue;
        Real rx, ry;
        sep(w, f, rx, ry);  // r_wf
        const Real wwf = kernel_w(c, std::sqrt(rx * rx + ry * ry));
        sw += wwf;
        spw += o.p[f] * wwf;
        srx += in.rho[f] * rx * wwf;
        sry += in.rho[f] * ry * wwf;
        sux += in.vel[2 * f] * wwf;
        suy += in.vel[2 * f + 1] * wwf;
      }
      if (adami_p) {
        // Fixed wall: a_w = 0.
        o.p[w] = sw > 0 ? (spw + gx * srx + gy * sry) / sw : 0;
        o.rho[w] = tait_density(c, o.p[w]);
      }
      if (adami_u) {
        const Real utx = sw > 0 ? sux / sw : in.wall_vel[2 * w];
        const Real uty = sw > 0 ? suy / sw : in.wall_vel[2 * w + 1];
        o.shear_vel[2 * w] = 2 * in.wall_vel[2 * w] - utx;
        o.shear_vel[2 * w + 1] = 2 * in.wall_vel[2 * w + 1] - uty;
      }
    }
  }
  auto shear_u = [&](std::size_t b, int k) { return fluid(b) ? u[2 * b + k] : o.shear_vel[2 * b + k]; };

  // SPS stress (§5.1), stored as tau/rho^2 (xx, xy, yy), fluid particles only.
  const bool sps = c.turbulence != sphflume::TurbulenceKind::none;
  if (sps) {
    const Real dl = c.sps_dl > 0 ? c.sps_dl : c.dp;
    for (std::size_t a = 0; a < n; ++a) {
      if (!fluid(a)) continue;
      Real g[2][2] = {{0, 0}, {0, 0}};  // g[i][j] = du_i/dx_j
      for (std::size_t b = 0; b < n; ++b) {
        if (b == a) continue;
        Real rx, ry;
        sep(a, b, rx, ry);
        const Real r = std::sqrt(rx * rx + ry * ry);
        if (r >= 2 * h) continue;
        const Real dw = kernel_dwdr(c, r);
        const Real grad[2] = {dw * rx / r, dw * ry / r};
        const Real vb = in.mass[b] / o.rho[b];
        for (int i = 0; i < 2; ++i)
          for (int j = 0; j < 2; ++j) g[i][j] += vb * (shear_u(b, i) - u[2 * a + i]) * grad[j];
      }
      Real s[2][2];
      for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2; ++j) s[i][j] = 0.5 * (g[i][j] + g[j][i]);
      Real ss = 0;
      for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2; ++j) ss += s[i][j] * s[i][j];
      const Real s_abs = std::sqrt(2 * ss);
      const Real nu_t = eddy_viscosity(c, s_abs, in.pos[2 * a + 1]);
      const Real skk = s[0][0] + s[1][1];
      Real tau_over_rho[2][2];
      for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2; ++j)
          tau_over_rho[i][j] = nu_t * (2 * s[i][j] - (i == j ? 2.0 / 3.0 * skk : 0)) -
                               (i == j ? 2.0 / 3.0 * c.ci * dl * dl * s_abs * s_abs : 0);
      o.nu_t[a] = nu_t;
      o.sps[3 * a] = tau_over_rho[0][0] / o.rho[a];
      o.sps[3 * a + 1] = tau_over_rho[0][1] / o.rho[a];
      o.sps[3 * a + 2] = tau_over_rho[1][1] / o.rho[a];
    }
  }

  // Pair terms (§4.1, §4.2).
  const Real b_tait = c.c0 * c.c0 * c.rho0 / c.gamma;
  for (std::size_t a = 0; a < n; ++a) {
    if (!fluid(a)) {
      // Wall: no acceleration; with DBC the continuity equation over fluid neighbours only,
      // with the wall's true velocity (zero).
      if (!dbc) continue;
      Real d = 0;
      for (std::size_t b = 0; b < n; ++b) {
        if (b == a || !fluid(b)) continue;
        Real rx, ry;
        sep(a, b, rx, ry);
        const Real r = std::sqrt(rx * rx + ry * ry);
        if (r >= 2 * h) continue;
        const Real dw = kernel_dwdr(c, r);
        ++o.wall_pairs;
        d += in.mass[b] * ((u[2 * a] - u[2 * b]) * dw * rx / r + (u[2 * a + 1] - u[2 * b + 1]) * dw * ry / r);
      }
      o.drho[a] = d;
      o.max_continuity = std::max(o.max_continuity, std::abs(d));
      continue;
    }
    const Real rho_a = o.rho[a], p_a = o.p[a];
    Real acc_p[2] = {0, 0}, acc_l[2] = {0, 0}, acc_art[2] = {0, 0}, acc_s[2] = {0, 0};
    Real cont = 0, diff = 0, hyd = 0, vmax = 0;
    for (std::size_t b = 0; b < n; ++b) {
      if (b == a) continue;
      Real rx, ry;
      sep(a, b, rx, ry);
      const Real r2 = rx * rx + ry * ry, r = std::sqrt(r2);
      if (r >= 2 * h) continue;
      ++o.fluid_pairs;
      const Real dw = kernel_dwdr(c, r);
      const Real grad[2] = {dw * rx / r, dw * ry / r};
      const Real rdotgrad = rx * grad[0] + ry * grad[1];
      const Real m_b = in.mass[b], rho_b = o.rho[b], p_b = o.p[b];
      const Real before_p[2] = {acc_p[0], acc_p[1]}, before_l[2] = {acc_l[0], acc_l[1]};
      const Real before_art[2] = {acc_art[0], acc_art[1]}, before_s[2] = {acc_s[0], acc_s[1]};
      const Real uab[2] = {u[2 * a] - u[2 * b], u[2 * a + 1] - u[2 * b + 1]};
      const Real ush[2] = {u[2 * a] - shear_u(b, 0), u[2 * a + 1] - shear_u(b, 1)};
      // Continuity with the true velocities.
      cont += m_b * (uab[0] * grad[0] + uab[1] * grad[1]);
      // Density diffusion.
      const Real lap = rdotgrad / (r2 + eta2) * m_b / rho_b;
      const Real coef = 2 * c.delta * h * c.c0;
      if (c.diffusion == DiffusionKind::molteni) {
        diff += coef * (rho_a - rho_b) * lap;
      } else if (c.diffusion == DiffusionKind::fourtakas && fluid(b)) {
        // physics.md §4.1 writes rho0 |g| (y_a - y_b) / B; the engine's header (and DualSPHysics'
        // DDTgz = rho0 |g_z| / B) uses the bed-normal component |g_y|, the physically right one
        // for a bed-aligned frame. We follow the header; with gravity (0.05, -9.81) the two
        // differ by 1.3e-5 relative, which this comparison does detect.
        const Real dy = in.pos[2 * a + 1] - in.pos[2 * b + 1];
        const Real rho_h_ba = c.rho0 * (std::pow(1 + c.rho0 * std::abs(gy) * dy / b_tait, 1 / c.gamma) - 1);
        diff += coef * ((rho_a - rho_b) + rho_h_ba) * lap;
        hyd += coef * rho_h_ba * lap;
      }
      // Pressure.
      const Real pf = c.pressure_form == sphflume::PressureForm::over_rho_squared
                          ? p_a / (rho_a * rho_a) + p_b / (rho_b * rho_b)
                          : (p_a + p_b) / (rho_a * rho_b);
      for (int k = 0; k < 2; ++k) acc_p[k] += -m_b * pf * grad[k];
      // Shear terms (wall b with its shear velocity; none with the wall function's bed).
      const bool shear = fluid(b) || c.bed != sphflume::BedModel::wall_function;
      if (!shear) {
      } else if (c.viscosity == ViscosityKind::laminar) {
        // No eta^2 guard in the laminar term (viscosity.hpp): r . grad W / r^2 is regular.
        const Real t = m_b * 4 * c.nu0 / kappa * rdotgrad / ((rho_a + rho_b) * r2);
        for (int k = 0; k < 2; ++k) acc_l[k] += t * ush[k];
        if (sps && c.sps_form == sphflume::SpsForm::eddy_laplacian) {
          // The eddy viscosity in the laminar operator, nu_t,ab = (nu_t,a + nu_t,b)/2, walls 0.
          const Real nu_ab = (o.nu_t[a] + (fluid(b) ? o.nu_t[b] : 0)) / 2;
          const Real te = m_b * 4 * nu_ab / kappa * rdotgrad / ((rho_a + rho_b) * r2);
          for (int k = 0; k < 2; ++k) acc_s[k] += te * ush[k];
        } else if (sps) {
          Real txx = o.sps[3 * a], txy = o.sps[3 * a + 1], tyy = o.sps[3 * a + 2];
          if (fluid(b)) txx += o.sps[3 * b], txy += o.sps[3 * b + 1], tyy += o.sps[3 * b + 2];
          acc_s[0] += m_b * (txx * grad[0] + txy * grad[1]);
          acc_s[1] += m_b * (txy * grad[0] + tyy * grad[1]);
        }
      } else if (c.viscosity == ViscosityKind::artificial) {
        const Real vr = ush[0] * rx + ush[1] * ry;
        if (vr < 0) {
          const Real mu = h * vr / (r2 + eta2);
          const Real pi_ab = -c.alpha * c.c0 * mu / ((rho_a + rho_b) / 2);
          for (int k = 0; k < 2; ++k) acc_art[k] += -m_b * pi_ab * grad[k];
        }
      }
      vmax = std::max(vmax, std::abs(uab[0] * rx + uab[1] * ry) / (r2 + eta2));
      if (!fluid(b))
        for (int k = 0; k < 2; ++k)
          o.wall_acc[2 * a + k] += (acc_p[k] - before_p[k]) + (acc_l[k] - before_l[k]) +
                                   (acc_art[k] - before_art[k]) + (acc_s[k] - before_s[k]);
    }
    for (int k = 0; k < 2; ++k)
      o.acc[2 * a + k] = (k == 0 ? gx : gy) + acc_p[k] + acc_l[k] + acc_art[k] + acc_s[k];
    o.drho[a] = cont + diff;
    o.visc_dt[a] = vmax;
    auto mag = [](const Real* v) { return std::sqrt(v[0] * v[0] + v[1] * v[1]); };
    o.max_pressure = std::max(o.max_pressure, mag(acc_p));
    o.max_laminar = std::max(o.max_laminar, mag(acc_l));
    o.max_artificial = std::max(o.max_artificial, mag(acc_art));
    o.max_sps = std::max(o.max_sps, mag(acc_s));
    o.max_continuity = std::max(o.max_continuity, std::abs(cont));
    o.max_diffusion = std::max(o.max_diffusion, std::abs(diff));
    o.max_hydrostatic_correction = std::max(o.max_hydrostatic_correction, std::abs(hyd));
  }
  if (c.bed == sphflume::BedModel::wall_function) {
    const std::vector<Real> ax = wall_function_acceleration(c, in);
    for (std::size_t i = 0; i < n; ++i) {
      o.acc[2 * i] += ax[i];
      o.wall_acc[2 * i] += ax[i];
    }
  }
  return o;
}

}  // namespace ref
