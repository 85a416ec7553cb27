#pragma once
/// \file whitted.h
/// Backward (Whitted 1980) ray tracing, host and device: primary rays, shadow rays to point
/// lights, mirror reflection and Fresnel-weighted refraction up to a maximum depth; Lambert +
/// Blinn–Phong for direct light. The integrator is templated on the tracer, so the CPU loop and
/// the CUDA kernel run this very function with their own traversal:
///   struct Trace { Hit closest(const Ray&) const; bool occluded(const Ray&) const; };
/// Recursion is replaced by an explicit depth-first stack: each popped ray pushes at most two
/// children (reflected, refracted), so max_depth + 1 entries always suffice.

#include <cstdint>

#include "cutrace/core/bits.h"
#include "cutrace/core/ray.h"
#include "cutrace/geometry/sphere.h"
#include "cutrace/geometry/triangle.h"
#include "cutrace/scene/material.h"

namespace cutrace {

/// Secondary-ray origins step this fraction of the scene's bounds diagonal off the surface, on top
/// of the rounding-error offset (ShadingView::surface_epsilon).
constexpr float kSurfaceEpsilonRelative = 1e-5f;

/// Deepest recursion the renderer supports (bounds the per-thread stack).
constexpr int kMaxRenderDepth = 16;

/// What shading reads (POD view). Triangles in primitive-id order.
struct ShadingView {
  const PackedTriangle* tris = nullptr;
  uint32_t num_tris = 0;
  const Sphere* spheres = nullptr;
  const uint32_t* tri_material = nullptr;
  const Vec3f* normals = nullptr;  ///< 3 shading normals per triangle (zero: none), or null
  const uint32_t* sphere_material = nullptr;
  const Material* materials = nullptr;
  const PointLight* lights = nullptr;
  uint32_t num_lights = 0;
  Vec3f ambient, background;
  /// Extra offset of secondary-ray origins along the normal, in world units (see spawn_origin).
  float surface_epsilon = 0.f;
};

struct SurfacePoint {
  Vec3f p;   ///< position, from barycentrics (triangles) or projected onto the sphere
  Vec3f n;   ///< unit geometric normal, as wound (triangles) or outward (spheres)
  Vec3f ns;  ///< unit shading normal: interpolated corner normals where the mesh has them, else n
  uint32_t material;
};

CT_HDI SurfacePoint surface_point(const ShadingView& s, const Ray& r, const Hit& h) {
  SurfacePoint sp;
  if (h.prim < s.num_tris) {
    const PackedTriangle& t = s.tris[h.prim];
    sp.p = t.v0 * (1.f - h.u - h.v) + t.v1 * h.u + t.v2 * h.v;
    sp.n = triangle_normal(t.v0, t.v1, t.v2);
    sp.ns = sp.n;
    if (s.normals) {
      const Vec3f* c = s.normals + 3 * size_t(h.prim);
      const Vec3f ni = c[0] * (1.f - h.u - h.v) + c[1] * h.u + c[2] * h.v;
      const float l = length(ni);
      // a corner without a normal (zero) keeps the geometric one
      if (l > 0.f && max_component(vabs(c[0])) > 0.f && max_component(vabs(c[1])) > 0.f && max_component(vabs(c[2])) > 0.f)
        sp.ns = dot(ni, sp.n) >= 0.f ? ni / l : -ni / l;  // on the wound side, like n
    }
    sp.material = s.tri_material[h.prim];
  } else {
    const uint32_t k = h.prim - s.num_tris;
    const Sphere& sph = s.spheres[k];
    const Vec3f d = ray_at(r, h.t) - sph.center;
    sp.n = normalize(d);
    sp.ns = sp.n;
    sp.p = sph.center + sp.n * sph.radius;
    sp.material = s.sphere_material[k];
  }
  return sp;
}

/// Origin for a ray leaving surface point p to the side of normal n, offset just far enough to
/// escape the surface's rounding error: Wächter & Binder, "A Fast and Robust Method for Avoiding
/// Self-Intersection" (Ray Tracing Gems, 2019, ch. 6) — an integer step in the float's bits,
/// proportional to |p|, with a small fixed step near the origin.
CT_HDI Vec3f offset_ray_origin(Vec3f p, Vec3f n) {
  constexpr float kOrigin = 1.f / 32.f, kFloatScale = 1.f / 65536.f, kIntScale = 256.f;
  Vec3f out;
  for (int a = 0; a < 3; ++a) {
    const int32_t of = static_cast<int32_t>(kIntScale * n[a]);
    const float pi = int_as_float(float_as_int(p[a]) + (p[a] < 0.f ? -of : of));
    out[a] = fabsf(p[a]) < kOrigin ? p[a] + kFloatScale * n[a] : pi;
  }
  return out;
}

/// Origin of a secondary ray: the rounding-error offset above, plus the scene's surface epsilon,
/// which steps over nearly coplanar layers that real models contain (carpet over floor in the
/// Conference Room) — geometry, not rounding, that the error-bound offset alone cannot clear.
CT_HDI Vec3f spawn_origin(const ShadingView& s, Vec3f p, Vec3f n) { return offset_ray_origin(p, n) + n * s.surface_epsilon; }

/// Mirror direction of d about the shading normal ns, kept on the geometric normal n's side (a
/// shading normal far from n could otherwise send the reflected ray into the surface).
CT_HDI Vec3f reflect_above(Vec3f d, Vec3f ns, Vec3f n) {
  const Vec3f r = reflect(d, ns);
  return dot(r, n) > 0.f ? r : reflect(d, n);
}

/// Unpolarised Fresnel reflectance of a dielectric interface (n1 → n2).
CT_HDI float fresnel_dielectric(float cos_i, float cos_t, float n1, float n2) {
  const float rs = (n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t);
  const float rp = (n2 * cos_i - n1 * cos_t) / (n2 * cos_i + n1 * cos_t);
  return 0.5f * (rs * rs + rp * rp);
}

/// Schlick's approximation for a coloured mirror of normal-incidence reflectance f0.
CT_HDI Vec3f fresnel_schlick(Vec3f f0, float cos_i) {
  const float m = 1.f - cos_i, m5 = m * m * m * m * m;
  return f0 + (Vec3f(1.f) - f0) * m5;
}

/// Radiance along `primary`. `rays_cast` (may be null) is incremented by every ray traced.
template <class Trace>
CT_HD Vec3f whitted_radiance(const ShadingView& s, const Trace& tr, const Ray& primary, int max_depth,
                             uint32_t* rays_cast) {
  struct Task {
    Ray ray;
    Vec3f weight;
    int depth;
  };
  constexpr float kMinWeight = 1e-3f;
  Task stack[kMaxRenderDepth + 2];
  int sp = 0;
  stack[sp++] = Task{primary, Vec3f(1.f), 0};
  Vec3f radiance;
  uint32_t count = 0;
  if (max_depth > kMaxRenderDepth) max_depth = kMaxRenderDepth;

  while (sp > 0) {
    const Task task = stack[--sp];
    const Hit hit = tr.closest(task.ray);
    ++count;
    if (!hit.valid()) {
      radiance += task.weight * s.background;
      continue;
    }
    const SurfacePoint sp_ = surface_point(s, task.ray, hit);
    const Material& m = s.materials[sp_.material];
    const Vec3f d = normalize(task.ray.dir);
    const bool entering = dot(sp_.n, d) < 0.f;
    const Vec3f n = entering ? sp_.n : -sp_.n;      // geometric, facing the incoming ray: offsets, sides
    Vec3f ns = entering ? sp_.ns : -sp_.ns;         // shading normal on the same side: lighting, bounces
    if (!(dot(ns, d) < 0.f)) ns = n;                // interpolation turned it away from the viewer
    const float cos_i = fminf(1.f, -dot(ns, d));
    radiance += task.weight * m.emission;

    // direct light: shadow ray to each point light, Lambert + Blinn–Phong
    if (max_component(m.diffuse) > 0.f || max_component(m.specular) > 0.f) {
      const Vec3f po = spawn_origin(s, sp_.p, n);
      for (uint32_t li = 0; li < s.num_lights; ++li) {
        const PointLight& light = s.lights[li];
        const Vec3f to_light = light.position - po;
        const float dist2 = dot(to_light, to_light);
        const float dist = sqrtf(dist2);
        const Vec3f l = to_light / dist;
        const float ndl = dot(ns, l);
        if (!(ndl > 0.f) || !(dot(n, l) > 0.f)) continue;
        const Ray shadow{po, 0.f, l, dist * (1.f - 1e-5f)};
        ++count;
        if (tr.occluded(shadow)) continue;
        const Vec3f e = light.intensity / dist2;
        const Vec3f h = normalize(l - d);
        const float spec = m.shininess > 0.f ? powf(fmaxf(0.f, dot(ns, h)), m.shininess) : 0.f;
        radiance += task.weight * e * (m.diffuse * ndl + m.specular * spec);
      }
      radiance += task.weight * m.diffuse * s.ambient;
    }
    if (task.depth >= max_depth) continue;

    // recursive rays
    auto push = [&](Vec3f org, Vec3f dir, Vec3f w) {
      if (max_component(w) > kMinWeight && sp < kMaxRenderDepth + 2)
        stack[sp++] = Task{Ray{org, 0.f, dir, INFINITY}, w, task.depth + 1};
    };
    if (m.is_glass()) {
      const float n1 = entering ? 1.f : m.ior, n2 = entering ? m.ior : 1.f;
      const float eta = n1 / n2;
      const float sin2_t = eta * eta * fmaxf(0.f, 1.f - cos_i * cos_i);
      float f = 1.f;  // total internal reflection unless refraction exists
      if (sin2_t < 1.f) {
        const float cos_t = sqrtf(1.f - sin2_t);
        f = fresnel_dielectric(cos_i, cos_t, n1, n2);
        const Vec3f t = d * eta + ns * (eta * cos_i - cos_t);
        push(spawn_origin(s, sp_.p, -n), normalize(t), task.weight * m.transmission * (1.f - f));
      }
      push(spawn_origin(s, sp_.p, n), reflect_above(d, ns, n), task.weight * f);
    } else if (m.is_mirror()) {
      const Vec3f f = m.fresnel_mirror ? fresnel_schlick(m.mirror, cos_i) : m.mirror;
      push(spawn_origin(s, sp_.p, n), reflect_above(d, ns, n), task.weight * f);
    }
  }
  if (rays_cast) *rays_cast += count;
  return radiance;
}

}  // namespace cutrace
