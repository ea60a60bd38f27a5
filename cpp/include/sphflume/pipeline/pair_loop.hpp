// The one generic neighbour loop of the engine, and the strain-rate pass of the SPS model.
//
// Gather only: each particle a sums over its own neighbours b and writes only its own
// entries. Options are template policies; a disabled option is an empty type removed by
// `if constexpr` (design.md §3).
//
// Fluid a:  drho_a/dt = sum_b m_b u_ab . grad_a W_ab + D_a           (physics.md §4.1)
//           du_a/dt  = pressure + shear terms + g                     (physics.md §4.2)
// Wall a (DBC only): drho_a/dt = sum_{b fluid} m_b u_ab . grad_a W_ab, the wall's true
//           velocity in u_ab, so the bed never leaks mass.
//
// Speed (issue: three times DualSPHysics). The loops read the step's neighbour list
// (neighbour_list.hpp) instead of scanning cells, and the per-particle quantities prepared by
// the equation-of-state stage (physics::Prepared), so that a pair costs one division and one
// square root. The inner loop over a particle's list has no branch: beyond the support (the
// list's skin) the kernel gradient is exactly 0, and so is every term, so `omp simd` runs it
// four pairs at a time (AVX2). The order of a particle's sum is then fixed by the build (its
// list and the SIMD width), not by the thread that computes it, so the outer loop may be
// scheduled dynamically: results stay bitwise identical for any thread count, and a thread
// that the OS deschedules (a busy second core) no longer holds the others at the barrier for
// a whole static share.
#pragma once

#include <sphflume/core/particles.hpp>
#include <sphflume/neighbours/neighbour_list.hpp>
#include <sphflume/physics/pair.hpp>
#include <sphflume/physics/turbulence_sps.hpp>

#if defined(SPHFLUME_HAVE_OPENMP)
#include <omp.h>
#endif

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <thread>
#include <type_traits>
#include <vector>

#if defined(SPHFLUME_HAVE_OPENMP)
#define SPHFLUME_PRAGMA(x) _Pragma(#x)
#define SPHFLUME_OMP_FOR(clauses) SPHFLUME_PRAGMA(omp parallel for schedule(dynamic, 64) clauses)
#define SPHFLUME_SIMD(clauses) SPHFLUME_PRAGMA(omp simd clauses)
#else
#define SPHFLUME_OMP_FOR(clauses)
#define SPHFLUME_SIMD(clauses)
#endif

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
  Real gx = 0, gy = 0;          // body force
  Real eta2 = 0;                // singularity guard
  Real wall_shear = 1;          // 0: no shear pair terms with walls (the wall function's bed)
  bool wall_continuity = true;  // DBC: walls carry the continuity equation
  bool parallel = true;         // run the loop on all OpenMP threads
  // Lagged SPS stress (Config::sps_lagged): the eddy viscosity and C_I dl^2 of the tau this
  // pass writes for the next evaluation (ParticleView::sps_next).
  turbulence::EddyViscosity eddy;
  Real ci_dl2 = 0;

  PairTerms() = default;
  explicit PairTerms(const Config& c)
      : kernel(c), diffusion(c), viscosity(c), pressure(c), gx(c.gravity[0]), gy(c.gravity[1]),
        eta2(c.eta2()), wall_shear(c.bed == BedModel::wall_function && c.wall_function_form == WallFunctionForm::force ? 0 : 1),
        wall_continuity(c.wall_pressure == WallPressureKind::dbc), eddy(c),
        ci_dl2(c.ci * c.sps_filter() * c.sps_filter()) {}
};

// The target's part of a pair (a's own quantities), read once per a.
struct Target {
  Real x, y, ux, uy, rho, inv_rho, p, p_rho2, txx = 0, txy = 0, tyy = 0;
};

using Col = physics::Prepared::Col;

template <class V>
inline Target target_of(const physics::Prepared& pr, Index a) {
  const Real* r = pr.row(a);
  Target t{};
  t.x = r[Col::x];
  t.y = r[Col::y];
  t.ux = r[Col::ux];
  t.uy = r[Col::uy];
  t.rho = r[Col::rho];
  t.inv_rho = r[Col::inv_rho];
  t.p = r[Col::p];
  t.p_rho2 = r[Col::p_rho2];
  if constexpr (V::sps) {
    t.txx = r[Col::txx];
    t.txy = r[Col::txy];
    t.tyy = r[Col::tyy];
  }
  return t;
}

// Everything a pair term sees of pair (a, b), r_ab given (minimum image). Shared by the rates
// loop and the stress-flux probe, so both see exactly the same pair. Built field by field
// inside the loop (no copy of a whole struct), which keeps the loop vectorisable.
// kUnit (the symmetric loop): the pair per unit mass of b, m_b = 1 and V_b = 1 / rho_b, so
// that the same terms serve a (times m_b) and b (times -m_a); b is fluid.
template <class V, class K, bool kUnit = false>
SPHFLUME_INLINE void fill_pair(physics::Pair& q, const K& kernel, Real eta2, Real wall_shear,
                      const Target& a, const Real* base, Index ib, Real rx, Real ry) {
  // rb[c] written as base[ib + c], an offset from one base pointer, which the vectoriser turns
  // into gathers (through a row pointer it does not).
  const auto rb = [base, ib](std::size_t c) { return base[ib + static_cast<Index>(c)]; };
  q.rx = rx;
  q.ry = ry;
  q.r2 = rx * rx + ry * ry;
  const Real fac = kernel.fac(std::sqrt(q.r2));
  q.fac = fac;
  q.gx = fac * rx;
  q.gy = fac * ry;
  q.rdotgrad = fac * q.r2;
  q.m_b = kUnit ? Real(1) : rb(Col::m);
  q.rho_a = a.rho;
  q.inv_rho_a = a.inv_rho;
  q.p_a = a.p;
  q.p_rho2_a = a.p_rho2;
  q.rho_b = rb(Col::rho);
  q.vol_b = kUnit ? rb(Col::inv_rho) : rb(Col::vol);
  q.p_b = rb(Col::p);
  q.p_rho2_b = rb(Col::p_rho2);
  q.fluid_b = kUnit ? Real(1) : rb(Col::fluid);
  // Exactly m_b for a fluid neighbour, and for a wall unless wall_shear = 0.
  q.ms_b = kUnit ? Real(1) : q.m_b * (q.fluid_b + (1 - q.fluid_b) * wall_shear);
  // One division for both reciprocals: d = 1 / ((rho_a + rho_b)(r^2 + eta^2)).
  const Real rho_sum = q.rho_a + q.rho_b, r2eta = q.r2 + eta2;
  const Real d = 1 / (rho_sum * r2eta);
  q.inv_r2eta = rho_sum * d;
  q.inv_rho_sum = r2eta * d;
  q.uabx = a.ux - rb(Col::ux);
  q.uaby = a.uy - rb(Col::uy);
  q.usx = a.ux - rb(Col::ushx);
  q.usy = a.uy - rb(Col::ushy);
  if constexpr (V::sps) {
    q.txx_a = a.txx;
    q.txy_a = a.txy;
    q.tyy_a = a.tyy;
    q.txx_b = rb(Col::txx);
    q.txy_b = rb(Col::txy);
    q.tyy_b = rb(Col::tyy);
  }
}

