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
// in the top two. After a build whose longest row leaves more than 2 kSpare entries unused,
// the rows are packed to the longest + kSpare (in place, once: the stride then changes only
// when the flow packs kSpare more neighbours than before, or kSpare fewer). The passes stream
// the table row after row, and a row's unused tail shares its cache lines: with the first
// stride of 48, rows of 16-30 entries (the half rows of the symmetric loop, and the full rows
// at h = 1.5 dp) read 1.5-3 times the bytes they use (A/B against the fixed 48, 2026-12-23:
// 1.07 times at 1e5-1e6 particles on one thread, the small cases within the noise;
// benchmarks/results/bench_step_ab_list_stride.md).
#pragma once

#include <sphflume/neighbours/cell_grid.hpp>

#include <algorithm>
#include <array>
#include <cstdint>
#include <stdexcept>
#include <vector>

#if defined(__AVX2__)
#include <immintrin.h>
#endif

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

  // Symmetric pair loop (pair_loop.hpp, symmetric_rates): each fluid-fluid pair is
  // evaluated once, by its lower index, and its terms are added to both particles. With
  // `symmetric` set before build(), every fluid row is partitioned, each part in the scan's
  // order: first the fluid b > a (the pairs this row evaluates for both), then its walls (for
  // a alone), then the fluid b < a (evaluated by b's row; the gather passes still read the
  // whole row). Rows of walls are left as they are.
  //
  // With `half` as well, fluid rows keep only their first two parts (count = up + walls): the
  // scan drops the fluid b < a and, in a sorted build, skips the cells of lower index (the
  // column left of a, the cells below a's in its own column) that hold no wall: all their
  // particles have lower indices. The list build then tests a third fewer candidates. Passes
  // that need whole fluid rows (the SPS strain-rate pass, the shear-flux probe) must be given
  // a list built without it (they refuse a half list).
  bool symmetric = false;
  bool half = false;
  bool is_half() const { return symmetric && half; }
  Index up_count(Index a) const { return up_[static_cast<std::size_t>(a)]; }
  Index wall_count(Index a) const { return walls_[static_cast<std::size_t>(a)]; }

  // The fluid particles in an order of tasks that can run at once without writing the same
  // particle (built with `symmetric`). A task is a block of cells of the grid the list was
  // built from (build_tasks); a pair reaches at most one cell beyond the block of its lower
  // index, so two blocks of one colour never write the same particle, also across the
  // periodic seam (an even number of block columns, or a single one). The blocks depend on
  // the grid alone, so the order in which any particle receives its terms, and hence every
  // sum, is the same for any number of threads.
  Index colours() const { return static_cast<Index>(colour_start_.size()) - 1; }
  Index colour_begin(Index c) const { return colour_start_[static_cast<std::size_t>(c)]; }
  Index colour_end(Index c) const { return colour_start_[static_cast<std::size_t>(c) + 1]; }
  Index task_begin(Index t) const { return task_start_[static_cast<std::size_t>(t)]; }
  Index task_end(Index t) const { return task_start_[static_cast<std::size_t>(t) + 1]; }
  const Index* task_particles() const { return task_particles_.data(); }
  // The wall particles of each task's cells (every wall in exactly one task), in the grid's
  // order: the wavefront runs a block's walls with its fluid, while their fluid neighbours'
  // rows are in the caches (symmetric_rates).
  Index task_wall_begin(Index t) const { return task_wall_start_[static_cast<std::size_t>(t)]; }
  Index task_wall_end(Index t) const { return task_wall_start_[static_cast<std::size_t>(t) + 1]; }
  const Index* task_walls() const { return task_walls_.data(); }

  // With AVX2 the candidate test runs four candidates at a time and their entries are
  // compressed into the row by a shuffle table (same entries, same order as one at a time).
  // Measured on the DualSPHysics-comparable case with callgrind: the list build was 24 % of
  // all instructions of a step, at 20 per candidate. false forces the scalar scan (tests).
  bool simd = true;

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
    up_.assign(symmetric ? static_cast<std::size_t>(n) : 0, 0);
    walls_.assign(symmetric ? static_cast<std::size_t>(n) : 0, 0);
    if (is_half() && order == nullptr) mark_wall_cells(grid, kind);
    for (;;) {
      // 4 entries of slack: the pair loops read up to 3 past a row's end (and mask them).
      entries_.resize(static_cast<std::size_t>(n * stride_ + 4));
      Index longest = 0;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel if (parallel)
#endif
      {
        std::vector<Entry> tmp;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp for schedule(static) reduction(max : longest)
#endif
        for (Index a = 0; a < n; ++a) {
          bool walls_seen = false;
          const Index c = order == nullptr
                              ? scan<false>(grid, pos, kind, a, radius * radius, order, walls_seen)
                              : scan<true>(grid, pos, kind, a, radius * radius, order, walls_seen);
          count_[static_cast<std::size_t>(a)] = c;
          longest = std::max(longest, c);
          if (symmetric && c <= stride_ && kind[a] == 0) {
            if (is_half() && !walls_seen) {  // only fluid b > a: nothing to move
              up_[static_cast<std::size_t>(a)] = c;
              walls_[static_cast<std::size_t>(a)] = 0;
            } else {
              partition(a, c, kind, tmp);
            }
          }
        }
      }
      // A row as long as the stride may have lost its last entry (the scan keeps writing its
      // rejected candidates there), so it counts as an overflow too.
      if (longest < stride_) {
        if (stride_ > longest + 2 * kSpare) pack(longest + kSpare);
        break;
      }
      stride_ = longest + kSpare;  // rare: the flow packs more neighbours than ever before
    }
    if (symmetric) build_tasks(grid, kind, n, order);
    // Particles indexed in the grid's cell order (a build right after the sort, or from the
    // positions of the last sort): a pair's higher index is then in its lower index's cell
    // or beyond it, never in a cell before it. A build from moved positions over the old
    // order (Simulation::refresh_list_if_needed) loses that: its pairs reach a cell to
    // either side.
    in_cell_order_ = true;
    if (order != nullptr)
      for (Index s = 0; s < n && in_cell_order_; ++s) in_cell_order_ = order[s] == s;
  }
  bool in_cell_order() const { return in_cell_order_; }

  // A kept list after some particles crossed the periodic seam (Simulation::search): particle
  // i's x changed by wrapped[i] L (wrapped[i] in {-1, 0, +1}), so that r_ab keeps its value
  // when the image k of each pair (offset k L, k = 0, -1, +1 for codes 0, 1, 2) becomes
  // k - wrapped[a] + wrapped[b]. Only rows of particles within `reach` of the seam (x from
  // `pos`) can hold a particle that crossed it; the others are skipped after one test.
  void shift_images(const signed char* wrapped, const Real* pos, Real x_lo, Real x_hi,
                    Real reach, [[maybe_unused]] bool parallel) {
    static constexpr int kOf[3] = {0, -1, 1};
    static constexpr Entry kCode[3] = {1, 0, 2};  // code of k + 1
    Index beyond = 0;
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel for schedule(static) reduction(+ : beyond) if (parallel)
#endif
    for (Index a = 0; a < n_; ++a) {
      const Real x = pos[2 * a];
      if (x - x_lo >= reach && x_hi - x >= reach) continue;
      Entry* row = entries_.data() + a * stride_;
      const int wa = wrapped[a];
      for (Index j = 0; j < count_[static_cast<std::size_t>(a)]; ++j) {
        const Entry e = row[j];
        const Index b = index(e);
        const int d = wrapped[b] - wa;
        if (d == 0) continue;
        const int k = kOf[image(e)] + d;
        if (k < -1 || k > 1) {
          ++beyond;
          continue;
        }
        row[j] = (e & kIndexMask) | (kCode[k + 1] << kShiftBits);
      }
    }
    if (beyond > 0)  // cannot happen while the period holds 3 list radii (Simulation)
      throw std::logic_error("shift_images: a listed pair beyond one period");
  }

 private:
  // Row a (fluid) reordered as [fluid b > a][walls][fluid b < a], each part in scan order, in
  // one pass (the fluid b > a move forward in place; the others wait in tmp).
  void partition(Index a, Index c, const std::int64_t* kind, std::vector<Entry>& tmp) {
    Entry* row = entries_.data() + a * stride_;
    tmp.resize(static_cast<std::size_t>(2 * stride_));
    Entry* walls = tmp.data();
    Entry* down = tmp.data() + stride_;
    Index up = 0, nw = 0, nd = 0;
    for (Index j = 0; j < c; ++j) {
      const Entry e = row[j];
      const Index b = index(e);
      if (kind[b] != 0) walls[nw++] = e;
      else if (b > a) row[up++] = e;
      else down[nd++] = e;
    }
    std::copy(walls, walls + nw, row + up);
    std::copy(down, down + nd, row + up + nw);
    up_[static_cast<std::size_t>(a)] = up;
    walls_[static_cast<std::size_t>(a)] = nw;
  }

  // wall_cell_[c]: cell c of the grid holds a wall particle (a sorted build: the fields are
  // in the grid's order).
  void mark_wall_cells(const CellGrid& grid, const std::int64_t* kind) {
    const std::size_t nc = static_cast<std::size_t>(grid.nx() * grid.ny());
    const auto& start = grid.cell_start();
    wall_cell_.assign(nc, 0);
    for (std::size_t c = 0; c < nc; ++c)
      for (Index s = start[c]; s < start[c + 1]; ++s)
        if (kind[s] != 0) {
          wall_cell_[c] = 1;
          break;
        }
  }

  // The tasks of the symmetric loop (see task_particles). With at least 8 blocks of about 4
  // cell columns, each block is a whole column of the grid and the colour its parity: two
  // colours, so two barriers per evaluation (a thread the OS deschedules holds the others at
  // every barrier). Otherwise blocks of about 4 x 2 cells, colour = (block column parity) +
  // 2 (block row parity). Every block is at least 2 cells wide (and high, unless it is the
  // whole height), so two blocks of one colour are a block apart.
  void build_tasks(const CellGrid& grid, const std::int64_t* kind, Index n, const Index* order) {
    const Index nx = grid.nx(), ny = grid.ny();
    Index bx = std::max<Index>(1, nx / 4);
    if (grid.spec().periodic_x && bx > 1 && bx % 2 == 1) --bx;
    const bool columns = bx >= 8;
    const Index by = columns ? 1 : std::max<Index>(1, ny / 2);
    const Index ncolours = columns ? 2 : 4;
    const auto& start = grid.cell_start();
    task_particles_.clear();
    task_particles_.reserve(static_cast<std::size_t>(n));
    task_start_.assign(1, 0);
    task_walls_.clear();
    task_wall_start_.assign(1, 0);
    colour_start_.assign(1, 0);
    for (Index colour = 0; colour < ncolours; ++colour) {
      for (Index J = colour / 2; J < by; J += 2) {
        for (Index I = colour % 2; I < bx; I += 2) {
          const Index x0 = I * nx / bx, x1 = (I + 1) * nx / bx;
          const Index y0 = J * ny / by, y1 = (J + 1) * ny / by;
          for (Index x = x0; x < x1; ++x)  // the grid's order: y fastest
            for (Index y = y0; y < y1; ++y) {
              const Index cell = x * ny + y;
              for (Index s = start[static_cast<std::size_t>(cell)];
                   s < start[static_cast<std::size_t>(cell + 1)]; ++s) {
                const Index a = order == nullptr ? s : order[s];
                if (kind[a] == 0) task_particles_.push_back(a);
                else task_walls_.push_back(a);
              }
            }
          task_start_.push_back(static_cast<Index>(task_particles_.size()));
          task_wall_start_.push_back(static_cast<Index>(task_walls_.size()));
        }
      }
      colour_start_.push_back(static_cast<Index>(task_start_.size()) - 1);
    }
  }

  // Fills row a (up to stride entries) and returns the number of neighbours found. The 3 cells
  // of a column of the grid are contiguous in the sorted order (y varies fastest), so each of
  // the 3 columns around a is one range of candidates; a column across the periodic seam
  // carries its image code, which for any pair within the radius (< L/3) is the minimum image.
  template <bool kIndirect>
  Index scan(const CellGrid& grid, const Real* pos, const std::int64_t* kind, Index a, Real r2max,
             const Index* order, bool& walls_seen) {
    const Index nx = grid.nx(), ny = grid.ny();
    const bool periodic = grid.spec().periodic_x;
    const auto& start = grid.cell_start();
    const Index cell = kIndirect ? grid.cell_of_input(a) : grid.cell_of(a);
    const Index cx = cell / ny, cy = cell % ny;
    const Index y0 = std::max<Index>(cy - 1, 0), y1 = std::min(cy + 1, ny - 1);
    const bool a_wall = kind[a] != 0;
    // Half rows (is_half): a fluid target keeps only fluid b > a and walls.
    const bool a_half = is_half() && !a_wall;
    const Real xa = pos[2 * a], ya = pos[2 * a + 1];
    Entry* out = entries_.data() + a * stride_;
    const Index last = stride_ - 1;  // a row that overflows keeps writing its last entry
    Index k = 0;
    // Candidates [s0, s1) of the sorted order, image code `code`.
    // plain: every candidate of the range is a fluid b > a (a half row's range after a, in
    // cells without walls), so the distance alone decides.
    auto range = [&](Index s0, Index s1, unsigned code, bool plain) {
      const Real off = offsets_[code];
      const Entry tag = Entry(code) << kShiftBits;
      Index slot = s0;
#if defined(__AVX2__)
      if constexpr (!kIndirect) {
        // Four candidates b = slot..slot+3 (contiguous: positions and kinds load as vectors)
        // while the row has room for a whole store of four; the rest one at a time below.
        if (simd && plain)
          slot = scan4<true>(pos, kind, a, xa, ya, off, tag, r2max, a_wall, a_half, s0, s1,
                             out, k, walls_seen);
        else if (simd)
          slot = scan4<false>(pos, kind, a, xa, ya, off, tag, r2max, a_wall, a_half, s0, s1,
                              out, k, walls_seen);
      }
#else
      (void)plain;
#endif
      for (; slot < s1; ++slot) {
        const Index b = kIndirect ? order[slot] : slot;
        const Real rx = (xa - pos[2 * b]) + off;
        const Real ry = ya - pos[2 * b + 1];
        // Appended without a branch (a third of the candidates are neighbours, so a branch
        // here mispredicts often); a rejected candidate is overwritten by the next one.
        const bool b_wall = kind[b] != 0;
        const bool keep = rx * rx + ry * ry < r2max && b != a && !(a_wall && b_wall) &&
                          (!a_half || b > a || b_wall);
        out[std::min(k, last)] = static_cast<Entry>(b) | tag;
        k += keep ? 1 : 0;
        walls_seen = walls_seen || (keep && b_wall);
      }
    };
    // A half row in a sorted build: the columns left of a's hold lower indices, those right of
    // it higher ones (across the periodic seam the other way round); in its own column the
    // cells below a's hold lower indices, those above higher ones, and its own cell lower
    // ones up to a. The candidates of a cell without walls that have lower indices are fluid
    // b < a, of which a half row keeps none: such a cell is skipped (a's own from a + 1), and
    // in the rest every candidate is a fluid b > a (plain). Cells with walls are tested in
    // full. Consecutive cells treated alike are one range.
    const bool sorted_half = !kIndirect && a_half;
    // side: -1 the column holds lower indices than a's, 0 a's own, +1 higher ones.
    auto column = [&](Index x, unsigned code, int side) __attribute__((always_inline)) {
      if (!sorted_half) {
        const Index s0 = start[static_cast<std::size_t>(x * ny + y0)];
        const Index s1 = start[static_cast<std::size_t>(x * ny + y1 + 1)];
        if (s0 < s1) range(s0, s1, code, false);
        return;
      }
      const std::size_t c0 = static_cast<std::size_t>(x * ny + y0);
      const std::size_t c1 = static_cast<std::size_t>(x * ny + y1 + 1);
      if (std::find(wall_cell_.begin() + c0, wall_cell_.begin() + c1, 1) ==
          wall_cell_.begin() + c1) {  // no wall: the common case, one plain range
        if (side < 0) return;
        const Index s0 = side > 0 ? start[c0] : std::max(start[c0], a + 1);
        if (s0 < start[c1]) range(s0, start[c1], code, true);
        return;
      }
      Index r0 = 0, r1 = 0;  // the pending range and its kind
      bool open = false, open_plain = false;
      for (Index y = y0; y <= y1; ++y) {
        const std::size_t c = static_cast<std::size_t>(x * ny + y);
        const int rel = side != 0 ? side : (y < cy ? -1 : y > cy ? 1 : 0);
        Index s0 = start[c];
        const Index s1 = start[c + 1];
        bool plain = false;
        if (wall_cell_[c] == 0) {
          if (rel < 0) continue;
          if (rel == 0) s0 = std::max(s0, a + 1);
          plain = true;
        }
        if (s0 >= s1) continue;
        if (open && s0 == r1 && plain == open_plain) {
          r1 = s1;
          continue;
        }
        if (open) range(r0, r1, code, open_plain);
        r0 = s0;
        r1 = s1;
        open = true;
        open_plain = plain;
      }
      if (open) range(r0, r1, code, open_plain);
    };
    if (!periodic) {
      if (cx > 0) column(cx - 1, 0, -1);
      column(cx, 0, 0);
      if (cx + 1 < nx) column(cx + 1, 0, 1);
    } else if (cx == 0) {
      column(nx - 1, 2, 1);  // across the seam: b near x_max, r_x + L
      column(0, 0, 0);
      column(1, 0, 1);
    } else if (cx == nx - 1) {
      column(nx - 2, 0, -1);
      column(nx - 1, 0, 0);
      column(0, 1, -1);      // across the seam: b near x_min, r_x - L
    } else {
      column(cx - 1, 0, -1);
      column(cx, 0, 0);
      column(cx + 1, 0, 1);
    }
    return k;
  }

