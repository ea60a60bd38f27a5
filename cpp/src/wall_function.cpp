#include <sphflume/boundaries/wall_function.hpp>
#include <sphflume/kernels/cubic_spline.hpp>
#include <sphflume/kernels/wendland_c2.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace sphflume::boundaries {

Real log_law_constant(Real re_star) {
  // Smooth below Re* = 5 (B -> -inf as Re* -> 0: the smooth law's u+ = 2.5 ln y+ + 5.5).
  if (re_star < 5) return Real(5.5) + Real(2.5) * std::log(std::max(re_star, Real(1e-300)));
  if (re_star <= 70) {
    const Real l = std::log(re_star);
    return Real(8.5) + (Real(2.5) * l - 3) * std::exp(Real(-0.121) * std::pow(l, Real(2.42)));
  }
  return Real(8.5);
}

Real log_law_ratio(Real y_lo, Real y_hi, Real offset, Real ks, Real nu, Real kappa,
                   Real u_tau) {
  // Mean of ln((y + offset)/ks) over [y_lo, y_hi]: [G(y_hi) - G(y_lo)] / (y_hi - y_lo) with
  // G(y) = (y + offset)(ln((y + offset)/ks) - 1); the point value when the band is empty.
  auto G = [&](Real y) { return (y + offset) * (std::log((y + offset) / ks) - 1); };
  const Real mean_ln = y_hi > y_lo ? (G(y_hi) - G(y_lo)) / (y_hi - y_lo)
                                   : std::log((y_lo + offset) / ks);
  return mean_ln / kappa + log_law_constant(std::abs(u_tau) * ks / nu);
}

Real friction_velocity(Real u, Real y_lo, Real y_hi, Real offset, Real ks, Real nu,
                       Real kappa) {
  const Real speed = std::abs(u);
  if (!(speed > 0)) return 0;
  // g(t) = t f(t) - |u| is -|u| at t = 0 (t ln t -> 0 on the smooth branch) and grows without
  // bound; f jumps at Re* = 5 and 70, so bisect a bracket rather than iterate.
  auto g = [&](Real t) {
    return t * log_law_ratio(y_lo, y_hi, offset, ks, nu, kappa, t) - speed;
  };
  Real lo = 0, hi = speed;
  for (int i = 0; i < 200 && g(hi) < 0; ++i) hi *= 2;
  if (g(hi) < 0) throw std::runtime_error("wall function: no friction velocity for u = " +
                                          std::to_string(u));
  for (int i = 0; i < 200 && hi - lo > Real(1e-12) * hi; ++i) {
    const Real mid = (lo + hi) / 2;
    (g(mid) < 0 ? lo : hi) = mid;
  }
  return std::copysign((lo + hi) / 2, u);
}

namespace {

// W1(z) = int W(sqrt(x^2 + z^2)) dx over the support: the kernel integrated along a line at
// distance z, by Simpson's rule (2000 intervals; the integrand is C^3 at the support's edge, so
// the error is ~1e-13 of W1).
template <class K>
Real line_integral(const K& kernel, Real z) {
  const Real R = kernel.support;
  const Real xm = std::sqrt(std::max(Real(0), R * R - z * z));
  if (!(xm > 0)) return 0;
  const int n = 2000;
  const Real dx = xm / n;
  Real s = kernel.w(std::abs(z)) + kernel.w(R);
  for (int i = 1; i < n; ++i) s += (i % 2 ? 4 : 2) * kernel.w(std::sqrt(i * dx * i * dx + z * z));
  return 2 * s * dx / 3;
}

}  // namespace

template <class K>
void WallFunction::tabulate(const K& kernel) {
  // gamma(d) = int_{z > d} W1(z) dz, tabulated with its derivative -W1(d) at table_size
  // heights; bed_fraction() interpolates by cubic Hermite (error ~1e-13).
  const std::size_t m = kTableSize;
  const Real step = support_ / static_cast<Real>(m - 1);
  std::vector<Real> w1(2 * m - 1);  // W1 at half steps
  for (std::size_t k = 0; k < w1.size(); ++k)
    w1[k] = line_integral(kernel, static_cast<Real>(k) * step / 2);
  gamma_table_.assign(m, 0);
  slope_table_.assign(m, 0);
  for (std::size_t k = m - 1; k-- > 0;) {
    gamma_table_[k] = gamma_table_[k + 1] + step / 6 * (w1[2 * k] + 4 * w1[2 * k + 1] + w1[2 * k + 2]);
  }
  for (std::size_t k = 0; k < m; ++k) slope_table_[k] = -w1[2 * k];
}

