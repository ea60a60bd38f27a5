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
        const Index c = order == nullptr ? scan<false>(grid, pos, kind, a, radius * radius, order)
                                         : scan<true>(grid, pos, kind, a, radius * radius, order);
        count_[static_cast<std::size_t>(a)] = c;
        longest = std::max(longest, c);
      }
      if (longest <= stride_) return;
      stride_ = longest + 8;  // rare: only when the flow packs more neighbours than ever before
    }
  }

 private:
  // Fills row a (up to stride entries) and returns the number of neighbours found. The 3 cells
  // of a row of the grid are contiguous in the sorted order (x varies fastest), so each row is
  // one or two ranges of candidates; a range across the periodic seam carries the image code of
  // its cell, which for any pair within the radius (< L/3) is the minimum image.
  template <bool kIndirect>
  Index scan(const CellGrid& grid, const Real* pos, const std::int64_t* kind, Index a, Real r2max,
             const Index* order) {
    const Index nx = grid.nx(), ny = grid.ny();
    const bool periodic = grid.spec().periodic_x;
    const auto& start = grid.cell_start();
    const Index cell = kIndirect ? grid.cell_of_input(a) : grid.cell_of(a);
    const Index cx = cell % nx, cy = cell / nx;
    const bool a_wall = kind[a] != 0;
    const Real xa = pos[2 * a], ya = pos[2 * a + 1];
    Entry* out = entries_.data() + a * stride_;
    const Index last = stride_ - 1;  // a row that overflows keeps writing its last entry
    Index k = 0;
    // Candidates [s0, s1) of the sorted order, image code `code`.
    auto range = [&](Index s0, Index s1, unsigned code) {
      const Real off = offsets_[code];
      const Entry tag = Entry(code) << kShiftBits;
      for (Index slot = s0; slot < s1; ++slot) {
        const Index b = kIndirect ? order[slot] : slot;
        const Real rx = (xa - pos[2 * b]) + off;
        const Real ry = ya - pos[2 * b + 1];
        // Appended without a branch (a third of the candidates are neighbours, so a branch
        // here mispredicts often); a rejected candidate is overwritten by the next one.
        const bool keep = rx * rx + ry * ry < r2max && b != a && !(a_wall && kind[b] != 0);
        out[std::min(k, last)] = static_cast<Entry>(b) | tag;
        k += keep ? 1 : 0;
      }
    };
    auto cells = [&](Index row, Index x0, Index x1, unsigned code) {  // cells x0..x1 of a row
      range(start[static_cast<std::size_t>(row * nx + x0)],
            start[static_cast<std::size_t>(row * nx + x1 + 1)], code);
    };
    for (Index dy = -1; dy <= 1; ++dy) {
      const Index y = cy + dy;
      if (y < 0 || y >= ny) continue;
      if (!periodic) {
        cells(y, std::max<Index>(cx - 1, 0), std::min(cx + 1, nx - 1), 0);
      } else if (cx == 0) {
        cells(y, nx - 1, nx - 1, 2);  // across the seam: b near x_max, r_x + L
        cells(y, 0, 1, 0);
      } else if (cx == nx - 1) {
        cells(y, nx - 2, nx - 1, 0);
        cells(y, 0, 0, 1);            // across the seam: b near x_min, r_x - L
      } else {
        cells(y, cx - 1, cx + 1, 0);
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