struct FluidSums {
  Real ax = 0, ay = 0, wax = 0, way = 0, drho = 0, diff = 0, visc = 0;
  Real dudx = 0, dudy = 0, dvdx = 0, dvdy = 0;  // velocity gradient (kGradient only)
  Index np = 0;
};

// The sums of one fluid target over its neighbour list: the vectorised inner loop. With
// kGradient it also sums the velocity gradient of the SPS model exactly as
// compute_sps_stress does (same pair terms, same order): four multiply-adds per pair on
// quantities the pair already holds, in place of a second pass over the pairs.
// Entries [first, first + count) of a's row; count < 0: the whole row.
template <int kForm, bool kGradient, class K, class D, class V, class P>
FluidSums sum_fluid_pairs(const PairTerms<K, D, V, P>& t,
                          const physics::Prepared& pr, const NeighbourList& nl, Index a,
                          const Target& ta, Index first = 0, Index part = -1) {
  const Real r2max = t.kernel.support * t.kernel.support;
  const Real* offsets = nl.image_offsets();
  const NeighbourList::Entry* row = nl.row(a) + first;
  const Index count = part < 0 ? nl.count(a) : part;
  // Everything the loop reads besides the neighbour rows is a local, so that the vectoriser
  // sees plain gathers from one base pointer.
  const Real* base = pr.data();
  const Target tl = ta;
  const K kernel = t.kernel;
  const D diffusion = t.diffusion;
  const V viscosity = t.viscosity;
  const P pressure = t.pressure;
  const Real eta2 = t.eta2;
  const Real wall_shear = t.wall_shear;
  const Real off0 = offsets[0], off1 = offsets[1], off2 = offsets[2];
  Real ax = 0, ay = 0, wax = 0, way = 0, drho = 0, diff = 0, visc = 0;
  Real dudx = 0, dudy = 0, dvdx = 0, dvdy = 0;
  Index np = 0;
  SPHFLUME_SIMD(reduction(+ : ax, ay, wax, way, drho, diff, np, dudx, dudy, dvdx, dvdy) \
                reduction(max : visc))
  for (Index j = 0; j < count; ++j) {
    const NeighbourList::Entry e = row[j];
    const Index ib = NeighbourList::index(e) * Index(physics::Prepared::width);
    const unsigned code = NeighbourList::image(e);
    const Real off = code == 0 ? off0 : (code == 1 ? off1 : off2);
    const Real rx = (tl.x - base[ib + Col::x]) + off;
    const Real ry = tl.y - base[ib + Col::y];
    physics::Pair q;
    fill_pair<V>(q, kernel, eta2, wall_shear, tl, base, ib, rx, ry);
    const Real inside = q.r2 < r2max ? Real(1) : Real(0);
    drho += q.m_b * (q.uabx * q.gx + q.uaby * q.gy);
    if constexpr (D::active) diff += diffusion.template term<kForm>(q);
    const Real s = pressure.coef(q);
    Real dax = s * q.gx, day = s * q.gy;
    if constexpr (V::active) viscosity.add(q, dax, day);
    ax += dax;
    ay += day;
    const Real wall_b = 1 - q.fluid_b;
    wax += wall_b * dax;
    way += wall_b * day;
    visc = std::max(visc, inside * std::abs(q.uabx * rx + q.uaby * ry) * q.inv_r2eta);
    if constexpr (kGradient) {
      // As compute_sps_stress: grad W V_b = (fac V_b) r_ab, u_b(shear) - u_a = -(u_a - u_b).
      const Real f = q.fac * q.vol_b;
      const Real gvx = f * rx, gvy = f * ry;
      const Real du = -q.usx, dv = -q.usy;
      dudx += du * gvx;
      dudy += du * gvy;
      dvdx += dv * gvx;
      dvdy += dv * gvy;
    }
    np += q.r2 < r2max ? 1 : 0;
  }
  return {ax, ay, wax, way, drho, diff, visc, dudx, dudy, dvdx, dvdy, np};
}

// Calls f(std::integral_constant<int, form>) for the diffusion's form (density_diffusion.hpp):
// only Fourtakas has more than one, so only its loops are instantiated three times.
template <class D, class F>
decltype(auto) with_form(const D& diffusion, F&& f) {
  if constexpr (D::kind == DiffusionKind::fourtakas) {
    switch (diffusion.form()) {
      case D::kLong: return f(std::integral_constant<int, D::kLong>{});
      case D::kPow: return f(std::integral_constant<int, D::kPow>{});
      default: break;
    }
  }
  return f(std::integral_constant<int, 0>{});
}

// sum_fluid_pairs with the diffusion's form chosen here, outside the loop.
template <bool kGradient, class K, class D, class V, class P>
FluidSums fluid_sums(const PairTerms<K, D, V, P>& t, const physics::Prepared& pr,
                     const NeighbourList& nl, Index a, const Target& ta) {
  return with_form(t.diffusion, [&](auto form) {
    return sum_fluid_pairs<decltype(form)::value, kGradient>(t, pr, nl, a, ta);
  });
}

