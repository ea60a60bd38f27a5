// A rough bed that needs no calibration: the law of the wall applied locally
// (flume.bed = "wall_function"; the paper's ghost velocity is flume.bed = "ghost_velocity").
//
// The paper's bed transmits its shear through the laminar and SPS pair terms between the fluid
// and the bed particles, tuned by one ghost velocity u_g per case and resolution. Here the bed
// stress is set by the law of the wall from the flow itself, node by node along the bed (1, 2),
// and the bed is made to transmit it in one of two forms (flume.wall_function_form):
// - "ghost_velocity" (default, 3a): the bed particles' ghost velocity is set per node, every
//   step, so that the bed's own pair terms transmit the law's stress: the paper's near-bed
//   numerics, with u_g found in the run instead of by trial runs;
// - "force" (3b): the stress as a force on the near-bed fluid, with the shear pair terms between
//   fluid and bed switched off (the bed still acts through its pressure, and the SPS
//   strain-rate pass still sees it at its true velocity 0).
//
// 1. Reference velocity. The bed is cut streamwise into N nodes x_k = x_min + (k + 1/2) D,
//    D = L/N (L = x_max - x_min, N = round(L / spacing)). Each fluid particle i at height
//    d_i = y_i - bed_y above the numerical bed shares its weight between its two nearest nodes
//    linearly (cloud in cell, c_ik, periodic in the periodic flume, held at the ends
//    otherwise). The particles in the reference band |d_i - y_r| < b give node k the mean
//    U_k = sum c_ik u_i / sum c_ik. It is filtered in time, once per step (after the step,
//    for the next one):
//        Ubar_k <- Ubar_k + (1 - exp(-dt / T_f)) (U_k - Ubar_k),
//    and a node without a particle in its band keeps its last value.
// 2. Law of the wall (physics.md §7, paper eqs. 12-13), averaged over the same band:
//        Ubar_k = u_tau [ (1/kappa) <ln((y + Dy) / ks)>_band + B(u_tau ks / nu) ],
//        <ln((y + Dy)/ks)>_band = [G(y_r + b) - G(y_r - b)] / 2b,  G(y) = (y + Dy)(ln((y + Dy)/ks) - 1),
//    with the offset Dy of the reference bed below the numerical bed and B(Re*) of the
//    smooth, transitional and rough regimes at the local Re* = |u_tau| ks / nu. The right
//    side is not monotone in u_tau (B jumps by -0.33 at Re* = 5), so the root is bracketed and
//    bisected to 1e-12 relative. The bed stress is tau_k = rho0 u_tau,k |u_tau,k|, against
//    the flow.
// 3a. Ghost form. The stress the bed transmitted in the step's last rates evaluation, per node,
//    T_k = -sum_i c_ik m_i a^bed_i,x / D (a^bed: the acceleration of fluid i due to the bed
//    particles, pressure and shear), filtered as Ubar_k; then integral control:
//        u_g,k <- u_g,k + dt/T_c (Tbar_k - tau_k) / (rho0 G_k),   G_k = kappa |u_tau,k| / 2,
//    G_k the conductance of the log layer at the first particle row, -dT/du_g / rho0 (measured
//    with frozen particles on H50s2ks10: 0.0074 and 0.0090 m/s at dp = 4 and 3 mm, against
//    kappa u* / 2 = 0.0064), so that T follows tau within about T_c = 0.2 s
//    (flume.wall_function_response). The bed particles get u_g interpolated linearly between
//    the nodes. In steady uniform flow the bed force balances gravity, T = rho0 g H s, so the
//    band's mean velocity is the law's at u_tau = u*: the profile is anchored to the law.
// 3b. Force form. tau_k D is spread over the near-bed fluid of node k with the weight
//    phi_i = V_i gamma(d_i), gamma(d) = the fraction of a particle's kernel support that lies
//    inside a flat bed at distance d below it, i.e. the way the bed's own pair terms reach into
//    the fluid (zero from d = 2h on):
//        a_i,x -= sum_k c_ik tau_k D gamma(d_i) / (rho_i S_k),   S_k = sum_j c_jk V_j gamma(d_j),
//    so that the force on the fluid of node k is exactly -tau_k D, whatever the particles'
//    disorder. It is recomputed at each of the step's two rates evaluations from the particles'
//    positions then, with the step's tau_k.
//
// Choices, and why (measured on H50s2ks10, periodic 4 H, 8 s; README "Wall function"):
// - The ghost form. Both forms anchor the band to the law, but the force form lets the
//   near-bed rows slip (the first row ran at 2.1-3.7 times the log law's velocity, against
//   2.2-3.0 with the ghost form) and had larger main-zone errors at dp = 4 and 3 mm (4.4 and
//   3.5 % against 2.8 and 2.6 %); the ghost form gives at each dp what the calibrated u_g
//   gives, and its nodes end at the calibrated u_g itself at dp = 2 mm (+0.0316 against
//   +0.032 m/s), without the trial runs.
// - The band: the main zone, y_r = 0.5 H, b = 0.3 H (flume.wall_function_height and
//   flume.wall_function_band, in H). A band one dp wide at 0.2 H anchors the profile near
//   the bed, and above it the profile follows the SPS model's shape, which is resolution
//   dependent: at dp = 3 and 2 mm about a third of the stress is carried by the pressure term
//   across the disordered particles rather than by the SPS stress, du/dy is 0.65-0.8 of the
//   log law's and the surface runs slow whatever the bed. With the near-bed band the
//   near-surface MRE was 3.7 / 4.4 / 2.2 % at dp = 4 / 3 / 2 mm, with the main-zone band
//   1.8 / 4.1 / 1.8 % (the near-bed band's depth mean was closer, +0.7 % at dp = 3 and 2 mm);
//   the near-bed particles are also the ones the bed treatment itself disturbs.
// - Dy = 0 by default (flume.wall_function_offset = false): the law the profiles are judged
//   against (physics.md §10 as the probes evaluate it); with the paper's 0.25 ks the main
//   zone's mean sits above that law by u*/kappa <ln((y + Dy)/y)>, 2.6 % at ks = 10 mm, H = 50 mm.
// - D = H (flume.wall_function_spacing, in H): local on the scale of the flow's largest eddies,
//   with about 0.6 (H/dp)^2 particles per node in the band.
// - T_f = 0.1 s (flume.wall_function_filter): a node's instantaneous mean carries the
//   particles' turbulent noise; the flow answers a change in the bed stress over H/u* ~ 1-3 s
//   on the paper's grid, so a filter 10-30 times shorter removes the noise without a lag that
//   matters.
// The filtered velocities are the wall function's state: they are checkpointed and restored,
// so a restart stays exact. All sums run serially in particle order, so the result does not
// depend on the thread count.
#pragma once

