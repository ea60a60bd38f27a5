// CellGrid neighbour search against brute force, the sort permutation, the periodic minimum
// image, and the SPH gradient of a linear field (physics.md §1, §5.1) computed through the grid.
#include <doctest/doctest.h>

#include <sphflume/kernels/cubic_spline.hpp>
#include <sphflume/kernels/wendland_c2.hpp>
#include <sphflume/neighbours/cell_grid.hpp>
#include <sphflume/neighbours/neighbour_list.hpp>
#include <sphflume/pipeline/pair_loop.hpp>

#include <Eigen/Dense>

#if defined(SPHFLUME_HAVE_OPENMP)
#include <omp.h>
#endif

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <utility>
#include <vector>

using sphflume::CellGrid;
using sphflume::GridSpec;
using sphflume::Index;
using sphflume::Real;
using sphflume::Vec2;

namespace {

// A few hundred points: uniform background, a tight cluster (many per cell), a line of
// points exactly on cell boundaries, and near-duplicates.
std::vector<Real> random_points(std::uint32_t seed, Real x_lo, Real x_hi, Real y_lo, Real y_hi,
                                Real cell) {
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<Real> ux(x_lo, x_hi), uy(y_lo, y_hi), un(-1, 1);
  std::vector<Real> p;
  for (int i = 0; i < 250; ++i) {
    p.push_back(ux(gen));
    p.push_back(uy(gen));
  }
  const Real cx = x_lo + 0.7 * (x_hi - x_lo), cy = y_lo + 0.4 * (y_hi - y_lo);
  for (int i = 0; i < 120; ++i) {  // cluster of radius 0.8 cell
    p.push_back(cx + 0.8 * cell * un(gen));
    p.push_back(cy + 0.8 * cell * un(gen));
  }
  for (int i = 0; i < 20; ++i) {  // on cell edges of the first point's lattice (non-periodic)
    p.push_back(x_lo + std::fmod((i % 5) * cell, x_hi - x_lo));
    p.push_back(y_lo + (i / 5) * cell);
  }
  for (int i = 0; i < 10; ++i) {  // pairs 1e-9 cell apart
    const Real x = ux(gen), y = uy(gen);
    p.push_back(x);
    p.push_back(y);
    p.push_back(std::min(x + 1e-9 * cell, x_hi - 1e-12));
    p.push_back(y);
  }
  // Points near both ends of x so that the periodic seam has pairs across it.
  for (int i = 0; i < 15; ++i) {
    p.push_back(x_lo + 0.3 * cell * std::abs(un(gen)));
    p.push_back(uy(gen));
    p.push_back(x_hi - 0.3 * cell * std::abs(un(gen)) - 1e-12);
    p.push_back(uy(gen));
  }
  return p;
}

std::vector<Real> permuted(const std::vector<Real>& pos, const std::vector<Index>& order) {
  std::vector<Real> out(pos.size());
  for (std::size_t i = 0; i < order.size(); ++i) {
    out[2 * i] = pos[2 * static_cast<std::size_t>(order[i])];
    out[2 * i + 1] = pos[2 * static_cast<std::size_t>(order[i]) + 1];
  }
  return out;
}

void check_permutation(const std::vector<Index>& order, std::size_t n) {
  REQUIRE(order.size() == n);
  std::vector<int> seen(n, 0);
  for (Index o : order) {
    REQUIRE(o >= 0);
    REQUIRE(static_cast<std::size_t>(o) < n);
    ++seen[static_cast<std::size_t>(o)];
  }
  CHECK(std::all_of(seen.begin(), seen.end(), [](int s) { return s == 1; }));
}

// Compares grid neighbours (in original indices) with brute force for every particle.
void compare_with_brute_force(const GridSpec& spec, const std::vector<Real>& pos0, Real radius) {
  const std::size_t n = pos0.size() / 2;
  CellGrid grid(spec);
  std::vector<Index> order;
  grid.build(pos0.data(), static_cast<Index>(n), order);
  check_permutation(order, n);
  const std::vector<Real> pos = permuted(pos0, order);

  // After the sort the cells are non-decreasing and cell_start indexes them.
  const auto& start = grid.cell_start();
  REQUIRE(start.size() == static_cast<std::size_t>(grid.nx() * grid.ny() + 1));
  CHECK(start.front() == 0);
  CHECK(start.back() == static_cast<Index>(n));
  bool sorted = true, in_range = true;
  for (std::size_t i = 0; i < n; ++i) {
    const Index c = grid.cell_of(static_cast<Index>(i));
    if (i > 0 && c < grid.cell_of(static_cast<Index>(i - 1))) sorted = false;
    if (!(start[static_cast<std::size_t>(c)] <= static_cast<Index>(i) &&
          static_cast<Index>(i) < start[static_cast<std::size_t>(c) + 1]))
      in_range = false;
  }
  CHECK(sorted);
  CHECK(in_range);
  // Stable sort: within a cell the original order is kept.
  bool stable = true;
  for (std::size_t i = 1; i < n; ++i)
    if (grid.cell_of(static_cast<Index>(i)) == grid.cell_of(static_cast<Index>(i - 1)) &&
        order[i] < order[i - 1])
      stable = false;
  CHECK(stable);

  const Real L = spec.x_max - spec.x_min;
  std::size_t mismatches = 0, total_pairs = 0, bad_vectors = 0;
  for (std::size_t a = 0; a < n; ++a) {
    std::vector<Index> got;
    grid.for_each_neighbour(pos.data(), static_cast<Index>(a), radius,
                            [&](Index b, const Vec2& r_ab, Real r2) {
                              got.push_back(order[static_cast<std::size_t>(b)]);
                              // The callback's vector is the minimum-image r_a - r_b.
                              Real dx = pos[2 * a] - pos[2 * static_cast<std::size_t>(b)];
                              const Real dy = pos[2 * a + 1] - pos[2 * static_cast<std::size_t>(b) + 1];
                              if (spec.periodic_x) dx -= L * std::round(dx / L);
                              if (std::abs(r_ab[0] - dx) > 1e-12 * L ||
                                  std::abs(r_ab[1] - dy) > 1e-15 ||
                                  std::abs(r2 - r_ab.squaredNorm()) > 1e-15 * radius * radius)
                                ++bad_vectors;
                            });
    std::sort(got.begin(), got.end());
    // Brute force in the original order, independent minimum image (round instead of the
    // engine's branches).
    const std::size_t a0 = static_cast<std::size_t>(order[a]);
    std::vector<Index> want;
    for (std::size_t b = 0; b < n; ++b) {
      if (b == a0) continue;
      Real dx = pos0[2 * a0] - pos0[2 * b];
      const Real dy = pos0[2 * a0 + 1] - pos0[2 * b + 1];
      if (spec.periodic_x) dx -= L * std::round(dx / L);
      if (dx * dx + dy * dy < radius * radius) want.push_back(static_cast<Index>(b));
    }
    total_pairs += want.size();
    if (got != want) ++mismatches;
  }
  CHECK(mismatches == 0);
  CHECK(bad_vectors == 0);
  // The test must exercise real neighbour lists (a few per particle at least, more in the
  // cluster), otherwise "equal" would be vacuous.
  CHECK(total_pairs > 4 * n);
}

}  // namespace

