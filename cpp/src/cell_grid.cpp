#include <sphflume/neighbours/cell_grid.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

#if defined(SPHFLUME_HAVE_OPENMP)
#include <omp.h>
#endif

namespace sphflume {

CellGrid::CellGrid(GridSpec spec) : spec_(spec) {
  if (!(spec_.cell_min > 0)) throw std::invalid_argument("cell size must be positive");
  if (spec_.periodic_x) {
    const Real L = spec_.x_max - spec_.x_min;
    if (!(L > 0)) throw std::invalid_argument("periodic x range must have x_max > x_min");
    nx_ = static_cast<Index>(std::floor(L / spec_.cell_min));
    if (nx_ < 3) {
      std::ostringstream msg;
      msg.precision(12);
      msg << "periodic length " << L << " m is shorter than 3 kernel supports ("
          << 3 * spec_.cell_min << " m)";
      throw std::invalid_argument(msg.str());
    }
    cell_x_ = L / static_cast<Real>(nx_);
    x0_ = spec_.x_min;
  }
}

void CellGrid::build(const Real* pos, Index n, std::vector<Index>& order,
                     [[maybe_unused]] bool parallel) {
  // One parallel region for the whole build (every region costs the threads a wake-up): the
  // bounds, the grid's size (one thread), then a stable counting sort by cell in which each
  // thread bins a contiguous share of the particles into counts of its own, the counts are
  // turned into each thread's first slot per cell (cell by cell, thread by thread: the
  // shares in index order), and each thread places its share. The order is the serial
  // sort's for any thread count. A grid with far more cells than particles (a spreading
  // run) is sorted by one thread, so that the per-thread counts stay small. Errors are
  // raised after the region (an exception must not leave it).
  Real xmin = std::numeric_limits<Real>::infinity(), xmax = -xmin;
  Real ymin = xmin, ymax = -xmin;
  int bad = 0;
  std::string error;
  bool threaded = false;
  std::size_t nc = 0;
  cell_of_.resize(static_cast<std::size_t>(n));
  order.resize(static_cast<std::size_t>(n));
  cell_sorted_.resize(static_cast<std::size_t>(n));
  Index* cells = cell_of_.data();
  Index* sorted = cell_sorted_.data();
  Index* ord = order.data();
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel if (parallel)
#endif
  {
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp for schedule(static) reduction(min : xmin, ymin) reduction(max : xmax, ymax) \
    reduction(| : bad)
#endif
    for (Index i = 0; i < n; ++i) {
      const Real x = pos[2 * i], y = pos[2 * i + 1];
      if (!std::isfinite(x) || !std::isfinite(y)) bad = 1;
      xmin = std::min(xmin, x);
      xmax = std::max(xmax, x);
      ymin = std::min(ymin, y);
      ymax = std::max(ymax, y);
    }
    Index team = 1, me = 0;
#if defined(SPHFLUME_HAVE_OPENMP)
    team = omp_get_num_threads();
    me = omp_get_thread_num();
#pragma omp single
#endif
    {
      if (bad != 0) {
        error = "particle position is not finite; the run has diverged";
      } else {
        if (n == 0) xmin = xmax = ymin = ymax = 0;
        const Real cell = spec_.cell_min;
        cell_y_ = cell;
        y0_ = ymin;
        ny_ = static_cast<Index>(std::floor((ymax - ymin) / cell)) + 1;
        if (!spec_.periodic_x) {
          cell_x_ = cell;
          x0_ = xmin;
          nx_ = static_cast<Index>(std::floor((xmax - xmin) / cell)) + 1;
        }
        const double ncells = static_cast<double>(nx_) * static_cast<double>(ny_);
        if (ncells > 4e8) {
          error = "particles spread over " + std::to_string(ncells) +
                  " grid cells; the run has diverged";
        } else {
          nc = static_cast<std::size_t>(nx_ * ny_);
          threaded = nc <= 4 * static_cast<std::size_t>(n) + 64;
          cell_start_.assign(nc + 1, 0);
          thread_counts_.assign((threaded ? static_cast<std::size_t>(team) : 1) * nc, 0);
        }
      }
    }
    if (error.empty()) {
      const bool mine = threaded || me == 0;  // unthreaded: thread 0 sorts everything
      if (!threaded) team = 1;
      const Index lo = n * me / team, hi = n * (me + 1) / team;
      Index* count =
          mine ? thread_counts_.data() + static_cast<std::size_t>(me) * nc : nullptr;
      const Real L = period();
      if (mine) {
        for (Index i = lo; i < hi; ++i) {
          const Real x = pos[2 * i];
          Index cx;
          if (spec_.periodic_x) {
            Real xr = x - x0_;
            xr -= L * std::floor(xr / L);
            cx = std::min(static_cast<Index>(xr / cell_x_), nx_ - 1);
          } else {
            cx = std::min(static_cast<Index>((x - x0_) / cell_x_), nx_ - 1);
          }
          const Index cy =
              std::min(static_cast<Index>((pos[2 * i + 1] - y0_) / cell_y_), ny_ - 1);
          const Index c = cx * ny_ + cy;  // y fastest (cell_grid.hpp)
          cells[i] = c;
          ++count[c];
        }
      }
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp barrier
#pragma omp single
#endif
      {
        Index* start = cell_start_.data();
        Index running = 0;
        for (std::size_t c = 0; c < nc; ++c) {
          start[c] = running;
          for (Index t = 0; t < team; ++t) {
            Index& slot = thread_counts_[static_cast<std::size_t>(t) * nc + c];
            const Index k = slot;
            slot = running;
            running += k;
          }
        }
        start[nc] = running;
      }
      if (mine) {
        for (Index i = lo; i < hi; ++i) {
          const Index c = cells[i];
          const Index dst = count[c]++;
          ord[dst] = i;
          sorted[dst] = c;
        }
      }
    }
  }
  if (!error.empty()) throw std::runtime_error(error);
}

}  // namespace sphflume
