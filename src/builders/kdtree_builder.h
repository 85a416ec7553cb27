#pragma once
// SAH kd-tree builder for the lecture's 8-byte-node kd-tree (kdtree.h).
#include <vector>

#include "cutrace/accel/kdtree.h"
#include "cutrace/builders/builder.h"

namespace cutrace {

/// Cost model of the builder (Wald & Havran 2006): traversal step, primitive test, and the
/// bonus for splits that cut off empty space (the cost is multiplied by 1 - kKdEmptyBonus).
constexpr double kKdTraversalCost = 1.0;
constexpr double kKdIntersectCost = 1.5;
constexpr double kKdEmptyBonus = 0.2;

struct KdTreeBuildResult {
  std::vector<KdNode> nodes;       ///< root first; children pairs (kdtree.h)
  std::vector<uint32_t> prim_ids;  ///< leaf runs of input box indices
  Aabb bounds;                     ///< root box: union of the finite input boxes
  double sah_cost = 0.0;           ///< Σ K_T·A(inner)/A(root) + Σ K_I·n·A(leaf)/A(root)
  uint64_t leaves = 0;
  uint64_t empty_leaves = 0;
  uint32_t depth = 0;              ///< deepest leaf, the root being at depth 1
  uint32_t depth_limit = 0;        ///< min(opt.max_depth, 8 + 1.3·log2 N), at most kKdMaxDepth
};

/// Builds over `boxes` (one per primitive; boxes that are empty or not finite are left out).
/// Throws cutrace::Error when opt.max_depth is outside 1..kKdMaxDepth or the tree outgrows the
/// 29-bit offsets.
KdTreeBuildResult build_kdtree(const std::vector<Aabb>& boxes, const BuildOptions& opt);

/// build_accel's kd-tree case: builds over out.prims (kept in id order; leaves list primitive
/// indices) and fills out's blob, view and statistics.
void build_kdtree_accel(BuiltAccel& out, const BuildOptions& opt);

}  // namespace cutrace