#if defined(__AVX2__)
  // Row of a shuffle table: for a 4-bit mask of kept candidates, the byte shuffle that moves
  // their 32-bit entries to the front, in order.
  static const std::array<std::array<std::uint8_t, 16>, 16>& compress_table() {
    static const auto table = [] {
      std::array<std::array<std::uint8_t, 16>, 16> t{};
      for (unsigned m = 0; m < 16; ++m) {
        unsigned w = 0;
        for (unsigned lane = 0; lane < 4; ++lane) {
          if (((m >> lane) & 1U) == 0) continue;
          for (unsigned byte = 0; byte < 4; ++byte)
            t[m][4 * w + byte] = static_cast<std::uint8_t>(4 * lane + byte);
          ++w;
        }
        for (unsigned i = 4 * w; i < 16; ++i) t[m][i] = 0x80;  // zero the unused lanes
      }
      return t;
    }();
    return table;
  }

  // The four-at-a-time part of a candidate range: the same test as the scalar loop,
  // rx = (x_a - x_b) + off, ry = y_a - y_b, r^2 < r2max, b != a, not wall-wall. Returns the
  // first slot it did not take; k advances by the number kept.
  // kPlain: every candidate is a fluid b > a (see scan's `plain`): no kinds are loaded and no
  // index is tested.
  template <bool kPlain>
  Index scan4(const Real* pos, const std::int64_t* kind, Index a, Real xa, Real ya, Real off,
              Entry tag, Real r2max, bool a_wall, bool a_half, Index s0, Index s1, Entry* out,
              Index& k, bool& walls_seen) const {
    const auto& table = compress_table();
    const __m256d vxa = _mm256_set1_pd(xa), vya = _mm256_set1_pd(ya);
    const __m256d voff = _mm256_set1_pd(off), vr2 = _mm256_set1_pd(r2max);
    const __m256i va = _mm256_set1_epi64x(static_cast<long long>(a));
    const __m256i vzero = _mm256_setzero_si256();
    const __m256i vawall = _mm256_set1_epi64x(a_wall ? -1 : 0);
    const __m256i vhalf = _mm256_set1_epi64x(a_half ? -1 : 0);
    __m256i kept_walls = _mm256_setzero_si256();
    const __m128i vtag = _mm_set1_epi32(static_cast<int>(tag));
    const __m128i step = _mm_setr_epi32(0, 1, 2, 3);
    const __m256i lanes = _mm256_setr_epi64x(0, 1, 2, 3);
    const __m256i pair_lanes = _mm256_setr_epi64x(0, 0, 1, 1);
    Index slot = s0;
    // Whole groups of four, then the last 1-3 candidates of the range as one group whose
    // loads are masked (no read past the range, which may be the end of the arrays).
    for (; slot < s1 && k + 4 <= stride_; slot += 4) {
      const Index left = s1 - slot;
      __m256d p01, p23;
      __m256i kb = vzero, valid;
      if (left >= 4) {
        p01 = _mm256_loadu_pd(pos + 2 * slot);
        p23 = _mm256_loadu_pd(pos + 2 * slot + 4);
        if constexpr (!kPlain)
          kb = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(kind + slot));
        valid = _mm256_set1_epi64x(-1);
      } else {
        const __m256i vleft = _mm256_set1_epi64x(static_cast<long long>(left));
        valid = _mm256_cmpgt_epi64(vleft, lanes);
        const __m256i m01 = _mm256_cmpgt_epi64(vleft, pair_lanes);
        const __m256i m23 = _mm256_cmpgt_epi64(
            vleft, _mm256_add_epi64(pair_lanes, _mm256_set1_epi64x(2)));
        p01 = _mm256_maskload_pd(pos + 2 * slot, m01);
        p23 = _mm256_maskload_pd(pos + 2 * slot + 4, m23);
        if constexpr (!kPlain)
          kb = _mm256_maskload_epi64(reinterpret_cast<const long long*>(kind + slot), valid);
      }
      // (x0 y0 x1 y1), (x2 y2 x3 y3) -> x = (x0 x1 x2 x3), y = (y0 y1 y2 y3)
      const __m256d lo = _mm256_unpacklo_pd(p01, p23);  // x0 x2 x1 x3
      const __m256d hi = _mm256_unpackhi_pd(p01, p23);  // y0 y2 y1 y3
      const __m256d xb = _mm256_permute4x64_pd(lo, 0xD8);
      const __m256d yb = _mm256_permute4x64_pd(hi, 0xD8);
      const __m256d rx = _mm256_add_pd(_mm256_sub_pd(vxa, xb), voff);
      const __m256d ry = _mm256_sub_pd(vya, yb);
      const __m256d r2 = _mm256_add_pd(_mm256_mul_pd(rx, rx), _mm256_mul_pd(ry, ry));
      const __m256i near = _mm256_castpd_si256(_mm256_cmp_pd(r2, vr2, _CMP_LT_OQ));
      __m256i keep;
      if constexpr (kPlain) {
        keep = _mm256_and_si256(near, valid);
      } else {
        const __m256i b = _mm256_add_epi64(_mm256_set1_epi64x(static_cast<long long>(slot)),
                                           lanes);
        const __m256i self = _mm256_cmpeq_epi64(b, va);
        const __m256i b_wall = _mm256_xor_si256(_mm256_cmpeq_epi64(kb, vzero),
                                                _mm256_set1_epi64x(-1));
        // A half row also drops fluid b < a (b > a or a wall is kept).
        const __m256i lower = _mm256_andnot_si256(
            _mm256_or_si256(_mm256_cmpgt_epi64(b, va), b_wall), vhalf);
        const __m256i drop =
            _mm256_or_si256(_mm256_or_si256(self, _mm256_and_si256(vawall, b_wall)), lower);
        keep = _mm256_and_si256(_mm256_andnot_si256(drop, near), valid);
        kept_walls = _mm256_or_si256(kept_walls, _mm256_and_si256(keep, b_wall));
      }
      const unsigned mask =
          static_cast<unsigned>(_mm256_movemask_pd(_mm256_castsi256_pd(keep)));
      const __m128i entries = _mm_or_si128(
          _mm_add_epi32(_mm_set1_epi32(static_cast<int>(slot)), step), vtag);
      const __m128i shuffle =
          _mm_loadu_si128(reinterpret_cast<const __m128i*>(table[mask].data()));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(out + k), _mm_shuffle_epi8(entries, shuffle));
      k += static_cast<Index>(__builtin_popcount(mask));
    }
    walls_seen = walls_seen || !_mm256_testz_si256(kept_walls, kept_walls);
    return std::min(slot, s1);
  }
#endif

  // Rows to the longest + kSpare (see the head of this file): the same rows, entry for
  // entry, at a smaller stride. Serial: row a moves down to a * stride from a * stride_, over
  // rows not yet moved.
  void pack(Index stride) {
    for (Index a = 1; a < n_; ++a)
      std::copy_n(entries_.data() + a * stride_, count_[static_cast<std::size_t>(a)],
                  entries_.data() + a * stride);
    stride_ = stride;
    entries_.resize(static_cast<std::size_t>(n_ * stride_ + 4));  // the 4 of slack kept
  }

  static constexpr Index kSpare = 8;
  Index n_ = 0;
  Index stride_ = 48;
  Real radius_ = 0;
  Real offsets_[3] = {0, 0, 0};
  BigVector<Index> count_;  // the large arrays on huge pages (huge_pages.hpp)
  BigVector<Entry> entries_;
  BigVector<Index> up_, walls_;  // symmetric: parts of each fluid row
  std::vector<char> wall_cell_;    // half, sorted builds: cells of the grid that hold walls
  std::vector<Index> task_particles_, task_start_, colour_start_;
  std::vector<Index> task_walls_, task_wall_start_;
  bool in_cell_order_ = true;
};

}  // namespace sphflume
