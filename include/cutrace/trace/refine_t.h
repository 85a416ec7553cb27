#pragma once
/// \file refine_t.h
/// Refining the t of a triangle hit after traversal (host and device).
///
/// The watertight test (geometry/triangle.h) computes t from the vertices minus the ray origin in
/// float, so a hit carries an absolute error of a few ulps of the *coordinates*: near the origin in
/// an 80-unit scene, t ≈ 10⁻³ comes back off by up to ~5·10⁻⁵. Once the traversal has decided the
/// hit (whether, and which triangle), t is recomputed as the intersection of the ray with the
/// triangle's plane in double precision,
///     o + t·d = v0 + u·(v1 − v0) + v·(v2 − v0)   (Cramer's rule),
/// where the edge differences and the cross products of float inputs are (nearly) exact in double,
/// so the one rounding to float leaves t within an ulp or two of the exact t. A hit whose exact
/// point lies outside the triangle (the watertight test took it at the rounding of an edge or
/// vertex, where a neighbour holds the point) keeps the traversal's t: that triangle's plane may
/// meet the ray elsewhere, and neighbours must keep agreeing at their shared edges. Only t changes: the
/// hit/miss decision, the primitive and (u, v) are the traversal's, so watertightness is kept; the
/// refined t is clamped into the ray's [tmin, tmax]. A refined t farther from the traversal's than
/// the traversal's own error can be (kRefineWindow of the coordinates' magnitude) is not taken: the
/// ray then grazes the plane (a hit the watertight test found at the rounding of an edge, whose
/// plane meets the ray somewhere else entirely), and the traversal's t is the answer. Spheres keep their t (their test already works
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

/// The larger of two finite floats (a plain comparison: fmaxf's NaN rules make it a library call on the host).
CT_HDI float refine_larger(float a, float b) { return a > b ? a : b; }

/// Largest absolute component of a finite vector.
CT_HDI float max_abs_component(Vec3f v) { return refine_larger(fabsf(v.x), refine_larger(fabsf(v.y), fabsf(v.z))); }

/// The ray's intersection with the plane of triangle p, solved in double (Cramer's rule, as
/// Möller–Trumbore arranges it): returns t, and `inside` says whether the point lies in the
/// triangle (barycentrics ≥ 0, summing to ≤ 1). NaN or ±inf for a degenerate triangle or a ray
/// parallel to its plane.
CT_HDI double plane_hit_t(const PackedPrim& p, const Ray& r, bool* inside) {
  const double ax = p.p0.x, ay = p.p0.y, az = p.p0.z;
  const double e1x = double(p.p1.x) - ax, e1y = double(p.p1.y) - ay, e1z = double(p.p1.z) - az;
  const double e2x = double(p.p2.x) - ax, e2y = double(p.p2.y) - ay, e2z = double(p.p2.z) - az;
  const double dx = r.dir.x, dy = r.dir.y, dz = r.dir.z;
  const double px = dy * e2z - dz * e2y, py = dz * e2x - dx * e2z, pz = dx * e2y - dy * e2x;  // d × e2
  const double det = e1x * px + e1y * py + e1z * pz;
  const double wx = double(r.org.x) - ax, wy = double(r.org.y) - ay, wz = double(r.org.z) - az;  // o − v0
  const double qx = wy * e1z - wz * e1y, qy = wz * e1x - wx * e1z, qz = wx * e1y - wy * e1x;   // (o − v0) × e1
  const double u = wx * px + wy * py + wz * pz, v = dx * qx + dy * qy + dz * qz;  // times det
  *inside = det > 0.0 ? u >= 0.0 && v >= 0.0 && u + v <= det : u <= 0.0 && v <= 0.0 && u + v >= det;
  return (e2x * qx + e2y * qy + e2z * qz) / det;
}

/// Bound on the error of the traversal's t, relative to the magnitudes it is computed from (the
/// origin's and the vertices' coordinates over the direction's): far above the watertight test's
/// few ulps at any angle but the most grazing.
constexpr double kRefineWindow = 1.0 / 1024.0;

/// Replaces the t of triangle hit h of `ray` (the ray as the caller gave it) by plane_hit_t,
/// clamped into [tmin, tmax]; misses, spheres and degenerate cases are left as they are.
CT_HDI void refine_hit_t(const RefineView& v, const Ray& ray, Hit& h) {
  if (!h.valid() || h.prim >= v.num_prims) return;
  const PackedPrim& p = v.prims[v.slot_of_id ? v.slot_of_id[h.prim] : h.prim];
  if (p.kind != kPrimTriangle) return;
  bool inside = false;
  const double t = plane_hit_t(p, ray, &inside);
  if (!inside) return;  // the hit is at the rounding of an edge: the plane's point is another triangle's
  const float m = refine_larger(refine_larger(max_abs_component(ray.org), max_abs_component(p.p0)),
                                refine_larger(max_abs_component(p.p1), max_abs_component(p.p2)));
  const double window = kRefineWindow * (double(fabsf(h.t)) + double(m) / double(max_abs_component(ray.dir)));
  if (!(fabs(t - double(h.t)) <= window)) return;  // grazing, degenerate or NaN: the traversal's t stands
  const float f = float(t);
  h.t = f < ray.tmin ? ray.tmin : (f > ray.tmax ? ray.tmax : f);
}

}  // namespace cutrace
