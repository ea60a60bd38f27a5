// What a pair term sees of one interacting pair (a = target, b = neighbour; physics.md §1).
//
// Everything a term would divide by is prepared once: per particle (1/rho, V = m/rho,
// Prepared below) and once per pair (1/(r^2 + eta^2) and 1/(rho_a + rho_b), from a single
// division). The terms themselves only multiply, so the pair loop pays one division and one
// square root per pair (measured before: 6 divisions and a square root, with an errno branch,
// 22 % of all samples of the DualSPHysics-comparable case).
#pragma once

#include <sphflume/core/huge_pages.hpp>
#include <sphflume/core/real.hpp>

#include <cstdint>
#include <vector>

namespace sphflume::physics {

struct Pair {
  Real rx, ry;            // r_ab = r_a - r_b (minimum image)
  Real r2;                // |r_ab|^2
  Real fac;               // fac_ab = W'(r)/r
  Real gx, gy;            // grad_a W_ab = fac_ab r_ab
  Real rdotgrad;          // r_ab . grad_a W_ab  (<= 0)
  Real inv_r2eta;         // 1 / (r^2 + eta^2)
  Real inv_rho_sum;       // 1 / (rho_a + rho_b)
  Real m_b, vol_b;        // mass and volume m_b / rho_b
  Real ms_b;              // m_b in the shear terms: 0 for a wall when the wall function
                          // carries the bed shear (boundaries/wall_function.hpp), else m_b
  Real rho_a, rho_b, inv_rho_a, p_a, p_b;
  Real p_rho2_a, p_rho2_b;  // p / rho^2
  Real uabx, uaby;          // true relative velocity u_a - u_b (continuity)
  Real usx, usy;            // relative velocity seen by the shear terms (wall b: its ghost velocity)
  Real fluid_b;             // 1 for a fluid neighbour, 0 for a wall (multiplies, so no branch)
  Real txx_a, txy_a, tyy_a;  // tau/rho^2 at a
  Real txx_b, txy_b, tyy_b;  // tau/rho^2 at b (0 for walls)
};

// Per-particle quantities every pair pass reads, refreshed after each change of position,
// density or pressure (equation of state, Adami walls, SPS pass), packed 16 to a particle: the
// pair loops gather a neighbour's data from two cache lines instead of a dozen arrays
// (measured on the DualSPHysics-comparable case: see benchmarks/results/bench_step.md).
struct Prepared {
  enum Col : std::size_t {
    x, y,        // position
    ushx, ushy,  // velocity shown to the shear terms: fluid u, wall its ghost (shear) velocity
    m, rho, vol, p,
    p_rho2,      // p / rho^2
    fluid,       // 1.0 fluid, 0.0 wall
    txx, txy, tyy,  // SPS tau / rho^2 (0 for walls and without a turbulence model)
    inv_rho,     // 1 / rho
    ux, uy,      // true velocity (walls: 0)
    width
  };
  static constexpr std::size_t kAlign = 64;

  void resize(std::size_t n) { base_ = aligned(storage_, n * width); }
  Real* row(Index i) { return base_ + static_cast<std::size_t>(i) * width; }
  const Real* row(Index i) const { return base_ + static_cast<std::size_t>(i) * width; }
  const Real* data() const { return base_; }

  // Scratch of the symmetric pair loop (pair_loop.hpp): the sums each particle receives from
  // its own pairs and from those of lower index, `size` reals, 64-byte aligned (a particle's
  // eight or four sums are one cache line or half of one), left at zero by the loop itself (sums_zero) for the next
  // evaluation; `kept` tells whether the buffer kept its size and so its contents.
  Real* sums(std::size_t size, bool& kept) {
    kept = size == sums_size_ && sums_ != nullptr;
    if (!kept) {
      sums_ = aligned(sums_storage_, size);
      sums_size_ = size;
    }
    return sums_;
  }
  bool sums_zero = false;

 private:
  // `size` zeroed reals in `storage`, the first on a kAlign-byte boundary.
  static Real* aligned(BigVector<Real>& storage, std::size_t size) {
    storage.assign(size + kAlign / sizeof(Real), Real(0));
    const auto addr = reinterpret_cast<std::uintptr_t>(storage.data());
    return storage.data() + ((kAlign - addr % kAlign) % kAlign) / sizeof(Real);
  }

  BigVector<Real> storage_;  // rows and sums on huge pages when large (huge_pages.hpp)
  Real* base_ = nullptr;
  BigVector<Real> sums_storage_;
  Real* sums_ = nullptr;
  std::size_t sums_size_ = 0;
};

}  // namespace sphflume::physics