TEST_CASE("neighbours: CellGrid equals brute force, non-periodic") {
  const Real cell = 0.03;  // 2h for h = 0.015
  const std::vector<Real> pos = random_points(12345, -0.1, 0.35, 0.02, 0.25, cell);
  GridSpec spec;
  spec.cell_min = cell;
  compare_with_brute_force(spec, pos, cell);        // radius = cell (as the engine uses it)
  compare_with_brute_force(spec, pos, 0.63 * cell);  // any smaller radius also works
}

TEST_CASE("neighbours: CellGrid equals brute force, periodic in x (minimum image)") {
  const Real cell = 0.03;
  for (Real L : {0.45, 0.0905, 0.09}) {  // many cells, and the minimum of 3 cells
    GridSpec spec;
    spec.cell_min = cell;
    spec.periodic_x = true;
    spec.x_min = -0.1;
    spec.x_max = -0.1 + L;
    const std::vector<Real> pos = random_points(777, spec.x_min, spec.x_max, 0.0, 0.2, cell);
    CAPTURE(L);
    compare_with_brute_force(spec, pos, cell);
    compare_with_brute_force(spec, pos, 0.8 * cell);
  }
}

namespace {

// The wavefront's shares (pair_loop.hpp, wavefront_shares) for 1 to 5 threads: every task in
// exactly one share; an odd block after the even blocks beside it in its share, or else
// waiting for a share's first task (which the waiting thread runs itself if no one has: the
// pair loop's proof that no thread waits for ever); each share's particles within two blocks'
// of n / shares, where a schedule(static) loop puts its thread's; on one thread the order
// e0, e1, o0, e2, o1, ... (blocks 0, 2, 1, 4, 3, ...).
void check_wavefront_shares(const sphflume::NeighbourList& sym, const std::vector<std::int64_t>& kind,
                            Index blocks, Index ne) {
  auto block = [&](Index t) { return t < ne ? 2 * t : 2 * (t - ne) + 1; };
  auto task_of = [&](Index c) { return c % 2 == 0 ? c / 2 : ne + c / 2; };
  Index n = 0, widest = 0;
  for (Index t = 0; t < blocks; ++t) {
    const Index size = (sym.task_end(t) - sym.task_begin(t)) + (sym.task_wall_end(t) - sym.task_wall_begin(t));
    n += size;
    widest = std::max(widest, size);
  }
  CHECK(n == static_cast<Index>(kind.size()));
  for (Index team = 1; team <= 5; ++team) {
    CAPTURE(team);
    const sphflume::pipeline::WavefrontShares w = sphflume::pipeline::wavefront_shares(sym, team);
    CHECK(w.shares() == std::min(team, (blocks + 1) / 2));
    std::vector<int> seen(static_cast<std::size_t>(blocks), 0);
    std::size_t bad_order = 0, bad_lead = 0;
    for (Index k = 0; k < w.shares(); ++k) {
      const auto b0 = w.begin[static_cast<std::size_t>(k)], b1 = w.begin[static_cast<std::size_t>(k + 1)];
      CHECK(b1 > b0);  // no empty share
      Index particles = 0;
      std::vector<Index> pos(static_cast<std::size_t>(blocks), -1);  // position in this share
      for (Index p = b0; p < b1; ++p) {
        const Index task = w.tasks[static_cast<std::size_t>(p)];
        ++seen[static_cast<std::size_t>(task)];
        pos[static_cast<std::size_t>(task)] = p - b0;
        particles += (sym.task_end(task) - sym.task_begin(task)) +
                     (sym.task_wall_end(task) - sym.task_wall_begin(task));
        bad_lead += (w.share_of[static_cast<std::size_t>(task)] == (p == b0 ? k : -1)) ? 0 : 1;
        const Index c = block(task);
        if (c % 2 == 0) continue;
        for (Index d : {c - 1, c + 1 < blocks ? c + 1 : Index(0)}) {
          const Index dep = task_of(d);
          const Index at = pos[static_cast<std::size_t>(dep)];
          const bool earlier = at >= 0 && at < p - b0;
          const bool lead = w.share_of[static_cast<std::size_t>(dep)] >= 0 && at < 0;
          if (!earlier && !lead) ++bad_order;
        }
      }
      CHECK(std::abs(particles * w.shares() - n) <= 2 * widest * w.shares());
    }
    CHECK(bad_order == 0);
    CHECK(bad_lead == 0);
    CHECK(std::count(seen.begin(), seen.end(), 1) == static_cast<std::ptrdiff_t>(blocks));
    if (team == 1) {
      std::vector<Index> want{task_of(0)};
      for (Index c = 2; c < blocks; c += 2) {
        want.push_back(task_of(c));
        want.push_back(task_of(c - 1));
      }
      if (blocks % 2 == 0) want.push_back(task_of(blocks - 1));
      CHECK(w.tasks == want);
    }
  }
}

// The neighbour list (neighbour_list.hpp) against brute force, in original indices: every
// pair within the radius and no other, each entry's image offset giving the minimum-image
// r_a - r_b, and wall targets listing fluid neighbours only. `indirect` builds it from a grid
// whose permutation is not applied (the refresh within a step).
void compare_list_with_brute_force(const GridSpec& spec, const std::vector<Real>& pos0,
                                   Real radius, bool indirect) {
  const std::size_t n = pos0.size() / 2;
  std::vector<std::int64_t> kind0(n);
  for (std::size_t i = 0; i < n; ++i) kind0[i] = (i % 5 == 0) ? 1 : 0;  // a fifth are walls
  CellGrid grid(spec);
  std::vector<Index> order;
  grid.build(pos0.data(), static_cast<Index>(n), order);
  std::vector<Real> pos = pos0;
  std::vector<std::int64_t> kind = kind0;
  std::vector<Index> original(n);  // original index of slot i
  for (std::size_t i = 0; i < n; ++i) original[i] = static_cast<Index>(i);
  if (!indirect) {
    pos = permuted(pos0, order);
    for (std::size_t i = 0; i < n; ++i) {
      kind[i] = kind0[static_cast<std::size_t>(order[i])];
      original[i] = order[i];
    }
  }
  sphflume::NeighbourList nl;
  nl.build(grid, pos.data(), kind.data(), static_cast<Index>(n), radius, false,
           indirect ? order.data() : nullptr);
  // The four-at-a-time scan (AVX2 builds) writes the same entries in the same order as the
  // scalar one.
  sphflume::NeighbourList scalar;
  scalar.simd = false;
  scalar.build(grid, pos.data(), kind.data(), static_cast<Index>(n), radius, false,
               indirect ? order.data() : nullptr);
  std::size_t differ = 0;
  for (std::size_t a = 0; a < n; ++a) {
    const auto ia = static_cast<Index>(a);
    if (nl.count(ia) != scalar.count(ia)) {
      ++differ;
      continue;
    }
    for (Index j = 0; j < nl.count(ia); ++j) differ += nl.row(ia)[j] != scalar.row(ia)[j] ? 1 : 0;
  }
  CHECK(differ == 0);
  const Real L = spec.x_max - spec.x_min;
  std::size_t mismatches = 0, bad_vectors = 0, total = 0, across = 0;
  for (std::size_t a = 0; a < n; ++a) {
    std::vector<Index> got;
    for (Index j = 0; j < nl.count(static_cast<Index>(a)); ++j) {
      const auto e = nl.row(static_cast<Index>(a))[j];
      const auto b = static_cast<std::size_t>(sphflume::NeighbourList::index(e));
      got.push_back(original[b]);
      const Real rx = (pos[2 * a] - pos[2 * b]) + nl.image_offsets()[sphflume::NeighbourList::image(e)];
      Real dx = pos[2 * a] - pos[2 * b];
      if (spec.periodic_x) dx -= L * std::round(dx / L);
      if (std::abs(rx - dx) > 1e-12 * L) ++bad_vectors;
      if (sphflume::NeighbourList::image(e) != 0) ++across;
    }
    std::sort(got.begin(), got.end());
    const auto a0 = static_cast<std::size_t>(original[a]);
    std::vector<Index> want;
    for (std::size_t b = 0; b < n; ++b) {
      if (b == a0 || (kind0[a0] != 0 && kind0[b] != 0)) continue;
      Real dx = pos0[2 * a0] - pos0[2 * b];
      const Real dy = pos0[2 * a0 + 1] - pos0[2 * b + 1];
      if (spec.periodic_x) dx -= L * std::round(dx / L);
      if (dx * dx + dy * dy < radius * radius) want.push_back(static_cast<Index>(b));
    }
    total += want.size();
    if (got != want) ++mismatches;
  }
  CHECK(mismatches == 0);
  CHECK(bad_vectors == 0);
  CHECK(total > 4 * n);
  if (spec.periodic_x) CHECK(across > 0);  // the seam is exercised
}

// The symmetric loop's layout (NeighbourList::symmetric): each fluid row holds the same entries
// as the plain list, as [fluid b > a][walls][fluid b < a] in the plain list's order; the tasks
// list every fluid particle once; and two tasks of one colour never write the same particle
// (a task writes its particles and their fluid b > a).
// With `half`, fluid rows keep the first two parts only.
void check_symmetric_layout(const GridSpec& spec, const std::vector<Real>& pos0, Real radius,
                            bool indirect, bool half) {
  const std::size_t n = pos0.size() / 2;
  // Walls (a fifth of the points) only in the lowest 5 cm, as a bed: the rows of cells above
  // hold none, so a half row skips the row below it there.
  Real y_min = pos0[1];
  for (std::size_t i = 0; i < n; ++i) y_min = std::min(y_min, pos0[2 * i + 1]);
  std::vector<std::int64_t> kind0(n);
  for (std::size_t i = 0; i < n; ++i)
    kind0[i] = (i % 5 == 0 && pos0[2 * i + 1] < y_min + 0.05) ? 1 : 0;
  CellGrid grid(spec);
  std::vector<Index> order;
  grid.build(pos0.data(), static_cast<Index>(n), order);
  std::vector<Real> pos = pos0;
  std::vector<std::int64_t> kind = kind0;
  if (!indirect) {
    pos = permuted(pos0, order);
    for (std::size_t i = 0; i < n; ++i) kind[i] = kind0[static_cast<std::size_t>(order[i])];
  }
  const Index* ord = indirect ? order.data() : nullptr;
  sphflume::NeighbourList plain, sym;
  sym.symmetric = true;
  sym.half = half;
  plain.build(grid, pos.data(), kind.data(), static_cast<Index>(n), radius, false, ord);
  sym.build(grid, pos.data(), kind.data(), static_cast<Index>(n), radius, false, ord);
  using E = sphflume::NeighbourList::Entry;
  std::size_t bad_rows = 0, fluid = 0, up_pairs = 0;
  for (Index a = 0; a < static_cast<Index>(n); ++a) {
    const E* pr = plain.row(a);
    const E* sr = sym.row(a);
    std::vector<E> want;
    if (kind[a] == 0) {
      ++fluid;
      auto part = [&](auto keep) {
        for (Index j = 0; j < plain.count(a); ++j)
          if (keep(sphflume::NeighbourList::index(pr[j]))) want.push_back(pr[j]);
      };
      part([&](Index b) { return kind[b] == 0 && b > a; });
      const auto up = static_cast<Index>(want.size());
      part([&](Index b) { return kind[b] != 0; });
      const auto walls = static_cast<Index>(want.size()) - up;
      if (!half) part([&](Index b) { return kind[b] == 0 && b < a; });
      if (sym.up_count(a) != up || sym.wall_count(a) != walls) ++bad_rows;
      up_pairs += static_cast<std::size_t>(up);
    } else {
      want.assign(pr, pr + plain.count(a));
    }
    if (sym.count(a) != static_cast<Index>(want.size()) ||
        !std::equal(want.begin(), want.end(), sr))
      ++bad_rows;
  }
  CHECK(bad_rows == 0);
  CHECK(up_pairs > fluid);  // pairs to share
  // Tasks: a permutation of the fluid particles; one colour's write sets disjoint.
  std::vector<int> seen(n, 0);
  std::size_t listed = 0, overlaps = 0, tasks = 0;
  for (Index c = 0; c < sym.colours(); ++c) {
    std::vector<Index> writer(n, -1);
    for (Index t = sym.colour_begin(c); t < sym.colour_end(c); ++t) {
      ++tasks;
      for (Index k = sym.task_begin(t); k < sym.task_end(t); ++k) {
        const Index a = sym.task_particles()[k];
        ++seen[static_cast<std::size_t>(a)];
        ++listed;
        auto mark = [&](Index b) {
          Index& w = writer[static_cast<std::size_t>(b)];
          if (w >= 0 && w != t) ++overlaps;
          w = t;
        };
        mark(a);
        for (Index j = 0; j < sym.up_count(a); ++j) mark(sphflume::NeighbourList::index(sym.row(a)[j]));
      }
    }
  }
  CHECK(listed == fluid);
  CHECK(std::count(seen.begin(), seen.end(), 1) == static_cast<std::ptrdiff_t>(fluid));
  // The tasks' walls: every wall in exactly one task, the task of its cell's block (the
  // blocks' layout as NeighbourList::build_tasks documents it, rebuilt here: bx x by blocks,
  // colour = column parity (+ 2 row parity), tasks colour by colour, rows of blocks, then
  // columns): the wavefront runs a block's walls with its fluid rows.
  const Index gnx = grid.nx(), gny = grid.ny();
  Index gbx = std::max<Index>(1, gnx / 4);
  if (spec.periodic_x && gbx > 1 && gbx % 2 == 1) --gbx;
  const bool by_columns = gbx >= 8;
  const Index gby = by_columns ? 1 : std::max<Index>(1, gny / 2);
  std::vector<Index> cell_task(static_cast<std::size_t>(gnx * gny), -1);
  for (Index colour = 0, task = 0; colour < (by_columns ? 2 : 4); ++colour)
    for (Index J = colour / 2; J < gby; J += 2)
      for (Index I = colour % 2; I < gbx; I += 2, ++task)
        for (Index x = I * gnx / gbx; x < (I + 1) * gnx / gbx; ++x)
          for (Index y = J * gny / gby; y < (J + 1) * gny / gby; ++y)
            cell_task[static_cast<std::size_t>(x * gny + y)] = task;
  std::vector<int> wall_seen(n, 0);
  std::size_t walls = 0, split_cells = 0;
  auto cell_of = [&](Index a) { return indirect ? grid.cell_of_input(a) : grid.cell_of(a); };
  auto claim = [&](Index a, Index t) {
    if (cell_task[static_cast<std::size_t>(cell_of(a))] != t) ++split_cells;
  };
  const Index ntasks = sym.colour_end(sym.colours() - 1);
  for (Index t = 0; t < ntasks; ++t) {
    for (Index k = sym.task_begin(t); k < sym.task_end(t); ++k) claim(sym.task_particles()[k], t);
    for (Index k = sym.task_wall_begin(t); k < sym.task_wall_end(t); ++k) {
      const Index w = sym.task_walls()[k];
      ++walls;
      ++wall_seen[static_cast<std::size_t>(w)];
      CHECK(kind[w] != 0);
      claim(w, t);
    }
  }
  const auto wall_count = static_cast<std::size_t>(n - fluid);
  CHECK(wall_count > 0);
  CHECK(walls == wall_count);
  CHECK(std::count(wall_seen.begin(), wall_seen.end(), 1) ==
        static_cast<std::ptrdiff_t>(wall_count));
  CHECK(split_cells == 0);
  // The wavefront's precondition (pair_loop.hpp, symmetric_rates): a list over the sorted
  // order is in cell order (over the random points' order it is not), and then, with blocks
  // of whole columns, every up entry of a task lies in its own block, in the next one, or
  // (block 0) in the last one across the periodic seam.
  CHECK(sym.in_cell_order() == !indirect);
  if (sym.colours() == 2 && sym.in_cell_order()) {
    const Index ne = sym.colour_end(0) - sym.colour_begin(0);
    const Index blocks = ne + sym.colour_end(1) - sym.colour_begin(1);
    auto block = [&](Index t) { return t < ne ? 2 * t : 2 * (t - ne) + 1; };
    std::vector<Index> block_of(n, -1);
    for (Index t = 0; t < blocks; ++t)
      for (Index k = sym.task_begin(t); k < sym.task_end(t); ++k)
        block_of[static_cast<std::size_t>(sym.task_particles()[k])] = block(t);
    std::size_t outside = 0, next = 0;
    for (Index a = 0; a < static_cast<Index>(n); ++a) {
      if (kind[a] != 0) continue;
      const Index ia = block_of[static_cast<std::size_t>(a)];
      for (Index j = 0; j < sym.up_count(a); ++j) {
        const Index ib =
            block_of[static_cast<std::size_t>(sphflume::NeighbourList::index(sym.row(a)[j]))];
        const bool seam = spec.periodic_x && ia == 0 && ib == blocks - 1;
        if (ib == ia + 1 || seam) ++next;
        else if (ib != ia) ++outside;
      }
    }
    CHECK(outside == 0);
    CHECK(next > 0);  // pairs across block edges exist, so the check means something
    check_wavefront_shares(sym, kind, blocks, ne);
  }
  CHECK(overlaps == 0);
  CHECK(tasks > 1);
  const Index nx = grid.nx();
  Index bx = std::max<Index>(1, nx / 4);
  if (spec.periodic_x && bx > 1 && bx % 2 == 1) --bx;
  CHECK(sym.colours() == (bx >= 8 ? 2 : 4));
}

}  // namespace

