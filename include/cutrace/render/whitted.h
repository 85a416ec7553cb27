#pragma once
/// \file whitted.h
/// Backward (Whitted 1980) ray tracing, host and device: primary rays, shadow rays to point
/// lights, mirror reflection and Fresnel-weighted refraction up to a maximum depth; Lambert +
/// Blinn–Phong for direct light; textures as render/texture.h reads them, the occlusion map
/// darkening the ambient term. The integrator is templated on the tracer, so the CPU loop and
/// the CUDA kernel run this very function with their own traversal:
///   struct Trace { Hit closest(const Ray&) const; bool occluded(const Ray&) const; };
/// Recursion is replaced by an explicit depth-first stack: each popped ray pushes at most two
/// children (reflected, refracted), so max_depth + 1 entries always suffice.

#include <cstdint>

#include "cutrace/core/bits.h"
#include "cutrace/core/ray.h"
#include "cutrace/geometry/primitive.h"
#include "cutrace/render/sampler.h"
#include "cutrace/render/texture.h"
#include "cutrace/scene/material.h"

namespace cutrace {

/// Secondary-ray origins step this fraction of the scene's bounds diagonal off the surface, on top
/// of the rounding-error offset (ShadingView::surface_epsilon).
constexpr float kSurfaceEpsilonRelative = 1e-5f;

/// Deepest recursion the renderer supports (bounds the per-thread stack).
constexpr int kMaxRenderDepth = 16;

/// What shading reads (POD view). The geometry is the Tracer's own: shading reads a hit's vertices
/// (or sphere) from the very primitive records the traversal tests (TraceView::records), so the
/// renderer holds no second copy of the scene.
struct ShadingView {
  const PackedPrim* prims = nullptr;      ///< the records, in the structure's order
  const uint32_t* slot_of_id = nullptr;   ///< primitive id → index into prims; null: the same index
  uint32_t num_tris = 0;
  const uint32_t* tri_material = nullptr;
  const Vec3f* normals = nullptr;  ///< 3 shading normals per triangle (zero: none), or null
  const Vec2f* uvs = nullptr;      ///< 3 texture coordinates per triangle, or null (all (0, 0))
  const Vec4f* tangents = nullptr; ///< 3 tangents per triangle (zero: derive from the UVs), or null
  TextureView textures;
  /// 1 when some material is not opaque (alpha MASK or BLEND): hits are then alpha-tested
  /// (AlphaTestedTrace); 0 lets every query go straight to the tracer.
  uint32_t alpha_tested = 0;
  const uint32_t* sphere_material = nullptr;
  const Material* materials = nullptr;
  /// Directional albedo of the GGX lobe (ggx_albedo_table(), render/bsdf.h) for the path tracer's
  /// multiple-scattering compensation of rough conductors, or null (single scattering).
  const float* ggx_albedo = nullptr;
  const PointLight* lights = nullptr;
  uint32_t num_lights = 0;
  Vec3f ambient, background;
  /// Extra offset of secondary-ray origins along the normal, in world units (see spawn_origin).
  float surface_epsilon = 0.f;
  /// Spread angle of a pixel's ray cone (radians; cone_width_at_hit); 0: no cones, textures read
  /// at level 0 (RenderOptions::mipmaps off).
  float pixel_spread = 0.f;
};

struct SurfacePoint {
  Vec3f p;   ///< position, from barycentrics (triangles) or projected onto the sphere
  Vec3f n;   ///< unit geometric normal, as wound (triangles) or outward (spheres)
  Vec3f ns;  ///< unit shading normal: interpolated corner normals where the mesh has them, else n
  uint32_t material;
};

/// The record of primitive `id` (triangle: p0, p1, p2; sphere: centre p0, radius p1.x).
CT_HDI const PackedPrim& shading_prim(const ShadingView& s, uint32_t id) {
  return s.prims[s.slot_of_id ? s.slot_of_id[id] : id];
}

CT_HDI SurfacePoint surface_point(const ShadingView& s, const Ray& r, const Hit& h) {
  SurfacePoint sp;
  const PackedPrim& t = shading_prim(s, h.prim);
  if (h.prim < s.num_tris) {
    sp.p = t.p0 * (1.f - h.u - h.v) + t.p1 * h.u + t.p2 * h.v;
    sp.n = triangle_normal(t.p0, t.p1, t.p2);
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
    const Vec3f d = ray_at(r, h.t) - t.p0;
    sp.n = normalize(d);
    sp.ns = sp.n;
    sp.p = t.p0 + sp.n * t.p1.x;
    sp.material = s.sphere_material[h.prim - s.num_tris];
  }
  return sp;
}

/// Texture coordinates of a hit: the corners' interpolated with the barycentrics (triangles), the
/// sphere's surface parameters (azimuth / 2π, polar angle / π) for spheres.
CT_HDI Vec2f hit_uv(const ShadingView& s, const Hit& h) {
  if (h.prim >= s.num_tris) return Vec2f{h.u, h.v};
  if (!s.uvs) return Vec2f{0.f, 0.f};
  const Vec2f* c = s.uvs + 3 * size_t(h.prim);
  const float w0 = 1.f - h.u - h.v;
  return Vec2f{c[0].x * w0 + c[1].x * h.u + c[2].x * h.v, c[0].y * w0 + c[1].y * h.u + c[2].y * h.v};
}

/// The shading normal `ns` (unit, on the wound side) turned by a tangent-space normal `nt` (z
/// along ns): tangent from the corners' tangents when the mesh has them (glTF TANGENT; bitangent
/// = cross(normal, tangent) × w), else from the triangle's texture-coordinate derivatives, with the
/// bitangent pointing up the image (decreasing v) as glTF normal maps expect. A triangle whose
/// texture coordinates are degenerate keeps ns.
CT_HDI Vec3f apply_normal_map(const ShadingView& s, const Hit& h, Vec3f ns, Vec3f nt) {
  if (h.prim >= s.num_tris) return ns;
  Vec3f t;
  float w = 1.f;
  const Vec4f* tc = s.tangents ? s.tangents + 3 * size_t(h.prim) : nullptr;
  if (tc && (tc[0].x != 0.f || tc[0].y != 0.f || tc[0].z != 0.f)) {
    const float w0 = 1.f - h.u - h.v;
    t = Vec3f(tc[0].x, tc[0].y, tc[0].z) * w0 + Vec3f(tc[1].x, tc[1].y, tc[1].z) * h.u + Vec3f(tc[2].x, tc[2].y, tc[2].z) * h.v;
    w = tc[0].w < 0.f ? -1.f : 1.f;
  } else {
    if (!s.uvs) return ns;
    const PackedPrim& tri = shading_prim(s, h.prim);
    const Vec2f* c = s.uvs + 3 * size_t(h.prim);
    const Vec3f e1 = tri.p1 - tri.p0, e2 = tri.p2 - tri.p0;
    const float du1 = c[1].x - c[0].x, dv1 = c[1].y - c[0].y, du2 = c[2].x - c[0].x, dv2 = c[2].y - c[0].y;
    const float det = du1 * dv2 - du2 * dv1;
    if (!(det != 0.f) || !isfinite(det)) return ns;
    t = (e1 * dv2 - e2 * dv1) / det;              // ∂p/∂u
    const Vec3f dpdv = (e2 * du1 - e1 * du2) / det;  // ∂p/∂v
    w = dot(cross(ns, t), dpdv) > 0.f ? -1.f : 1.f;  // the bitangent points along −∂p/∂v
  }
  t = t - ns * dot(ns, t);
  const float lt = length(t);
  if (!(lt > 0.f) || !isfinite(lt)) return ns;
  t = t / lt;
  const Vec3f b = cross(ns, t) * w;
  const Vec3f n = t * nt.x + b * nt.y + ns * nt.z;
  const float ln = length(n);
  return ln > 0.f && isfinite(ln) ? n / ln : ns;
}

/// Ray cones for the texture level of detail (Akenine-Möller et al., "Improved Shader and Texture
/// Level of Detail Using Ray Cones", JCGT 10(1), 2021): a camera ray's cone starts at width 0
/// with the pixel's spread angle (ShadingView::pixel_spread) and widens linearly with distance;
/// after a delta (mirror, smooth glass) bounce the cone goes on from its width at the hit with the
/// same spread (surface curvature is ignored); after any other bounce it ends (width −1: textures
/// at level 0). The cone's width at hit `h` of `r` whose width at the origin is `width_at_origin`.
CT_HDI float cone_width_at_hit(const ShadingView& s, const Ray& r, const Hit& h, float width_at_origin) {
  if (!(s.pixel_spread > 0.f) || width_at_origin < 0.f) return -1.f;
  return width_at_origin + s.pixel_spread * h.t * length(r.dir);
}

/// The texture-independent part of the ray cone's level of detail at a hit (the paper's λ less the
/// texture's size, which slot_lod adds): log2(cone width / |cos| of the ray and the geometric
/// normal) + ½ log2(texture-coordinate area / world area) of the triangle, or, for spheres, of
/// their (azimuth / 2π, polar angle / π) parametrisation at the hit (dA = 2π² r² sin θ du dv).
/// −∞ (level 0) without a cone or texture coordinates, and where the ratio is not finite.
CT_HDI float hit_lod_base(const ShadingView& s, const Ray& r, const Hit& h, const SurfacePoint& sp, float cone_width) {
  if (!(cone_width > 0.f)) return -INFINITY;
  const PackedPrim& t = shading_prim(s, h.prim);
  float ratio;
  if (h.prim < s.num_tris) {
    if (!s.uvs) return -INFINITY;
    const Vec2f* c = s.uvs + 3 * size_t(h.prim);
    const float uv_area = fabsf((c[1].x - c[0].x) * (c[2].y - c[0].y) - (c[2].x - c[0].x) * (c[1].y - c[0].y));
    ratio = uv_area / length(cross(t.p1 - t.p0, t.p2 - t.p0));
  } else {
    const float rad = t.p1.x;
    ratio = 1.f / (19.7392088f * rad * rad * sinf(3.14159265f * h.v));
  }
  const float cos_a = fabsf(dot(sp.n, r.dir)) / length(r.dir);
  const float lod = log2f(cone_width / cos_a) + 0.5f * log2f(ratio);
  return isfinite(lod) ? lod : -INFINITY;
}

/// A hit with its material as the textures make it there.
struct ShadedHit {
  SurfacePoint sp;       ///< ns normal-mapped when the material has a normal map
  Material m;
  float occlusion = 1.f; ///< the occlusion map's value (Whitted's ambient term)
};

/// `cone_width`: the ray cone's width at the hit (cone_width_at_hit; negative: textures at level 0).
CT_HDI ShadedHit shade_hit(const ShadingView& s, const Ray& r, const Hit& h, float cone_width) {
  ShadedHit out;
  out.sp = surface_point(s, r, h);
  const Material& base = s.materials[out.sp.material];
  if (!base.has_textures()) {
    out.m = base;
    return out;
  }
  const TexturedMaterial tm = textured_material(s.textures, base, hit_uv(s, h), hit_lod_base(s, r, h, out.sp, cone_width));
  out.m = tm.m;
  out.occlusion = tm.occlusion;
  if (base.normal_map.used()) out.sp.ns = apply_normal_map(s, h, out.sp.ns, tm.normal_ts);
  return out;
}

/// Whether a hit counts under its material's alpha mode: always for OPAQUE; MASK: alpha ≥ cutoff;
/// BLEND: stochastic coverage (Enderton et al., "Stochastic Transparency", I3D 2010) — the hit
/// counts when a hash of the ray and the primitive, uniform in [0, 1), is below alpha, so every
/// query of the same ray decides alike and a pixel's samples average to alpha-blending.
CT_HDI bool hit_is_opaque(const ShadingView& s, const Ray& r, const Hit& h) {
  const Material& m = s.materials[h.prim < s.num_tris ? s.tri_material[h.prim] : s.sphere_material[h.prim - s.num_tris]];
  if (m.alpha_mode == AlphaMode::Opaque) return true;
  const float a = material_alpha_at(s.textures, m, hit_uv(s, h));
  if (m.alpha_mode == AlphaMode::Mask) return a >= m.alpha_cutoff;
  uint32_t k = hash_combine(uint32_t(float_as_int(r.org.x)), uint32_t(float_as_int(r.org.y)));
  k = hash_combine(k, uint32_t(float_as_int(r.org.z)));
  k = hash_combine(k, uint32_t(float_as_int(r.dir.x)));
  k = hash_combine(k, uint32_t(float_as_int(r.dir.y)));
  k = hash_combine(k, uint32_t(float_as_int(r.dir.z)));
  k = hash_combine(k, h.prim);
  return fixed_to_unit(k) < a;
}

/// Alpha-tested hits skipped layer after layer this many times at most; the next hit then counts.
constexpr int kMaxAlphaLayers = 64;

/// One step of the alpha continuation: whether hit `h` of `r`, the ray's `layer`-th re-trace, is
/// skipped (its material's alpha rejects it and fewer than kMaxAlphaLayers were skipped); if so,
/// r.tmin moves to the next float after it, ready to trace again. The megakernel loops over it
/// (AlphaTestedTrace), the wavefront runs it as a stage over its queues (render/wavefront.h).
CT_HDI bool alpha_skip(const ShadingView& s, Ray& r, const Hit& h, int layer) {
  if (layer >= kMaxAlphaLayers || !h.valid() || hit_is_opaque(s, r, h)) return false;
  r.tmin = nextafterf(fmaxf(h.t, r.tmin), INFINITY);
  return true;
}

/// The renderer's tracer with alpha testing as a hit continuation: a closest hit that its
/// material's alpha rejects (hit_is_opaque) is skipped by tracing the same ray again from the next
/// float after its distance (the re-based traversal never finds a hit at t again from there, and
/// loses none beyond it: accel/rebase.h), for every query — camera, bounce and shadow rays. An
/// occlusion query first asks the tracer for any hit; only when there is one does it walk the
/// closest hits from the start. Re-traced rays are added to *rays. Scenes without such materials go straight
/// to the tracer.
template <class Trace>
struct AlphaTestedTrace {
  const ShadingView& s;
  const Trace& tr;
  uint32_t* rays;

