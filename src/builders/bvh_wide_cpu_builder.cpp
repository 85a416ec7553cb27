// Binary BVH → 8-wide CPU BVH (accel/bvh_wide_cpu.h): each wide node takes its binary node's
// children and opens the inner child of largest surface area until it holds eight or only leaves
// (the greedy collapse of Wald et al., "Getting Rid of Packets", RT 2008, and of cwbvh_builder.cpp;
// Embree collapses the same way).
#include "builders/bvh_wide_cpu_builder.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <new>

#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "cutrace/core/error.h"

namespace cutrace {

namespace {
constexpr size_t kHugePage = size_t(2) << 20;
}  // namespace

void* wide_alloc(size_t bytes) {
  if (bytes < kHugePage) {
    void* p = std::aligned_alloc(64, (bytes + 63) / 64 * 64);
    if (!p) throw std::bad_alloc();
    return p;
  }
  const size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
  void* p = std::aligned_alloc(kHugePage, rounded);
  if (!p) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  madvise(p, rounded, MADV_HUGEPAGE);  // advice only: ignored where transparent huge pages are off
#endif
  return p;
}

void wide_free(void* p) noexcept { std::free(p); }

namespace {

struct Collapser {
  const BvhView& bin;
  const PackedPrim* prims;
  WideBvhCpu& out;

  uint32_t leaf(uint32_t b) {
    const BvhNode& n = bin.nodes[b];
    WideLeaf l{n.a, n.count(), uint32_t(out.blocks.size()), 0};
    bool triangles = true;
    for (uint32_t i = l.prim_begin; i < l.prim_begin + l.prim_count; ++i) triangles &= prims[i].kind == kPrimTriangle;
    if (triangles) {
      for (uint32_t first = 0; first < l.prim_count; first += kTriBlockWidth) {
        TriBlock blk{};
        for (int lane = 0; lane < kTriBlockWidth; ++lane) {
          blk.id[lane] = kInvalidId;
          if (first + lane >= l.prim_count) continue;
          const PackedPrim& p = prims[l.prim_begin + first + lane];
          const Vec3f v[3] = {p.p0, p.p1, p.p2};
          for (int k = 0; k < 3; ++k)
            for (int a = 0; a < 3; ++a) blk.v[k][a][lane] = v[k][a];
          blk.id[lane] = p.id;
        }
        out.blocks.push_back(blk);
        ++l.block_count;
      }
    }
    out.leaves.push_back(l);
    const uint32_t index = uint32_t(out.leaves.size() - 1);
    if (index > kWideLeafIndexMask) throw Error("wide BVH: more than 2^28 leaves");
    return wide_leaf_ref(index, l.block_begin, l.block_count);
  }

  /// Emits the wide node of binary inner node `b` and its subtree; returns its reference.
  uint32_t node(uint32_t b, uint32_t depth) {
    out.depth = std::max(out.depth, depth);
    const uint32_t idx = uint32_t(out.nodes.size());
    out.nodes.emplace_back();
    uint32_t kids[kWideWidth] = {b + 1, bin.nodes[b].a};
    int count = 2;
    while (count < kWideWidth) {
      int open = -1;
      float best = -1.f;
      for (int k = 0; k < count; ++k) {
        const BvhNode& c = bin.nodes[kids[k]];
        const float area = c.box().area();
        if (!c.is_leaf() && area > best) best = area, open = k;
      }
      if (open < 0) break;
      const uint32_t c = kids[open];
      kids[open] = c + 1;
      kids[count++] = bin.nodes[c].a;
    }
    WideNode w;
    for (int s = 0; s < kWideWidth; ++s) {
      for (int a = 0; a < 3; ++a) {
        w.lo[a][s] = INFINITY;
        w.hi[a][s] = -INFINITY;
      }
      w.child[s] = kWideNone;
    }
    for (int s = 0; s < count; ++s) {
      const BvhNode& c = bin.nodes[kids[s]];
      for (int a = 0; a < 3; ++a) {
        w.lo[a][s] = c.lo[a];
        w.hi[a][s] = c.hi[a];
      }
      w.child[s] = c.is_leaf() ? leaf(kids[s]) : node(kids[s], depth + 1);
    }
    out.nodes[idx] = w;
    return idx;
  }
};

}  // namespace

WideBvhCpu build_wide_bvh_cpu(const BvhView& bin, const PackedPrim* prims) {
  WideBvhCpu out;
  if (bin.num_nodes == 0) return out;
  Collapser c{bin, prims, out};
  // the arrays' exact lengths first (one allocation each, no copies while they grow): every binary
  // leaf is one WideLeaf of ceil(count / 4) blocks (triangle leaves; a sphere's leaf has none), and
  // wide nodes are at most the binary inner nodes
  size_t leaves = 0, blocks = 0;
  for (uint32_t i = 0; i < bin.num_nodes; ++i) {
    const BvhNode& n = bin.nodes[i];
    if (!n.is_leaf()) continue;
    ++leaves;
    blocks += (n.count() + kTriBlockWidth - 1) / kTriBlockWidth;
  }
  out.nodes.reserve(bin.num_nodes - leaves);
  out.leaves.reserve(leaves);
  out.blocks.reserve(blocks);
  if (bin.nodes[0].is_leaf()) {
    out.depth = 1;
    out.root = c.leaf(0);
  } else {
    out.root = c.node(0, 1);
  }
  if (out.depth > kWideMaxDepth) throw Error("wide BVH deeper than " + std::to_string(kWideMaxDepth) + " levels");
  return out;
}

}  // namespace cutrace