TEST_CASE("neighbours: the symmetric layout (rows split at a, tasks of one colour apart)") {
  const Real cell = 0.03;
  GridSpec open;
  open.cell_min = cell;
  const std::vector<Real> pos = random_points(4242, -0.1, 0.35, 0.02, 0.25, cell);
  for (bool indirect : {false, true})
    for (bool half : {false, true}) {
      CAPTURE(indirect);
      CAPTURE(half);
      check_symmetric_layout(open, pos, cell, indirect, half);
    }
  // Not periodic, 1.35 m (45 cells): 11 block columns, an odd number (the wavefront's last
  // block even; its shares' last one block long when the team is large).
  {
    GridSpec spec;
    spec.cell_min = cell;
    spec.x_min = -0.1;
    spec.x_max = 1.25;
    const std::vector<Real> pp = random_points(77, spec.x_min, spec.x_max, 0.0, 0.2, cell);
    for (bool half : {false, true}) {
      CAPTURE(half);
      check_symmetric_layout(spec, pp, cell, false, half);
    }
  }
  // Periodic: an even number of block columns (0.45 m: 15 cells, 3 blocks -> 2), a single one
  // (0.0905 m: 3 cells), and 0.36 m (12 cells, 3 blocks -> 2).
  // 1.05 and 1.2 m (35 and 40 cells): 8 and 10 block columns, whole-height blocks and two
  // colours.
  for (Real L : {0.45, 0.0905, 0.36, 0.6, 1.05, 1.2}) {
    GridSpec spec;
    spec.cell_min = cell;
    spec.periodic_x = true;
    spec.x_min = -0.1;
    spec.x_max = -0.1 + L;
    const std::vector<Real> pp = random_points(99, spec.x_min, spec.x_max, 0.0, 0.2, cell);
    for (bool indirect : {false, true})
      for (bool half : {false, true}) {
        CAPTURE(L);
        CAPTURE(indirect);
        CAPTURE(half);
        check_symmetric_layout(spec, pp, cell, indirect, half);
      }
  }
}

