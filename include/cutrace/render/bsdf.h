#pragma once
/// \file bsdf.h
/// Scattering functions of the path tracer (host and device), evaluated in a local shading frame
/// (z = shading normal): Lambert; GGX microfacets (Trowbridge & Reitz 1975; Walter, Marschner, Li,
/// Torrance, "Microfacet Models for Refraction through Rough Surfaces", EGSR 2007) with the
/// height-correlated Smith masking-shadowing term (Heitz, "Understanding the Masking-Shadowing
/// Function in Microfacet-Based BRDFs", JCGT 3(2), 2014) and sampling of the visible normals
/// (Heitz, "Sampling the GGX Distribution of Visible Normals", JCGT 7(4), 2018).
///
/// A Bsdf is one of three kinds, built from a Material by make_bsdf():
/// - Layered: Lambert diffuse weighted by (1 − max F0) plus a GGX reflection lobe with Schlick's
///   Fresnel of normal-incidence reflectance F0 (MTL Ks, glTF's dielectric 0.04 or metal base colour).
/// - Conductor: a GGX (or, below kSmoothAlpha, perfect) mirror of reflectance F0, constant or with
///   Schlick's Fresnel, plus an optional Lambert lobe (a diffuse base under a mirror coat).
/// - Dielectric: GGX (or smooth) reflection and refraction with the exact unpolarised Fresnel term;
///   transmitted radiance is scaled by 1/η² (non-symmetric scattering, Veach 1997 ch. 5).
/// f values returned include the cosine factor |cos θ_i| (what the estimators multiply by).
///
/// Multiple scattering: a rough conductor's lobe is scaled by 1 + F0 (1 − E(μo)) / E(μo)
/// (Turquin, "Practical multiple scattering compensation for microfacet models", Industrial Light &
/// Magic technical report, 2019; after Kulla & Conty, "Revisiting Physically Based Shading at
/// Imageworks", SIGGRAPH 2017 course), E(μ, α) the directional albedo of the single-scattering GGX
/// lobe with F = 1, tabulated once per process (ggx_albedo_table()) and looked up bilinearly.

#include <cstdint>
#include <vector>

#include "cutrace/core/vec.h"
#include "cutrace/render/sampler.h"
#include "cutrace/scene/material.h"

