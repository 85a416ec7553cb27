#pragma once
// Conversion of the binary BVH (bvh.h) into the CPU's 8-wide layout (accel/bvh_wide_cpu.h).
#include <cstddef>
#include <vector>

#include "cutrace/accel/bvh.h"
#include "cutrace/accel/bvh_wide_cpu.h"

namespace cutrace {

/// The wide BVH's arrays; view() binds them for the kernels.
struct WideBvhCpu {
  std::vector<WideNode> nodes;
  std::vector<WideLeaf> leaves;
  std::vector<TriBlock> blocks;
  uint32_t root = kWideNone;
  uint32_t depth = 0;  ///< wide levels on the deepest path (a root leaf: 1)

  WideBvhView view(const PackedPrim* prims) const {
    return WideBvhView{nodes.data(), leaves.data(), blocks.data(), prims, root};
  }
  size_t bytes() const {
    return nodes.size() * sizeof(WideNode) + leaves.size() * sizeof(WideLeaf) + blocks.size() * sizeof(TriBlock);
  }
};

/// Collapses `bin` (nodes in depth-first order, leaves indexing `prims`, the array the binary
/// traversal reads) into the wide layout over the same primitive array.
WideBvhCpu build_wide_bvh_cpu(const BvhView& bin, const PackedPrim* prims);

}  // namespace cutrace
