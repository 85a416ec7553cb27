#pragma once
// Builders of the uniform grid (uniform_grid.h) and the two-level grid (hierarchical_grid.h), and
// the pieces they share. Both see only primitive boxes (and, to drop cells a triangle's box covers
// but the triangle misses, its vertices) and keep the primitives in id order.
//
// Robustness: the traversal decides cells in float, so a ray may walk through a neighbour of the
// cell that truly holds a hit point when it passes within rounding distance of a cell edge. Each
// primitive box (and cell, for the triangle test) is therefore padded by a bound on that error:
//   - the running sums tMax += tDelta: at most (u/2)·r² cells after r steps (u = 2^-24, r the grid's
//     largest resolution; the bound for recursive summation, Higham, "Accuracy and Stability of
//     Numerical Algorithms", §4.2), padded 4× as 2u·r² cells;
//   - the entry point (org − lo) + dir·t and the watertight test's own v − org: about 2u of the
//     distance from the ray origin, padded as 4u·(scene diagonal);
//   - plus a fixed 10^-5 cell.
// The grid-aligned rays of tests/unit/test_grid.cpp agree with brute force even without the
// fixed part. A ray from farther away is re-based before traversal (accel/rebase.h) to half a
// diagonal before the scene box, so every origin a grid sees is within that reach.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "cutrace/accel/uniform_grid.h"
#include "cutrace/builders/builder.h"
#include "cutrace/core/parallel.h"

namespace cutrace {

/// Builds AccelKind::Grid into `out` (out.prims stays in id order): cells ≈ opt.grid_density × N,
/// capped at opt.grid_max_cells, then lowered until the references fit reference_budget(N).
void build_uniform_grid(BuiltAccel& out, const BuildOptions& opt);
/// Builds AccelKind::HGrid into `out`: a top grid of ≈ N/8 cells, and in each non-empty top cell
/// a sub-grid of ≈ opt.grid_density cells per primitive of the cell, over its primitives' bounds.
/// The top grid's references fit reference_budget(N), and so do all sub-grids' together (each
/// sub-grid gets the share of the budget that its top cell has of the top references).
void build_hierarchical_grid(BuiltAccel& out, const BuildOptions& opt);

namespace grid_build {

/// Largest grid_max_cells accepted: 1024³ cells (the per-axis cap of the uniform and top grids,
/// cubed). Beyond it the cell table alone would take over 4 GiB.
constexpr uint64_t kMaxCellsCap = uint64_t(1) << 30;

/// Reference budget of one grid level over n primitives: max(kRefsPerPrim · n, kMinRefBudget)
/// (cell, primitive) references, i.e. at most 64 per primitive on average, and never less than
/// 2^20 (4 MiB of ids) so small scenes keep the density heuristic's resolution. The density
/// heuristic alone gives references ≈ N × cells when every primitive spans the whole scene
/// (e.g. 100k coincident triangles: ~10^10); the builders lower the resolution until the O(N)
/// estimate (estimate_refs) fits the budget.
constexpr uint64_t kRefsPerPrim = 64;
constexpr uint64_t kMinRefBudget = uint64_t(1) << 20;
inline uint64_t reference_budget(uint64_t n) { return std::max(kRefsPerPrim * n, kMinRefBudget); }

/// Validates the grid options (density finite and > 0, 1 ≤ max cells ≤ kMaxCellsCap); throws
/// cutrace::Error naming the option.
void check_options(const BuildOptions& opt);

/// Union of the non-empty boxes; *count receives how many there are.
Aabb occupied_bounds(const std::vector<Aabb>& boxes, uint64_t* count);

/// `b` grown by a small margin on every axis so no extent is zero (flat and point-like scenes).
Aabb pad_bounds(const Aabb& b);

/// Cells per axis for ≈ `target_cells` cubic-ish cells over a box of `extent` (all > 0):
/// res_a = max(1, round(extent_a · (target / Π extent)^(1/d))), where axes that would get less than
/// one cell (flat boxes) are set to 1 and d counts the others; then scaled down until the total is
/// ≤ max_cells and every axis ≤ max_axis.
std::array<uint32_t, 3> resolution(Vec3f extent, double target_cells, uint64_t max_cells, uint32_t max_axis);

/// One step down in resolution for a grid whose `measure` (cells, or estimated references) should
/// become ≈ `target`: every axis above 1 cell is scaled by (target / measure)^(1/d), at least one
/// cell comes off the largest axis, and no axis drops below 1.
void shrink_resolution(std::array<uint32_t, 3>& res, double target, double measure);

/// A grid being filled: its frame (as the traversal sees it) and the padding of primitive boxes
/// (world units per axis) that covers the traversal's rounding (see the note above).
struct Frame {
  GridFrame g;
  std::array<double, 3> pad{};
  Frame() = default;  ///< no cells
  /// Grid over `box` with `res` cells; `reach` bounds the distance of ray origins (scene diagonal).
  Frame(const Aabb& box, const std::array<uint32_t, 3>& res, double reach);
  uint64_t num_cells() const { return uint64_t(g.res[0]) * g.res[1] * g.res[2]; }
  /// Inclusive cell range [lo, hi] per axis overlapped by `b` grown by `pad`, clamped to the grid.
  void cell_range(const Aabb& b, uint32_t lo[3], uint32_t hi[3]) const;
  /// x-fastest index of cell (x, y, z).
  uint64_t index(uint32_t x, uint32_t y, uint32_t z) const { return x + uint64_t(g.res[0]) * (y + uint64_t(g.res[1]) * z); }
};

/// Upper bound on the references `f` gets from boxes box_at(0..n) (empty boxes skipped): the sum
/// of each box's cell range size, Π per axis (hi - lo + 1). O(n); emit_pairs never emits more.
/// Summed on `threads` host threads (1: inline, for callers already inside a parallel_for).
template <class BoxAt>
uint64_t estimate_refs(const Frame& f, size_t n, unsigned threads, BoxAt&& box_at) {
  const size_t chunks = std::max<size_t>(1, std::min<size_t>(n / 4096 + 1, 8 * size_t(resolve_threads(threads))));
  std::vector<uint64_t> sums(chunks, 0);
  auto run = [&](size_t c) {
    uint64_t sum = 0;
    for (size_t i = c * n / chunks; i < (c + 1) * n / chunks; ++i) {
      const Aabb b = box_at(i);
      if (b.empty()) continue;
      uint32_t lo[3], hi[3];
      f.cell_range(b, lo, hi);
      sum += uint64_t(hi[0] - lo[0] + 1) * (hi[1] - lo[1] + 1) * (hi[2] - lo[2] + 1);
    }
    sums[c] = sum;
  };
  if (chunks == 1 || threads == 1)
    for (size_t c = 0; c < chunks; ++c) run(c);
  else
    parallel_for(chunks, 1, threads, [&](size_t b, size_t e) {
      for (size_t c = b; c < e; ++c) run(c);
    });
  uint64_t total = 0;
  for (uint64_t v : sums) total += v;
  return total;
}

/// How bound_references changed a resolution.
struct RefBound {
  std::array<uint32_t, 3> from{}, to{};  ///< the heuristic's resolution, and the one kept
  uint64_t estimate_from = 0, estimate_to = 0;  ///< estimate_refs at each
  bool reduced() const { return from != to; }
};

/// The frame over `box` with resolution `res`, or, while estimate_refs exceeds `budget`, with every
/// axis scaled by (budget / estimate)^(1/d) (d = axes with more than one cell, so in 3D the cube
/// root; at least 1 cell per axis, and at least one cell fewer per round) and re-estimated. Ends at
/// one cell if need be (n references, which every budget ≥ n admits).
template <class BoxAt>
Frame bound_references(const Aabb& box, std::array<uint32_t, 3> res, double reach, uint64_t budget, size_t n,
                       unsigned threads, BoxAt&& box_at, RefBound* info = nullptr) {
  Frame f(box, res, reach);
  uint64_t est = estimate_refs(f, n, threads, box_at);
  if (info) {
    info->from = res;
    info->estimate_from = est;
  }
  while (est > budget && f.num_cells() > 1) {
    shrink_resolution(res, double(budget), double(est));
    f = Frame(box, res, reach);
    est = estimate_refs(f, n, threads, box_at);
  }
  if (info) {
    info->to = res;
    info->estimate_to = est;
  }
  return f;
}

/// Whether a triangle overlaps boxes of half extents `half` (the padded cells of one grid): the
/// separating axis test of Akenine-Möller, "Fast 3D Triangle-Box Overlap Testing" (JGT 2001), in
/// double precision. The triangle's projections onto the 13 candidate axes are computed once;
/// each box then costs one projection of its centre per axis.
class TriangleCellTest {
 public:
  TriangleCellTest() = default;  ///< no axes: overlaps everything
  TriangleCellTest(const PackedPrim& tri, const std::array<double, 3>& half);
  /// True unless an axis separates the triangle from the box centred at `c`.
  bool overlaps(const std::array<double, 3>& c) const;