namespace cutrace {

constexpr float kPi = 3.14159265358979323846f;
constexpr float kInvPi = 0.31830988618379067f;
/// GGX α below which a lobe is treated as perfectly smooth (a delta distribution).
constexpr float kSmoothAlpha = 1e-3f;

/// Orthonormal frame around a unit normal (Duff et al., "Building an Orthonormal Basis,
/// Revisited", JCGT 6(1), 2017).
struct Frame {
  Vec3f s, t, n;
  CT_HDI Frame() {}
  CT_HDI explicit Frame(Vec3f nn) : n(nn) {
    const float sign = copysignf(1.f, n.z);
    const float a = -1.f / (sign + n.z), b = n.x * n.y * a;
    s = Vec3f(1.f + sign * n.x * n.x * a, sign * b, -sign * n.x);
    t = Vec3f(b, sign + n.y * n.y * a, -n.y);
  }
  CT_HDI Vec3f to_local(Vec3f v) const { return Vec3f(dot(v, s), dot(v, t), dot(v, n)); }
  CT_HDI Vec3f to_world(Vec3f v) const { return s * v.x + t * v.y + n * v.z; }
};

CT_HDI float luminance(Vec3f c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }

/// Cosine-weighted direction on the upper hemisphere (Malley's method); pdf cos θ / π.
CT_HDI Vec3f sample_cosine_hemisphere(Vec2f u) {
  const Vec2f d = sample_concentric_disk(u);
  return Vec3f(d.x, d.y, sqrtf(fmaxf(0.f, 1.f - d.x * d.x - d.y * d.y)));
}

// ---- GGX

/// GGX normal distribution D(m), m a unit microfacet normal in the local frame.
CT_HDI float ggx_d(Vec3f m, float alpha) {
  if (m.z <= 0.f) return 0.f;
  const float a2 = alpha * alpha, c2 = m.z * m.z;
  const float k = c2 * (a2 - 1.f) + 1.f;
  return a2 / (kPi * k * k);
}
/// Smith's Λ(w) for GGX (isotropic).
CT_HDI float ggx_lambda(Vec3f w, float alpha) {
  const float c2 = w.z * w.z;
  if (c2 >= 1.f) return 0.f;
  if (c2 <= 0.f) return 1e30f;
  const float t2 = (1.f - c2) / c2;
  return 0.5f * (sqrtf(1.f + alpha * alpha * t2) - 1.f);
}
CT_HDI float ggx_g1(Vec3f w, float alpha) { return 1.f / (1.f + ggx_lambda(w, alpha)); }
/// Height-correlated masking-shadowing G2(wo, wi).
CT_HDI float ggx_g2(Vec3f wo, Vec3f wi, float alpha) { return 1.f / (1.f + ggx_lambda(wo, alpha) + ggx_lambda(wi, alpha)); }
/// Density of visible normals D_wo(m) = G1(wo) max(0, wo·m) D(m) / |wo.z| (for wo on either side;
/// m in the upper hemisphere, wo taken on m's side).
CT_HDI float ggx_visible_pdf(Vec3f wo, Vec3f m, float alpha) {
  const float c = fabsf(wo.z);
  if (c == 0.f) return 0.f;
  return ggx_g1(wo, alpha) * fabsf(dot(wo, m)) * ggx_d(m, alpha) / c;
}
/// Samples a visible normal for wo (wo.z > 0) (Heitz 2018: stretch, sample the projected
/// hemisphere, unstretch).
CT_HDI Vec3f ggx_sample_visible(Vec3f wo, float alpha, Vec2f u) {
  const Vec3f vh = normalize(Vec3f(alpha * wo.x, alpha * wo.y, wo.z));
  const float lensq = vh.x * vh.x + vh.y * vh.y;
  const Vec3f t1 = lensq > 0.f ? Vec3f(-vh.y, vh.x, 0.f) * (1.f / sqrtf(lensq)) : Vec3f(1.f, 0.f, 0.f);
  const Vec3f t2 = cross(vh, t1);
  const float r = sqrtf(u.x), phi = 2.f * kPi * u.y;
  const float p1 = r * cosf(phi);
  float p2 = r * sinf(phi);
  const float s = 0.5f * (1.f + vh.z);
  p2 = (1.f - s) * sqrtf(fmaxf(0.f, 1.f - p1 * p1)) + s * p2;
  const Vec3f nh = t1 * p1 + t2 * p2 + vh * sqrtf(fmaxf(0.f, 1.f - p1 * p1 - p2 * p2));
  return normalize(Vec3f(alpha * nh.x, alpha * nh.y, fmaxf(1e-6f, nh.z)));
}

// ---- Fresnel

/// Unpolarised Fresnel reflectance of a dielectric interface of relative index eta (inside over
/// outside); cos_i < 0: the light arrives from inside.
CT_HDI float fresnel_dielectric_eta(float cos_i, float eta) {
  cos_i = fminf(1.f, fmaxf(-1.f, cos_i));
  if (cos_i < 0.f) {
    eta = 1.f / eta;
    cos_i = -cos_i;
  }
  const float sin2_t = (1.f - cos_i * cos_i) / (eta * eta);
  if (sin2_t >= 1.f) return 1.f;
  const float cos_t = sqrtf(fmaxf(0.f, 1.f - sin2_t));
  const float r_par = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
  const float r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
  return 0.5f * (r_par * r_par + r_perp * r_perp);
}
CT_HDI Vec3f schlick(Vec3f f0, float cos_i) {
  const float m = fminf(1.f, fmaxf(0.f, 1.f - cos_i)), m5 = m * m * m * m * m;
  return f0 + (Vec3f(1.f) - f0) * m5;
}
/// Refraction of w about n (w and n unit; n on either side); eta is inside over outside, with
/// "outside" the side n points to. Returns false on total internal reflection; *etap gets the
/// ratio (transmitted side over incident side).
CT_HDI bool refract_dir(Vec3f w, Vec3f n, float eta, Vec3f* wt, float* etap) {
  float cos_i = dot(n, w);
  if (cos_i < 0.f) {
    eta = 1.f / eta;
    cos_i = -cos_i;
    n = -n;
  }
  const float sin2_t = fmaxf(0.f, 1.f - cos_i * cos_i) / (eta * eta);
  if (sin2_t >= 1.f) return false;
  const float cos_t = sqrtf(1.f - sin2_t);
  *wt = -w / eta + n * (cos_i / eta - cos_t);
  *etap = eta;
  return true;
}

// ---- directional albedo of the GGX reflection lobe (for multiple-scattering compensation)

/// Nodes of the albedo table per axis: μ_i = i / (kGgxAlbedoRes − 1), α_j = j / (kGgxAlbedoRes − 1).
constexpr int kGgxAlbedoRes = 32;
/// Floats in the table: E(μ_i, α_j) at index j · kGgxAlbedoRes + i.
constexpr int kGgxAlbedoSize = kGgxAlbedoRes * kGgxAlbedoRes;

/// E(μ, α) = ∫ D G2 / (4 μ) dωi of the GGX reflection lobe with F = 1 (μ = cos θo), by the midpoint
/// rule on an n × n grid over the visible-normal sampler's unit square: each point's weight
/// f cos / pdf is G2(wo, wi) / G1(wo), zero where the mirrored direction falls below the horizon.
/// The radial coordinate is substituted u = 1 − (1 − t)⁴ to crowd the grid towards u = 1, where
/// the heavy tail of D (the normals tilted beyond 45°, a fraction of order α² of the square) lies.
inline float ggx_albedo_quadrature(float mu, float alpha, int n) {
  if (alpha < kSmoothAlpha) return 1.f;  // a perfect mirror
  mu = fmaxf(mu, 1e-4f);                 // the grazing limit
  const Vec3f wo(sqrtf(fmaxf(0.f, 1.f - mu * mu)), 0.f, mu);
  const float g1 = ggx_g1(wo, alpha);
  double sum = 0.0;
  for (int a = 0; a < n; ++a) {
    const double s = 1.0 - (a + 0.5) / n, s3 = s * s * s;  // 1 − t
    double row = 0.0;
    for (int b = 0; b < n; ++b) {
      const Vec3f m = ggx_sample_visible(wo, alpha, Vec2f{float(1.0 - s3 * s), (b + 0.5f) / n});
      const Vec3f wi = reflect(-wo, m);
      if (wi.z > 0.f) row += ggx_g2(wo, wi, alpha) / g1;
    }
    sum += row * 4.0 * s3;  // du/dt
  }
  return float(sum / (double(n) * n));
}

/// The albedo table (see kGgxAlbedoSize), computed on first use (64 × 64 points per node) and kept
/// for the process; the renderer copies it into its shading data (host and device).
inline const std::vector<float>& ggx_albedo_table() {
  static const std::vector<float> table = [] {
    std::vector<float> t(kGgxAlbedoSize);
    for (int j = 0; j < kGgxAlbedoRes; ++j)
      for (int i = 0; i < kGgxAlbedoRes; ++i)
        t[j * kGgxAlbedoRes + i] = ggx_albedo_quadrature(float(i) / (kGgxAlbedoRes - 1), float(j) / (kGgxAlbedoRes - 1), 64);
    return t;
  }();
  return table;
}

/// E(μ, α) from the table, bilinear between nodes (α above 1 reads α = 1).
CT_HDI float ggx_albedo(const float* table, float mu, float alpha) {
  constexpr float r = float(kGgxAlbedoRes - 1);
  const float x = fminf(fmaxf(mu * r, 0.f), r), y = fminf(fmaxf(alpha * r, 0.f), r);
  const int x0 = int(x) < kGgxAlbedoRes - 1 ? int(x) : kGgxAlbedoRes - 2;
  const int y0 = int(y) < kGgxAlbedoRes - 1 ? int(y) : kGgxAlbedoRes - 2;
  const float fx = x - float(x0), fy = y - float(y0);
  const float* row = table + y0 * kGgxAlbedoRes + x0;
  const float e0 = row[0] + (row[1] - row[0]) * fx;
  const float e1 = row[kGgxAlbedoRes] + (row[kGgxAlbedoRes + 1] - row[kGgxAlbedoRes]) * fx;
  return e0 + (e1 - e0) * fy;
}

// ---- the BSDF

enum class BsdfKind : uint32_t { Layered = 0, Conductor = 1, Dielectric = 2 };

struct BsdfSample {
  Vec3f wi;         ///< local frame
  Vec3f weight;     ///< f |cos θ_i| / pdf
  float pdf = 0.f;  ///< solid-angle density (meaningless when delta)
  bool delta = false;
};

struct Bsdf {
  BsdfKind kind = BsdfKind::Layered;
  Vec3f diffuse;        ///< Lambert albedo (already weighted)
  Vec3f f0;             ///< normal-incidence reflectance of the specular / mirror lobe
  Vec3f tint{1.f, 1.f, 1.f};  ///< dielectric: transmission filter
  float alpha = 0.f;    ///< GGX α
  float eta = 1.5f;     ///< dielectric: inside over outside
  bool schlick_f = true;///< conductor: Fresnel by Schlick (else constant f0)
  float p_spec = 0.f;   ///< probability of sampling the specular lobe (layered, conductor)
  /// Conductor: the albedo table (ggx_albedo_table()) that compensates the rough lobe's
  /// multiple scattering; null: single scattering only.
  const float* albedo_table = nullptr;

