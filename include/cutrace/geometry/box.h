#pragma once
/// \file box.h
/// Ray–box slab test (Kay & Kajiya 1986) made robust as in Ize, "Robust BVH Ray Traversal",
/// JCGT 2013: the far distance is scaled by 1 + 2·γ(3) so rounding can never cull a box that the
/// ray really crosses (conservative), and zero direction components (inv = ±inf) are handled by
/// the NaN-discarding minimum and maximum (slab_min/slab_max): a slab the ray runs inside of constrains nothing, a slab it runs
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

/// max(a, b) for a slab distance `a` that may be NaN (0·inf) and a running bound `b` that is not:
/// b when a is NaN, as fmaxf. fmaxf itself on the GPU (one instruction); a comparison on the host,
/// where fmaxf's NaN rules make it a libm call (x86-64: `a > b ? a : b` is one maxss).
CT_HDI float slab_max(float a, float b) {
#if CT_DEVICE_CODE
  return fmaxf(a, b);
#else
  return a > b ? a : b;
#endif
}
/// min(a, b) with slab_max's rules.
CT_HDI float slab_min(float a, float b) {
#if CT_DEVICE_CODE
  return fminf(a, b);
#else
  return a < b ? a : b;
#endif
}

/// Entry/exit parameters of the ray in `b`, clipped to [tmin, tmax]; true when t_enter <= t_exit.
CT_HDI bool intersect_box(const Aabb& b, const BoxRay& r, float tmin, float tmax, float* t_enter,
                          float* t_exit) {
  float t0 = tmin, t1 = tmax;
  for (int a = 0; a < 3; ++a) {
    const bool neg = r.inv[a] < 0.f;  // near plane: hi when the ray runs toward −a
    const float tn = ((neg ? b.hi[a] : b.lo[a]) - r.org[a]) * r.inv[a];
    const float tf = ((neg ? b.lo[a] : b.hi[a]) - r.org[a]) * r.inv_far[a];
    t0 = slab_max(tn, t0);  // NaN (0·inf) leaves t0 as it was
    t1 = slab_min(tf, t1);
  }
  *t_enter = t0;
  *t_exit = t1;
  return t0 <= t1;
}

/// a·b + c: one fused multiply-add on the device, two roundings on the host (the host build never
/// contracts); the pads of the FMA-form box tests cover either.
CT_HDI float box_madd(float a, float b, float c) {
#if CT_DEVICE_CODE
  return fmaf(a, b, c);
#else
  return a * b + c;
#endif
}

/// The slab test in the form t = plane·inv + (−o·inv), one multiply-add per plane instead of a
/// subtraction and a multiply, made conservative by padding (the FMA-form box test of Ylitie et
/// al. 2017 §3.3). The two terms are rounded at the size of the coordinates, not of t, so every
/// distance carries an error below 3u·(|plane| + |o|)·|inv| (u = 2^-24); with every plane inside
/// `bounds` (|plane| ≤ M per axis), near distances are lowered and far ones raised by
/// 8u·(M + |o|)·|inv|, so the test accepts every box the exact slab test would (and at most that
/// pad more). Usable only when `ok`: a zero or denormal direction component (inv not finite) or
/// terms near overflow need the exact test (intersect_box).
struct FmaBoxRay {
  Vec3f inv, near_off, far_off;
  bool ok = false;
  CT_HDI FmaBoxRay(const BoxRay& r, const Aabb& bounds) : inv(r.inv) {
    ok = true;
    float no[3], fo[3];
#if defined(__CUDACC__)
#pragma unroll
#endif
    for (int a = 0; a < 3; ++a) {
      const float m = fmaxf(fabsf(bounds.lo[a]), fabsf(bounds.hi[a]));
      const float oi = -r.org[a] * r.inv[a];
      const float pad = (m + fabsf(r.org[a])) * fabsf(r.inv[a]) * 4.76837158203125e-07f;  // 8u = 2^-21
      ok = ok && pad <= 1e30f;  // false for inf and NaN; below it every distance stays finite
      no[a] = oi - pad;
      fo[a] = oi + pad;
    }
    near_off = Vec3f(no[0], no[1], no[2]);
    far_off = Vec3f(fo[0], fo[1], fo[2]);
  }
};

/// intersect_box in the FMA form (r.ok must hold; `b` inside the bounds r was made for).
CT_HDI bool intersect_box_fma(const Aabb& b, const FmaBoxRay& r, float tmin, float tmax, float* t_enter, float* t_exit) {
  float t0 = tmin, t1 = tmax;
#if defined(__CUDACC__)
#pragma unroll
#endif
  for (int a = 0; a < 3; ++a) {
    const bool neg = r.inv[a] < 0.f;
    t0 = slab_max(box_madd(neg ? b.hi[a] : b.lo[a], r.inv[a], r.near_off[a]), t0);
    t1 = slab_min(box_madd(neg ? b.lo[a] : b.hi[a], r.inv[a], r.far_off[a]), t1);
  }
  *t_enter = t0;
  *t_exit = t1;
  return t0 <= t1;
}

}  // namespace cutrace
