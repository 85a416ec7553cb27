#pragma once
// Host builds of the binary BVH by the linear builders (lbvh.h, ploc.h). The GPU builder
// (src/builders/cuda/gpu_bvh_builder.cu) runs the same steps and returns the same arrays.
#include <vector>

#include "builders/bvh_builder.h"
#include "cutrace/builders/lbvh.h"

namespace cutrace {

/// Morton codes + Karras's radix tree, SAH collapse. Depth ≤ opt.max_depth by construction (the
/// Morton bits are chosen for it, lbvh.h morton_bits_per_axis).
BvhBuildResult build_lbvh(const std::vector<Aabb>& boxes, const BuildOptions& opt);

/// Morton codes + PLOC clustering (radius kPlocRadius), SAH collapse. If the clustered tree would
/// be deeper than opt.max_depth, the LBVH tree over the same codes is used (depth_fallback).
BvhBuildResult build_ploc(const std::vector<Aabb>& boxes, const BuildOptions& opt);

/// The collapse rule of the options: leaves forced at ≤ bvh_leaf_size, SAH up to kBvhMaxLeafSize.
CollapseRule collapse_rule(const BuildOptions& opt);

/// The Morton frame's bits per axis for n primitives under opt.max_depth.
uint32_t lbvh_morton_bits(size_t n, const BuildOptions& opt);

}  // namespace cutrace