  CT_HDI bool specular_is_delta() const { return alpha < kSmoothAlpha; }
  /// True if no lobe can be evaluated for arbitrary directions (NEE useless).
  CT_HDI bool is_delta() const {
    return (kind == BsdfKind::Dielectric || p_spec >= 1.f) && specular_is_delta();
  }

  CT_HDI Vec3f spec_fresnel(float cos_h) const {
    if (kind == BsdfKind::Conductor && !schlick_f) return f0;
    return schlick(f0, cos_h);
  }

  /// Turquin's multiple-scattering factor 1 + F0 (1 − E(μo)) / E(μo) of the rough conductor lobe
  /// (1 for other kinds, smooth lobes or without a table). It depends on wo only, so sampling by
  /// visible normals keeps its density and the sample weight takes the factor.
  CT_HDI Vec3f multiscatter_scale(float cos_o) const {
    if (kind != BsdfKind::Conductor || !albedo_table || specular_is_delta()) return Vec3f(1.f);
    const float e = fmaxf(1e-4f, ggx_albedo(albedo_table, cos_o, alpha));
    return Vec3f(1.f) + f0 * ((1.f - e) / e);
  }

  /// f(wo, wi) |cos θ_i| of the non-delta lobes, and their sampling density.
  CT_HDI Vec3f eval(Vec3f wo, Vec3f wi, float* pdf) const {
    *pdf = 0.f;
    if (kind == BsdfKind::Dielectric) return eval_dielectric(wo, wi, pdf);
    if (wo.z <= 0.f || wi.z <= 0.f) return Vec3f(0.f);
    Vec3f f = diffuse * (kInvPi * wi.z);
    float p = (1.f - p_spec) * wi.z * kInvPi;
    if (!specular_is_delta() && p_spec > 0.f) {
      const Vec3f m = normalize(wo + wi);
      const float d = ggx_d(m, alpha);
      f += spec_fresnel(dot(wo, m)) * multiscatter_scale(wo.z) * (d * ggx_g2(wo, wi, alpha) / (4.f * wo.z));
      p += p_spec * ggx_visible_pdf(wo, m, alpha) / (4.f * dot(wo, m));
    }
    *pdf = p;
    return f;
  }

