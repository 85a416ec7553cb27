#pragma once
/// \file refit.h
/// Refitting the binary BVH (bvh.h) after its primitives moved (host and device): the topology
/// stays, every box is recomputed bottom up — a leaf from its primitives, an inner node from its
/// two children — by lbvh.h's atomic-arrival pass (propagate_up), one thread per leaf. The host
/// refit (src/builders/accel_refit.cpp, on the worker pool) and the GPU refit
/// (src/builders/cuda/gpu_refit.cu, a kernel per step) run these functions.
///
/// The steps of one refit:
///  1. refit_gather: every slot of the structure's primitive array takes the new record of the
///     primitive it holds (records carry their id, so the slot → id map is the array itself);
///  2. bvh_refit_from_leaf for every leaf: its box, then up to the root;
///  3. bvh_sah_term summed over the nodes: the SAH cost, which the Tracer compares with the cost
///     at build to decide whether to rebuild (Tracer::update_vertices).
///
/// Kopta et al., "Fast, Effective BVH Updates for Animated Scenes" (I3D 2012) discuss when a refit
/// tree degrades and restructuring or rebuilding pays; here the criterion is the SAH ratio alone.

#include <cstdint>

#include "cutrace/accel/bvh.h"
#include "cutrace/builders/lbvh.h"
#include "cutrace/geometry/primitive.h"

namespace cutrace {

/// Slot s of the structure's primitives takes the record of its primitive from `by_id` (id order).
CT_HDI void refit_gather(uint32_t s, PackedPrim* prims, const PackedPrim* by_id) { prims[s] = by_id[prims[s].id]; }

/// Reads a node box another GPU thread may have just written (past the non-coherent L1 there).
CT_HDI Aabb load_bvh_box(const BvhNode* p) {
#if CT_DEVICE_CODE
  const float4* q = reinterpret_cast<const float4*>(p);
  const float4 a = __ldcg(q), b = __ldcg(q + 1);
  return Aabb{Vec3f(a.x, a.y, a.z), Vec3f(b.x, b.y, b.z)};
#else
  return p->box();
#endif
}

CT_HDI void store_bvh_box(BvhNode* n, const Aabb& b) {
  n->lo = b.lo;
  n->hi = b.hi;
}

/// Box of a leaf from its primitives, as the builders box them (prim_build_box: non-finite → empty).
CT_HDI Aabb bvh_leaf_box(const BvhNode& leaf, const PackedPrim* prims) {
  Aabb b;
  for (uint32_t i = leaf.a, e = leaf.a + leaf.count(); i < e; ++i) b.extend(prim_build_box(prims[i]));
  return b;
}

/// Refits leaf node `k` from its primitives, then every ancestor whose other child is done
/// (propagate_up with `arrive` counting per node index). Only boxes are written; the links (a, b)
/// are never touched, so they can be read without care.
template <class Arrive>
CT_HDI void bvh_refit_from_leaf(uint32_t k, BvhNode* nodes, const PackedPrim* prims, const uint32_t* parent,
                                Arrive&& arrive) {
  store_bvh_box(nodes + k, bvh_leaf_box(nodes[k], prims));
  propagate_up(k, parent, arrive, [&](uint32_t p) {
    Aabb b = load_bvh_box(nodes + p + 1);  // the left child follows its parent
    b.extend(load_bvh_box(nodes + nodes[p].a));
    store_bvh_box(nodes + p, b);
  });
}

/// Node k's term of bvh_sah_cost before normalisation: its area, times its primitives for a leaf
/// (unit traversal and intersection costs, as the builders').
CT_HDI double bvh_sah_term(const BvhNode& n) {
  const double a = double(n.box().area());
  return n.is_leaf() ? a * double(n.count()) : a;
}

}  // namespace cutrace