// The symmetric loop's per-particle sums (Prepared::sums): what a particle receives from its
// own pairs and from those of lower index, eight to a particle (one cache line) when the pass
// sums the velocity gradient (the lagged SPS stress), else the first four (half a line: the
// sums are read and written back once per evaluation, so at 1e5-1e6 particles every byte of
// them is a byte from memory). What a particle receives from its own pairs alone (the
// viscous bound, the wall part of the acceleration) its task writes to the rates at once
// (it went to a third array before). Both against the engine before (A/B, 6 rounds,
// 2026-12-24, benchmarks/results/bench_step_ab_sums_width.md): 1.06 at 1e5 and 1.03 at 1e6
// particles on one thread, 1.06 at 1e5 on two, 1.03 on the flume set (the third array
// alone), the small cases within the noise.
// The viscous time-step bound of a pair,
// max |u_ab . r_ab| / (r^2 + eta^2), is kept by the lower index alone: the time step takes
// the maximum over all particles, which is the maximum over all pairs either way, so a
// particle's visc_dt is the maximum over its own pairs (fluid b > a and walls) and the step
// is unchanged (tested).
namespace sums {
enum : std::size_t { ax, ay, drho, diff, dudx, dudy, dvdx, dvdy, width };
constexpr std::size_t narrow = dudx;  // without the velocity gradient
template <bool kGradient>
constexpr Index kWidth = Index(kGradient ? width : narrow);
}  // namespace sums

// A separation beyond any support [m]: the pair terms of a padding lane vanish exactly.
constexpr Real kFar = 1e10;

// The fluid pairs (a, b > a) of a's row, each evaluated once: a's part is summed and
// returned, b's part added to b's sums (Prepared::sums). A block of at most kBlock pairs
// runs in three loops: the pair terms per unit mass / volume of the other particle into small
// arrays (vectorised, nothing summed: with a's ten sums live as well the loop spilled a third
// of its instructions to the stack), a's sums over them (vectorised), and b's shares added
// one pair at a time.
template <int kForm, bool kGradient, class K, class D, class V, class P>
[[gnu::always_inline]] inline FluidSums sum_up_pairs(const PairTerms<K, D, V, P>& t,
                                                     const physics::Prepared& pr,
                                                     const NeighbourList& nl, Index a,
                                                     const Target& ta, Real* out) {
  constexpr Index kBlock = 32;  // pairs per block (a multiple of kLanes)
  constexpr Index kLanes = 4;
  using Entry = NeighbourList::Entry;
  const Real r2max = t.kernel.support * t.kernel.support;
  const Real* offsets = nl.image_offsets();
  const Entry* row = nl.row(a);
  const Index count = nl.up_count(a);
  const Real* base = pr.data();
  const Target tl = ta;
  const K kernel = t.kernel;
  const D diffusion = t.diffusion;
  const V viscosity = t.viscosity;
  const P pressure = t.pressure;
  const Real eta2 = t.eta2;
  const Real off0 = offsets[0], off1 = offsets[1], off2 = offsets[2];
  const Real* ra = pr.row(a);
  const Real m_a = ra[Col::m], vol_a = ra[Col::vol];
  Real ax = 0, ay = 0, drho = 0, diff = 0, visc = 0, np = 0;
  Real dudx = 0, dudy = 0, dvdx = 0, dvdy = 0;
  // Per pair: the terms per unit mass (acceleration, continuity) or volume (diffusion, the
  // velocity gradient) of the other particle, b's mass and volume, and the pair's own values.
  alignas(64) Real fx[kBlock], fy[kBlock], fc[kBlock], fda[kBlock], fdb[kBlock], fv[kBlock];
  alignas(64) Real f0[kBlock], f1[kBlock], f2[kBlock], f3[kBlock], fm[kBlock], fvol[kBlock];
  alignas(64) Real fin[kBlock];
  alignas(64) Index ibs[kBlock];
  alignas(64) Real offs[kBlock];
  const Entry self = static_cast<Entry>(a);
  for (Index j0 = 0; j0 < count; j0 += kBlock) {
    const Index m = std::min(kBlock, count - j0);
    const Entry* blk = row + j0;
    // Whole vectors: a lane past the row's end is a itself shifted far beyond the support,
    // whose every term is an exact zero (GCC leaves a loop of run-time length with a scalar
    // remainder, which for a row of ten pairs cost as much as its vector part). The entries
    // are decoded first into 64-bit row offsets and image shifts, so that the pair loop
    // handles doubles and 64-bit indices only and vectorises four lanes wide (with the 32-bit
    // entries inside, GCC vectorised eight wide and ran rows shorter than eight in scalar
    // code). A padding lane's entry is read in bounds (the list keeps slack after its last
    // row) and masked without a branch.
    const Index m4 = (m + kLanes - 1) / kLanes * kLanes;
    if (m4 % kLanes != 0) __builtin_unreachable();
    for (Index j = 0; j < m4; ++j) {
      const Entry read = blk[j];
      const Entry keep = Entry(0) - Entry(j < m);
      const Entry e = (read & keep) | (self & ~keep);
      const unsigned code = NeighbourList::image(e);
      ibs[j] = NeighbourList::index(e) * Index(physics::Prepared::width);
      offs[j] = j < m ? (code == 0 ? off0 : (code == 1 ? off1 : off2)) : kFar;
    }
    SPHFLUME_SIMD()
    for (Index j = 0; j < m4; ++j) {
      const Index ib = ibs[j];
      const Real rx = (tl.x - base[ib + Col::x]) + offs[j];
      const Real ry = tl.y - base[ib + Col::y];
      physics::Pair q;
      fill_pair<V, K, true>(q, kernel, eta2, Real(1), tl, base, ib, rx, ry);
      fm[j] = base[ib + Col::m];
      fvol[j] = base[ib + Col::vol];
      fin[j] = q.r2 < r2max ? Real(1) : Real(0);
      fc[j] = q.uabx * q.gx + q.uaby * q.gy;
      if constexpr (D::active) {
        Real da, db;
        diffusion.template both<kForm>(q, da, db);
        fda[j] = da;
        fdb[j] = db;
      }
      const Real s = pressure.coef(q);
      Real dax = s * q.gx, day = s * q.gy;
      if constexpr (V::active) viscosity.add(q, dax, day);
      fx[j] = dax;
      fy[j] = day;
      fv[j] = fin[j] * std::abs(q.uabx * rx + q.uaby * ry) * q.inv_r2eta;
      if constexpr (kGradient) {
        // (u_b - u_a) (x) W' r / r: a takes it times V_b, b times V_a.
        const Real gvx = q.fac * rx, gvy = q.fac * ry;
        const Real du = -q.usx, dv = -q.usy;
        f0[j] = du * gvx;
        f1[j] = du * gvy;
        f2[j] = dv * gvx;
        f3[j] = dv * gvy;
      }
    }
    SPHFLUME_SIMD(reduction(+ : ax, ay, drho, diff, np, dudx, dudy, dvdx, dvdy) \
                  reduction(max : visc))
    for (Index j = 0; j < m4; ++j) {
      const Real mb = fm[j], vb = fvol[j];
      ax += mb * fx[j];
      ay += mb * fy[j];
      drho += mb * fc[j];
      if constexpr (D::active) diff += vb * fda[j];
      visc = std::max(visc, fv[j]);
      if constexpr (kGradient) {
        dudx += vb * f0[j];
        dudy += vb * f1[j];
        dvdx += vb * f2[j];
        dvdy += vb * f3[j];
      }
      np += fin[j];
    }
    for (Index j = 0; j < m; ++j) {
      Real* o = out + NeighbourList::index(blk[j]) * sums::kWidth<kGradient>;
      o[sums::ax] += -m_a * fx[j];
      o[sums::ay] += -m_a * fy[j];
      o[sums::drho] += m_a * fc[j];
      if constexpr (D::active) o[sums::diff] += vol_a * fdb[j];
      if constexpr (kGradient) {
        o[sums::dudx] += vol_a * f0[j];
        o[sums::dudy] += vol_a * f1[j];
        o[sums::dvdx] += vol_a * f2[j];
        o[sums::dvdy] += vol_a * f3[j];
      }
    }
  }
  FluidSums r;
  r.ax = ax;
  r.ay = ay;
  r.drho = drho;
  r.diff = diff;
  r.visc = visc;
  r.dudx = dudx;
  r.dudy = dudy;
  r.dvdx = dvdx;
  r.dvdy = dvdy;
  r.np = static_cast<Index>(np);
  return r;
}

