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

/// A built two-level scene (host arrays).
struct BuiltInstances {
  AccelKind kind = AccelKind::Bvh;       ///< the meshes' structure
  std::vector<BuiltAccel> meshes;        ///< bottom levels, one per mesh, in mesh order
  std::vector<BvhNode> top;              ///< top-level BVH over the instances (depth-first, bvh.h)
  std::vector<InstanceRecord> records;   ///< the instances in top-level leaf order
  RebaseFrame rebase;                    ///< the union of the instances' world boxes
  AccelBuildStats stats;                 ///< both levels together (details say how many of each)

  /// Bytes a query reads: every mesh's structure and primitives, the top level and the records.
  size_t bytes() const;
  /// The top level's View over the host arrays.
  BvhView top_view() const { return BvhView{top.data(), uint32_t(top.size())}; }
};

/// World box of a mesh box under `t`: its eight corners mapped in double, padded outwards by
/// 2^-16 of (extent + largest coordinate), so the top level never culls a ray the mesh's
/// object-space traversal would hit through the rounding of the transformed ray.
Aabb transform_box(const Aabb& box, const Transform3x4& t);

/// Builds `kind` over every mesh (primitives in id order within the mesh) and the top level over
/// `instances` (instance i gets id i). Throws cutrace::Error for an instance naming a mesh that
/// does not exist, a non-finite or singular transform (inverse_transform), more instances than
/// the top-level builder takes (2^27), or bad build options.
BuiltInstances build_instances(AccelKind kind, std::vector<std::vector<PackedPrim>> meshes,
                               const std::vector<Instance>& instances, const BuildOptions& opt = {});

}  // namespace cutrace
