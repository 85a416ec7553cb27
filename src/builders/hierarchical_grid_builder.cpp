// Two-level grid builder (hierarchical_grid.h) after Kalojanov, Billeter & Slusallek, "Two-Level
// Grids for Ray Tracing on GPUs" (Eurographics 2011), sort-based at both levels:
//   1. top grid from the density heuristic with λ_top cells per primitive; (top cell, primitive)
//      pairs sorted by cell give each top cell's primitives;
//   2. each non-empty top cell gets a sub-grid over its primitives' bounds clipped to the cell, its
//      resolution from the same heuristic with λ_leaf on the cell's primitive count;
//   Either level's resolution is lowered where the references would exceed the budget
//   (grid_builder.h, reference_budget: 100k coincident triangles would otherwise need ~10^10);
//   3. (leaf cell, primitive) pairs over all sub-grids, sorted by the global leaf cell index, give
//      the leaf cell table (leaf cells of one top cell are consecutive).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "builders/grid_builder.h"
#include "cutrace/accel/hierarchical_grid.h"
#include "cutrace/core/bits.h"
#include "cutrace/core/error.h"

namespace cutrace {
namespace {

// λ_top: top cells per primitive. With λ_leaf = grid_density (5 by default), 1/16..1/4 gave the
// same work per ray on teapot and bunny (tests/unit/test_grid.cpp prints it); fewer top cells cost
// fewer sub-grid entries per ray.
constexpr double kTopDensity = 0.125;
constexpr uint32_t kTopMaxAxisRes = 1024;

/// Box of top cell (x, y, z) of `top`, grown by the top level's padding and rounded outwards to
/// float (far from the origin a float step can exceed the padding).
Aabb top_cell_box(const grid_build::Frame& top, uint32_t x, uint32_t y, uint32_t z) {
  const uint32_t c[3] = {x, y, z};
  Aabb b;
  for (int a = 0; a < 3; ++a) {
    const double lo = double(top.g.lo[a]) + double(c[a]) * top.g.cell[a] - top.pad[a];
    const double hi = double(top.g.lo[a]) + double(c[a] + 1) * top.g.cell[a] + top.pad[a];
    b.lo[a] = float_at_or_below(lo);
    b.hi[a] = float_at_or_above(hi);
  }
  return b;
}

/// `b` clamped into `cell` (never empty: a box outside shrinks to a point on the cell's boundary).
Aabb clip(const Aabb& b, const Aabb& cell) {
  return Aabb{vmin(vmax(b.lo, cell.lo), cell.hi), vmin(vmax(b.hi, cell.lo), cell.hi)};
}

}  // namespace

void build_hierarchical_grid(BuiltAccel& out, const BuildOptions& opt) {
  using namespace grid_build;
  check_options(opt);
  const std::vector<Aabb> boxes = prim_boxes(out.prims);
  uint64_t n = 0;
  Aabb bounds = occupied_bounds(boxes, &n);
  out.stats.depth = 2;
  HierarchicalGridView v;
  if (n == 0) {  // the empty grid (res 0) misses every ray
    out.set_view(v);
    out.stats.details = "empty two-level grid";
    return;
  }
  bounds = pad_bounds(bounds);
  const double reach = length(bounds.extent());
  const double leaf_density = double(opt.grid_density);  // λ_leaf

  // 1. top grid (lowered until its references fit the budget) and its primitive lists
  const uint64_t budget = reference_budget(n);
  RefBound top_rb;
  const Frame top = bound_references(
      bounds, resolution(bounds.extent(), kTopDensity * double(n), opt.grid_max_cells, kTopMaxAxisRes), reach, budget,
      boxes.size(), opt.threads, [&](size_t i) { return boxes[i]; }, &top_rb);
  const uint64_t num_top = top.num_cells();
  const Csr top_csr = sort_pairs(num_top, emit_parallel(boxes.size(), opt.threads, [&](size_t i, Pairs& p) {
                                   if (!boxes[i].empty()) emit_pairs(top, boxes[i], out.prims[i], uint32_t(i), 0, p);
                                 }));
  auto cell_box = [&](uint64_t c) {
    return top_cell_box(top, uint32_t(c % top.g.res[0]), uint32_t(c / top.g.res[0] % top.g.res[1]),
                        uint32_t(c / (uint64_t(top.g.res[0]) * top.g.res[1])));
  };

  // 2. a sub-grid per non-empty top cell, over its primitives' boxes clipped to the cell; its
  //    resolution lowered until its references fit its share of the budget, that of its top cell
  //    in the top references (so all leaf references together fit the budget too), never < n_c
  const double top_refs = double(std::max<size_t>(1, top_csr.ids.size()));
  std::vector<Frame> subs(num_top);
  std::vector<uint8_t> sub_reduced(num_top, 0);
  parallel_for(num_top, 16, opt.threads, [&](size_t begin, size_t end) {
    for (size_t c = begin; c < end; ++c) {
      const uint32_t first = top_csr.begin[c], last = top_csr.begin[c + 1];
      if (first == last) continue;
      const Aabb cb = cell_box(c);
      Aabb sub;
      for (uint32_t k = first; k < last; ++k) sub.extend(clip(boxes[top_csr.ids[k]], cb));
      sub = pad_bounds(sub);
      const uint64_t count = last - first;
      const uint64_t share = std::max<uint64_t>(count, uint64_t(std::ceil(double(budget) * double(count) / top_refs)));
      RefBound rb;
      subs[c] = bound_references(
          sub, resolution(sub.extent(), leaf_density * double(count), opt.grid_max_cells, kHGridMaxRes), reach, share,
          count, 1, [&](size_t i) { return clip(boxes[top_csr.ids[first + i]], cb); }, &rb);
      sub_reduced[c] = rb.reduced();
    }
  });
  uint64_t num_sub_reduced = 0;
  for (uint8_t r : sub_reduced) num_sub_reduced += r;
  std::vector<HGridTopCell> cells(num_top);
  uint64_t num_leaves = 0, non_empty_top = 0;
  uint32_t max_res = 0;
  for (uint64_t c = 0; c < num_top; ++c) {
    const GridFrame& g = subs[c].g;
    cells[c] = HGridTopCell{g.lo, uint32_t(num_leaves), g.cell, g.res[0] | g.res[1] << kHGridResBits | g.res[2] << (2 * kHGridResBits)};
    num_leaves += subs[c].num_cells();
    if (num_leaves >= 0xFFFFFFFFull) throw Error("two-level grid: more than 2^32-1 leaf cells; lower grid_density");
    non_empty_top += g.res[0] != 0;
    max_res = std::max({max_res, g.res[0], g.res[1], g.res[2]});
  }

  // 3. (leaf cell, primitive) pairs of all sub-grids, sorted by global leaf cell
  const Csr leaf_csr = sort_pairs(num_leaves, emit_parallel(num_top, opt.threads, [&](size_t c, Pairs& p) {
                                    const Aabb cb = cell_box(c);
                                    for (uint32_t k = top_csr.begin[c]; k < top_csr.begin[c + 1]; ++k) {
                                      const uint32_t id = top_csr.ids[k];
                                      emit_pairs(subs[c], clip(boxes[id], cb), out.prims[id], id, cells[c].leaf_begin, p);
                                    }
                                  }));

  v.top_grid = top.g;
  v.top = out.blob.append(cells);
  v.leaf_begin = out.blob.append(leaf_csr.begin);
  v.prim_ids = out.blob.append(leaf_csr.ids);
  out.set_view(v);
  out.stats.nodes = top.num_cells() + num_leaves;
  for (uint64_t l = 0; l < num_leaves; ++l) out.stats.leaves += leaf_csr.begin[l + 1] > leaf_csr.begin[l];
  out.stats.bytes = cells.size() * sizeof(HGridTopCell) + (leaf_csr.begin.size() + leaf_csr.ids.size()) * sizeof(uint32_t);
  out.stats.prim_refs = leaf_csr.ids.size();
  char details[480];
  int len = std::snprintf(
      details, sizeof(details),
      "top %ux%ux%u (λ=%g, %llu non-empty), %llu leaf cells (λ=%g, ≤%u per axis), %.2f refs/prim, mailbox %d",
      top.g.res[0], top.g.res[1], top.g.res[2], kTopDensity, (unsigned long long)non_empty_top,
      (unsigned long long)num_leaves, leaf_density, max_res, double(leaf_csr.ids.size()) / double(n), kGridMailboxSize);
  if (top_rb.reduced())
    len += std::snprintf(details + len, sizeof(details) - size_t(len),
                         "; top resolution reduced from %ux%ux%u to %ux%ux%u to bound references (estimate %llu > "
                         "budget %llu)",
                         top_rb.from[0], top_rb.from[1], top_rb.from[2], top.g.res[0], top.g.res[1], top.g.res[2],
                         (unsigned long long)top_rb.estimate_from, (unsigned long long)budget);
  if (num_sub_reduced > 0)
    std::snprintf(details + len, sizeof(details) - size_t(len),
                  "; resolution reduced in %llu sub-grids to bound references (budget %llu in all)",
                  (unsigned long long)num_sub_reduced, (unsigned long long)budget);
  out.stats.details = details;
}

}  // namespace cutrace
