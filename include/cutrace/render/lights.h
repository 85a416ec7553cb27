#pragma once
/// \file lights.h
/// Lights of the path tracer (host and device, POD views): emissive triangles (area lights,
/// emitting on the side their winding faces), point, spot and directional lights, chosen in proportion to
/// their power with an alias table (Walker 1977; Vose 1991), and an environment — a constant
/// radiance or an equirectangular map importance-sampled by luminance × sin θ through marginal and
/// conditional CDFs (Pharr, Jakob, Humphreys, "Physically Based Rendering", 4th ed., 2023, ch. 12).

#include <cstdint>

#include "cutrace/core/ray.h"
#include "cutrace/core/vec.h"
#include "cutrace/render/bsdf.h"
#include "cutrace/render/sampler.h"

namespace cutrace {

CT_HDI uint32_t umin(uint32_t a, uint32_t b) { return a < b ? a : b; }

enum class LightKind : uint32_t { Triangle = 0, Point = 1, Spot = 2, Directional = 3 };

/// One light the direct-light estimator can choose.
struct RenderLight {
  LightKind kind = LightKind::Point;
  uint32_t prim = 0;   ///< triangle: its primitive id
  Vec3f p;             ///< triangle: v0; point/spot: position
  Vec3f e1, e2;        ///< triangle: edges v1 − v0, v2 − v0
  Vec3f n;             ///< triangle: unit normal (emitting side); spot, directional: unit direction of travel
  Vec3f radiance;      ///< triangle: emitted radiance; point/spot: radiant intensity; directional: irradiance
  float area = 0.f;    ///< triangle area
  float cos_outer = -1.f, cos_inner = -1.f;  ///< spot cone: no light beyond outer, full inside inner
};

/// Walker alias table entry: keep `i` with probability prob, else take `alias`; pmf is i's own
/// probability (for MIS).
struct AliasEntry {
  float prob = 1.f;
  uint32_t alias = 0;
  float pmf = 0.f;
};

/// Equirectangular environment map (mapping: env_direction()); radiance is the texel times
/// LightView::env_intensity.
struct EnvMapView {
  const Vec3f* texels = nullptr;     ///< width × height, row-major
  const float* marginal = nullptr;   ///< height + 1 CDF values over rows
  const float* conditional = nullptr;///< height × (width + 1) CDF values within each row
  const float* row_integral = nullptr;  ///< height: unnormalised weight of each row
  uint32_t width = 0, height = 0;
  float total = 0.f;                 ///< sum of every texel's weight (normalisation)
};

struct LightView {
  const RenderLight* lights = nullptr;
  const AliasEntry* alias = nullptr;
  uint32_t num_lights = 0;
  /// Per triangle: probability density (area measure) that light sampling picks a point on it,
  /// or null when no triangle emits.
  const float* tri_area_pdf = nullptr;
  Vec3f env_radiance;   ///< constant environment (used when there is no map)
  float env_intensity = 1.f;
  EnvMapView env;       ///< map, when env.texels is set
  float env_select = 0.f;  ///< probability that direct-light sampling picks the map (0: never)
};

struct LightSample {
  Vec3f wi;            ///< unit direction towards the light
  float dist = 0.f;    ///< distance to the sampled point (INFINITY for the environment)
  Vec3f li;            ///< radiance (area, environment) or intensity / d² (point, spot)
  float pdf = 0.f;     ///< solid angle density including the light choice; delta lights: the choice probability
  bool delta = false;
  uint32_t prim = kInvalidId;  ///< triangle lights: the triangle sampled, at barycentrics (b1, b2)
  float b1 = 0.f, b2 = 0.f;
};

/// Equirectangular mapping: (u, v) ∈ [0,1)² → direction; v = 0 is +y, u = 0 is −z, u = 1/4 is +x.
CT_HDI Vec3f env_direction(float u, float v) {
  const float theta = v * kPi, phi = u * 2.f * kPi;
  const float st = sinf(theta);
  return Vec3f(st * sinf(phi), cosf(theta), -st * cosf(phi));
}
CT_HDI void env_uv(Vec3f d, float* u, float* v) {
  const float y = fminf(1.f, fmaxf(-1.f, d.y));
  *v = acosf(y) * kInvPi;
  float phi = atan2f(d.x, -d.z);
  if (phi < 0.f) phi += 2.f * kPi;
  *u = phi * (0.5f * kInvPi);
}

/// Environment radiance seen along direction d.
CT_HDI Vec3f env_lookup(const LightView& L, Vec3f d) {
  if (!L.env.texels) return L.env_radiance;
  float u, v;
  env_uv(d, &u, &v);
  const uint32_t x = umin(L.env.width - 1, uint32_t(u * L.env.width));
  const uint32_t y = umin(L.env.height - 1, uint32_t(v * L.env.height));
  return L.env.texels[size_t(y) * L.env.width + x] * L.env_intensity;
}

/// Index i with cdf[i] <= u < cdf[i + 1] in an (n + 1)-entry CDF (cdf[0] = 0, cdf[n] = 1).
CT_HDI uint32_t find_interval(const float* cdf, uint32_t n, float u) {
  uint32_t lo = 0, hi = n;
  while (hi - lo > 1) {
    const uint32_t mid = (lo + hi) / 2;
    if (cdf[mid] <= u) lo = mid; else hi = mid;
  }
  return lo;
}

/// Density (solid angle) of env_sample() producing direction d, given the map was chosen.
CT_HDI float env_pdf(const LightView& L, Vec3f d) {
  if (!L.env.texels || !(L.env.total > 0.f)) return 0.f;
  float u, v;
  env_uv(d, &u, &v);
  const uint32_t x = umin(L.env.width - 1, uint32_t(u * L.env.width));
  const uint32_t y = umin(L.env.height - 1, uint32_t(v * L.env.height));
  const float st = sinf((y + 0.5f) / L.env.height * kPi);
  const float w = luminance(L.env.texels[size_t(y) * L.env.width + x]) * st;
  const float p_uv = w / L.env.total * float(L.env.width) * float(L.env.height);
  const float s = sinf(v * kPi);
  return s > 0.f ? p_uv / (2.f * kPi * kPi * s) : 0.f;
}

CT_HDI bool env_sample(const LightView& L, Vec2f u, LightSample* out) {
  const EnvMapView& e = L.env;
  const uint32_t y = find_interval(e.marginal, e.height, u.x);
  const float* cdf = e.conditional + size_t(y) * (e.width + 1);
  const uint32_t x = find_interval(cdf, e.width, u.y);
  // uniform inside the texel
  const float dy = e.marginal[y + 1] - e.marginal[y], dx = cdf[x + 1] - cdf[x];
  const float fy = dy > 0.f ? (u.x - e.marginal[y]) / dy : 0.5f, fx = dx > 0.f ? (u.y - cdf[x]) / dx : 0.5f;
  const float uu = (x + fminf(fx, 0.99999994f)) / e.width, vv = (y + fminf(fy, 0.99999994f)) / e.height;
  out->wi = env_direction(uu, vv);
  out->dist = INFINITY;
  out->li = e.texels[size_t(y) * e.width + x] * L.env_intensity;
  out->pdf = env_pdf(L, out->wi) * L.env_select;
  out->delta = false;
  return out->pdf > 0.f;
}

/// Samples a light for shading point p: env_select of the time the environment map, otherwise
/// one light from the alias table and a point on it. Returns false when nothing was sampled.
CT_HDI bool sample_light(const LightView& L, Vec3f p, float u_sel, Vec2f u, LightSample* out) {
  if (L.env_select > 0.f) {
    if (u_sel < L.env_select || L.num_lights == 0) return env_sample(L, u, out);
    u_sel = (u_sel - L.env_select) / (1.f - L.env_select);
  }
  if (L.num_lights == 0) return false;
  const float scaled = u_sel * L.num_lights;
  uint32_t i = umin(L.num_lights - 1, uint32_t(scaled));
  const float frac = scaled - float(i);
  if (frac >= L.alias[i].prob) i = L.alias[i].alias;
  const float pmf = L.alias[i].pmf * (1.f - L.env_select);
  const RenderLight& l = L.lights[i];
  if (l.kind == LightKind::Triangle) {
    const float su = sqrtf(u.x);
    const float b1 = 1.f - su, b2 = u.y * su;  // uniform on the triangle
    const Vec3f x = l.p + l.e1 * b1 + l.e2 * b2;
    const Vec3f to = x - p;
    const float d2 = dot(to, to);
    if (!(d2 > 0.f)) return false;
    const float d = sqrtf(d2);
    out->wi = to / d;
    const float cos_l = -dot(l.n, out->wi);
    if (!(cos_l > 0.f)) return false;  // the back of the emitter
    out->dist = d;
    out->li = l.radiance;
    out->pdf = pmf * d2 / (cos_l * l.area);
    out->delta = false;
    out->prim = l.prim;
    out->b1 = b1;
    out->b2 = b2;
    return true;
  }
  if (l.kind == LightKind::Directional) {
    out->wi = -l.n;
    out->dist = INFINITY;
    out->li = l.radiance;
    out->pdf = pmf;
    out->delta = true;
    return true;
  }
  const Vec3f to = l.p - p;
  const float d2 = dot(to, to);
  if (!(d2 > 0.f)) return false;
  const float d = sqrtf(d2);
  out->wi = to / d;
  out->dist = d;
  float falloff = 1.f;
  if (l.kind == LightKind::Spot) {
    const float c = -dot(out->wi, l.n);
    if (c <= l.cos_outer) return false;
    if (c < l.cos_inner) {
      const float t = (c - l.cos_outer) / (l.cos_inner - l.cos_outer);
      falloff = t * t * (3.f - 2.f * t);  // smoothstep between the cones
    }
  }
  out->li = l.radiance * (falloff / d2);
  out->pdf = pmf;
  out->delta = true;
  return true;
}

}  // namespace cutrace
