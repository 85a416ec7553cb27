#pragma once
/// \file refine_t.h
/// Refining the t of a triangle hit after traversal (host and device).
///
/// The watertight test (geometry/triangle.h) computes t from the vertices minus the ray origin in
/// float, so a hit carries an absolute error of a few ulps of the *coordinates*: near the origin in
/// an 80-unit scene, t ≈ 10⁻³ comes back off by up to ~5·10⁻⁵. Once the traversal has decided the
/// hit (whether, and which triangle), t is recomputed as the intersection of the ray with the
/// triangle's plane in double precision,
///     t = n·(v0 − o) / n·d,   n = (v1 − v0) × (v2 − v0),
/// where the edge differences and the cross products of float inputs are (nearly) exact in double,
/// so the one rounding to float leaves t within an ulp or two of the exact t. Only t changes: the
/// hit/miss decision, the primitive and (u, v) are the traversal's, so watertightness is kept; the
/// refined t is clamped into the ray's [tmin, tmax]. Spheres keep their t (their test already works
/// relative to the centre). The backends call refine_hit_t after the traversal, in a pass of its
/// own (TraceOptions::refine_t); the traversal loops are untouched.

#include <cmath>
#include <cstdint>

#include "cutrace/core/ray.h"
#include "cutrace/geometry/primitive.h"

namespace cutrace {

/// What refine_hit_t reads: the structure's primitive records and where each id sits among them.
struct RefineView {
  const PackedPrim* prims = nullptr;     ///< the records in the structure's order
  const uint32_t* slot_of_id = nullptr;  ///< primitive id → index into prims; null: the same index
  uint32_t num_prims = 0;
};

/// t where the ray meets the plane of triangle p, evaluated in double (NaN or ±inf for a degenerate
/// triangle or a ray parallel to its plane).
CT_HDI double plane_hit_t(const PackedPrim& p, const Ray& r) {
  const double ax = p.p0.x, ay = p.p0.y, az = p.p0.z;
  const double e1x = double(p.p1.x) - ax, e1y = double(p.p1.y) - ay, e1z = double(p.p1.z) - az;
  const double e2x = double(p.p2.x) - ax, e2y = double(p.p2.y) - ay, e2z = double(p.p2.z) - az;
  const double nx = e1y * e2z - e1z * e2y, ny = e1z * e2x - e1x * e2z, nz = e1x * e2y - e1y * e2x;
  const double wx = ax - double(r.org.x), wy = ay - double(r.org.y), wz = az - double(r.org.z);
  const double num = nx * wx + ny * wy + nz * wz;
  const double den = nx * double(r.dir.x) + ny * double(r.dir.y) + nz * double(r.dir.z);
  return num / den;
}

/// Replaces the t of triangle hit h of `ray` (the ray as the caller gave it) by plane_hit_t,
/// clamped into [tmin, tmax]; misses, spheres and degenerate cases are left as they are.
CT_HDI void refine_hit_t(const RefineView& v, const Ray& ray, Hit& h) {
  if (!h.valid() || h.prim >= v.num_prims) return;
  const PackedPrim& p = v.prims[v.slot_of_id ? v.slot_of_id[h.prim] : h.prim];
  if (p.kind != kPrimTriangle) return;
  const double t = plane_hit_t(p, ray);
  if (!(t >= -1e300 && t <= 1e300)) return;  // NaN or infinite: the traversal's t stands
  h.t = fminf(fmaxf(float(t), ray.tmin), ray.tmax);
}

}  // namespace cutrace