WallFunction::WallFunction(const Config& c)
    : x_min_(c.x_min), bed_y_(c.bed_y), y_r_(c.wall_function_height),
      band_(c.wall_function_band > 0 ? c.wall_function_band : c.dp),
      filter_(c.wall_function_filter), offset_(c.wall_function_offset), ks_(c.roughness),
      nu_(c.nu0), kappa_(c.kappa), rho0_(c.rho0), support_(c.support()),
      response_(c.wall_function_response), periodic_(c.periodic_x),
      ghost_(c.wall_function_form == WallFunctionForm::ghost_velocity) {
  const Real L = c.x_max - c.x_min;
  const auto n = static_cast<Index>(std::max<Real>(1, std::round(L / c.wall_function_spacing)));
  spacing_ = L / static_cast<Real>(n);
  x_.resize(n);
  for (Index k = 0; k < n; ++k) x_[k] = x_min_ + (static_cast<Real>(k) + Real(0.5)) * spacing_;
  ubar_.assign(n, 0);
  tbar_.assign(n, 0);
  ug_.assign(n, 0);
  u_tau_.assign(n, 0);
  tau_.assign(n, 0);
  norm_.assign(n, 0);
  if (c.kernel == KernelKind::wendland_c2) tabulate(kernels::WendlandC2(c));
  else tabulate(kernels::CubicSpline(c));
}

void WallFunction::cic(Real x, Index& k0, Index& k1, Real& c0, Real& c1) const {
  const Index n = nodes();
  const Real s = (x - x_min_) / spacing_ - Real(0.5);
  Real fl = std::floor(s);
  Real f = s - fl;
  auto k = static_cast<Index>(fl);
  if (periodic_) {
    k0 = ((k % n) + n) % n;
    k1 = (k0 + 1) % n;
  } else if (k < 0) {
    k0 = k1 = 0;
    f = 0;
  } else if (k >= n - 1) {
    k0 = k1 = n - 1;
    f = 0;
  } else {
    k0 = k;
    k1 = k + 1;
  }
  c0 = 1 - f;
  c1 = f;
}

Real WallFunction::bed_fraction(Real d) const {
  if (!(d < support_)) return 0;
  const Real step = support_ / static_cast<Real>(kTableSize - 1);
  const Real pos = std::max(Real(0), d) / step;
  const auto j = std::min(static_cast<std::size_t>(pos), kTableSize - 2);
  const Real t = pos - static_cast<Real>(j), t2 = t * t, t3 = t2 * t;
  return (2 * t3 - 3 * t2 + 1) * gamma_table_[j] + (t3 - 2 * t2 + t) * step * slope_table_[j] +
         (-2 * t3 + 3 * t2) * gamma_table_[j + 1] + (t3 - t2) * step * slope_table_[j + 1];
}

namespace {
bool is_fluid(const ParticleView& v, Index i) {
  return v.kind[i] == static_cast<std::int64_t>(Kind::fluid);
}
}  // namespace

template <class Value>
void WallFunction::deposit(const ParticleView& v, Value value, std::vector<Real>& sum,
                           std::vector<Real>* weight) const {
  std::fill(sum.begin(), sum.end(), Real(0));
  if (weight != nullptr) std::fill(weight->begin(), weight->end(), Real(0));
  for (Index i = 0; i < v.n; ++i) {
    Real x = 0;
    if (!value(i, x)) continue;
    Index k0, k1;
    Real c0, c1;
    cic(v.pos[2 * i], k0, k1, c0, c1);
    sum[k0] += c0 * x;
    sum[k1] += c1 * x;
    if (weight != nullptr) {
      (*weight)[k0] += c0;
      (*weight)[k1] += c1;
    }
  }
}

void WallFunction::sample(const ParticleView& v, Real dt) {
  const Index n = nodes();
  std::vector<Real> num(n), den(n);
  // The band [y_r - b, y_r + b], every fluid particle in it with the same weight.
  deposit(v, [&](Index i, Real& u) {
    if (!is_fluid(v, i) || !(std::abs(v.pos[2 * i + 1] - bed_y_ - y_r_) < band_)) return false;
    u = v.vel[2 * i];
    return true;
  }, num, &den);
  const Real alpha = (!started_ || filter_ <= 0) ? Real(1) : 1 - std::exp(-dt / filter_);
  for (Index k = 0; k < n; ++k) {
    if (den[k] > 0) ubar_[k] += alpha * (num[k] / den[k] - ubar_[k]);
    u_tau_[k] = friction_velocity(ubar_[k], y_r_ - band_, y_r_ + band_, offset_, ks_, nu_, kappa_);
    tau_[k] = rho0_ * u_tau_[k] * std::abs(u_tau_[k]);
  }
  started_ = true;
}

void WallFunction::start(const ParticleView& v) {
  sample(v, 0);
  if (!ghost_) return;
  // The nodes' ghost velocities start at the bed particles' own (the case's u_g).
  const Index n = nodes();
  std::vector<Real> num(n), den(n);
  deposit(v, [&](Index i, Real& u) {
    u = v.wall_vel[2 * i];
    return !is_fluid(v, i);
  }, num, &den);
  for (Index k = 0; k < n; ++k) ug_[k] = den[k] > 0 ? num[k] / den[k] : 0;
  set_bed_velocity(v);
}

void WallFunction::update(const ParticleView& v, Real dt) {
  sample(v, dt);
  if (ghost_) control(v, dt);
}

