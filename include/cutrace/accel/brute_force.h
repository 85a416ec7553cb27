#pragma once
/// \file brute_force.h
/// Brute force: every ray against every primitive — the lecture's "метод грубой силы", and the
/// oracle every acceleration structure is tested against. It is the degenerate structure with a
/// single leaf, traversed by the same trace_ray() and leaf functor as the trees (leaf.h).

#include <cstdint>

#include "cutrace/accel/leaf.h"

namespace cutrace {

/// The primitives a trace reads (POD view; memory owned by a host vector or a device buffer).
struct PrimitiveView {
  const PackedPrim* prims = nullptr;
  uint32_t num_prims = 0;
  RebaseFrame rebase;  ///< far origins are re-based against this box (rebase.h)
};

/// Brute force as a structure: one leaf holding every primitive.
struct BruteForceAccel {
  struct View {
    uint32_t num_prims = 0;
    CT_HDI void relocate(const uint8_t*) {}
  };
  template <bool AnyHit, class Leaf>
  CT_HDI static void traverse(const View& v, const Ray&, Leaf& leaf, Hit& hit) {
    leaf.count_node();
    leaf.range(0, v.num_prims, hit);
  }
};

/// Brute-force query of one ray: closest hit (AnyHit = false) or the first hit found (true).
/// Invalid rays (NaN/Inf, zero direction, empty interval) are misses.
template <TriangleAlgo A, bool AnyHit>
CT_HDI Hit brute_force_trace(const PrimitiveView& p, const Ray& ray) {
  return trace_ray<BruteForceAccel, A, AnyHit, false>(BruteForceAccel::View{p.num_prims}, p.prims, p.rebase, ray, nullptr);
}

}  // namespace cutrace
