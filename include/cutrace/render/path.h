#pragma once
/// \file path.h
/// Unidirectional path tracing (Kajiya, "The Rendering Equation", SIGGRAPH 1986), host and device,
/// templated on the tracer like whitted_radiance(). At every non-delta vertex the direct light is
/// estimated twice — a light sample (next-event estimation) and the BSDF sample that continues the
/// path — and the two are combined with the power heuristic (β = 2) of multiple importance
/// sampling (Veach & Guibas, "Optimally Combining Sampling Techniques for Monte Carlo Rendering",
/// SIGGRAPH 1995). Paths end at max_depth bounces, or by Russian roulette (Arvo & Kirk 1990) from
/// the third bounce on, with survival probability min(1, max component of the throughput).
/// Emitters: triangles with emission (one-sided, the winding's side; sampled by NEE; an emissive
/// map scales the radiance at the sampled point), spheres with emission (two-sided; reached by
/// BSDF sampling only), and the environment. Hits go through AlphaTestedTrace (alpha MASK/BLEND).

#include <cstdint>

#include "cutrace/render/bsdf.h"
#include "cutrace/render/lights.h"
#include "cutrace/render/sampler.h"
#include "cutrace/render/whitted.h"
#include "cutrace/scene/camera.h"

namespace cutrace {

/// Deepest path the path tracer follows (bounces).
constexpr int kMaxPathDepth = 1024;

/// A light sample on an emissive triangle whose material has an emissive map: its radiance at the
/// sampled point (the light's radiance is the material's emission factor). False when it is black.
CT_HDI bool textured_emission(const ShadingView& s, LightSample* ls) {
  if (ls->prim == kInvalidId) return true;
  const Material& m = s.materials[s.tri_material[ls->prim]];
  if (!m.emissive_map.used()) return true;
  const Hit h{0.f, ls->prim, ls->b1, ls->b2};
  ls->li = ls->li * rgb(sample_slot(s.textures, m.emissive_map, hit_uv(s, h), true));
  return max_component(ls->li) > 0.f;
}

/// Power heuristic weight of the technique with density pa against one with density pb.
CT_HDI float power_heuristic(float pa, float pb) {
  const float a = pa * pa, b = pb * pb;
  return a + b > 0.f ? a / (a + b) : 0.f;
}

/// First-hit values for denoisers (AOVs).
struct PathAov {
  Vec3f albedo;  ///< diffuse + specular reflectance of the first surface (its emission if it only emits)
  Vec3f normal;  ///< shading normal of the first surface, world space, facing the camera
  float depth = INFINITY;  ///< distance along the primary ray
};

/// Everything a path keeps from one bounce to the next: the megakernel holds it in registers, the
/// wavefront stages in memory between kernels (render/wavefront.h).
struct PathState {
  Vec3f radiance;           ///< gathered so far
  Vec3f beta = Vec3f(1.f);  ///< throughput
  float prev_pdf = 0.f;     ///< density of the BSDF sample that produced the path's current ray
  uint32_t depth = 0;       ///< bounces so far
  uint32_t rays = 0;        ///< rays traced for it: extension, shadow and alpha re-traces
  bool prev_delta = true;   ///< the camera ray counts as a delta "sample": emitters seen get weight 1
  float cone = 0.f;         ///< ray cone width at the current ray's origin (cone_width_at_hit; −1: none)
};

/// What shading one hit asks the tracer for next: a shadow ray whose contribution `shadow_li`
/// counts when nothing occludes it (next-event estimation), and the extension ray.
struct PathBounce {
  Ray shadow;
  Vec3f shadow_li;
  Ray next;
  bool has_shadow = false;
  bool extend = false;
};

/// The path's ray `ray` left the scene: the environment's radiance, MIS-weighted against the light
/// sample that could have chosen the same direction.
CT_HDI void path_miss(const LightView& L, PathState& st, const Ray& ray) {
  const Vec3f d = normalize(ray.dir);
  const Vec3f le = env_lookup(L, d);
  const float w = st.prev_delta || L.env_select <= 0.f ? 1.f : power_heuristic(st.prev_pdf, L.env_select * env_pdf(L, d));
  st.radiance += st.beta * le * w;
}

/// One bounce at hit `hit` of the path's ray `ray`: emission reached (MIS-weighted against NEE), the
/// first hit's AOVs, then — below max_depth — a light sample (the shadow ray, not traced here), the
/// BSDF sample that continues the path and Russian roulette. The sampler draws the same dimensions
/// in the same order whatever the caller does with the rays, so the megakernel and the wavefront
/// stages give the same numbers.
CT_HD inline PathBounce path_shade(const ShadingView& s, const LightView& L, PathState& st, const Ray& ray, const Hit& hit,
                                   PixelSampler& smp, int max_depth, PathAov* aov) {
  PathBounce out;
  const Vec3f d = normalize(ray.dir);
  const float cone = cone_width_at_hit(s, ray, hit, st.cone);
  const ShadedHit sh = shade_hit(s, ray, hit, cone);
  const SurfacePoint& sp = sh.sp;
  const Material& m = sh.m;
  const bool front = dot(sp.n, d) < 0.f;

  // emission reached by this path
  if (max_component(m.emission) > 0.f) {
    if (hit.prim >= s.num_tris) {
      st.radiance += st.beta * m.emission;
    } else if (front) {
      float w = 1.f;
      if (!st.prev_delta && L.tri_area_pdf) {
        const float cos_l = -dot(sp.n, d);
        const float light_pdf = L.tri_area_pdf[hit.prim] * hit.t * hit.t * dot(ray.dir, ray.dir) / cos_l;
        w = power_heuristic(st.prev_pdf, light_pdf);
      }
      st.radiance += st.beta * m.emission * w;
    }
  }

  const Bsdf bsdf = make_bsdf(m, s.ggx_albedo);
  // orientation: opaque surfaces shade on the viewer's side; dielectrics keep outside = normal
  const Vec3f n_face = front ? sp.n : -sp.n;
  Vec3f ns = bsdf.kind == BsdfKind::Dielectric ? sp.ns : (front ? sp.ns : -sp.ns);
  if (bsdf.kind != BsdfKind::Dielectric && !(dot(ns, d) < 0.f)) ns = n_face;
  if (aov && st.depth == 0) {
    aov->albedo = bsdf.kind == BsdfKind::Dielectric ? bsdf.tint : m.diffuse + bsdf.f0;
    if (max_component(aov->albedo) <= 0.f) aov->albedo = m.emission;
    aov->normal = dot(ns, d) < 0.f ? ns : -ns;
    aov->depth = hit.t * length(ray.dir);
  }
  if (int(st.depth) >= max_depth) return out;
  const Frame frame(ns);
  const Vec3f wo = frame.to_local(-d);

  // next-event estimation
  const float u_light = smp.next_1d();
  const Vec2f u_light2 = smp.next_2d();
  if (!bsdf.is_delta()) {
    LightSample ls;
    if (sample_light(L, sp.p, u_light, u_light2, &ls) && textured_emission(s, &ls)) {
      const Vec3f wi = frame.to_local(ls.wi);
      float bsdf_pdf;
      const Vec3f f = bsdf.eval(wo, wi, &bsdf_pdf);
      // the geometric normal decides the side: reflection stays above it, transmission below
      const bool geo_ok = (dot(ls.wi, n_face) > 0.f) == (wi.z * wo.z > 0.f);
      if (max_component(f) > 0.f && geo_ok) {
        const Vec3f side = dot(ls.wi, n_face) > 0.f ? n_face : -n_face;
        const Vec3f o = spawn_origin(s, sp.p, side);
        const float tmax = isinf(ls.dist) ? INFINITY : length(sp.p + ls.wi * ls.dist - o) * (1.f - 1e-4f);
        const float w = ls.delta ? 1.f : power_heuristic(ls.pdf, bsdf_pdf);
        out.shadow = Ray{o, 0.f, ls.wi, tmax};
        out.shadow_li = st.beta * f * ls.li * (w / ls.pdf);
        out.has_shadow = true;
      }
    }
  }

  // continue the path by sampling the BSDF
  const float u_lobe = smp.next_1d();
  const Vec2f u_dir = smp.next_2d();
  const float u_rr = smp.next_1d();
  BsdfSample bs;
  if (!bsdf.sample(wo, u_lobe, u_dir, &bs)) return out;
  const Vec3f wi = frame.to_world(bs.wi);
  const bool reflect_side = bs.wi.z * wo.z > 0.f;
  if ((dot(wi, n_face) > 0.f) != reflect_side) return out;  // the shading normal sent it through the surface
  st.beta *= bs.weight;
  if (!is_finite(st.beta) || max_component(st.beta) <= 0.f) return out;
  st.prev_pdf = bs.pdf;
  st.prev_delta = bs.delta;
  st.cone = bs.delta ? cone : -1.f;  // specular chains keep their cone; other bounces read level 0
  if (st.depth >= 2) {
    const float q = fminf(1.f, max_component(st.beta));
    if (u_rr >= q) return out;
    st.beta = st.beta / q;
  }
  out.next = Ray{spawn_origin(s, sp.p, reflect_side ? n_face : -n_face), 0.f, wi, INFINITY};
  out.extend = true;
  ++st.depth;
  return out;
}

/// Radiance arriving along `ray`, the megakernel way: the bounces of path_shade one after the other,
/// each ray traced as soon as it exists. `rays_cast` (may be null) counts every ray traced
/// (extension and shadow rays); `aov` (may be null) receives the first hit's albedo, normal and depth.
template <class Trace>
CT_HD Vec3f path_radiance(const ShadingView& s, const LightView& L, const Trace& trace, Ray ray, PixelSampler& smp,
                          int max_depth, uint32_t* rays_cast, PathAov* aov) {
  PathState st;
  const AlphaTestedTrace<Trace> tr{s, trace, &st.rays};
  for (;;) {
    const Hit hit = tr.closest(ray);
    ++st.rays;
    if (!hit.valid()) {
      path_miss(L, st, ray);
      break;
    }
    const PathBounce b = path_shade(s, L, st, ray, hit, smp, max_depth, aov);
    if (b.has_shadow) {
      ++st.rays;
      if (!tr.occluded(b.shadow)) st.radiance += b.shadow_li;
    }
    if (!b.extend) break;
    ray = b.next;
  }
  if (rays_cast) *rays_cast += st.rays;
  return st.radiance;
}

/// Which integrator a render runs.
enum class Integrator : uint32_t { Whitted = 0, Path = 1 };

/// Everything one pixel sample needs besides the tracer (POD, passed to kernels by value).
struct PixelParams {
  ShadingView shade;
  LightView lights;
  CameraFrame frame;
  Integrator integrator = Integrator::Whitted;
  int max_depth = 5;
  uint32_t seed = 0;
  /// Whitted at one sample per pixel: the ray through the pixel centre (the classic image).
  bool pixel_centre = false;
};

/// The camera ray of pixel (x, y) for the sample `smp` stands for (PixelSampler(seed, pixel,
/// sample index), its first two dimension pairs): a tent-filtered position in the pixel and a point
/// on the lens.
CT_HDI Ray camera_sample(const PixelParams& P, uint32_t x, uint32_t y, PixelSampler& smp) {
  const Vec2f up = smp.next_2d();
  const Vec2f ul = smp.next_2d();
  double px = x + 0.5, py = y + 0.5;
  if (!P.pixel_centre) {
    px += sample_tent(up.x);
    py += sample_tent(up.y);
  }
  const Vec2f lens = sample_concentric_disk(ul);
  return thin_lens_ray(P.frame, px, py, lens.x, lens.y);
}

/// Radiance of sample `sample_index` of pixel (x, y): the camera ray, then the integrator. The same
/// on every backend for the same arguments.
template <class Trace>
CT_HD Vec3f pixel_sample(const PixelParams& P, const Trace& tr, uint32_t x, uint32_t y, uint32_t sample_index,
                         uint32_t* rays_cast, PathAov* aov) {
  PixelSampler smp(P.seed, y * P.frame.width + x, sample_index);
  const Ray ray = camera_sample(P, x, y, smp);
  if (P.integrator == Integrator::Path) return path_radiance(P.shade, P.lights, tr, ray, smp, P.max_depth, rays_cast, aov);
  return whitted_radiance(P.shade, tr, ray, P.max_depth, rays_cast);
}

/// Per-pixel sums of a progressive render (POD; host or device memory). Each pixel's samples are
/// added in sample order, so the sums do not depend on how the work was scheduled.
struct FilmView {
  Vec3f* sum = nullptr;
  Vec3f* albedo = nullptr;          ///< AOV sums, or null (then normal, depth, depth_hits are null too)
  Vec3f* normal = nullptr;
  float* depth = nullptr;
  uint32_t* depth_hits = nullptr;   ///< samples whose primary ray hit (the depth AOV's divisor)
  unsigned long long* rays = nullptr;  ///< rays traced per pixel
};

/// Adds one sample of pixel `idx` to the film (every pipeline's last step).
CT_HDI void film_add(const FilmView& f, size_t idx, Vec3f radiance, const PathAov& a, uint32_t rays) {
  f.sum[idx] += radiance;
  f.rays[idx] += rays;
  if (!f.albedo) return;
  f.albedo[idx] += a.albedo;
  f.normal[idx] += a.normal;
  if (isfinite(a.depth)) {
    f.depth[idx] += a.depth;
    ++f.depth_hits[idx];
  }
}

}  // namespace cutrace