TEST_CASE("neighbours: the neighbour list equals brute force (sorted and refresh builds)") {
  const Real cell = 0.03;
  GridSpec open;
  open.cell_min = cell;
  const std::vector<Real> pos = random_points(4242, -0.1, 0.35, 0.02, 0.25, cell);
  for (bool indirect : {false, true}) {
    CAPTURE(indirect);
    compare_list_with_brute_force(open, pos, cell, indirect);
    compare_list_with_brute_force(open, pos, 0.7 * cell, indirect);
  }
  for (Real L : {0.45, 0.0905}) {
    GridSpec spec;
    spec.cell_min = cell;
    spec.periodic_x = true;
    spec.x_min = -0.1;
    spec.x_max = -0.1 + L;
    const std::vector<Real> pp = random_points(99, spec.x_min, spec.x_max, 0.0, 0.2, cell);
    for (bool indirect : {false, true}) {
      CAPTURE(L);
      CAPTURE(indirect);
      compare_list_with_brute_force(spec, pp, cell, indirect);
    }
  }
}

// The table's stride follows the longest row (NeighbourList::pack): one list rebuilt at a
// larger radius (its rows grow past the stride), then at a smaller one (packed down), holds
// each time the rows of a list built fresh at that radius, which the test above checks
// against brute force.
TEST_CASE("neighbours: the list's stride grows and packs down with its longest row") {
  const Real cell = 0.03;
  GridSpec spec;
  spec.cell_min = cell;
  spec.periodic_x = true;
  spec.x_min = -0.1;
  spec.x_max = 0.35;
  const std::vector<Real> pos0 = random_points(4242, spec.x_min, spec.x_max, 0.02, 0.25, cell);
  const std::size_t n = pos0.size() / 2;
  CellGrid grid(spec);
  std::vector<Index> order;
  grid.build(pos0.data(), static_cast<Index>(n), order);
  const std::vector<Real> pos = permuted(pos0, order);
  std::vector<std::int64_t> kind(n);
  for (std::size_t i = 0; i < n; ++i) kind[i] = (order[i] % 5 == 0) ? 1 : 0;
  for (bool symmetric : {false, true}) {
    CAPTURE(symmetric);
    sphflume::NeighbourList kept;
    kept.symmetric = symmetric;
    Index previous = kept.stride();
    for (Real radius : {0.6 * cell, cell, 0.5 * cell}) {
      CAPTURE(radius);
      kept.build(grid, pos.data(), kind.data(), static_cast<Index>(n), radius, false);
      sphflume::NeighbourList fresh;
      fresh.symmetric = symmetric;
      fresh.build(grid, pos.data(), kind.data(), static_cast<Index>(n), radius, false);
      Index longest = 0;
      std::size_t differ = 0;
      for (Index a = 0; a < static_cast<Index>(n); ++a) {
        longest = std::max(longest, kept.count(a));
        if (kept.count(a) != fresh.count(a)) {
          ++differ;
          continue;
        }
        for (Index j = 0; j < kept.count(a); ++j) differ += kept.row(a)[j] != fresh.row(a)[j];
        if (symmetric)
          differ += kept.up_count(a) != fresh.up_count(a) ||
                    kept.wall_count(a) != fresh.wall_count(a);
      }
      CHECK(differ == 0);
      // And the kept list against brute force: as many entries as neighbours, each within the
      // radius. (At 0.5 cell the fresh list has a row of 48 entries, its first stride: such a
      // row used to lose its last entry to the scan's rejected candidates, which `differ`
      // caught here.)
      const Real L = spec.x_max - spec.x_min;
      std::size_t wrong = 0;
      for (std::size_t a = 0; a < n; ++a) {
        Index want = 0;
        for (std::size_t b = 0; b < n; ++b) {
          if (b == a || (kind[a] != 0 && kind[b] != 0)) continue;
          Real dx = pos[2 * a] - pos[2 * b];
          dx -= L * std::round(dx / L);
          const Real dy = pos[2 * a + 1] - pos[2 * b + 1];
          want += dx * dx + dy * dy < radius * radius ? 1 : 0;
        }
        const auto ia = static_cast<Index>(a);
        wrong += kept.count(ia) != want;
        for (Index j = 0; j < kept.count(ia); ++j) {
          const auto e = kept.row(ia)[j];
          const auto b = static_cast<std::size_t>(sphflume::NeighbourList::index(e));
          const Real rx = (pos[2 * a] - pos[2 * b]) +
                          kept.image_offsets()[sphflume::NeighbourList::image(e)];
          const Real ry = pos[2 * a + 1] - pos[2 * b + 1];
          wrong += rx * rx + ry * ry < radius * radius ? 0 : 1;
        }
      }
      CHECK(wrong == 0);
      CHECK(kept.stride() >= longest);
      CHECK(kept.stride() <= longest + 16);
      CHECK(kept.stride() != previous);  // this radius ladder grows it, then packs it down
      previous = kept.stride();
    }
  }
}

