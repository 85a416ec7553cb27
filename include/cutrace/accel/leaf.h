#pragma once
/// \file leaf.h
/// The leaf functor every traversal calls (host and device), and per-ray traversal statistics.
///
/// A structure's traversal is written once as
///   template <bool AnyHit, class Leaf>
///   CT_HD void traverse(const View&, const Ray&, Leaf& leaf, Hit& hit);
/// where `hit` arrives with hit.t = ray.tmax (the running tmax) and the traversal calls
///   leaf.range(begin, end, hit)     // primitives [begin, end) of the (reordered) primitive array
///   leaf.list(ids, n, hit)          // primitives ids[0..n) (structures whose leaves share primitives)
///   leaf.count_node()               // once per node or cell visited
/// Each returns true when something was hit; with AnyHit the traversal stops at the first true.
/// Counting is a template flag of the leaf: with Stats = false it compiles to nothing. With Stats
/// on the GPU, the leaf also reads the SM clock around every leaf call and trace_ray around the
/// whole traversal, so a query can tell the share of its time spent intersecting primitives (the
/// lecture's traversal-vs-intersection charts). The cycles are per thread: a thread waiting on
/// diverged lanes of its warp counts those cycles wherever it waits. On the host they stay 0.

#include <cstdint>

#include "cutrace/accel/rebase.h"
#include "cutrace/geometry/primitive.h"

namespace cutrace {

/// Per-ray work counters (the lecture's "where is the bottleneck" question).
struct TraversalStats {
  uint32_t nodes = 0;         ///< nodes or cells visited
  uint32_t prims = 0;         ///< primitive intersection tests
  uint32_t leaf_cycles = 0;   ///< GPU only: SM cycles inside leaf calls (primitive tests)
  uint32_t total_cycles = 0;  ///< GPU only: SM cycles of the whole traversal
};

/// SM clock (cycles) on the device, 0 on the host.
CT_HDI uint64_t device_clock() {
#if CT_DEVICE_CODE
  return uint64_t(clock64());
#else
  return 0;
#endif
}

template <TriangleAlgo A, bool AnyHit, bool Stats>
struct PrimLeaf {
  const PackedPrim* prims;
  Ray ray;
  TriangleIntersector<A> isect;
  TraversalStats stats;

  CT_HDI PrimLeaf(const PackedPrim* p, const Ray& r) : prims(p), ray(r), isect(r) {}

  CT_HDI bool test(const PackedPrim& p, Hit& hit) {
    if (Stats) ++stats.prims;
    float t, u, v;
    if (intersect_prim(p, isect, ray, ray.tmin, hit.t, &t, &u, &v) && hit_is_closer(t, p.id, hit)) {
      hit = Hit{t, p.id, u, v};
      return true;
    }
    return false;
  }
  CT_HDI bool range(uint32_t begin, uint32_t end, Hit& hit) {
    const uint64_t c0 = Stats ? device_clock() : 0;
    bool found = false;
    for (uint32_t i = begin; i < end; ++i) {
      if (test(load_prim(prims, i), hit)) {
        found = true;
        if (AnyHit) break;
      }
    }
    if (Stats) stats.leaf_cycles += uint32_t(device_clock() - c0);
    return found;
  }
  CT_HDI bool list(const uint32_t* ids, uint32_t n, Hit& hit) {
    const uint64_t c0 = Stats ? device_clock() : 0;
    bool found = false;
    for (uint32_t k = 0; k < n; ++k) {
      if (test(load_prim(prims, ids[k]), hit)) {
        found = true;
        if (AnyHit) break;
      }
    }
    if (Stats) stats.leaf_cycles += uint32_t(device_clock() - c0);
    return found;
  }
  CT_HDI void count_node() {
    if (Stats) ++stats.nodes;
  }
};

/// Runs structure `Accel`'s traversal for one ray: validity check, re-basing of a far origin
/// (rebase.h), running-tmax set-up, and the miss convention (t = inf, prim = kInvalidId). `stats`
/// (may be null) receives the counters.
template <class Accel, TriangleAlgo A, bool AnyHit, bool Stats>
CT_HDI Hit trace_ray(const typename Accel::View& view, const PackedPrim* prims, const RebaseFrame& frame, const Ray& given,
                     TraversalStats* stats) {
  Hit hit = miss_hit();
  if (!ray_is_valid(given)) {
    if (Stats && stats) *stats = TraversalStats{};
    return hit;
  }
  const uint64_t c0 = Stats ? device_clock() : 0;
  Ray ray = given;
  const float shift = rebase_ray(frame, ray);
  hit.t = ray.tmax;
  PrimLeaf<A, AnyHit, Stats> leaf(prims, ray);
  Accel::template traverse<AnyHit>(view, ray, leaf, hit);
  hit.t = hit.valid() ? unrebase_t(hit.t, shift) : INFINITY;
  if (Stats) leaf.stats.total_cycles = uint32_t(device_clock() - c0);
  if (Stats && stats) *stats = leaf.stats;
  return hit;
}

}  // namespace cutrace
