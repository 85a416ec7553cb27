#pragma once
/// \file uniform_grid.h
/// Uniform grid (the lecture's "Регулярная сетка") and its traversal (host and device): the 3D-DDA
/// of Amanatides & Woo, "A Fast Voxel Traversal Algorithm for Ray Tracing" (Eurographics 1987),
/// visiting the cells a ray pierces in order, with per-ray mailboxing (Arnaldi, Priol & Bouatouch,
/// "A New Space Subdivision Method for Ray Tracing CSG Modelled Scenes", The Visual Computer 1987)
/// so a primitive that overlaps several cells is tested once, not "7 times with the same triangle"
/// as the lecture's figure shows.
///
/// Layout: `res` cells per axis over the box [lo, hi], cell (x, y, z) at index x + rx·(y + ry·z);
/// cell c references prim_ids[cell_begin[c] .. cell_begin[c + 1]) (CSR), indices into the primitive
/// array, which the grid builder leaves in id order. The builder assigns a primitive to every cell
/// that its box, and for a triangle the triangle itself, overlaps once grown by a bound on the
/// traversal's rounding error (see src/builders/grid_builder.h), so float cell decisions never lose a
/// hit (ray origins are within reach of the scene: farther ones are re-based, accel/rebase.h).
///
/// Resolution: cells ≈ grid_density × N (capped by grid_max_cells ≤ 1024³), then lowered (every
/// axis scaled by the cube root of budget / estimate, ≥ 1 cell per axis) until an O(N) estimate of
/// the references, Σ over primitive boxes of their cell-range size, fits the budget
/// max(64·N, 2^20) (grid_build::reference_budget). Without it N primitives that all span the scene
/// (100k coincident triangles) need ≈ N × cells ≈ 10^10 references. The build stats' details say
/// when this happened ("resolution reduced from … to … to bound references").
///
/// The DDA pieces (GridDda, GridMailbox, grid_visit_cell) are shared with hierarchical_grid.h.

#include <cstdint>

#include "cutrace/accel/accel.h"
#include "cutrace/geometry/box.h"

namespace cutrace {

/// Primitives a ray remembers as already tested (a shift register, so it stays in GPU registers).
constexpr int kGridMailboxSize = 8;

/// Per-ray mailbox: the last kGridMailboxSize primitive indices tested. Forgetting older ones only
/// costs a repeated test, never a wrong answer.
struct GridMailbox {
  uint32_t ids[kGridMailboxSize];

  CT_HDI GridMailbox() {
    for (int k = 0; k < kGridMailboxSize; ++k) ids[k] = 0xFFFFFFFFu;
  }
  /// True when `id` was tested already; otherwise remembers it and returns false.
  CT_HDI bool seen_or_insert(uint32_t id) {
    bool seen = false;
    for (int k = 0; k < kGridMailboxSize; ++k) seen |= ids[k] == id;
    if (seen) return true;
    for (int k = kGridMailboxSize - 1; k > 0; --k) ids[k] = ids[k - 1];
    ids[0] = id;
    return false;
  }
};

/// Geometry of a regular grid: box, cell size, its reciprocal, cells per axis.
struct GridFrame {
  Vec3f lo, hi;       ///< world-space box (hi = lo + cell·res up to rounding)
  Vec3f cell;         ///< cell size per axis (> 0)
  Vec3f inv_cell;     ///< 1 / cell
  uint32_t res[3] = {0, 0, 0};  ///< cells per axis (all 0: empty grid)

  CT_HDI Aabb box() const { return Aabb{lo, hi}; }
  CT_HDI uint32_t num_cells() const { return res[0] * res[1] * res[2]; }
};

/// The grid with corner `lo`, cell size `cell` and `r` cells per axis (hi and 1/cell derived, in
/// the one way the builders and the traversals share).
CT_HDI GridFrame make_grid_frame(Vec3f lo, Vec3f cell, uint32_t rx, uint32_t ry, uint32_t rz) {
  GridFrame g;
  g.lo = lo;
  g.cell = cell;
  g.res[0] = rx;
  g.res[1] = ry;
  g.res[2] = rz;
  g.hi = lo + cell * Vec3f(float(rx), float(ry), float(rz));
  g.inv_cell = Vec3f(1.f / cell.x, 1.f / cell.y, 1.f / cell.z);
  return g;
}

/// Amanatides–Woo walk through the cells of one grid. Ray parameters are kept relative to the
/// entry parameter `t_base`, so the increments accumulate rounding on grid-sized numbers only,
/// not on the (possibly large) distance from the ray origin.
struct GridDda {
  int cell[3];       ///< current cell
  int step[3];       ///< +1, -1, or 0 for an axis the ray does not move along
  int res[3];
  float t_max[3];    ///< the lecture's tMax: where the ray crosses the next cell boundary of each axis
  float t_delta[3];  ///< the lecture's tDelta: ray parameter per cell along each axis
  float t_base;      ///< entry parameter; t_max are relative to it

