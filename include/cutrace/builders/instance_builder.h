#pragma once
/// \file instance_builder.h
/// Building two-level scenes (accel/instances.h), host: one bottom-level structure per mesh
/// (build_accel), and the top-level binary BVH over the instances' world boxes, built by the binned
/// SAH builder (which, like every builder, sees only boxes).

#include <string>
#include <vector>

#include "cutrace/accel/bvh.h"
#include "cutrace/accel/instances.h"
#include "cutrace/builders/builder.h"
#include "cutrace/scene/scene.h"

namespace cutrace {

/// A top level built over a two-level scene's instances (build_top_level): the BVH over their world
/// boxes, the records in its leaf order, the world box, and the numbers AccelBuildStats reports.
struct TopLevel {
  std::vector<BvhNode> nodes;           ///< depth-first, bvh.h
  std::vector<InstanceRecord> records;  ///< the instances in leaf order
  RebaseFrame rebase;                   ///< the union of the instances' world boxes
  uint32_t leaves = 0;
  uint32_t depth = 0;
  double sah_cost = -1.0;
};

/// A built two-level scene (host arrays).
struct BuiltInstances {
  AccelKind kind = AccelKind::Bvh;       ///< the meshes' structure
  std::vector<BuiltAccel> meshes;        ///< bottom levels, one per mesh, in mesh order
  std::vector<BvhNode> top;              ///< top-level BVH over the instances (depth-first, bvh.h)
  std::vector<InstanceRecord> records;   ///< the instances in top-level leaf order
  RebaseFrame rebase;                    ///< the union of the instances' world boxes
  AccelBuildStats stats;                 ///< both levels together (details say how many of each)
  std::vector<Instance> instances;       ///< the placements, in id order (what the top level was built over)

  /// Bytes a query reads: every mesh's structure and primitives, the top level and the records.
  size_t bytes() const;
  /// The top level's View over the host arrays.
  BvhView top_view() const { return BvhView{top.data(), uint32_t(top.size())}; }
  /// Replaces the top level (and the placements it was built over) by `t`, updating the statistics
  /// (sah_cost, nodes, leaves, depth, bytes; build_ms stays the first build's). The meshes stay.
  void set_top_level(TopLevel t, std::vector<Instance> placed);

 private:
  uint32_t top_leaves_ = 0;  ///< the top level's share of stats.leaves
};

/// World box of a mesh box under `t`: its eight corners mapped in double, padded outwards by
/// 2^-16 of (extent + largest coordinate), so the top level never culls a ray the mesh's
/// object-space traversal would hit through the rounding of the transformed ray.
Aabb transform_box(const Aabb& box, const Transform3x4& t);

/// The inverse transform of every instance, after checking that it names one of `num_meshes`
/// meshes and its transform is finite and invertible. Throws cutrace::Error naming the instance.
std::vector<Transform3x4> checked_inverses(const std::vector<Instance>& instances, size_t num_meshes);

/// The top level over `instances` placing the bottom levels `meshes` (their rebase boxes): checked
/// as checked_inverses does, world boxes by transform_box, the binned SAH builder down to one
/// instance per leaf. Changes nothing; throws cutrace::Error for a bad instance or an overflowing
/// world box. Tracer::update_instances rebuilds the top level with it, the meshes untouched.
TopLevel build_top_level(const std::vector<BuiltAccel>& meshes, const std::vector<Instance>& instances,
                         const BuildOptions& opt = {});

/// Builds `kind` over every mesh (primitives in id order within the mesh) and the top level over
/// `instances` (instance i gets id i). Throws cutrace::Error for an instance naming a mesh that
/// does not exist, a non-finite or singular transform (inverse_transform), more instances than
/// the top-level builder takes (2^27), or bad build options.
BuiltInstances build_instances(AccelKind kind, std::vector<std::vector<PackedPrim>> meshes,
                               const std::vector<Instance>& instances, const BuildOptions& opt = {});

}  // namespace cutrace