// One task of the symmetric loop: its particles' rows in order (see symmetric_rates), in a
// function of its own with sum_up_pairs inlined into it. Measured against the rows called
// one by one from the OpenMP region (A/B, 6 rounds, 2026-12-22): 1.04 times on the
// comparable case at 1 and 2 threads, 1.01 on the flume set; inlined into the region's
// outlined body instead, sum_up_pairs lost its vectorisation (1.4 times slower).
// Returns the pair evaluations within the support.
template <int kForm, bool kGradient, class K, class D, class V, class P>
Index symmetric_task(const PairTerms<K, D, V, P>& t, const ParticleView& v,
                     const physics::Prepared& pr, const NeighbourList& nl, const Index* tp,
                     Index k0, Index k1, Real* out) {
  Index fluid_pairs = 0;
  for (Index k = k0; k < k1; ++k) {
    const Index a = tp[k];
    const Target ta = target_of<V>(pr, a);
    const Index up = nl.up_count(a), walls = nl.wall_count(a);
    // Most fluid particles have no wall neighbour: no call for an empty part.
    const FluidSums u = sum_up_pairs<kForm, kGradient>(t, pr, nl, a, ta, out);
    FluidSums w;
    if (walls > 0) w = sum_fluid_pairs<kForm, kGradient>(t, pr, nl, a, ta, up, walls);
    Real* o = out + a * sums::kWidth<kGradient>;
    o[sums::ax] += u.ax + w.ax;
    o[sums::ay] += u.ay + w.ay;
    o[sums::drho] += u.drho + w.drho;
    o[sums::diff] += u.diff + w.diff;
    if constexpr (kGradient) {
      o[sums::dudx] += u.dudx + w.dudx;
      o[sums::dudy] += u.dudy + w.dudy;
      o[sums::dvdx] += u.dvdx + w.dvdx;
      o[sums::dvdy] += u.dvdy + w.dvdy;
    }
    // a's own (fluid_rates<true> leaves them): complete once its row is summed.
    v.visc_dt[a] = std::max(u.visc, w.visc);
    if (v.wall_acc != nullptr) {
      v.wall_acc[2 * a] = w.wax;
      v.wall_acc[2 * a + 1] = w.way;
    }
    fluid_pairs += 2 * u.np + w.np;
  }
  return fluid_pairs;
}

// A wall target: zero rates, and with DBC its continuity over its fluid neighbours (the
// list of a wall holds fluid neighbours only). Returns its pairs within the support.
template <class K, class D, class V, class P>
Index wall_rates(const PairTerms<K, D, V, P>& t, const ParticleView& v,
                 const physics::Prepared& pr, const NeighbourList& nl, Index a) {
  const Real r2max = t.kernel.support * t.kernel.support;
  const Real* offsets = nl.image_offsets();
  const NeighbourList::Entry* row = nl.row(a);
  const Index count = nl.count(a);
  const Real xa = v.pos[2 * a], ya = v.pos[2 * a + 1];
  const Real uax = v.vel[2 * a], uay = v.vel[2 * a + 1];
  v.acc[2 * a] = 0;
  v.acc[2 * a + 1] = 0;
  if (v.wall_acc != nullptr) v.wall_acc[2 * a] = v.wall_acc[2 * a + 1] = 0;
  v.visc_dt[a] = 0;
  if constexpr (V::sps) {
    if (v.sps_next != nullptr) {
      v.sps_next[3 * a] = v.sps_next[3 * a + 1] = v.sps_next[3 * a + 2] = 0;
      v.nu_t[a] = 0;
      if (v.nu_t_next != nullptr) v.nu_t_next[a] = 0;
    }
  }
  Real drho = 0;
  Index np = 0;
  if (t.wall_continuity) {
    const Real* base = pr.data();
    const K kernel = t.kernel;
    const Real off0 = offsets[0], off1 = offsets[1], off2 = offsets[2];
    SPHFLUME_SIMD(reduction(+ : drho, np))
    for (Index j = 0; j < count; ++j) {
      const NeighbourList::Entry e = row[j];
      const Index ib = NeighbourList::index(e) * Index(physics::Prepared::width);
      const unsigned code = NeighbourList::image(e);
      const Real off = code == 0 ? off0 : (code == 1 ? off1 : off2);
      const Real rx = (xa - base[ib + Col::x]) + off;
      const Real ry = ya - base[ib + Col::y];
      const Real r2 = rx * rx + ry * ry;
      const Real fac = kernel.fac(std::sqrt(r2));
      drho += base[ib + Col::m] *
              ((uax - base[ib + Col::ux]) * rx + (uay - base[ib + Col::uy]) * ry) * fac;
      np += r2 < r2max ? 1 : 0;
    }
  }
  v.drho[a] = drho;
  return np;
}

