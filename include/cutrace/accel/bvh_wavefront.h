#pragma once
/// \file bvh_wavefront.h
/// The binary BVH's traversal cut into two resumable stages, for wavefront execution (host and
/// device): a traversal stage that advances a ray until it reaches a leaf (or finishes), and an
/// intersection stage that tests that leaf's primitives. Between stages a ray's whole state lives
/// in memory — the node to resume at, its stack, its running hit — so each stage can be its own
/// kernel, fed by a queue of the rays that need it (trace/cuda/wavefront.cu; the CPU backend runs
/// the same stages over the batch in turn). The order of visits is exactly Bvh::traverse's (near
/// child first, popped nodes farther than the hit skipped), so the hits are identical.
///
/// The stack is stored entry-major ("structure of arrays"): entry k of ray r is at k·stride + r,
/// so the threads of a warp, holding consecutive rays, touch consecutive words.

#include <cstdint>

#include "cutrace/accel/bvh.h"
#include "cutrace/accel/leaf.h"

namespace cutrace {

/// Resume codes of WavefrontRayState::node besides a node index.
constexpr uint32_t kWavefrontStart = 0xFFFFFFFFu;  ///< root box not yet tested
constexpr uint32_t kWavefrontPop = 0xFFFFFFFEu;    ///< continue with the stack's top

/// The traversal stack of every ray of a batch (entry-major).
struct WavefrontStack {
  uint32_t* nodes;
  float* ts;
  uint32_t stride;  ///< rays in the batch
  CT_HDI void push(uint32_t ray, uint32_t& sp, uint32_t node, float t) const {
    nodes[size_t(sp) * stride + ray] = node;
    ts[size_t(sp) * stride + ray] = t;
    ++sp;
  }
};

/// Stack entries a ray can need in a BVH whose deepest leaf is at `tree_depth` (at most one push
/// per level; 0 = unknown).
inline uint32_t wavefront_stack_entries(uint32_t tree_depth) {
  return tree_depth > 0 && tree_depth < kBvhMaxDepth ? tree_depth + 1 : kBvhMaxDepth;
}

/// Advances ray `ray_index` from `node` (a node whose box was hit, kWavefrontStart or
/// kWavefrontPop) until it stands at a leaf — returns true with the leaf's index in `*leaf`, and
/// leaves `node` = kWavefrontPop to resume after it — or has nothing left to visit (returns false).
/// `hit_t` is the running closest distance (ray.tmax before any hit). `nodes_visited` counts boxes.
CT_HDI bool bvh_wavefront_traverse(const BvhView& v, const Ray& ray, float hit_t, uint32_t ray_index, uint32_t& node,
                                   uint32_t& sp, const WavefrontStack& stack, uint32_t* leaf) {
  const BoxRay br(ray);
  float t0, t1;
  if (node == kWavefrontStart) {
    if (v.num_nodes == 0 || !intersect_box(v.nodes[0].box(), br, ray.tmin, hit_t, &t0, &t1)) return false;
    node = 0;
  }
  for (;;) {
    if (node == kWavefrontPop) {
      for (;;) {
        if (sp == 0) return false;
        --sp;
        const size_t k = size_t(sp) * stack.stride + ray_index;
        if (stack.ts[k] <= hit_t) {
          node = stack.nodes[k];
          break;
        }
      }
    }
    const BvhNode n = v.nodes[node];
    if (n.is_leaf()) {
      *leaf = node;
      node = kWavefrontPop;
      return true;
    }
    const uint32_t l = node + 1, r = n.a;
    float tl0, tl1, tr0, tr1;
    const bool hl = intersect_box(v.nodes[l].box(), br, ray.tmin, hit_t, &tl0, &tl1);
    const bool hr = intersect_box(v.nodes[r].box(), br, ray.tmin, hit_t, &tr0, &tr1);
    if (hl && hr) {
      const bool left_first = tl0 <= tr0;
      stack.push(ray_index, sp, left_first ? r : l, left_first ? tr0 : tl0);
      node = left_first ? l : r;
    } else if (hl || hr) {
      node = hl ? l : r;
    } else {
      node = kWavefrontPop;
    }
  }
}

/// Tests the primitives of leaf `leaf` against `ray`, updating `hit` (hit.t = the running closest
/// distance, ray.tmax before any hit). True when something closer was hit.
template <bool AnyHit>
CT_HDI bool bvh_wavefront_intersect(const BvhView& v, const PackedPrim* prims, const Ray& ray, uint32_t leaf, Hit& hit) {
  const BvhNode n = v.nodes[leaf];
  PrimLeaf<TriangleAlgo::Watertight, AnyHit, false> pl(prims, ray);
  return pl.range(n.a, n.a + n.count(), hit);
}

}  // namespace cutrace
