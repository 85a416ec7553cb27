// build_instances: bottom levels per mesh, the top-level SAH BVH over instance world boxes.
#include "cutrace/builders/instance_builder.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "builders/bvh_builder.h"
#include "cutrace/core/error.h"

namespace cutrace {

size_t BuiltInstances::bytes() const {
  size_t b = top.size() * sizeof(BvhNode) + records.size() * sizeof(InstanceRecord);
  for (const BuiltAccel& m : meshes) b += m.blob.size_bytes() + m.prims.size() * sizeof(PackedPrim);
  return b;
}

Aabb transform_box(const Aabb& box, const Transform3x4& t) {
  if (box.empty()) return Aabb{};
  double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  for (int corner = 0; corner < 8; ++corner) {
    const double p[3] = {double(corner & 1 ? box.hi.x : box.lo.x), double(corner & 2 ? box.hi.y : box.lo.y),
                         double(corner & 4 ? box.hi.z : box.lo.z)};
    for (int r = 0; r < 3; ++r) {
      const double w = double(t.m[r][0]) * p[0] + double(t.m[r][1]) * p[1] + double(t.m[r][2]) * p[2] + double(t.m[r][3]);
      lo[r] = std::fmin(lo[r], w);
      hi[r] = std::fmax(hi[r], w);
    }
  }
  double reach = 0.0;
  for (int r = 0; r < 3; ++r) reach = std::fmax(reach, (hi[r] - lo[r]) + std::fmax(std::fabs(lo[r]), std::fabs(hi[r])));
  const double pad = std::ldexp(reach, -16);
  Aabb out;
  out.lo = Vec3f(float(lo[0] - pad), float(lo[1] - pad), float(lo[2] - pad));
  out.hi = Vec3f(float(hi[0] + pad), float(hi[1] + pad), float(hi[2] + pad));
  if (!is_finite(out.lo) || !is_finite(out.hi)) throw Error("an instance's world box overflows float");
  return out;
}

std::vector<Transform3x4> checked_inverses(const std::vector<Instance>& instances, size_t num_meshes) {
  if (instances.size() >= (size_t(1) << 27))
    throw Error(std::to_string(instances.size()) + " instances: the top level holds fewer than 2^27");
  std::vector<Transform3x4> inverse(instances.size());
  for (size_t i = 0; i < instances.size(); ++i) {
    const Instance& in = instances[i];
    const std::string what = "instance " + std::to_string(i);
    if (in.mesh >= num_meshes)
      throw Error(what + ": mesh " + std::to_string(in.mesh) + " does not exist (" + std::to_string(num_meshes) + " meshes)");
    inverse[i] = inverse_transform(in.transform, what);
  }
  return inverse;
}

TopLevel build_top_level(const std::vector<BuiltAccel>& meshes, const std::vector<Instance>& instances,
                         const BuildOptions& opt) {
  const std::vector<Transform3x4> inverse = checked_inverses(instances, meshes.size());
  std::vector<Aabb> boxes(instances.size());
  Aabb world;
  for (size_t i = 0; i < instances.size(); ++i) {
    boxes[i] = transform_box(meshes[instances[i].mesh].rebase.box, instances[i].transform);
    if (!boxes[i].empty()) world.extend(boxes[i]);
  }
  TopLevel out;
  out.rebase = RebaseFrame::around(world);
  // every instance costs a whole mesh traversal: split the top level down to single instances
  BuildOptions top_opt = opt;
  top_opt.bvh_leaf_size = 1;
  BvhBuildResult top = build_bvh(boxes, top_opt);
  out.nodes = std::move(top.nodes);
  out.records.resize(instances.size());
  for (size_t k = 0; k < top.order.size(); ++k) {
    const uint32_t i = top.order[k];
    out.records[k] = InstanceRecord{inverse[i], instances[i].transform, instances[i].mesh, instances[i].mask, i, 0};
  }
  out.leaves = top.leaves;
  out.depth = top.depth;
  out.sah_cost = top.sah_cost;
  return out;
}

void BuiltInstances::set_top_level(TopLevel t, std::vector<Instance> placed) {
  AccelBuildStats& s = stats;
  s.nodes = s.nodes + t.nodes.size() - top.size();
  s.leaves = s.leaves + t.leaves - top_leaves_;
  s.bytes = s.bytes + (t.nodes.size() - top.size()) * sizeof(BvhNode);
  uint32_t mesh_depth = 0;
  for (const BuiltAccel& m : meshes) mesh_depth = std::max(mesh_depth, m.stats.depth);
  s.depth = t.depth + mesh_depth;
  s.sah_cost = t.sah_cost;
  top = std::move(t.nodes);
  records = std::move(t.records);
  rebase = t.rebase;
  top_leaves_ = t.leaves;
  instances = std::move(placed);
}

BuiltInstances build_instances(AccelKind kind, std::vector<std::vector<PackedPrim>> meshes,
                               const std::vector<Instance>& instances, const BuildOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  checked_inverses(instances, meshes.size());  // before the meshes are built
  BuiltInstances out;
  out.kind = kind;
  out.meshes.reserve(meshes.size());
  for (std::vector<PackedPrim>& m : meshes) out.meshes.push_back(build_accel(kind, std::move(m), opt));
  TopLevel top = build_top_level(out.meshes, instances, opt);
  AccelBuildStats& s = out.stats;
  for (const BuiltAccel& m : out.meshes) {
    s.nodes += m.stats.nodes;
    s.leaves += m.stats.leaves;
    s.prim_refs += m.stats.prim_refs;
    s.bytes += m.stats.bytes;
  }
  s.bytes += instances.size() * sizeof(InstanceRecord);
  s.details = "two levels: " + std::to_string(instances.size()) + " instances of " + std::to_string(out.meshes.size()) +
              " meshes (" + to_string(kind) + "), top-level BVH of " + std::to_string(top.nodes.size()) +
              " nodes (sah_cost is the top level's)";
  out.set_top_level(std::move(top), instances);
  s.build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace cutrace
