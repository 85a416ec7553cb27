#pragma once
/// \file primitive.h
/// The record every traversal tests: one 48-byte PackedPrim per primitive (three 16-byte words,
/// three vector loads on the GPU), a triangle (three vertices) or a sphere (centre, radius),
/// carrying its primitive id — the lecture's `selfIndex` — so builders may reorder them.

#include <cstdint>

#include "cutrace/geometry/sphere.h"
#include "cutrace/geometry/triangle.h"

namespace cutrace {

enum PrimKind : uint32_t { kPrimTriangle = 0, kPrimSphere = 1 };

struct alignas(16) PackedPrim {
  Vec3f p0;       ///< triangle v0, or sphere centre
  uint32_t id;    ///< primitive id (triangles 0..T-1, spheres T..)
  Vec3f p1;       ///< triangle v1, or (radius, 0, 0)
  uint32_t kind;  ///< PrimKind
  Vec3f p2;       ///< triangle v2
  uint32_t pad;
};
static_assert(sizeof(PackedPrim) == 48, "PackedPrim is three 16-byte words");

CT_HDI PackedPrim pack_triangle(Vec3f v0, Vec3f v1, Vec3f v2, uint32_t id) {
  PackedPrim p;
  p.p0 = v0; p.id = id; p.p1 = v1; p.kind = kPrimTriangle; p.p2 = v2; p.pad = 0;
  return p;
}
CT_HDI PackedPrim pack_sphere(const Sphere& s, uint32_t id) {
  PackedPrim p;
  p.p0 = s.center; p.id = id; p.p1 = Vec3f(s.radius, 0.f, 0.f); p.kind = kPrimSphere; p.p2 = Vec3f(); p.pad = 0;
  return p;
}

/// Primitive i of an array of records: on the device three 16-byte loads through the read-only
/// data cache (a plain copy of the struct compiles to one scalar load per field used, up to eleven
/// per triangle), on the host a copy. `prims` must be 16-byte aligned, as every record array the
/// builders and uploads make is.
CT_HDI PackedPrim load_prim(const PackedPrim* prims, uint32_t i) {
#if CT_DEVICE_CODE
  const float4* p = reinterpret_cast<const float4*>(prims + i);
  const float4 a = __ldg(p), b = __ldg(p + 1), c = __ldg(p + 2);
  PackedPrim r;
  r.p0 = Vec3f(a.x, a.y, a.z);
  r.id = __float_as_uint(a.w);
  r.p1 = Vec3f(b.x, b.y, b.z);
  r.kind = __float_as_uint(b.w);
  r.p2 = Vec3f(c.x, c.y, c.z);
  r.pad = 0;
  return r;
#else
  return prims[i];
#endif
}

/// Tests one primitive; true on a hit in [tmin, tmax] with t, u, v written.
template <TriangleAlgo A>
CT_HDI bool intersect_prim(const PackedPrim& p, const TriangleIntersector<A>& isect, const Ray& ray, float tmin,
                           float tmax, float* t, float* u, float* v) {
  if (p.kind == kPrimTriangle) return isect.intersect(p.p0, p.p1, p.p2, tmin, tmax, t, u, v);
  return intersect_sphere(Sphere{p.p0, p.p1.x}, ray, tmin, tmax, t, u, v);
}

}  // namespace cutrace