  /// Starts at parameter `t_enter` (the ray clipped to the grid box). The entry cell is clamped to
  /// the grid, so rounding at the box faces, and entry points far from the origin, stay inside.
  CT_HDI void init(const GridFrame& g, const Ray& ray, const BoxRay& br, float t_enter) {
    t_base = t_enter;
    for (int a = 0; a < 3; ++a) {
      res[a] = int(g.res[a]);
      const float q = (ray.org[a] - g.lo[a]) + ray.dir[a] * t_enter;  // entry point, grid coordinates
      // fmaxf maps a NaN (0·inf) to cell 0; clamping in float keeps huge values convertible
      const float c = fminf(fmaxf(floorf(q * g.inv_cell[a]), 0.f), float(res[a] - 1));
      cell[a] = int(c);
      const float inv = br.inv[a];
      if (isinf(inv)) {  // zero (or denormal) direction component: never steps on this axis
        step[a] = 0;
        t_max[a] = INFINITY;
        t_delta[a] = INFINITY;
      } else {
        step[a] = inv > 0.f ? 1 : -1;
        const float boundary = (inv > 0.f ? c + 1.f : c) * g.cell[a];
        t_max[a] = fmaxf((boundary - q) * inv, 0.f);
        t_delta[a] = g.cell[a] * fabsf(inv);
      }
    }
  }
  /// Cell index in the grid's x-fastest order.
  CT_HDI uint32_t index() const { return uint32_t(cell[0] + res[0] * (cell[1] + res[1] * cell[2])); }
  /// Parameter where the ray leaves the current cell (t_max are never NaN, so plain comparisons
  /// serve; they spare the host a libm call per cell).
  CT_HDI float exit() const {
    const float t = t_max[0] < t_max[1] ? t_max[0] : t_max[1];
    return t_base + (t < t_max[2] ? t : t_max[2]);
  }
  /// The lecture's step to the next cell (written out per axis so the arrays stay in registers on
  /// the GPU); false once the walk leaves the grid.
  CT_HDI bool advance() {
    if (t_max[0] <= t_max[1] && t_max[0] <= t_max[2]) {
      t_max[0] += t_delta[0];
      cell[0] += step[0];
      return cell[0] >= 0 && cell[0] < res[0];
    }
    if (t_max[1] <= t_max[2] && t_max[1] <= t_max[0]) {
      t_max[1] += t_delta[1];
      cell[1] += step[1];
      return cell[1] >= 0 && cell[1] < res[1];
    }
    t_max[2] += t_delta[2];
    cell[2] += step[2];
    return cell[2] >= 0 && cell[2] < res[2];
  }
  /// Hard bound on the cells a walk can visit: it can never loop forever.
  CT_HDI uint32_t max_steps() const { return uint32_t(res[0] + res[1] + res[2] + 3); }
};

/// Tests the primitives ids[0..n) of one cell, skipping those the mailbox has seen; counts the
/// cell. Returns true when something was hit (with AnyHit it stops at the first hit).
template <bool AnyHit, class Leaf>
CT_HDI bool grid_visit_cell(const uint32_t* ids, uint32_t n, GridMailbox& mailbox, Leaf& leaf, Hit& hit) {
  leaf.count_node();
  bool found = false;
  for (uint32_t k = 0; k < n; ++k) {
    if (mailbox.seen_or_insert(ids[k])) continue;
    if (leaf.list(ids + k, 1, hit)) {
      found = true;
      if (AnyHit) return true;
    }
  }
  return found;
}

struct UniformGridView {
  GridFrame grid;
  const uint32_t* cell_begin = nullptr;  ///< num_cells + 1 entries into prim_ids
  const uint32_t* prim_ids = nullptr;    ///< primitive indices, grouped by cell
  CT_HDI void relocate(const uint8_t* base) {
    relocate_pointer(cell_begin, base);
    relocate_pointer(prim_ids, base);
  }
};

/// Uniform grid traversal: clip to the grid box, then walk the cells front to back.
struct UniformGrid {
  using View = UniformGridView;
  template <bool AnyHit, class Leaf>
  CT_HDI static void traverse(const View& v, const Ray& ray, Leaf& leaf, Hit& hit) {
    if (v.grid.res[0] == 0) return;
    const BoxRay br(ray);
    float t0, t1;
    if (!intersect_box(v.grid.box(), br, ray.tmin, hit.t, &t0, &t1)) return;
    GridDda dda;
    dda.init(v.grid, ray, br, t0);
    GridMailbox mailbox;
    for (uint32_t s = dda.max_steps(); s > 0; --s) {
      const uint32_t c = dda.index();
      const uint32_t begin = v.cell_begin[c];
      if (grid_visit_cell<AnyHit>(v.prim_ids + begin, v.cell_begin[c + 1] - begin, mailbox, leaf, hit) && AnyHit) return;
      // closest hit: every cell that could hold a nearer point has been visited
      if (hit.t <= dda.exit()) return;
      if (!dda.advance()) return;
    }
  }
};

}  // namespace cutrace