 private:
  struct Axis {
    std::array<double, 3> d;  ///< direction (not normalized)
    double lo, hi;            ///< the triangle's projection
    double r;                 ///< the box's projected half width
  };
  Axis axes_[13];
  int n_ = 0;
};

/// (cell, primitive) reference pairs emitted by one chunk of work.
struct Pairs {
  std::vector<uint32_t> keys, values;
};

/// Appends a (key_offset + cell, value) pair for every cell of `f` that `range` (padded) overlaps
/// and, when `prim` is a triangle, that the triangle itself overlaps (cell padded likewise).
void emit_pairs(const Frame& f, const Aabb& range, const PackedPrim& prim, uint32_t value, uint64_t key_offset,
                Pairs& out);

/// Runs emit(i, pairs) for i in [0, n) on `threads` host threads (0 = all), each contiguous chunk
/// of i into its own Pairs; the chunks come back in order, so the result does not depend on the
/// number of threads.
template <class Fn>
std::vector<Pairs> emit_parallel(size_t n, unsigned threads, Fn&& emit) {
  const size_t chunks = std::max<size_t>(1, std::min<size_t>(n, 8 * size_t(resolve_threads(threads))));
  std::vector<Pairs> out(chunks);
  parallel_for(chunks, 1, threads, [&](size_t begin, size_t end) {
    for (size_t c = begin; c < end; ++c)
      for (size_t i = c * n / chunks; i < (c + 1) * n / chunks; ++i) emit(i, out[c]);
  });
  return out;
}

/// Reference pairs sorted by cell: begin has num_keys + 1 entries, key k owns
/// ids[begin[k] .. begin[k + 1]). The sort is a counting sort (a one-digit radix sort over the cell
/// index), stable over the chunks in order. Throws cutrace::Error past 2^32-1 references.
struct Csr {
  std::vector<uint32_t> begin;
  std::vector<uint32_t> ids;
};
Csr sort_pairs(uint64_t num_keys, const std::vector<Pairs>& chunks);

}  // namespace grid_build
}  // namespace cutrace
