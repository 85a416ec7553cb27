// Uniform grid builder (uniform_grid.h), sort-based as in Kalojanov & Slusallek, "A Parallel
// Algorithm for Construction of Uniform Grids" (HPG 2009): every primitive emits a (cell, primitive)
// pair for each cell its padded box overlaps, the pairs are sorted by cell, and the sorted order is
// the CSR cell table. Resolution from the density heuristic of Cleary & Wyvill (1988) as used by
// Wald et al., "Ray Tracing Animated Scenes using Coherent Grid Traversal" (SIGGRAPH 2006):
// cells ≈ λ·N, each axis proportional to the scene's extent.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "builders/grid_builder.h"
#include "cutrace/core/error.h"

namespace cutrace {
namespace grid_build {

namespace {
constexpr double kRoundoff = 1.0 / 16777216.0;  // u = 2^-24, float unit roundoff
constexpr double kPadCells = 1e-5;             // fixed part of the primitive padding, in cells
constexpr uint32_t kMaxAxisRes = 1024;          // uniform and top grids: cells per axis
}  // namespace

void check_options(const BuildOptions& opt) {
  if (!(opt.grid_density > 0.f) || !std::isfinite(opt.grid_density))
    throw Error("grid density must be a finite number > 0 (got " + std::to_string(opt.grid_density) + ")");
  if (opt.grid_max_cells == 0) throw Error("grid_max_cells must be at least 1");
  if (opt.grid_max_cells > kMaxCellsCap)
    throw Error("grid_max_cells must be at most 2^30 = 1024^3 (got " + std::to_string(opt.grid_max_cells) + ")");
}

Aabb occupied_bounds(const std::vector<Aabb>& boxes, uint64_t* count) {
  Aabb bounds;
  *count = 0;
  for (const Aabb& b : boxes)
    if (!b.empty()) {
      bounds.extend(b);
      ++*count;
    }
  return bounds;
}

Aabb pad_bounds(const Aabb& b) {
  const float max_extent = max_component(b.extent());
  const Vec3f max_abs = vmax(vabs(b.lo), vabs(b.hi));
  Vec3f pad;
  for (int a = 0; a < 3; ++a)  // at least one ulp of the axis' coordinates, so lo - pad < lo
    pad[a] = std::max({1e-5f * max_extent, 2.f * float(kRoundoff) * max_abs[a], 1e-20f});
  return Aabb{b.lo - pad, b.hi + pad};
}

void shrink_resolution(std::array<uint32_t, 3>& res, double target, double measure) {
  int d = 0;
  for (uint32_t r : res) d += r > 1;
  const double s = std::pow(target / measure, 1.0 / d);
  bool shrunk = false;
  for (uint32_t& r : res) {
    const uint32_t nr = std::max<uint32_t>(1, uint32_t(std::floor(r * s)));
    shrunk |= nr < r;
    r = nr;
  }
  if (!shrunk) --*std::max_element(res.begin(), res.end());
}

std::array<uint32_t, 3> resolution(Vec3f extent, double target_cells, uint64_t max_cells, uint32_t max_axis) {
  const double e[3] = {extent.x, extent.y, extent.z};
  bool free_axis[3] = {true, true, true};
  double k = 0.0;  // cells per unit length
  for (bool changed = true; changed;) {
    changed = false;
    double measure = 1.0;
    int d = 0;
    for (int a = 0; a < 3; ++a)
      if (free_axis[a]) {
        measure *= e[a];
        ++d;
      }
    if (d == 0) break;
    k = std::pow(target_cells / measure, 1.0 / d);
    for (int a = 0; a < 3; ++a)
      if (free_axis[a] && e[a] * k < 1.0) {  // flat axis: one cell, the others share the cells
        free_axis[a] = false;
        changed = true;
      }
  }
  std::array<uint32_t, 3> res;
  for (int a = 0; a < 3; ++a)
    res[a] = free_axis[a] ? uint32_t(std::clamp<double>(std::round(e[a] * k), 1.0, max_axis)) : 1u;
  auto total = [&] { return uint64_t(res[0]) * res[1] * res[2]; };
  while (total() > max_cells) {
    shrink_resolution(res, double(max_cells), double(total()));
  }
  return res;
}

Frame::Frame(const Aabb& box, const std::array<uint32_t, 3>& res, double reach) {
  const Vec3f ext = box.extent();
  const Vec3f cell(ext.x / float(res[0]), ext.y / float(res[1]), ext.z / float(res[2]));
  g = make_grid_frame(box.lo, cell, res[0], res[1], res[2]);
  const double r = *std::max_element(res.begin(), res.end());
  for (int a = 0; a < 3; ++a) pad[a] = double(cell[a]) * (kPadCells + 2.0 * kRoundoff * r * r) + 4.0 * kRoundoff * reach;
}

void Frame::cell_range(const Aabb& b, uint32_t lo[3], uint32_t hi[3]) const {
  for (int a = 0; a < 3; ++a) {
    const double inv = 1.0 / double(g.cell[a]);
    const double top = double(g.res[a] - 1);
    lo[a] = uint32_t(std::clamp(std::floor((double(b.lo[a]) - g.lo[a] - pad[a]) * inv), 0.0, top));
    hi[a] = uint32_t(std::clamp(std::floor((double(b.hi[a]) - g.lo[a] + pad[a]) * inv), 0.0, top));
  }
}

TriangleCellTest::TriangleCellTest(const PackedPrim& tri, const std::array<double, 3>& half) {
  using D3 = std::array<double, 3>;
  const D3 v[3] = {{tri.p0.x, tri.p0.y, tri.p0.z}, {tri.p1.x, tri.p1.y, tri.p1.z}, {tri.p2.x, tri.p2.y, tri.p2.z}};
  auto sub = [](const D3& a, const D3& b) { return D3{a[0] - b[0], a[1] - b[1], a[2] - b[2]}; };
  auto cross = [](const D3& a, const D3& b) {
    return D3{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
  };
  auto add = [&](const D3& a) {
    if (a[0] == 0.0 && a[1] == 0.0 && a[2] == 0.0) return;  // parallel edge and axis: no axis
    Axis& x = axes_[n_++];
    x.d = a;
    x.lo = INFINITY;
    x.hi = -INFINITY;
    for (const D3& p : v) {
      const double d = p[0] * a[0] + p[1] * a[1] + p[2] * a[2];
      x.lo = std::min(x.lo, d);
      x.hi = std::max(x.hi, d);
    }
    x.r = half[0] * std::fabs(a[0]) + half[1] * std::fabs(a[1]) + half[2] * std::fabs(a[2]);
  };
  const D3 e[3] = {sub(v[1], v[0]), sub(v[2], v[1]), sub(v[0], v[2])};
  const D3 unit[3] = {{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}};
  for (const D3& u : unit) add(u);  // the box's face normals
  add(cross(e[0], e[1]));           // the triangle's normal
  for (const D3& edge : e)          // edge × box axis
    for (const D3& u : unit) add(cross(edge, u));
}

bool TriangleCellTest::overlaps(const std::array<double, 3>& c) const {
  for (int k = 0; k < n_; ++k) {
    const Axis& x = axes_[k];
    const double d = c[0] * x.d[0] + c[1] * x.d[1] + c[2] * x.d[2];
    if (x.lo > d + x.r || x.hi < d - x.r) return false;
  }
  return true;
}

void emit_pairs(const Frame& f, const Aabb& range, const PackedPrim& prim, uint32_t value, uint64_t key_offset,
                Pairs& out) {
  uint32_t lo[3], hi[3];
  f.cell_range(range, lo, hi);
  // A triangle whose range is more than one cell wide on two axes is tested against each
  // (padded) cell. Within a one-cell-wide row or column every cell spans the box's cross
  // section, and the connected triangle crosses each of them (for a box clipped to a top cell,
  // the row may hold a few cells more: conservative).
  const int wide = (hi[0] > lo[0]) + (hi[1] > lo[1]) + (hi[2] > lo[2]);
  const bool exact = prim.kind == kPrimTriangle && wide >= 2;
  std::array<double, 3> half;
  for (int a = 0; a < 3; ++a) half[a] = 0.5 * double(f.g.cell[a]) + f.pad[a];
  const TriangleCellTest test = exact ? TriangleCellTest(prim, half) : TriangleCellTest();
  std::array<double, 3> centre;
  for (uint32_t z = lo[2]; z <= hi[2]; ++z) {
    centre[2] = double(f.g.lo[2]) + (z + 0.5) * double(f.g.cell[2]);
    for (uint32_t y = lo[1]; y <= hi[1]; ++y) {
      centre[1] = double(f.g.lo[1]) + (y + 0.5) * double(f.g.cell[1]);
      for (uint32_t x = lo[0]; x <= hi[0]; ++x) {
        centre[0] = double(f.g.lo[0]) + (x + 0.5) * double(f.g.cell[0]);
        if (exact && !test.overlaps(centre)) continue;
        out.keys.push_back(uint32_t(key_offset + f.index(x, y, z)));
        out.values.push_back(value);
      }
    }
  }
}

Csr sort_pairs(uint64_t num_keys, const std::vector<Pairs>& chunks) {
  uint64_t total = 0;
  for (const Pairs& p : chunks) total += p.keys.size();
  if (total > 0xFFFFFFFFull || num_keys >= 0xFFFFFFFFull)
    throw Error("grid: more than 2^32-1 cells or primitive references; lower grid_density or grid_max_cells");
  Csr r;
  r.begin.assign(num_keys + 1, 0);
  for (const Pairs& p : chunks)
    for (uint32_t k : p.keys) ++r.begin[k + 1];
  // exclusive scan shifted by one: begin[k + 1] = first slot of key k, advanced while scattering
  uint32_t sum = 0;
  for (uint64_t k = 1; k <= num_keys; ++k) {
    const uint32_t c = r.begin[k];
    r.begin[k] = sum;
    sum += c;
  }
  r.ids.resize(total);
  for (const Pairs& p : chunks)
    for (size_t i = 0; i < p.keys.size(); ++i) r.ids[r.begin[p.keys[i] + 1]++] = p.values[i];
  return r;  // now begin[k + 1] is the end of key k
}

}  // namespace grid_build

void build_uniform_grid(BuiltAccel& out, const BuildOptions& opt) {
  using namespace grid_build;
  check_options(opt);
  const std::vector<Aabb> boxes = prim_boxes(out.prims);
  uint64_t n = 0;
  Aabb bounds = occupied_bounds(boxes, &n);
  out.stats.depth = 1;
  UniformGridView v;
  if (n == 0) {  // nothing to hit: the empty grid (res 0) misses every ray
    out.set_view(v);
    out.stats.details = "empty grid";
    return;
  }
  bounds = pad_bounds(bounds);
  // the density heuristic, lowered until the references fit the budget (coincident or
  // scene-sized primitives would otherwise cost N × cells references)
  RefBound rb;
  const Frame f = bound_references(
      bounds, resolution(bounds.extent(), double(opt.grid_density) * double(n), opt.grid_max_cells, kMaxAxisRes),
      length(bounds.extent()), reference_budget(n), boxes.size(), opt.threads, [&](size_t i) { return boxes[i]; }, &rb);
  const std::array<uint32_t, 3> res = rb.to;
  const Csr csr = sort_pairs(f.num_cells(), emit_parallel(boxes.size(), opt.threads, [&](size_t i, Pairs& p) {
                               if (!boxes[i].empty()) emit_pairs(f, boxes[i], out.prims[i], uint32_t(i), 0, p);
                             }));

  v.grid = f.g;
  v.cell_begin = out.blob.append(csr.begin);
  v.prim_ids = out.blob.append(csr.ids);
  out.set_view(v);
  out.stats.nodes = f.num_cells();
  for (uint64_t c = 0; c < f.num_cells(); ++c) out.stats.leaves += csr.begin[c + 1] > csr.begin[c];
  out.stats.bytes = (csr.begin.size() + csr.ids.size()) * sizeof(uint32_t);
  out.stats.prim_refs = csr.ids.size();
  char details[320];
  int len = std::snprintf(details, sizeof(details), "grid %ux%ux%u, λ=%g, %.2f refs/prim, mailbox %d", res[0], res[1],
                          res[2], double(opt.grid_density), double(csr.ids.size()) / double(n), kGridMailboxSize);
  if (rb.reduced())
    std::snprintf(details + len, sizeof(details) - size_t(len),
                  "; resolution reduced from %ux%ux%u to %ux%ux%u to bound references (estimate %llu > budget %llu)",
                  rb.from[0], rb.from[1], rb.from[2], res[0], res[1], res[2], (unsigned long long)rb.estimate_from,
                  (unsigned long long)reference_budget(n));
  out.stats.details = details;
}

}  // namespace cutrace