// A fluid target's rates from its sums; with the lagged SPS stress (gradient summed) the tau
// of the next evaluation, as compute_sps_stress forms it from the gradient. kOwnWritten: the
// viscous bound and the wall part of the acceleration are written already (symmetric_task).
template <bool kOwnWritten = false, class K, class D, class V, class P>
void fluid_rates(const PairTerms<K, D, V, P>& t, const ParticleView& v, Index a,
                 const Target& ta, const FluidSums& r) {
  if constexpr (V::sps) {
    if (v.sps_next != nullptr) {
      const Real sxx = r.dudx, syy = r.dvdy, two_sxy = r.dudy + r.dvdx;
      const Real s_abs = std::sqrt(2 * (sxx * sxx + syy * syy) + two_sxy * two_sxy);
      const Real nu_t = t.eddy.nu_t(s_abs, ta.y);
      v.nu_t[a] = nu_t;
      if (v.nu_t_next != nullptr) v.nu_t_next[a] = nu_t;
      turbulence::sps_stress(r.dudx, r.dudy, r.dvdx, r.dvdy, ta.rho, nu_t, t.ci_dl2,
                             v.sps_next + 3 * a);
    }
  }
  v.acc[2 * a] = t.gx + r.ax;
  v.acc[2 * a + 1] = t.gy + r.ay;
  v.drho[a] = r.drho + r.diff;
  if constexpr (!kOwnWritten) {
    if (v.wall_acc != nullptr) {
      v.wall_acc[2 * a] = r.wax;
      v.wall_acc[2 * a + 1] = r.way;
    }
    v.visc_dt[a] = r.visc;
  }
}

// Waits until another thread has marked a task done (acquire: its writes are then seen).
// Spins briefly, then yields the core, so that a waiting thread leaves a busy core to the
// thread it waits for.
inline void wait_done(const std::atomic<int>& flag) {
  for (int spins = 0; flag.load(std::memory_order_acquire) == 0; ++spins) {
    if (spins < 2048) {
#if defined(__x86_64__) || defined(__i386__)
      __builtin_ia32_pause();
#endif
    } else {
      std::this_thread::yield();
    }
  }
}

// The wavefront's tasks cut into one share per thread (symmetric_rates). Blocks are numbered
// along x, c = 0 .. B - 1 (B = ne + no; even block 2j is task j, odd block 2j + 1 task ne + j),
// and share k holds blocks [c_k, c_{k+1}) with c_k even, in the order
//   c_k, c_k + 2, c_k + 1, c_k + 4, c_k + 3, ..., and the odd block c_{k+1} - 1 last,
// so that each odd block follows the even blocks beside it within its share, but for the
// share's last odd block, which needs block c_{k+1} (the next share's first task; for the last
// share block 0, across the seam). The cuts put each share's particles where a
// schedule(static) loop over all n puts its thread's (indices in cell order run along x): the
// equation of state, the integrator and the list build then give each thread the particles
// whose rows, sums and rates it writes in the pair loop, and they stay in its core's caches.
// On this host a cache line written by the other core is read at 5.5-6 ns against 2 ns for
// the core's own, slower than from memory (benchmarks/core_to_core.cpp, 2026-12-24).
// The host moves the two cores: at some moments they share a cache, at others they do not
// (benchmarks/results/core_to_core.md). Measured against one shared counter over the whole
// domain (A/B, 28 rounds in three sittings, 2026-12-24, benchmarks/results/
// bench_step_ab_shares.md), the sittings' medians on two threads: 0.97-1.07 at 1e4 particles,
// 0.99-1.05 at 1e5, 0.99-1.00 at 1e6, 0.99-1.10 on the comparable case, 1.01-1.06 on the
// flume set: a few per cent at most, no loss beyond the noise; one thread unchanged (the
// same order).
struct WavefrontShares {
  std::vector<Index> tasks;    // share after share, each in its order
  std::vector<Index> begin;    // share k: tasks[begin[k] .. begin[k + 1])
  std::vector<Index> share_of; // share_of[task]: its share if it is the share's first, else -1
  Index shares() const { return static_cast<Index>(begin.size()) - 1; }
};

inline WavefrontShares wavefront_shares(const NeighbourList& nl, Index shares) {
  const Index e0 = nl.colour_begin(0), ne = nl.colour_end(0) - e0;
  const Index o0 = nl.colour_begin(1), no = nl.colour_end(1) - o0;
  const Index B = ne + no;
  const auto task_of = [&](Index c) { return c % 2 == 0 ? e0 + c / 2 : o0 + c / 2; };
  // first[c]: the particles (fluid and walls) of the blocks before c, which in cell order is
  // the index of c's first particle.
  std::vector<Index> first(static_cast<std::size_t>(B + 1), 0);
  for (Index c = 0; c < B; ++c) {
    const Index task = task_of(c);
    first[static_cast<std::size_t>(c + 1)] =
        first[static_cast<std::size_t>(c)] + (nl.task_end(task) - nl.task_begin(task)) +
        (nl.task_wall_end(task) - nl.task_wall_begin(task));
  }
  const Index n = first[static_cast<std::size_t>(B)];
  shares = std::max<Index>(1, std::min(shares, (B + 1) / 2));
  const auto off = [&](Index c, Index k) {  // |first[c] - k n / shares|, times shares
    const Index d = first[static_cast<std::size_t>(c)] * shares - k * n;
    return d < 0 ? -d : d;
  };
  std::vector<Index> cut(static_cast<std::size_t>(shares + 1), B);
  cut[0] = 0;
  for (Index k = 1; k < shares; ++k) {
    // The even block whose first particle is nearest to k n / shares, after the cut before
    // and leaving each share after it two blocks (the last one, with B odd, one).
    const Index last = B - 2 * (shares - k) + B % 2;
    Index best = cut[static_cast<std::size_t>(k - 1)] + 2;
    for (Index c = best + 2; c <= last; c += 2)
      if (off(c, k) < off(best, k)) best = c;
    cut[static_cast<std::size_t>(k)] = best;
  }
  WavefrontShares w;
  w.tasks.reserve(static_cast<std::size_t>(B));
  w.begin.assign(1, 0);
  w.share_of.assign(static_cast<std::size_t>(B), -1);
  for (Index k = 0; k < shares; ++k) {
    const Index c0 = cut[static_cast<std::size_t>(k)], c1 = cut[static_cast<std::size_t>(k + 1)];
    if (c1 > c0) {
      w.share_of[static_cast<std::size_t>(task_of(c0))] = k;
      w.tasks.push_back(task_of(c0));
      for (Index c = c0 + 2; c < c1; c += 2) {
        w.tasks.push_back(task_of(c));
        w.tasks.push_back(task_of(c - 1));
      }
      if ((c1 - c0) % 2 == 0) w.tasks.push_back(task_of(c1 - 1));
    }
    w.begin.push_back(static_cast<Index>(w.tasks.size()));
  }
  return w;
}

