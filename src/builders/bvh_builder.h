#pragma once
// Binned SAH builder for the binary BVH (bvh.h).
#include <string>
#include <vector>

#include "cutrace/accel/bvh.h"
#include "cutrace/builders/builder.h"

namespace cutrace {

struct BvhBuildResult {
  std::vector<BvhNode> nodes;   ///< depth-first, escape indices set
  std::vector<uint32_t> order;  ///< leaf primitive ranges index order[]: position → input box
  double sah_cost = 0.0;
  uint64_t leaves = 0;
  uint32_t depth = 0;
  uint32_t iterations = 0;      ///< PLOC: clustering iterations
  bool depth_fallback = false;  ///< PLOC: the clustered tree was too deep, the LBVH tree was used
};

/// Throws cutrace::Error unless 1 ≤ bvh_leaf_size ≤ 15, 34 ≤ max_depth ≤ 64 and n < 2^27.
void check_bvh_options(const BuildOptions& opt, size_t n);

/// SAH cost of a depth-first BVH with unit costs: Σ A(inner)/A(root) + Σ count·A(leaf)/A(root),
/// summed in array order (as the SAH builder sums it).
double bvh_sah_cost(const std::vector<BvhNode>& nodes);

/// Builds over `boxes` (one per primitive) with the binned SAH. Depth never exceeds opt.max_depth ≤ kBvhMaxDepth.
BvhBuildResult build_bvh(const std::vector<Aabb>& boxes, const BuildOptions& opt);

/// The host build by opt.bvh_builder: build_bvh, or build_lbvh / build_ploc (lbvh_builder.h).
BvhBuildResult build_binary_bvh(const std::vector<Aabb>& boxes, const BuildOptions& opt);

/// Fills out's blob, view and stats from the node array of a tree structure (View has `nodes` and
/// `num_nodes`) whose primitive order out.prims already follows.
template <class View, class Node>
void set_tree_accel(BuiltAccel& out, const std::vector<Node>& nodes, uint64_t leaves, uint32_t depth, double sah_cost,
                    std::string details) {
  View v;
  v.nodes = out.blob.append(nodes);
  v.num_nodes = uint32_t(nodes.size());
  out.set_view(v);
  out.stats.nodes = nodes.size();
  out.stats.leaves = leaves;
  out.stats.depth = depth;
  out.stats.bytes = nodes.size() * sizeof(Node);
  out.stats.prim_refs = out.prims.size();
  out.stats.sah_cost = sah_cost;
  out.stats.details = std::move(details);
}

/// Fills out's blob, view and stats from a binary BVH whose order out.prims already follows.
void set_bvh_accel(BuiltAccel& out, const BvhBuildResult& r, const BuildOptions& opt);

/// stats.details of a binary BVH built by opt.bvh_builder.
std::string bvh_build_details(const BvhBuildResult& r, const BuildOptions& opt);

}  // namespace cutrace
