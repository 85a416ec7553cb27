#pragma once
/// \file refine_t.h
/// Refining the t of a triangle hit after traversal (host and device).
///
/// The watertight test (geometry/triangle.h) computes t from the vertices minus the ray origin in
/// float, so a hit carries an absolute error of a few ulps of the *coordinates*: near the origin in
/// an 80-unit scene, t ≈ 10⁻³ comes back off by up to ~5·10⁻⁵. Once the traversal has decided the
/// hit (whether, and which triangle), t is solved again in double from the same float inputs (their
/// differences and cross products are nearly exact in double) and rounded once, so t lands within
/// an ulp or two of the exact t (exact_hit_t):
///  - where the ray meets the triangle's plane, o + t·d = v0 + u·(v1 − v0) + v·(v2 − v0), when that
///    point lies inside the triangle;
///  - otherwise the watertight test took the hit at the rounding of an edge or vertex (a neighbour
///    holds the exact point, and a grazing plane may meet the ray far away): the t where the ray
///    passes closest to that edge or vertex, which is where it crosses the neighbour — so two
///    triangles sharing the edge give the same t, whichever the traversal reports.
/// Only t changes: the hit/miss decision, the primitive and (u, v) are the traversal's, so
/// watertightness is kept. The refined t is clamped into the ray's [tmin, tmax], and not taken when
/// it lies farther from the traversal's t than the traversal's own error can (kRefineWindow of the
/// coordinates' magnitude: a degenerate triangle). Spheres keep their t (their test already works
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

/// t of the ray's point closest to the segment [a, b] (a point when a = b), in double.
CT_HDI double ray_segment_t(const double* o, const double* d, const double* a, const double* b) {
  const double v[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, w[3] = {a[0] - o[0], a[1] - o[1], a[2] - o[2]};
  const double dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2], dv = d[0] * v[0] + d[1] * v[1] + d[2] * v[2];
  const double vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2], dw = d[0] * w[0] + d[1] * w[1] + d[2] * w[2];
  const double vw = v[0] * w[0] + v[1] * w[1] + v[2] * w[2];
  const double den = dd * vv - dv * dv;  // minimises |a + s·v − (o + t·d)| over s in [0, 1]
  double s = den > 0.0 ? (dv * dw - dd * vw) / den : 0.0;
  s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
  return (dw + s * dv) / dd;
}

/// The exact t of a triangle hit of the ray o + t·d, in double, from the triangle's vertices
/// v0, v1, v2: where the ray meets the triangle's plane (Cramer's rule, arranged as Möller–Trumbore)
/// when that point lies in the triangle; otherwise — the watertight test took the hit at the
/// rounding of an edge or vertex, and the plane may meet the ray far from it — where the ray passes
/// closest to the edge or vertex it went past, which is where it crosses the neighbour sharing
/// that edge. NaN or ±inf for a degenerate triangle.
CT_HDI double exact_hit_t(const double* v0, const double* v1, const double* v2, const double* o, const double* d) {
  const double e1x = v1[0] - v0[0], e1y = v1[1] - v0[1], e1z = v1[2] - v0[2];
  const double e2x = v2[0] - v0[0], e2y = v2[1] - v0[1], e2z = v2[2] - v0[2];
  const double px = d[1] * e2z - d[2] * e2y, py = d[2] * e2x - d[0] * e2z, pz = d[0] * e2y - d[1] * e2x;  // d × e2
  double det = e1x * px + e1y * py + e1z * pz;
  const double wx = o[0] - v0[0], wy = o[1] - v0[1], wz = o[2] - v0[2];                                  // o − v0
  const double qx = wy * e1z - wz * e1y, qy = wz * e1x - wx * e1z, qz = wx * e1y - wy * e1x;              // (o − v0) × e1
  const double t = (e2x * qx + e2y * qy + e2z * qz) / det;
  // barycentric weights of v1, v2 and v0, times det, made positive inside
  double u = wx * px + wy * py + wz * pz, v = d[0] * qx + d[1] * qy + d[2] * qz;
  if (det < 0.0) {
    u = -u;
    v = -v;
    det = -det;
  }
  const double w = det - u - v;
  if (u >= 0.0 && v >= 0.0 && w >= 0.0) return t;
  if (u < 0.0 && v < 0.0) return ray_segment_t(o, d, v0, v0);
  if (u < 0.0 && w < 0.0) return ray_segment_t(o, d, v2, v2);
  if (v < 0.0 && w < 0.0) return ray_segment_t(o, d, v1, v1);
  if (u < 0.0) return ray_segment_t(o, d, v0, v2);
  if (v < 0.0) return ray_segment_t(o, d, v0, v1);
  return ray_segment_t(o, d, v1, v2);
}

/// exact_hit_t of triangle record p and ray r.
CT_HDI double exact_hit_t(const PackedPrim& p, const Ray& r) {
  const double v0[3] = {p.p0.x, p.p0.y, p.p0.z}, v1[3] = {p.p1.x, p.p1.y, p.p1.z}, v2[3] = {p.p2.x, p.p2.y, p.p2.z};
  const double o[3] = {r.org.x, r.org.y, r.org.z}, d[3] = {r.dir.x, r.dir.y, r.dir.z};
  return exact_hit_t(v0, v1, v2, o, d);
}

/// Bound on the error of the traversal's t, relative to the magnitudes it is computed from (the
/// origin's and the vertices' coordinates over the direction's): far above the watertight test's
/// few ulps at any angle but the most grazing.
constexpr double kRefineWindow = 1.0 / 1024.0;

/// Replaces h.t by the exact t `t` of its hit of `ray` (exact_hit_t), clamped into [tmin, tmax],
/// unless t lies farther from the traversal's than kRefineWindow allows (grazing, degenerate, NaN);
/// `magnitude` is the largest coordinate of the ray's origin and the triangle's vertices.
CT_HDI void take_refined_t(double t, float magnitude, const Ray& ray, Hit& h) {
  const double window = kRefineWindow * (double(fabsf(h.t)) + double(magnitude) / double(max_abs_component(ray.dir)));
  if (!(fabs(t - double(h.t)) <= window)) return;  // grazing, degenerate or NaN: the traversal's t stands
  const float f = float(t);
  h.t = f < ray.tmin ? ray.tmin : (f > ray.tmax ? ray.tmax : f);
}

/// Replaces the t of triangle hit h of `ray` (the ray as the caller gave it) by exact_hit_t,
/// clamped into [tmin, tmax]; misses, spheres and degenerate cases are left as they are.
CT_HDI void refine_hit_t(const RefineView& v, const Ray& ray, Hit& h) {
  if (!h.valid() || h.prim >= v.num_prims) return;
  const PackedPrim& p = v.prims[v.slot_of_id ? v.slot_of_id[h.prim] : h.prim];
  if (p.kind != kPrimTriangle) return;
  const float m = refine_larger(refine_larger(max_abs_component(ray.org), max_abs_component(p.p0)),
                                refine_larger(max_abs_component(p.p1), max_abs_component(p.p2)));
  take_refined_t(exact_hit_t(p, ray), m, ray, h);
}

}  // namespace cutrace
