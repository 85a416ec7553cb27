#pragma once
/// \file dispatch.h
/// Host-side switch from run-time enums to template instantiations: no virtual calls or function
/// pointers reach traversal code, and each instantiation is compiled where it is called.

#include <type_traits>

#include "cutrace/accel/brute_force.h"
#include "cutrace/accel/bvh.h"
#include "cutrace/accel/cwbvh.h"
#include "cutrace/accel/hierarchical_grid.h"
#include "cutrace/accel/kdtree.h"
#include "cutrace/geometry/triangle.h"

namespace cutrace {

template <TriangleAlgo A>
using AlgoTag = std::integral_constant<TriangleAlgo, A>;

/// Calls fn(AlgoTag<A>{}) for the run-time `algo`.
template <class Fn>
decltype(auto) dispatch_triangle_algo(TriangleAlgo algo, Fn&& fn) {
  switch (algo) {
    case TriangleAlgo::Lecture: return fn(AlgoTag<TriangleAlgo::Lecture>{});
    case TriangleAlgo::MollerTrumbore: return fn(AlgoTag<TriangleAlgo::MollerTrumbore>{});
    case TriangleAlgo::Watertight: break;
  }
  return fn(AlgoTag<TriangleAlgo::Watertight>{});
}

/// Calls fn(Tag{}) where Tag::type is the traversal of `kind` (BruteForceAccel, Bvh, …).
template <class T>
struct AccelTag {
  using type = T;
};
template <class Fn>
decltype(auto) dispatch_accel(AccelKind kind, Fn&& fn) {
  switch (kind) {
    case AccelKind::Bvh: return fn(AccelTag<Bvh>{});
    case AccelKind::BvhStackless: return fn(AccelTag<BvhStackless>{});
    case AccelKind::KdTree: return fn(AccelTag<KdTree>{});
    case AccelKind::Cwbvh: return fn(AccelTag<Cwbvh>{});
    case AccelKind::Grid: return fn(AccelTag<UniformGrid>{});
    case AccelKind::HGrid: return fn(AccelTag<HierarchicalGrid>{});
    case AccelKind::Brute: break;
  }
  return fn(AccelTag<BruteForceAccel>{});
}

}  // namespace cutrace
