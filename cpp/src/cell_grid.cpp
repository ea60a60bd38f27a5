#include <sphflume/neighbours/cell_grid.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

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

void CellGrid::build(const Real* pos, Index n, std::vector<Index>& order) {
  Real xmin = std::numeric_limits<Real>::infinity(), xmax = -xmin;
  Real ymin = xmin, ymax = -xmin;
  for (Index i = 0; i < n; ++i) {
    const Real x = pos[2 * i], y = pos[2 * i + 1];
    if (!std::isfinite(x) || !std::isfinite(y)) {
      throw std::runtime_error("particle position is not finite; the run has diverged");
    }
    xmin = std::min(xmin, x);
    xmax = std::max(xmax, x);
    ymin = std::min(ymin, y);
    ymax = std::max(ymax, y);
  }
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
    throw std::runtime_error("particles spread over " + std::to_string(ncells) +
                             " grid cells; the run has diverged");
  }
  const auto nc = static_cast<std::size_t>(nx_ * ny_);
  cell_of_.resize(static_cast<std::size_t>(n));
  for (Index i = 0; i < n; ++i) {
    Real x = pos[2 * i];
    Index cx;
    if (spec_.periodic_x) {
      const Real L = period();
      Real xr = x - x0_;
      xr -= L * std::floor(xr / L);
      cx = std::min(static_cast<Index>(xr / cell_x_), nx_ - 1);
    } else {
      cx = std::min(static_cast<Index>((x - x0_) / cell_x_), nx_ - 1);
    }
    const Index cy = std::min(static_cast<Index>((pos[2 * i + 1] - y0_) / cell_y_), ny_ - 1);
    cell_of_[static_cast<std::size_t>(i)] = cy * nx_ + cx;
  }
  // Stable counting sort by cell.
  cell_start_.assign(nc + 1, 0);
  for (Index i = 0; i < n; ++i) ++cell_start_[static_cast<std::size_t>(cell_of_[i] + 1)];
  for (std::size_t c = 0; c < nc; ++c) cell_start_[c + 1] += cell_start_[c];
  std::vector<Index> next(cell_start_.begin(), cell_start_.end() - 1);
  order.resize(static_cast<std::size_t>(n));
  cell_sorted_.resize(static_cast<std::size_t>(n));
  for (Index i = 0; i < n; ++i) {
    const auto c = static_cast<std::size_t>(cell_of_[static_cast<std::size_t>(i)]);
    const auto dst = static_cast<std::size_t>(next[c]++);
    order[dst] = i;
    cell_sorted_[dst] = static_cast<Index>(c);
  }
}

}  // namespace sphflume
