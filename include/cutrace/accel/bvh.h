#pragma once
/// \file bvh.h
/// Binary BVH with 32-byte nodes in depth-first order, and its two traversals (host and device):
///
/// - Bvh (stack): near child first, far child pushed with its entry distance on a fixed stack in
///   local memory (the lecture's "стек на локальной памяти"); popped nodes farther than the
///   current hit are skipped. The builder bounds the depth, so kBvhMaxDepth entries suffice.
/// - BvhStackless: the lecture's stackless walk — the node array is visited strictly left to
///   right; a missed node (or a finished leaf) jumps to its escape index, the first node after
///   its subtree. No stack, no ordering; every node box on the ray's path is tested.
///
/// Node (two 16-byte words): box lo + word a, box hi + word b.
///   inner: a = index of the right child (the left child is the next node), b = escape index;
///   leaf:  a = first primitive, b = escape index | (primitive count << 28), count 1..15.

#include <cstdint>

#include "cutrace/accel/accel.h"
#include "cutrace/geometry/box.h"

namespace cutrace {

constexpr uint32_t kBvhMaxDepth = 64;        ///< builders never exceed it; traversal stacks hold it
constexpr uint32_t kBvhMaxLeafSize = 15;     ///< fits the 4-bit count
constexpr uint32_t kBvhEscapeMask = (1u << 28) - 1u;

struct alignas(16) BvhNode {
  Vec3f lo;
  uint32_t a;
  Vec3f hi;
  uint32_t b;

  CT_HDI uint32_t count() const { return b >> 28; }
  CT_HDI bool is_leaf() const { return count() != 0; }
  CT_HDI uint32_t escape() const { return b & kBvhEscapeMask; }
  CT_HDI Aabb box() const { return Aabb{lo, hi}; }
};
static_assert(sizeof(BvhNode) == 32, "the lecture's 32-byte BVH node");

struct BvhView {
  const BvhNode* nodes = nullptr;
  uint32_t num_nodes = 0;
  CT_HDI void relocate(const uint8_t* base) { relocate_pointer(nodes, base); }
};

/// Stack traversal, near child first. The node being visited is carried in registers: the two
/// child nodes are loaded together (one round of two 32-byte loads per step, as with the 64-byte
/// "both child boxes in the parent" layout of Aila & Laine 2009) and the near one becomes the
/// current node without being loaded again; only a popped node is reloaded.
struct Bvh {
  using View = BvhView;
  /// The box test of the traversal: the exact slab test, or its FMA form (box.h).
  struct ExactBoxes {
    const BoxRay& br;
    CT_HDI bool operator()(const BvhNode& n, float tmin, float tmax, float* t0, float* t1) const {
      return intersect_box(n.box(), br, tmin, tmax, t0, t1);
    }
  };
  struct FmaBoxes {
    const FmaBoxRay& fr;
    CT_HDI bool operator()(const BvhNode& n, float tmin, float tmax, float* t0, float* t1) const {
      return intersect_box_fma(n.box(), fr, tmin, tmax, t0, t1);
    }
  };

  template <bool AnyHit, class Leaf>
  CT_HDI static void traverse(const View& v, const Ray& ray, Leaf& leaf, Hit& hit) {
    if (v.num_nodes == 0) return;
    const BoxRay br(ray);
    float t0, t1;
    leaf.count_node();
    const BvhNode root = v.nodes[0];
    if (!intersect_box(root.box(), br, ray.tmin, hit.t, &t0, &t1)) return;
    // every node lies inside the root box: the FMA form's pad is set by it
    const FmaBoxRay fr(br, root.box());
    if (fr.ok) walk<AnyHit>(v, ray, leaf, hit, root, FmaBoxes{fr});
    else walk<AnyHit>(v, ray, leaf, hit, root, ExactBoxes{br});
  }

  template <bool AnyHit, class Leaf, class Boxes>
  CT_HDI static void walk(const View& v, const Ray& ray, Leaf& leaf, Hit& hit, BvhNode n, const Boxes& boxes) {
    struct Entry {
      uint32_t node;
      float t;
    };
    Entry stack[kBvhMaxDepth];
    uint32_t sp = 0;
    uint32_t node = 0;
    for (;;) {
      if (n.is_leaf()) {
        if (leaf.range(n.a, n.a + n.count(), hit) && AnyHit) return;
      } else {
        const uint32_t l = node + 1, r = n.a;
        const BvhNode nl = v.nodes[l], nr = v.nodes[r];
        float tl0, tl1, tr0, tr1;
        leaf.count_node();
        leaf.count_node();
        const bool hl = boxes(nl, ray.tmin, hit.t, &tl0, &tl1);
        const bool hr = boxes(nr, ray.tmin, hit.t, &tr0, &tr1);
        if (hl && hr) {
          const bool left_first = tl0 <= tr0;
          stack[sp++] = Entry{left_first ? r : l, left_first ? tr0 : tl0};
          node = left_first ? l : r;
          n = left_first ? nl : nr;
          continue;
        }
        if (hl || hr) {
          node = hl ? l : r;
          n = hl ? nl : nr;
          continue;
        }
      }
      // pop the nearest pending node that can still hold a closer hit
      for (;;) {
        if (sp == 0) return;
        const Entry e = stack[--sp];
        if (e.t <= hit.t) {
          node = e.node;
          break;
        }
      }
      n = v.nodes[node];
    }
  }
};

/// Stackless traversal: left to right over the depth-first node array with escape indices.
struct BvhStackless {
  using View = BvhView;
  template <bool AnyHit, class Leaf>
  CT_HDI static void traverse(const View& v, const Ray& ray, Leaf& leaf, Hit& hit) {
    const BoxRay br(ray);
    uint32_t node = 0;
    while (node < v.num_nodes) {
      const BvhNode n = v.nodes[node];
      float t0, t1;
      leaf.count_node();
      if (!intersect_box(n.box(), br, ray.tmin, hit.t, &t0, &t1)) {
        node = n.escape();
        continue;
      }
      if (n.is_leaf()) {
        if (leaf.range(n.a, n.a + n.count(), hit) && AnyHit) return;
        node = n.escape();
      } else {
        node = node + 1;
      }
    }
  }
};

}  // namespace cutrace