TEST_CASE("neighbours: a periodic range shorter than 3 supports throws std::invalid_argument") {
  GridSpec spec;
  spec.cell_min = 0.03;
  spec.periodic_x = true;
  spec.x_min = 0;
  spec.x_max = 0.0899;  // 2.997 supports
  CHECK_THROWS_AS(CellGrid{spec}, std::invalid_argument);
  spec.x_max = 0.05;
  CHECK_THROWS_AS(CellGrid{spec}, std::invalid_argument);
  spec.x_max = 0.0;  // empty range
  CHECK_THROWS_AS(CellGrid{spec}, std::invalid_argument);
  spec.x_max = 0.0901;  // just over 3 supports: accepted
  CHECK_NOTHROW(CellGrid{spec});
  GridSpec bad;
  bad.cell_min = 0;
  CHECK_THROWS_AS(CellGrid{bad}, std::invalid_argument);
}

namespace {

// M_ij = sum_b V_b (r_b - r_a)_i dW_ab/dx_{a,j} and G_j = sum_b V_b (f_b - f_a) dW_ab/dx_{a,j}
// for f = c + g . r, through the engine's grid.
template <class K>
void gradient_sums(const K& k, const std::vector<Real>& pos, const CellGrid& grid, Index a,
                   Real vol, const Vec2& g, Eigen::Matrix2d& m, Vec2& grad) {
  m.setZero();
  grad.setZero();
  const Real c = 3.25;
  auto f = [&](Index i) { return c + g[0] * pos[2 * i] + g[1] * pos[2 * i + 1]; };
  grid.for_each_neighbour(pos.data(), a, k.support, [&](Index b, const Vec2& r_ab, Real r2) {
    const Vec2 grad_w = k.fac(std::sqrt(r2)) * r_ab;  // grad_a W_ab
    const Vec2 r_ba = -r_ab;
    m += vol * r_ba * grad_w.transpose();
    grad += vol * (f(b) - f(a)) * grad_w;
  });
}

}  // namespace