// The symmetric loop (NeighbourList::symmetric): each fluid pair once, by its lower index, its
// terms added to both particles, in tasks (NeighbourList::task_particles) that run either in a
// wavefront (blocks of whole columns, below) or colour after colour (blocks of cells), so that
// no two threads write one particle and every particle receives its terms in an order fixed
// by the grid alone: bitwise the same for any thread count. The walls of a fluid row are
// summed for the fluid alone (as in the gather loop); walls' own continuity is a gather over
// their fluid neighbours, which needs no sums: in the wavefront each block's walls run in its
// task, after its fluid rows; colour after colour they run after the tasks, without a barrier.
template <int kForm, class K, class D, class V, class P>
RatesResult symmetric_rates(const PairTerms<K, D, V, P>& t, const ParticleView& v,
                            physics::Prepared& pr, const NeighbourList& nl) {
  const Index n = v.n;
  bool gradient = false;
  if constexpr (V::sps) gradient = v.sps_next != nullptr;
  // The finishing loop below zeroes each particle's sums after reading them, so the next
  // evaluation starts from zeros without a pass (and a barrier) of its own.
  const Index width = gradient ? sums::kWidth<true> : sums::kWidth<false>;
  const std::size_t size = static_cast<std::size_t>(n * width);
  bool kept = false;
  Real* out = pr.sums(size, kept);
  const bool zero = pr.sums_zero && kept;
  pr.sums_zero = false;
  const Index* tp = nl.task_particles();
  Index fluid_pairs = 0, wall_pairs = 0;
  [[maybe_unused]] const bool parallel = t.parallel;
  // Blocks of whole columns (two colours, the column parity): one sweep in a wavefront
  // instead of colour after colour. A block's particles receive terms from their own block
  // and from the block before (the last block also from block 0, across the periodic seam);
  // an odd block runs once the even blocks beside it are done, so every particle still
  // receives its terms in the order of colour after colour (each sum bitwise the same for
  // any thread count, tested), and two blocks that write the same particle never run at once.
  // Each thread runs a share of the blocks (wavefront_shares), the one whose particles its
  // schedule(static) loops handle, taking the share's tasks in order from the share's own
  // counter; a thread whose share is done goes on with the next shares' remaining tasks, so
  // that a thread the OS deschedules (a busy second core) holds up one task, not its share.
  // Every task an odd block waits for is earlier in its share, hence taken already by a thread
  // that runs it, or the first task of a share, which the waiting thread takes and runs itself
  // if no one has (an even block, which waits for nothing): no thread waits for ever, on any
  // team size. Each block's particles are finished as soon as their sums are complete, while
  // they are in the caches: one sweep over the domain per evaluation, and no barrier between
  // the colours or before the finish (four barriers fewer per step than colour after colour,
  // against which the wavefront measured 1.03-1.07 times on two threads and within the noise
  // on one: A/B, 2026-12-23, benchmarks/results/bench_step_ab_wavefront.md).
  // Task ids are 0 .. ne + no - 1 (e0 = 0, o0 = ne), which index `done`.
  // Only on a list whose indices follow the cell order (NeighbourList::in_cell_order): on a
  // list built over an older order a block's pairs also reach the block before it, so an even
  // block is written by the odd blocks on both sides, and colour after colour (whose blocks
  // of one colour are a block apart either way) keeps it right. Both give the same bits.
  const bool wavefront = nl.colours() == 2 && nl.in_cell_order();
  const Index e0 = nl.colour_begin(0), ne = nl.colour_end(0) - e0;
  const Index o0 = nl.colour_begin(1), no = nl.colour_end(1) - o0;
  WavefrontShares shares;
  std::unique_ptr<std::atomic<int>[]> done;
  std::unique_ptr<std::atomic<Index>[]> front;  // per share: the position of its next task
  if (wavefront) {
    Index team = 1;
#if defined(SPHFLUME_HAVE_OPENMP)
    if (parallel) team = std::max(1, omp_get_max_threads());
#endif
    shares = wavefront_shares(nl, team);
    front.reset(new std::atomic<Index>[static_cast<std::size_t>(shares.shares())]);
    for (Index k = 0; k < shares.shares(); ++k)
      front[static_cast<std::size_t>(k)].store(0, std::memory_order_relaxed);
    done.reset(new std::atomic<int>[static_cast<std::size_t>(ne + no)]);
    for (Index k = 0; k < ne + no; ++k)
      done[static_cast<std::size_t>(k)].store(0, std::memory_order_relaxed);
  }
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel if (parallel)
#endif
  {
    if (!zero) {  // the same for every thread: all or none of them meet this loop's barrier
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp for schedule(static)
#endif
      for (Index i = 0; i < n * width; ++i) out[i] = 0;
    }
    auto run = [&](Index task) {
      Index np = 0;
      if (gradient) {
        if constexpr (V::sps)
          np = symmetric_task<kForm, true>(t, v, pr, nl, tp, nl.task_begin(task),
                                           nl.task_end(task), out);
      } else {
        np = symmetric_task<kForm, false>(t, v, pr, nl, tp, nl.task_begin(task),
                                          nl.task_end(task), out);
      }
      return np;
    };
    // A fluid particle's rates from its sums, which are zeroed for the next evaluation.
    auto finish = [&](Index a) {
      Real* o = out + a * width;
      FluidSums r;
      r.ax = o[sums::ax];
      r.ay = o[sums::ay];
      r.drho = o[sums::drho];
      r.diff = o[sums::diff];
      if (gradient) {
        r.dudx = o[sums::dudx];
        r.dudy = o[sums::dudy];
        r.dvdx = o[sums::dvdx];
        r.dvdy = o[sums::dvdy];
      }
      std::fill(o, o + width, Real(0));
      fluid_rates<true>(t, v, a, target_of<V>(pr, a), r);
    };
    auto finish_task = [&](Index task) {
      for (Index k = nl.task_begin(task); k < nl.task_end(task); ++k) finish(tp[k]);
    };
    // A task's walls: each a gather over its fluid neighbours, which are the block's own and
    // its neighbours' bottom rows, read moments before by the task and still in the caches.
    // Run as a separate loop over all particles after the tasks, each column's walls read a
    // short burst of rows from memory. Measured against that loop (A/B, 8 rounds, 2026-12-24,
    // benchmarks/results/bench_step_ab_walls_in_tasks.md): 1.04 at 1e5 particles and 1.02
    // at 1e6 on one thread, 1.02 on the comparable case on one thread; on two threads
    // 0.99-1.03 (the loop after the tasks also filled the wavefront's tail).
    // Running the walls while other tasks run is safe because wall_rates reads only the
    // packed rows and the wall's own state and writes only the wall's rates: it must stay so.
    const Index* tw = nl.task_walls();
    auto walls_of = [&](Index task) {
      Index np = 0;
      for (Index k = nl.task_wall_begin(task); k < nl.task_wall_end(task); ++k)
        np += wall_rates(t, v, pr, nl, tw[k]);
      return t.wall_continuity ? np : Index(0);
    };
    if (wavefront) {
      Index mine_pairs = 0, mine_walls = 0;
      const Index S = shares.shares();
      // Share k's next task, taken (-1: the share is done).
      auto take = [&](Index k) -> Index {
        const auto b0 = shares.begin[static_cast<std::size_t>(k)];
        const Index len = shares.begin[static_cast<std::size_t>(k + 1)] - b0;
        std::atomic<Index>& f = front[static_cast<std::size_t>(k)];
        for (Index p = f.load(std::memory_order_relaxed); p < len;)
          if (f.compare_exchange_weak(p, p + 1, std::memory_order_relaxed))
            return shares.tasks[static_cast<std::size_t>(b0 + p)];
        return Index(-1);
      };
      auto even = [&](Index task) {
        mine_pairs += run(task);
        mine_walls += walls_of(task);
        if (task == e0) finish_task(e0);
        done[static_cast<std::size_t>(task)].store(1, std::memory_order_release);
      };
      // Waits for an even block; first takes and runs it if it leads a share no one has begun.
      auto await = [&](Index task) {
        const Index k = shares.share_of[static_cast<std::size_t>(task)];
        if (k >= 0) {
          Index p = 0;
          if (front[static_cast<std::size_t>(k)].compare_exchange_strong(
                  p, 1, std::memory_order_relaxed))
            even(task);
        }
        wait_done(done[static_cast<std::size_t>(task)]);
      };
      auto execute = [&](Index task) {
        if (task < o0) return even(task);
        const Index j = task - o0;  // odd block j (column of blocks 2j + 1)
        await(e0 + j);
        if (j + 1 < ne) await(e0 + j + 1);
        if (j + 1 == no) await(e0);  // the seam
        mine_pairs += run(task);
        mine_walls += walls_of(task);
        finish_task(task);
        if (j + 1 < ne) finish_task(e0 + j + 1);
        done[static_cast<std::size_t>(task)].store(1, std::memory_order_release);
      };
      Index home = 0;
#if defined(SPHFLUME_HAVE_OPENMP)
      home = omp_get_thread_num();
#endif
      for (Index i = 0; i < S; ++i) {
        const Index k = (home + i) % S;
        for (Index task = take(k); task >= 0; task = take(k)) execute(task);
      }
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp atomic
#endif
      fluid_pairs += mine_pairs;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp atomic
#endif
      wall_pairs += mine_walls;
    } else {
      for (Index colour = 0; colour < nl.colours(); ++colour) {
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp for schedule(dynamic, 1) reduction(+ : fluid_pairs)
#endif
        for (Index task = nl.colour_begin(colour); task < nl.colour_end(colour); ++task)
          fluid_pairs += run(task);
      }
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp for schedule(dynamic, 64) reduction(+ : wall_pairs) nowait
#endif
      for (Index a = 0; a < n; ++a) {
        if (v.kind[a] != static_cast<std::int64_t>(Kind::fluid)) {
          const Index np = wall_rates(t, v, pr, nl, a);
          if (t.wall_continuity) wall_pairs += np;
        } else {
          finish(a);
        }
      }
    }
  }
  pr.sums_zero = true;
  return {fluid_pairs, wall_pairs};
}