#include <sphflume/core/config.hpp>
#include <sphflume/core/particles.hpp>

#include <vector>

namespace sphflume::boundaries {

// B(Re*) of physics.md §7 (paper eq. 13): smooth, transitional and fully rough.
Real log_law_constant(Real re_star);

// u / u_tau of the law of the wall averaged over heights y_lo..y_hi above the numerical bed
// (y_lo = y_hi: at that height).
Real log_law_ratio(Real y_lo, Real y_hi, Real offset, Real ks, Real nu, Real kappa, Real u_tau);

// The u_tau (sign of u) for which the band mean of the law of the wall is u.
Real friction_velocity(Real u, Real y_lo, Real y_hi, Real offset, Real ks, Real nu, Real kappa);

class WallFunction {
 public:
  explicit WallFunction(const Config& c);

  // At the start of the run: the filter at the initial velocities, the nodes' ghost velocities
  // at the bed particles' own.
  void start(const ParticleView& v);
  // Once per step, after it (dt: the step's): the reference velocities and bed stresses for the
  // next step, and in the ghost-velocity form the bed particles' ghost velocities.
  void update(const ParticleView& v, Real dt);
  // Each rates evaluation: adds the bed shear to acc (and to wall_acc when recorded).
  void apply(const ParticleView& v, bool parallel);
  // The streamwise acceleration apply() gives each particle (0 for walls), for the stress probe.
  void accelerations(const ParticleView& v, std::vector<Real>& ax);

  // gamma(d): the fraction of the kernel support of a particle at height d above the bed that
  // lies inside the bed (1/2 at d = 0, 0 from d = 2h on).
  Real bed_fraction(Real d) const;
  Real spacing() const { return spacing_; }
  Index nodes() const { return static_cast<Index>(x_.size()); }
  const std::vector<Real>& node_x() const { return x_; }
  const std::vector<Real>& node_velocity() const { return ubar_; }  // filtered U_k [m/s]
  const std::vector<Real>& node_friction_velocity() const { return u_tau_; }  // [m/s]
  const std::vector<Real>& node_stress() const { return tau_; }  // rho0 u_tau |u_tau| [Pa]
  // Ghost-velocity form: the filtered stress the bed's pair terms transmit [Pa] and u_g [m/s].
  const std::vector<Real>& node_transmitted_stress() const { return tbar_; }
  const std::vector<Real>& node_ghost_velocity() const { return ug_; }
  bool ghost_form() const { return ghost_; }

  // Checkpoint: the filtered velocities, the filtered transmitted stresses and the ghost
  // velocities of the nodes, then the two start flags.
  std::vector<Real> state() const;
  void set_state(const std::vector<Real>& s);

 private:
  // Node weights of particle i: nodes k0, k1 and their weights.
  void cic(Real x, Index& k0, Index& k1, Real& c0, Real& c1) const;
  void sample(const ParticleView& v, Real dt);   // the band means, filtered; u_tau and tau
  void control(const ParticleView& v, Real dt);  // ghost form: u_g of the nodes
  void set_bed_velocity(const ParticleView& v) const;  // u_g of the nodes onto the bed particles
  void weights(const ParticleView& v);  // S_k at the particles' current positions
  // sum_k += c_ik x_i (and weight_k += c_ik) over the particles i for which value(i, x_i) holds.
  template <class Value>
  void deposit(const ParticleView& v, Value value, std::vector<Real>& sum,
               std::vector<Real>* weight) const;
  Real acceleration(const ParticleView& v, Index i) const;  // after weights()

  Real x_min_ = 0, spacing_ = 0, bed_y_ = 0, y_r_ = 0, band_ = 0, filter_ = 0;
  Real offset_ = 0, ks_ = 0, nu_ = 0, kappa_ = 0, rho0_ = 0, support_ = 0, response_ = 0;
  bool periodic_ = false, ghost_ = true, started_ = false, controlled_ = false;
  std::vector<Real> x_, ubar_, tbar_, ug_, u_tau_, tau_, norm_;
  template <class K>
  void tabulate(const K& kernel);
  static constexpr std::size_t kTableSize = 513;
  std::vector<Real> gamma_table_, slope_table_;  // gamma and dgamma/dd at d = 2h j / (size - 1)
};

}  // namespace sphflume::boundaries