  CT_HDI bool sample(Vec3f wo, float u_lobe, Vec2f u, BsdfSample* out) const {
    if (kind == BsdfKind::Dielectric) return sample_dielectric(wo, u_lobe, u, out);
    if (wo.z <= 0.f) return false;
    if (u_lobe < p_spec) {
      if (specular_is_delta()) {
        out->wi = Vec3f(-wo.x, -wo.y, wo.z);
        out->weight = spec_fresnel(wo.z) / p_spec;
        out->pdf = p_spec;
        out->delta = true;
        return true;
      }
      const Vec3f m = ggx_sample_visible(wo, alpha, u);
      out->wi = reflect(-wo, m);
    } else {
      out->wi = sample_cosine_hemisphere(u);
    }
    out->delta = false;
    if (out->wi.z <= 0.f) return false;
    const Vec3f f = eval(wo, out->wi, &out->pdf);
    if (!(out->pdf > 0.f)) return false;
    out->weight = f / out->pdf;
    return true;
  }

 private:
  CT_HDI Vec3f eval_dielectric(Vec3f wo, Vec3f wi, float* pdf) const {
    if (specular_is_delta() || wo.z == 0.f || wi.z == 0.f) return Vec3f(0.f);
    const bool reflection = wo.z * wi.z > 0.f;
    const float etap = reflection ? 1.f : (wo.z > 0.f ? eta : 1.f / eta);
    Vec3f m = wi * etap + wo;
    if (dot(m, m) == 0.f) return Vec3f(0.f);
    m = normalize(m);
    if (m.z < 0.f) m = -m;
    if (dot(m, wi) * wi.z < 0.f || dot(m, wo) * wo.z < 0.f) return Vec3f(0.f);  // back-facing microfacet
    const float r = fresnel_dielectric_eta(dot(wo, m), eta), t = 1.f - r;
    const float d = ggx_d(m, alpha), g = ggx_g2(wo, wi, alpha);
    const float vis = ggx_visible_pdf(wo, m, alpha);
    if (reflection) {
      *pdf = vis / (4.f * fabsf(dot(wo, m))) * r;
      return Vec3f(d * g * r / (4.f * fabsf(wo.z)));
    }
    const float denom = dot(wi, m) + dot(wo, m) / etap;
    const float denom2 = denom * denom;
    if (denom2 == 0.f) return Vec3f(0.f);
    const float dm_dwi = fabsf(dot(wi, m)) / denom2;
    *pdf = vis * dm_dwi * t;
    const float ft = t * d * g * fabsf(dot(wi, m) * dot(wo, m)) / (fabsf(wo.z) * denom2) / (etap * etap);
    return tint * ft;
  }

