// Compact neighbour lists, built once per step from the cell grid and read by every pair pass
// of that step (design.md §4).
//
// Before, each of the four pair passes of a step (SPS strain and forces, at t^n and t^{n+1/2})
// scanned the 3 x 3 cells of size 2h around every particle: 69 candidates for 21.5 neighbours
// per fluid particle, a quarter of the step (measured with perf on the DualSPHysics-comparable
// case). The list keeps, for each particle a, the particles b within R = 2h + skin, in the
// order the cell scan visits them (so that each sum runs over its terms in a fixed order and
// results stay bitwise identical for any thread count), together with the periodic image of
// the pair:
//   r_ab = (r_a - r_b) + (shift(e) L, 0),  shift in {0, -1, +1}  (minimum image).
// Wall targets keep only fluid neighbours: no pass couples two wall particles.
//
// Validity (Verlet 1967): a pair outside the list at build time has |r_ab| >= R. If no particle
// moved more than skin/2 since the build, |r_ab| >= R - skin = 2h, so the list still holds
// every pair within the support. The simulation rebuilds the list before the half-step
// evaluation whenever that bound fails (Simulation::step).
//
// Storage is a dense table of `stride` entries per particle (ELL), grown when a particle has
// more neighbours; an entry is a 32-bit word, the index in its low 30 bits and the image code
// in the top two.
#pragma once

#include <sphflume/neighbours/cell_grid.hpp>

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <vector>

namespace sphflume {

class NeighbourList {
 public:
  using Entry = std::uint32_t;
  static constexpr int kShiftBits = 30;
  static constexpr Entry kIndexMask = (Entry(1) << kShiftBits) - 1;

  static Index index(Entry e) { return static_cast<Index>(e & kIndexMask); }
  static unsigned image(Entry e) { return e >> kShiftBits; }

  // Streamwise offset added to r_a - r_b for image code k: 0, -L, +L.
  const Real* image_offsets() const { return offsets_; }
  Index stride() const { return stride_; }
  Index count(Index a) const { return count_[static_cast<std::size_t>(a)]; }
  const Entry* row(Index a) const { return entries_.data() + a * stride_; }
  Real radius() const { return radius_; }
  Index size() const { return n_; }

  // Lists of all n particles within `radius` (<= the grid's cell size), from a grid built on
  // the same positions. kind[i] == 0 marks fluid. With `order` null the fields were permuted
  // by the grid's sort (the normal case); otherwise `order` is the grid's permutation, not
  // applied (a refresh within a step, when the integrator's copies must keep their order).
  void build(const CellGrid& grid, const Real* pos, const std::int64_t* kind, Index n,
             Real radius, [[maybe_unused]] bool parallel, const Index* order = nullptr) {
    if (static_cast<std::uint64_t>(n) > kIndexMask)
      throw std::invalid_argument("too many particles for the neighbour list (2^30 at most)");
    n_ = n;
    radius_ = radius;
    const Real L = grid.spec().periodic_x ? grid.period() : 0;
    offsets_[0] = 0;
    offsets_[1] = -L;
    offsets_[2] = L;
    count_.assign(static_cast<std::size_t>(n), 0);
    for (;;) {
      entries_.resize(static_cast<std::size_t>(n * stride_));
      Index longest = 0;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) reduction(max : longest) if (parallel)
#endif
      for (Index a = 0; a < n; ++a) {
        const Index c = scan(grid, pos, kind, a, radius * radius, L, order);
        count_[static_cast<std::size_t>(a)] = c;
        longest = std::max(longest, c);
      }
      if (longest <= stride_) return;
      stride_ = longest + 8;  // rare: only when the flow packs more neighbours than ever before
    }
  }

 private:
  // Fills row a (up to stride entries) and returns the number of neighbours found.
  Index scan(const CellGrid& grid, const Real* pos, const std::int64_t* kind, Index a, Real r2max,
             Real L, const Index* order) {
    const Index nx = grid.nx(), ny = grid.ny();
    const bool periodic = grid.spec().periodic_x;
    const auto& start = grid.cell_start();
    const Index cell = order == nullptr ? grid.cell_of(a) : grid.cell_of_input(a);
    const Index cx = cell % nx, cy = cell / nx;
    const bool a_wall = kind[a] != 0;
    const Real xa = pos[2 * a], ya = pos[2 * a + 1];
    Entry* out = entries_.data() + a * stride_;
    Index k = 0;
    for (Index dy = -1; dy <= 1; ++dy) {
      const Index y = cy + dy;
      if (y < 0 || y >= ny) continue;
      for (Index dx = -1; dx <= 1; ++dx) {
        Index x = cx + dx;
        if (periodic) {
          if (x < 0) x += nx;
          else if (x >= nx) x -= nx;
        } else if (x < 0 || x >= nx) {
          continue;
        }
        const Index c = y * nx + x;
        const Index end = start[static_cast<std::size_t>(c + 1)];
        for (Index slot = start[static_cast<std::size_t>(c)]; slot < end; ++slot) {
          const Index b = order == nullptr ? slot : order[slot];
          if (b == a || (a_wall && kind[b] != 0)) continue;
          Real rx = xa - pos[2 * b];
          unsigned code = 0;
          if (periodic) {
            if (rx > L / 2) code = 1;
            else if (rx < -L / 2) code = 2;
            rx += offsets_[code];
          }
          const Real ry = ya - pos[2 * b + 1];
          if (rx * rx + ry * ry >= r2max) continue;
          if (k < stride_) out[k] = static_cast<Entry>(b) | (Entry(code) << kShiftBits);
          ++k;
        }
      }
    }
    return k;
  }

  Index n_ = 0;
  Index stride_ = 48;
  Real radius_ = 0;
  Real offsets_[3] = {0, 0, 0};
  std::vector<Index> count_;
  std::vector<Entry> entries_;
};

}  // namespace sphflume