TEST_CASE_TEMPLATE("neighbours: SPH gradient of a linear field on a lattice (first-order form)", K,
                   sphflume::kernels::WendlandC2, sphflume::kernels::CubicSpline) {
  // What is true: sum_b V_b (f_b - f_a) grad_a W_ab = M^T grad f exactly (algebra), with
  // M_ij = sum_b V_b (r_b - r_a)_i dW/dx_j. On a regular lattice interior M = m I by symmetry,
  // m = 1 + (lattice quadrature error): m - 1 = -2.6e-3 (Wendland, h = 1.5 dp), -3.6e-2
  // (Wendland, 1.2 dp), +6.7e-3 (cubic, 1.5 dp), -9.2e-3 (cubic, 1.2 dp). So the plain form is
  // not exact: it is off by (m - 1) grad f. The renormalised gradient M^-T G is exact to
  // rounding on any particle set (here also on a perturbed lattice).
  const Real dp = 0.01;
  const bool wendland = std::is_same_v<K, sphflume::kernels::WendlandC2>;
  const Vec2 g(0.7, -2.3);
  for (Real hf : {1.5, 1.2}) {
    const K k(hf * dp);
    const Real m_expected = wendland ? (hf == 1.5 ? 0.997399268443895 : 0.963849799009984)
                                     : (hf == 1.5 ? 1.006724514752872 : 0.9907930613688712);
    for (Real jitter : {0.0, 0.2}) {
      std::mt19937_64 gen(99);
      std::uniform_real_distribution<Real> u(-1, 1);
      const int nx = 17, ny = 15;
      std::vector<Real> pos0;
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
          pos0.push_back(0.123 + i * dp + jitter * dp * u(gen));
          pos0.push_back(-0.05 + j * dp + jitter * dp * u(gen));
        }
      GridSpec spec;
      spec.cell_min = k.support;
      CellGrid grid(spec);
      std::vector<Index> order;
      grid.build(pos0.data(), static_cast<Index>(pos0.size() / 2), order);
      const std::vector<Real> pos = permuted(pos0, order);
      int interior = 0;
      for (Index a = 0; a < static_cast<Index>(order.size()); ++a) {
        const Index a0 = order[static_cast<std::size_t>(a)];
        const int i = static_cast<int>(a0 % nx), j = static_cast<int>(a0 / nx);
        const int margin = static_cast<int>(std::ceil(k.support / dp)) + 1;
        if (i < margin || i >= nx - margin || j < margin || j >= ny - margin) continue;
        ++interior;
        Eigen::Matrix2d m;
        Vec2 grad;
        gradient_sums(k, pos, grid, a, dp * dp, g, m, grad);
        CAPTURE(hf);
        CAPTURE(jitter);
        // Renormalised gradient: exact up to rounding (cond(M) ~ 1, sums of ~30 terms).
        const Vec2 corrected = m.transpose().fullPivLu().solve(grad);
        CHECK((corrected - g).norm() <= 1e-11 * g.norm());
        if (jitter == 0.0) {
          // Lattice interior: M = m I, off-diagonals cancel by reflection symmetry.
          CHECK(std::abs(m(0, 1)) <= 1e-12);
          CHECK(std::abs(m(1, 0)) <= 1e-12);
          CHECK(std::abs(m(0, 0) - m(1, 1)) <= 1e-12);
          CHECK(std::abs(m(0, 0) - m_expected) <= 1e-12);  // independent Python evaluation
          // Hence the plain first-order form gives m grad f, i.e. grad f to |m - 1|.
          CHECK((grad - m_expected * g).norm() <= 1e-11 * g.norm());
          CHECK((grad - g).norm() <= (std::abs(m_expected - 1) + 1e-11) * g.norm());
          if (hf == 1.5) CHECK((grad - g).norm() <= 7e-3 * g.norm());
        }
      }
      CHECK(interior >= 9);
    }
  }
}