void WallFunction::control(const ParticleView& v, Real dt) {
  // The stress the bed's pair terms transmitted in the step's last rates evaluation: the
  // streamwise force of the bed particles on the fluid of each node, per unit bed length.
  const Index n = nodes();
  std::vector<Real> force(n);
  deposit(v, [&](Index i, Real& f) {
    f = -v.mass[i] * v.wall_acc[2 * i];
    return is_fluid(v, i);
  }, force, nullptr);
  const Real alpha = (!controlled_ || filter_ <= 0) ? Real(1) : 1 - std::exp(-dt / filter_);
  for (Index k = 0; k < n; ++k) {
    tbar_[k] += alpha * (force[k] / spacing_ - tbar_[k]);
    // d tau_bed / d u_g ~ -rho0 G with G ~ kappa u_tau / 2, the conductance of the log layer
    // at the first particle row (measured: 0.0074 and 0.0090 m/s at dp = 4 and 3 mm on
    // H50s2ks10, where kappa u* / 2 = 0.0064); integral control at the rate 1 / T_c.
    const Real g = kappa_ / 2 * std::max({std::abs(u_tau_[k]), Real(0.01) * std::abs(ubar_[k]),
                                          Real(1e-4)});
    if (controlled_) ug_[k] += dt / response_ * (tbar_[k] - tau_[k]) / (rho0_ * g);
  }
  controlled_ = true;
  set_bed_velocity(v);
}

void WallFunction::set_bed_velocity(const ParticleView& v) const {
  for (Index i = 0; i < v.n; ++i) {
    if (is_fluid(v, i)) continue;
    Index k0, k1;
    Real c0, c1;
    cic(v.pos[2 * i], k0, k1, c0, c1);
    v.wall_vel[2 * i] = c0 * ug_[k0] + c1 * ug_[k1];
  }
}

void WallFunction::weights(const ParticleView& v) {
  deposit(v, [&](Index i, Real& w) {
    if (!is_fluid(v, i)) return false;
    w = v.mass[i] / v.rho[i] * bed_fraction(v.pos[2 * i + 1] - bed_y_);
    return w > 0;
  }, norm_, nullptr);
}

Real WallFunction::acceleration(const ParticleView& v, Index i) const {
  if (!is_fluid(v, i)) return 0;
  const Real gm = bed_fraction(v.pos[2 * i + 1] - bed_y_);
  if (!(gm > 0)) return 0;
  Index k0, k1;
  Real c0, c1;
  cic(v.pos[2 * i], k0, k1, c0, c1);
  Real f = 0;
  if (norm_[k0] > 0) f += c0 * tau_[k0] / norm_[k0];
  if (norm_[k1] > 0) f += c1 * tau_[k1] / norm_[k1];
  return -f * spacing_ * gm / v.rho[i];
}

void WallFunction::accelerations(const ParticleView& v, std::vector<Real>& ax) {
  weights(v);
  ax.resize(static_cast<std::size_t>(v.n));
  for (Index i = 0; i < v.n; ++i) ax[i] = acceleration(v, i);
}

void WallFunction::apply(const ParticleView& v, [[maybe_unused]] bool parallel) {
  weights(v);
  const Index n = v.n;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) if (parallel)
#endif
  for (Index i = 0; i < n; ++i) {
    const Real a = acceleration(v, i);
    v.acc[2 * i] += a;
    if (v.wall_acc != nullptr) v.wall_acc[2 * i] += a;
  }
}

std::vector<Real> WallFunction::state() const {
  std::vector<Real> s(ubar_);
  s.insert(s.end(), tbar_.begin(), tbar_.end());
  s.insert(s.end(), ug_.begin(), ug_.end());
  s.push_back(started_ ? 1 : 0);
  s.push_back(controlled_ ? 1 : 0);
  return s;
}

void WallFunction::set_state(const std::vector<Real>& s) {
  const std::size_t n = ubar_.size();
  if (s.size() != 3 * n + 2)
    throw std::invalid_argument("wall function state has " + std::to_string(s.size()) +
                                " values, expected " + std::to_string(3 * n + 2) +
                                " (three per node and two flags)");
  for (Real u : s)
    if (!std::isfinite(u)) throw std::invalid_argument("wall function state must be finite");
  std::copy(s.begin(), s.begin() + n, ubar_.begin());
  std::copy(s.begin() + n, s.begin() + 2 * n, tbar_.begin());
  std::copy(s.begin() + 2 * n, s.begin() + 3 * n, ug_.begin());
  started_ = s[3 * n] != 0;
  controlled_ = s[3 * n + 1] != 0;
  for (std::size_t k = 0; k < ubar_.size(); ++k) {
    u_tau_[k] = friction_velocity(ubar_[k], y_r_ - band_, y_r_ + band_, offset_, ks_, nu_, kappa_);
    tau_[k] = rho0_ * u_tau_[k] * std::abs(u_tau_[k]);
  }
}

}  // namespace sphflume::boundaries
