#pragma once
/// \file faces.h
/// Which way a primitive faces, in primitive-id order (host and device): the unit geometric
/// normal of every triangle and the spheres, as back-face culling, hit normals and signed
/// distances read them.

#include <cmath>
#include <cstdint>

#include "cutrace/core/ray.h"
#include "cutrace/geometry/sphere.h"

namespace cutrace {

/// Per-primitive facing data (POD view; host or device memory).
struct FaceView {
  const Vec3f* tri_normal = nullptr;  ///< unit (v1 − v0) × (v2 − v0) of triangle i; 0 if degenerate
  const Sphere* spheres = nullptr;    ///< sphere k has primitive id num_triangles + k
  uint32_t num_triangles = 0;
  uint32_t num_prims = 0;
};

/// Unit (v1 − v0) × (v2 − v0), computed in double (host); zero for a degenerate triangle.
inline Vec3f unit_triangle_normal(Vec3f v0, Vec3f v1, Vec3f v2) {
  const double e1[3] = {double(v1.x) - v0.x, double(v1.y) - v0.y, double(v1.z) - v0.z};
  const double e2[3] = {double(v2.x) - v0.x, double(v2.y) - v0.y, double(v2.z) - v0.z};
  const double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
  const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  if (!(len > 0.0)) return Vec3f();
  return Vec3f(float(n[0] / len), float(n[1] / len), float(n[2] / len));
}

/// Geometric normal of primitive `prim` at point `p` (unit length): the stored triangle normal,
/// or the outward normal of a sphere.
CT_HDI Vec3f geometric_normal(const FaceView& f, uint32_t prim, Vec3f p) {
  if (prim < f.num_triangles) return f.tri_normal[prim];
  const Sphere s = f.spheres[prim - f.num_triangles];
  return normalize(p - s.center);
}

/// A back face: the geometric normal points along the ray (grazing hits count as front faces).
CT_HDI bool is_back_face(const FaceView& f, const Ray& ray, const Hit& h) {
  return dot(geometric_normal(f, h.prim, ray_at(ray, h.t)), ray.dir) > 0.f;
}

}  // namespace cutrace