TEST_CASE("neighbours: the threaded cell sort gives the serial sort's order and cells") {
  // Every particle's cell and the stable order must not depend on the thread count: the
  // per-thread counts are merged cell by cell in thread order (CellGrid::build).
  for (const bool periodic : {false, true}) {
    const Real cell = 0.1;
    std::vector<Real> pos = random_points(7, 0.0, 2.0, -0.3, 0.5, cell);
    std::mt19937_64 gen(11);
    std::uniform_real_distribution<Real> u(0.0, 2.0), v(-0.3, 0.5);
    for (int i = 0; i < 5000; ++i) {  // enough that each thread's share spans many cells
      pos.push_back(u(gen));
      pos.push_back(v(gen));
    }
    GridSpec spec;
    spec.cell_min = cell;
    spec.periodic_x = periodic;
    spec.x_min = 0.0;
    spec.x_max = 2.0;
    const auto n = static_cast<Index>(pos.size() / 2);
    CellGrid serial(spec), threaded(spec);
    std::vector<Index> order_serial, order_threaded;
    serial.build(pos.data(), n, order_serial, false);
#if defined(SPHFLUME_HAVE_OPENMP)
    omp_set_num_threads(2);
#endif
    threaded.build(pos.data(), n, order_threaded, true);
    CAPTURE(periodic);
    CHECK(order_threaded == order_serial);
    CHECK(threaded.cell_start() == serial.cell_start());
    bool same_cells = true;
    for (Index i = 0; i < n; ++i) {
      same_cells = same_cells && threaded.cell_of(i) == serial.cell_of(i) &&
                   threaded.cell_of_input(i) == serial.cell_of_input(i);
    }
    CHECK(same_cells);
    // Stable: within a cell the input order is kept.
    bool stable = true;
    for (Index i = 1; i < n; ++i) {
      if (serial.cell_of(i) == serial.cell_of(i - 1)) {
        stable = stable && order_serial[static_cast<std::size_t>(i)] >
                               order_serial[static_cast<std::size_t>(i - 1)];
      }
    }
    CHECK(stable);
  }
}

