#pragma once
// Conversion of the binary BVH (bvh.h) into the CPU's 8-wide layout (accel/bvh_wide_cpu.h).
#include <cstddef>
#include <vector>

#include "cutrace/accel/bvh.h"
#include "cutrace/accel/bvh_wide_cpu.h"

namespace cutrace {

/// Memory for the wide BVH's arrays. Arrays of at least 2 MiB are placed on 2 MiB boundaries and,
/// on Linux, offered to the kernel as transparent huge pages (madvise MADV_HUGEPAGE): the traversal
/// reads nodes and triangle blocks all over arrays of tens of MiB, where with 4 KiB pages nearly
/// every cache miss also misses the TLB (a page walk before the memory access); 2 MiB pages cover
/// the whole structure with a few hundred TLB entries. Where the kernel declines (THP off), the
/// memory is ordinary memory and only the alignment remains.
void* wide_alloc(size_t bytes);
/// Frees memory of wide_alloc.
void wide_free(void* p) noexcept;

/// std::allocator's interface over wide_alloc.
template <class T>
struct WideAllocator {
  using value_type = T;
  WideAllocator() = default;
  template <class U>
  WideAllocator(const WideAllocator<U>&) {}
  T* allocate(size_t n) { return static_cast<T*>(wide_alloc(n * sizeof(T))); }
  void deallocate(T* p, size_t) noexcept { wide_free(p); }
  template <class U>
  bool operator==(const WideAllocator<U>&) const { return true; }
  template <class U>
  bool operator!=(const WideAllocator<U>&) const { return false; }
};

/// The wide BVH's arrays; view() binds them for the kernels.
struct WideBvhCpu {
  std::vector<WideNode, WideAllocator<WideNode>> nodes;
  std::vector<WideLeaf, WideAllocator<WideLeaf>> leaves;
  std::vector<TriBlock, WideAllocator<TriBlock>> blocks;
  uint32_t root = kWideNone;
  uint32_t depth = 0;  ///< wide levels on the deepest path (a root leaf: 1)

  WideBvhView view(const PackedPrim* prims) const {
    return WideBvhView{nodes.data(), leaves.data(), blocks.data(), prims, root};
  }
  /// Share of the blocks' triangle lanes that hold a triangle, in percent (100: no block has an empty lane).
  int lane_fill_percent() const {
    size_t used = 0;
    for (const WideLeaf& l : leaves) used += l.block_count ? l.prim_count : 0;
    return blocks.empty() ? 100 : int(100.0 * double(used) / double(blocks.size() * kTriBlockWidth) + 0.5);
  }
  size_t bytes() const {
    return nodes.size() * sizeof(WideNode) + leaves.size() * sizeof(WideLeaf) + blocks.size() * sizeof(TriBlock);
  }
};

/// Collapses `bin` (nodes in depth-first order, leaves indexing `prims`, the array the binary
/// traversal reads) into the wide layout over the same primitive array.
WideBvhCpu build_wide_bvh_cpu(const BvhView& bin, const PackedPrim* prims);

}  // namespace cutrace