template <class K, class D, class V, class P>
RatesResult compute_rates(const PairTerms<K, D, V, P>& t, const ParticleView& v,
                          physics::Prepared& pr, const NeighbourList& nl) {
  if (nl.symmetric) {
    return with_form(t.diffusion, [&](auto form) {
      return symmetric_rates<decltype(form)::value>(t, v, pr, nl);
    });
  }
  const Index n = v.n;
  Index fluid_pairs = 0, wall_pairs = 0;
  [[maybe_unused]] const bool parallel = t.parallel;
  SPHFLUME_OMP_FOR(reduction(+ : fluid_pairs, wall_pairs) if (parallel))
  for (Index a = 0; a < n; ++a) {
    if (v.kind[a] != static_cast<std::int64_t>(Kind::fluid)) {
      const Index np = wall_rates(t, v, pr, nl, a);
      if (t.wall_continuity) wall_pairs += np;
      continue;
    }
    const Target ta = target_of<V>(pr, a);
    // The diffusion's forms (density_diffusion.hpp) are chosen in fluid_sums, outside
    // the loop, so that the loop itself has no branch.
    FluidSums r;
    bool gradient = false;
    if constexpr (V::sps) {
      gradient = v.sps_next != nullptr;
      if (gradient) r = fluid_sums<true>(t, pr, nl, a, ta);
    }
    if (!gradient) r = fluid_sums<false>(t, pr, nl, a, ta);
    fluid_pairs += r.np;
    fluid_rates(t, v, a, ta, r);
  }
  return {fluid_pairs, wall_pairs};
}