TEST_CASE("neighbours: a sparse grid (far more cells than particles) sorts as the serial sort") {
  // More than 4 cells per particle: the threaded build sorts on one thread (CellGrid::build).
  std::mt19937_64 gen(5);
  std::uniform_real_distribution<Real> u(0.0, 30.0), v(0.0, 3.0);
  std::vector<Real> pos;
  for (int i = 0; i < 400; ++i) {
    pos.push_back(u(gen));
    pos.push_back(v(gen));
  }
  GridSpec spec;
  spec.cell_min = 0.05;  // 600 x 60 cells for 400 particles
  CellGrid serial(spec), threaded(spec);
  std::vector<Index> order_serial, order_threaded;
  const auto n = static_cast<Index>(pos.size() / 2);
  serial.build(pos.data(), n, order_serial, false);
  threaded.build(pos.data(), n, order_threaded, true);
  REQUIRE(static_cast<double>(serial.nx() * serial.ny()) > 4.0 * static_cast<double>(n) + 64);
  CHECK(order_threaded == order_serial);
  CHECK(threaded.cell_start() == serial.cell_start());
}

TEST_CASE("neighbours: a non-finite position stops the threaded cell sort with a clear error") {
  std::vector<Real> pos = random_points(3, 0.0, 1.0, 0.0, 1.0, 0.1);
  pos[17] = std::nan("");
  GridSpec spec;
  spec.cell_min = 0.1;
  CellGrid grid(spec);
  std::vector<Index> order;
  CHECK_THROWS_WITH_AS(grid.build(pos.data(), static_cast<Index>(pos.size() / 2), order, true),
                       "particle position is not finite; the run has diverged",
                       std::runtime_error);
}
