// build_accel: the one entry point that builds any structure from primitives in id order.
#include <chrono>

#include "builders/bvh_builder.h"
#include "builders/cwbvh_builder.h"
#include "builders/grid_builder.h"
#include "builders/kdtree_builder.h"
#include "cutrace/accel/brute_force.h"
#include "cutrace/accel/structures.h"
#include "cutrace/builders/builder.h"
#include "cutrace/builders/lbvh.h"
#include "cutrace/core/error.h"

namespace cutrace {
namespace {

void build_brute(BuiltAccel& out) {
  out.set_view(BruteForceAccel::View{uint32_t(out.prims.size())});
  out.stats.nodes = 1;
  out.stats.leaves = 1;
  out.stats.depth = 1;
  out.stats.prim_refs = out.prims.size();
}

void build_bvh_accel(BuiltAccel& out, const BuildOptions& opt) {
  const BvhBuildResult r = build_binary_bvh(prim_boxes(out.prims), opt);
  reorder_prims(out, r.order);
  set_bvh_accel(out, r, opt);
}

}  // namespace

void set_bvh_accel(BuiltAccel& out, const BvhBuildResult& r, const BuildOptions& opt) {
  set_tree_accel<BvhView>(out, r.nodes, r.leaves, r.depth, r.sah_cost, bvh_build_details(r, opt));
}

Aabb prim_bounds(const PackedPrim& p) { return prim_aabb(p); }

void reorder_prims(BuiltAccel& out, const std::vector<uint32_t>& order) {
  std::vector<PackedPrim> sorted(order.size());
  for (size_t i = 0; i < order.size(); ++i) sorted[i] = out.prims[order[i]];
  out.prims.swap(sorted);
}

std::vector<Aabb> prim_boxes(const std::vector<PackedPrim>& prims) {
  std::vector<Aabb> boxes(prims.size());
  for (size_t i = 0; i < prims.size(); ++i) boxes[i] = prim_build_box(prims[i]);
  return boxes;
}

RebaseFrame make_rebase_frame(const std::vector<PackedPrim>& prims) {
  Aabb box;
  for (const PackedPrim& p : prims) box.extend(prim_build_box(p));
  return RebaseFrame::around(box);
}

const char* to_string(AccelKind k) { return structure_info(k).name; }

AccelKind parse_accel(const std::string& s) {
  for (const StructureInfo& row : kStructureTable)
    if (s == row.name) return row.kind;
  throw Error("unknown acceleration structure '" + s + "' (choose " + structure_names() + ")");
}

BuiltAccel build_accel(AccelKind kind, std::vector<PackedPrim> prims, const BuildOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  BuiltAccel out;
  out.kind = kind;
  out.prims = std::move(prims);
  switch (kind) {
    case AccelKind::Brute: build_brute(out); break;
    case AccelKind::Grid: build_uniform_grid(out, opt); break;
    case AccelKind::HGrid: build_hierarchical_grid(out, opt); break;
    case AccelKind::Bvh:
    case AccelKind::BvhStackless: build_bvh_accel(out, opt); break;
    case AccelKind::KdTree: build_kdtree_accel(out, opt); break;
    case AccelKind::Cwbvh: build_cwbvh_accel(out, opt); break;
    default: throw Error(std::string("acceleration structure '") + to_string(kind) + "' is not available in this build");
  }
  out.rebase = make_rebase_frame(out.prims);
  out.stats.build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace cutrace
