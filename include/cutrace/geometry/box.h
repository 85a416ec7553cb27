#pragma once
/// \file box.h
/// Ray–box slab test (Kay & Kajiya 1986) made robust as in Ize, "Robust BVH Ray Traversal",
/// JCGT 2013: the far distance is scaled by 1 + 2·γ(3) so rounding can never cull a box that the
/// ray really crosses (conservative), and zero direction components (inv = ±inf) are handled by
/// the NaN-discarding fminf/fmaxf: a slab the ray runs inside of constrains nothing, a slab it runs
/// outside of yields +inf/-inf and culls the box. Near and far planes are chosen by the sign of the
/// reciprocal (Williams et al., "An Efficient and Robust Ray–Box Intersection Algorithm", JGT 2005),
/// not by comparing the two distances: with the origin on a face and a zero component one distance
/// is 0·inf = NaN, and a comparison would leave a -0 component's slab reversed and cull the box.
/// An empty Aabb (lo > hi) is never hit by a valid ray. A NaN direction component constrains nothing (its
/// distances are NaN); traversal rejects such rays beforehand (ray_is_valid).

#include <cmath>

#include "cutrace/core/aabb.h"
#include "cutrace/core/ray.h"

namespace cutrace {

/// 1 + 2·γ(3) with γ(n) = nε/(1 - nε), ε = 2^-24 (Ize 2013, pbrt-v3 §3.9).
constexpr float kSlabFarScale = 1.0000003576278687f;

/// Per-ray data for box tests: origin, reciprocal direction (±inf for zero components), and the
/// reciprocal scaled by kSlabFarScale for the far planes. Scaling the reciprocal once per ray
/// instead of every far distance keeps the same number of roundings in the far distance (three
/// beside the shared 1/d), so the Ize bound holds unchanged, and saves a multiply per slab.
struct BoxRay {
  Vec3f org, inv, inv_far;
  CT_HDI explicit BoxRay(const Ray& r)
      : org(r.org), inv(1.f / r.dir.x, 1.f / r.dir.y, 1.f / r.dir.z),
        inv_far(inv.x * kSlabFarScale, inv.y * kSlabFarScale, inv.z * kSlabFarScale) {}
};

/// Entry/exit parameters of the ray in `b`, clipped to [tmin, tmax]; true when t_enter <= t_exit.
CT_HDI bool intersect_box(const Aabb& b, const BoxRay& r, float tmin, float tmax, float* t_enter,
                          float* t_exit) {
  float t0 = tmin, t1 = tmax;
  for (int a = 0; a < 3; ++a) {
    const bool neg = r.inv[a] < 0.f;  // near plane: hi when the ray runs toward −a
    const float tn = ((neg ? b.hi[a] : b.lo[a]) - r.org[a]) * r.inv[a];
    const float tf = ((neg ? b.lo[a] : b.hi[a]) - r.org[a]) * r.inv_far[a];
    t0 = fmaxf(tn, t0);  // NaN (0·inf) leaves t0 as it was
    t1 = fminf(tf, t1);
  }
  *t_enter = t0;
  *t_exit = t1;
  return t0 <= t1;
}

}  // namespace cutrace
