// Dense 2D cell grid for the neighbour search.
//
// Cell size >= kernel support, so all neighbours of a particle lie in its own and the 8
// surrounding cells. build() computes each particle's cell, then a stable counting sort gives
// the permutation that groups particles by cell, column by column (y fastest, cell =
// x ny + y); the caller permutes every field with it, after which cell_start() indexes the
// sorted arrays.
//
// Columns, not rows: a flume is long in x and shallow, so a column of cells holds a few
// dozen particles and the three columns around a particle lie within a few hundred
// particles of it in memory. With rows (x fastest, before) the rows above and below were a
// whole flume length of particles away (about 111,000 particles at 1e6, 3,900 in the 50 H
// validation flume), and each particle's data was fetched again from L3 or memory when the
// row above it was swept. Measured A/B against rows, 3 interleaved rounds on a quiet
// machine: 1.05-1.09 at 1e6 particles on 2 threads, 1.05-1.07 on the flume's effect set at
// 1e5, 1.00-1.08 at 1e5 on 1 thread, 0.96-1.02 on the 14,000-particle comparable case (whose
// rows fit in L2 either way). A domain taller than long would want rows; the flumes never are.
//
// Periodicity in x wraps the cell index and uses the minimum-image pair vector, with no ghost
// copies; it needs at least 3 cells across the period so that a pair is never visited twice.
#pragma once

#include <sphflume/core/huge_pages.hpp>
#include <sphflume/core/real.hpp>

#include <vector>

namespace sphflume {

struct GridSpec {
  Real cell_min = 0;     // minimum cell size (the kernel support)
  bool periodic_x = false;
  Real x_min = 0;        // periodic period [x_min, x_max) when periodic_x
  Real x_max = 0;
};

class CellGrid {
 public:
  explicit CellGrid(GridSpec spec = {});
  const GridSpec& spec() const { return spec_; }

  // Bins n positions (n x 2 row-major); fills order (new[i] = old[order[i]]). With
  // parallel, on the OpenMP threads: the same order for any thread count.
  void build(const Real* pos, Index n, std::vector<Index>& order, bool parallel = false);

  Index nx() const { return nx_; }
  Index ny() const { return ny_; }
  Real period() const { return spec_.x_max - spec_.x_min; }
  // After build + permutation: particles of cell c are [cell_start[c], cell_start[c + 1]).
  const std::vector<Index>& cell_start() const { return cell_start_; }
  Index cell_of(Index i) const { return cell_sorted_[static_cast<std::size_t>(i)]; }
  // Cell of particle i in the order the positions were given to build() (for a grid whose
  // permutation is not applied to the fields).
  Index cell_of_input(Index i) const { return cell_of_[static_cast<std::size_t>(i)]; }

  // Minimum-image separation r_a - r_b.
  Vec2 separation(const Real* pa, const Real* pb) const {
    Vec2 r(pa[0] - pb[0], pa[1] - pb[1]);
    if (spec_.periodic_x) {
      const Real L = period();
      if (r[0] > L / 2) r[0] -= L;
      else if (r[0] < -L / 2) r[0] += L;
    }
    return r;
  }

  // Calls f(b, r_ab, r2) for every b != a with |r_ab| < radius (radius <= cell size).
  template <class F>
  void for_each_neighbour(const Real* pos, Index a, Real radius, F&& f) const {
    const Real r2max = radius * radius;
    const Index c = cell_sorted_[static_cast<std::size_t>(a)];
    const Index cx = c / ny_;
    const Index cy = c % ny_;
    const Real* pa = pos + 2 * a;
    for (Index dy = -1; dy <= 1; ++dy) {
      const Index y = cy + dy;
      if (y < 0 || y >= ny_) continue;
      for (Index dx = -1; dx <= 1; ++dx) {
        Index x = cx + dx;
        if (spec_.periodic_x) {
          if (x < 0) x += nx_;
          else if (x >= nx_) x -= nx_;
        } else if (x < 0 || x >= nx_) {
          continue;
        }
        const Index cell = x * ny_ + y;
        const Index end = cell_start_[static_cast<std::size_t>(cell + 1)];
        for (Index b = cell_start_[static_cast<std::size_t>(cell)]; b < end; ++b) {
          if (b == a) continue;
          const Vec2 r_ab = separation(pa, pos + 2 * b);
          const Real r2 = r_ab.squaredNorm();
          if (r2 < r2max) f(b, r_ab, r2);
        }
      }
    }
  }

 private:
  GridSpec spec_;
  Index nx_ = 0, ny_ = 0;
  Real x0_ = 0, y0_ = 0, cell_x_ = 1, cell_y_ = 1;
  BigVector<Index> cell_of_;      // cell of each particle in input order (huge_pages.hpp)
  BigVector<Index> cell_sorted_;  // cell of each particle in sorted order
  std::vector<Index> cell_start_;
  std::vector<Index> thread_counts_;  // the sort's counts per thread and cell (scratch)
};

}  // namespace sphflume