  CT_HD Hit closest(Ray r) const {
    Hit h = tr.closest(r);
    if (!s.alpha_tested) return h;
    for (int layer = 0; alpha_skip(s, r, h, layer); ++layer) {
      h = tr.closest(r);
      ++*rays;
    }
    return h;
  }
  CT_HD bool occluded(const Ray& r) const {
    if (!tr.occluded(r)) return false;
    if (!s.alpha_tested) return true;
    ++*rays;
    return closest(r).valid();
  }
};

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
CT_HD Vec3f whitted_radiance(const ShadingView& s, const Trace& trace, const Ray& primary, int max_depth,
                             uint32_t* rays_cast) {
  struct Task {
    Ray ray;
    Vec3f weight;
    int depth;
    float cone;  ///< the ray cone's width at the ray's origin
  };
  constexpr float kMinWeight = 1e-3f;
  Task stack[kMaxRenderDepth + 2];
  int sp = 0;
  stack[sp++] = Task{primary, Vec3f(1.f), 0, 0.f};
  Vec3f radiance;
  uint32_t count = 0;
  const AlphaTestedTrace<Trace> tr{s, trace, &count};
  if (max_depth > kMaxRenderDepth) max_depth = kMaxRenderDepth;

  while (sp > 0) {
    const Task task = stack[--sp];
    const Hit hit = tr.closest(task.ray);
    ++count;
    if (!hit.valid()) {
      radiance += task.weight * s.background;
      continue;
    }
    const float cone = cone_width_at_hit(s, task.ray, hit, task.cone);
    const ShadedHit sh = shade_hit(s, task.ray, hit, cone);
    const SurfacePoint& sp_ = sh.sp;
    const Material& m = sh.m;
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
      radiance += task.weight * m.diffuse * s.ambient * sh.occlusion;
    }
    if (task.depth >= max_depth) continue;

    // recursive rays
    auto push = [&](Vec3f org, Vec3f dir, Vec3f w) {
      if (max_component(w) > kMinWeight && sp < kMaxRenderDepth + 2)
        stack[sp++] = Task{Ray{org, 0.f, dir, INFINITY}, w, task.depth + 1, cone};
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