  CT_HDI bool sample_dielectric(Vec3f wo, float u_lobe, Vec2f u, BsdfSample* out) const {
    if (wo.z == 0.f) return false;
    if (specular_is_delta()) {
      const float r = fresnel_dielectric_eta(wo.z, eta);
      out->delta = true;
      if (u_lobe < r) {
        out->wi = Vec3f(-wo.x, -wo.y, wo.z);
        out->weight = Vec3f(1.f);
        out->pdf = r;
        return true;
      }
      float etap;
      if (!refract_dir(wo, Vec3f(0.f, 0.f, 1.f), eta, &out->wi, &etap)) return false;
      out->weight = tint / (etap * etap);
      out->pdf = 1.f - r;
      return true;
    }
    const Vec3f wo_up = wo.z > 0.f ? wo : -wo;
    const Vec3f m = ggx_sample_visible(wo_up, alpha, u);
    const float r = fresnel_dielectric_eta(dot(wo, m), eta);
    if (u_lobe < r) {
      out->wi = reflect(-wo, m);
      if (out->wi.z * wo.z <= 0.f) return false;
    } else {
      float etap;
      if (!refract_dir(wo, m, eta, &out->wi, &etap)) return false;
      if (out->wi.z * wo.z >= 0.f) return false;
    }
    out->delta = false;
    const Vec3f f = eval_dielectric(wo, out->wi, &out->pdf);
    if (!(out->pdf > 0.f)) return false;
    out->weight = f / out->pdf;
    return true;
  }
};

/// GGX α of a material's specular / mirror / glass lobe (see Material::roughness).
CT_HDI float material_alpha(const Material& m, bool phong_lobe) {
  if (m.roughness >= 0.f) return m.roughness * m.roughness;
  return phong_lobe ? sqrtf(2.f / (fmaxf(m.shininess, 0.f) + 2.f)) : 0.f;
}

/// The path tracer's reading of a Material (see the file comment); `albedo_table` (may be null: no
/// compensation) is ggx_albedo_table(), for a rough conductor's multiple-scattering compensation.
CT_HDI Bsdf make_bsdf(const Material& m, const float* albedo_table = nullptr) {
  Bsdf b;
  if (m.is_glass()) {
    b.kind = BsdfKind::Dielectric;
    b.tint = m.transmission;
    b.eta = m.ior > 0.f ? m.ior : 1.5f;
    b.alpha = material_alpha(m, false);
    return b;
  }
  const bool conductor = m.is_mirror();
  b.kind = conductor ? BsdfKind::Conductor : BsdfKind::Layered;
  b.f0 = conductor ? m.mirror : m.specular;
  b.schlick_f = conductor ? m.fresnel_mirror != 0u : true;
  b.alpha = material_alpha(m, !conductor);
  if (conductor) b.albedo_table = albedo_table;
  if (!conductor && b.alpha < kSmoothAlpha) b.alpha = kSmoothAlpha;  // the layered lobe is always glossy
  b.diffuse = m.diffuse * (1.f - fminf(1.f, max_component(b.f0)));
  const float ws = max_component(b.f0) > 0.f ? luminance(b.f0) + 1e-3f : 0.f, wd = luminance(b.diffuse);
  b.p_spec = ws + wd > 0.f ? ws / (ws + wd) : 0.f;
  if (max_component(b.diffuse) <= 0.f && ws > 0.f) b.p_spec = 1.f;
  return b;
}

}  // namespace cutrace