// Shear stress as the momentum flux of the pair forces across horizontal planes: for each
// edge y_k, the streamwise force that particles above the plane exert on particles below it
// (fluid a above, any b below), summed over pairs whose upper particle a lies in
// [x_lo, x_hi). Divided by the window length this is the stress the discrete momentum
// equation transmits (Irving & Kirkwood 1950, configurational part); with the advective part
// -<u'v'> it must balance the driving force, u*^2 (1 - y/H) in uniform open-channel flow.
// Serial: it is a probe, called at sampling times only. It needs no density diffusion, so it
// is instantiated over the kernel, shear and pressure policies only. Units: N/m per unit width.
template <class K, class V, class P>
void shear_flux(const K& kernel, const V& viscosity, const P& pressure, Real eta2,
                Real wall_shear, const ParticleView& v, const physics::Prepared& pr, const NeighbourList& nl,
                const std::vector<Real>& edges, Real x_lo, Real x_hi, std::vector<Real>& flux) {
  if (nl.is_half()) throw std::logic_error("shear_flux needs whole rows (NeighbourList::half)");
  flux.assign(edges.size(), Real(0));
  const Real r2max = kernel.support * kernel.support;
  const Real* offsets = nl.image_offsets();
  for (Index a = 0; a < v.n; ++a) {
    if (v.kind[a] != static_cast<std::int64_t>(Kind::fluid)) continue;
    const Real xa = v.pos[2 * a], ya = v.pos[2 * a + 1];
    if (xa < x_lo || xa >= x_hi) continue;
    const Target ta = target_of<V>(pr, a);
    const NeighbourList::Entry* row = nl.row(a);
    for (Index j = 0; j < nl.count(a); ++j) {
      const NeighbourList::Entry e = row[j];
      const Index b = NeighbourList::index(e);
      const Real rx = (xa - v.pos[2 * b]) + offsets[NeighbourList::image(e)];
      const Real ry = ya - v.pos[2 * b + 1];
      if (rx * rx + ry * ry >= r2max) continue;
      const Real yb = ya - ry;
      if (!(yb < ya)) continue;
      physics::Pair q;
      fill_pair<V>(q, kernel, eta2, wall_shear, ta, pr.data(), b * Index(physics::Prepared::width),
                   rx, ry);
      const Real s = pressure.coef(q);
      Real dax = s * q.gx, day = s * q.gy;
      if constexpr (V::active) viscosity.add(q, dax, day);
      // The force on a from b crosses every plane between them: b below pushes on a above,
      // so the stress below -> above is minus the force on the upper particle.
      const Real f = -v.mass[a] * dax;
      auto k0 = std::upper_bound(edges.begin(), edges.end(), yb) - edges.begin();
      for (auto k = static_cast<std::size_t>(k0); k < edges.size() && edges[k] <= ya; ++k)
        flux[k] += f;
    }
  }
}

// Velocity gradient and SPS stress of every fluid particle (physics.md §5.1). Wall neighbours
// enter with their shear velocity; walls themselves carry no stress.
template <class K>
Index compute_sps_stress(const K& kernel, const turbulence::EddyViscosity& eddy, Real ci_dl2,
                         const ParticleView& v, physics::Prepared& pr,
                         const NeighbourList& nl, [[maybe_unused]] bool parallel,
                         bool eddy_form = false) {
  if (nl.is_half())
    throw std::logic_error("compute_sps_stress needs whole rows (NeighbourList::half)");
  const Index n = v.n;
  const Real r2max = kernel.support * kernel.support;
  const Real* offsets = nl.image_offsets();
  const Real off0 = offsets[0], off1 = offsets[1], off2 = offsets[2];
  const Real* base = pr.data();
  Index pairs = 0;
  SPHFLUME_OMP_FOR(reduction(+ : pairs) if (parallel))
  for (Index a = 0; a < n; ++a) {
    const K kern = kernel;
    Real* out = v.sps + 3 * a;
    Real* ra = pr.row(a);
    if (v.kind[a] != static_cast<std::int64_t>(Kind::fluid)) {
      out[0] = out[1] = out[2] = 0;
      ra[Col::txx] = ra[Col::txy] = ra[Col::tyy] = 0;
      v.nu_t[a] = 0;
      continue;
    }
    const Real xa = ra[Col::x], ya = ra[Col::y];
    const Real ua = ra[Col::ux], va = ra[Col::uy];
    const NeighbourList::Entry* row = nl.row(a);
    const Index count = nl.count(a);
    Real dudx = 0, dudy = 0, dvdx = 0, dvdy = 0;
    Index np = 0;
    SPHFLUME_SIMD(reduction(+ : dudx, dudy, dvdx, dvdy, np))
    for (Index j = 0; j < count; ++j) {
      const NeighbourList::Entry e = row[j];
      const Index ib = NeighbourList::index(e) * Index(physics::Prepared::width);
      const unsigned code = NeighbourList::image(e);
      const Real off = code == 0 ? off0 : (code == 1 ? off1 : off2);
      const Real rx = (xa - base[ib + Col::x]) + off;
      const Real ry = ya - base[ib + Col::y];
      const Real r2 = rx * rx + ry * ry;
      const Real f = kern.fac(std::sqrt(r2)) * base[ib + Col::vol];
      const Real gx = f * rx, gy = f * ry;
      const Real du = base[ib + Col::ushx] - ua, dv = base[ib + Col::ushy] - va;
      dudx += du * gx;
      dudy += du * gy;
      dvdx += dv * gx;
      dvdy += dv * gy;
      np += r2 < r2max ? 1 : 0;
    }
    pairs += np;
    const Real sxx = dudx, syy = dvdy, two_sxy = dudy + dvdx;
    const Real s_abs = std::sqrt(2 * (sxx * sxx + syy * syy) + two_sxy * two_sxy);
    const Real nu_t = eddy.nu_t(s_abs, ya);
    v.nu_t[a] = nu_t;
    turbulence::sps_stress(dudx, dudy, dvdx, dvdy, ra[Col::rho], nu_t, ci_dl2, out);
    // The pair terms' columns: tau/rho^2 (LaminarSps) or nu_t in txy (LaminarEddy).
    ra[Col::txx] = eddy_form ? Real(0) : out[0];
    ra[Col::txy] = eddy_form ? nu_t : out[1];
    ra[Col::tyy] = eddy_form ? Real(0) : out[2];
  }
  return pairs;
}

}  // namespace sphflume::pipeline
