#pragma once
// Conversion of the binary BVH into the 8-wide compressed BVH (cwbvh.h).
#include <vector>

#include "cutrace/accel/cwbvh.h"
#include "builders/bvh_builder.h"
#include "cutrace/builders/builder.h"

namespace cutrace {

struct CwbvhBuildResult {
  std::vector<CwbvhNode> nodes;  ///< root first; each node's inner children contiguous
  std::vector<uint32_t> order;   ///< leaf primitive slots → input box index; every input once, those
                                 ///< of empty/non-finite boxes (no leaf references them) last
  double sah_cost = 0.0;         ///< Σ A(node)/A(root) + Σ n·A(leaf)/A(root), unit costs
  uint64_t leaves = 0;
  uint32_t depth = 0;            ///< wide-node levels, the root being level 1
};

/// Builds the binary BVH over `boxes` by opt.bvh_builder (leaf size min(opt.bvh_leaf_size, 3)) and collapses it
/// into 8-wide nodes. Throws cutrace::Error on bad options or a tree deeper than kCwbvhMaxDepth.
CwbvhBuildResult build_cwbvh(const std::vector<Aabb>& boxes, const BuildOptions& opt);

/// The options of the binary build under a CWBVH: leaf size min(opt.bvh_leaf_size, 3).
BuildOptions cwbvh_binary_options(const BuildOptions& opt);

/// The collapse of binary BVH `bvh` (built over `boxes`, non-finite ones empty, with
/// cwbvh_binary_options) into 8-wide nodes. Throws cutrace::Error on a tree deeper than kCwbvhMaxDepth.
CwbvhBuildResult cwbvh_from_binary(const std::vector<Aabb>& boxes, BvhBuildResult bvh);

/// Grid origin and exponents of `node` for the (non-empty) box of its children, so that 255 steps
/// reach the box's high corner (the builder's, and the refit's requantization: accel_refit.cpp).
void cwbvh_set_grid(CwbvhNode& node, const Aabb& box);

/// Conservative quantization of child box `b` (non-empty, inside the node's grid) into slot `s`:
/// floor for lo, ceil for hi, then stepped until both the float dequantization and the exact planes
/// p + q·scale (traversal's two box tests) enclose the box.
void cwbvh_quantize(CwbvhNode& node, uint32_t s, const Aabb& b);

/// Fills out's blob, view and stats from `r` (out.prims already in r.order).
void set_cwbvh_accel(BuiltAccel& out, const CwbvhBuildResult& r, const BuildOptions& opt);

/// build_accel's case: builds over out.prims, reorders them for the leaves, fills blob, view, stats.
void build_cwbvh_accel(BuiltAccel& out, const BuildOptions& opt);

}  // namespace cutrace
