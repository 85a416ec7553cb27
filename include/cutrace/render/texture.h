#pragma once
/// \file texture.h
/// The texture sampler of both integrators (host and device, header-only): a POD view of the
/// scene's TextureStore (scene/texture.h), wrap modes (repeat, clamp to edge, mirrored repeat as
/// glTF samplers define them), bilinear or nearest filtering over 8-bit texels, trilinear
/// filtering between mip levels for a level of detail (from the ray cone of render/whitted.h), the
/// sRGB transfer function (IEC 61966-2-1) for colour textures, and the per-hit reading of a
/// material's maps. Filtering happens after decoding, in linear values.

#include <cstdint>

#include "cutrace/core/vec.h"
#include "cutrace/scene/material.h"
#include "cutrace/scene/texture.h"

namespace cutrace {

/// The textures of a render (pointers into host or device memory).
struct TextureView {
  const uint8_t* texels = nullptr;       ///< RGBA8, TextureStore::texels
  const TextureDesc* textures = nullptr;
  uint32_t count = 0;
};

/// sRGB-encoded value in [0, 1] → linear (the exact piecewise curve, not a gamma of 2.2).
CT_HDI float srgb_to_linear(float c) {
  return c <= 0.04045f ? c * (1.f / 12.92f) : powf((c + 0.055f) * (1.f / 1.055f), 2.4f);
}

/// Integer texel coordinate i (any integer) mapped into [0, n) by a wrap mode.
CT_HDI uint32_t wrap_texel(int64_t i, uint32_t n, TextureWrap mode) {
  const int64_t m = int64_t(n);
  if (mode == TextureWrap::ClampToEdge) return uint32_t(i < 0 ? 0 : (i >= m ? m - 1 : i));
  if (mode == TextureWrap::MirroredRepeat) {
    int64_t r = i % (2 * m);
    if (r < 0) r += 2 * m;
    return uint32_t(r < m ? r : 2 * m - 1 - r);
  }
  int64_t r = i % m;
  return uint32_t(r < 0 ? r + m : r);
}

/// Where mip level `level` of texture `d` lies: its first texel and size.
struct TextureLevel {
  uint64_t offset;
  uint32_t width, height;
};

CT_HDI TextureLevel texture_level(const TextureDesc& d, uint32_t level) {
  if (level == 0) return TextureLevel{d.offset, d.width, d.height};
  uint64_t off = d.mip_offset;
  for (uint32_t l = 1; l < level; ++l) off += uint64_t(mip_side(d.width, l)) * mip_side(d.height, l);
  return TextureLevel{off, mip_side(d.width, level), mip_side(d.height, level)};
}

/// Texel (x, y) of a texture level as floats in [0, 1]; rgb decoded from sRGB when `srgb` (alpha
/// is always linear).
CT_HDI Vec4f fetch_texel(const TextureView& tv, const TextureLevel& lv, uint32_t x, uint32_t y, bool srgb) {
  const uint8_t* t = tv.texels + (lv.offset + uint64_t(y) * lv.width + x) * 4;
  constexpr float k = 1.f / 255.f;
  Vec4f c{t[0] * k, t[1] * k, t[2] * k, t[3] * k};
  if (srgb) {
    c.x = srgb_to_linear(c.x);
    c.y = srgb_to_linear(c.y);
    c.z = srgb_to_linear(c.z);
  }
  return c;
}

/// Texel (x, y) of texture `d`'s image (level 0).
CT_HDI Vec4f fetch_texel(const TextureView& tv, const TextureDesc& d, uint32_t x, uint32_t y, bool srgb) {
  return fetch_texel(tv, texture_level(d, 0), x, y, srgb);
}

/// Texture coordinates of a slot: its transform applied to uv.
CT_HDI Vec2f slot_uv(const TextureSlot& slot, Vec2f uv) {
  return Vec2f{slot.xf[0] * uv.x + slot.xf[1] * uv.y + slot.xf[2], slot.xf[3] * uv.x + slot.xf[4] * uv.y + slot.xf[5]};
}

/// Level `level` of texture `d` filtered at texture coordinates (fu, fv) (finite): bilinear over
/// the four texels around them, wrapped one by one, or the texel holding them when `nearest`.
CT_HDI Vec4f filter_level(const TextureView& tv, const TextureDesc& d, uint32_t level, float fu, float fv, bool srgb,
                          bool nearest) {
  const TextureLevel lv = texture_level(d, level);
  // far outside [0, 1] float loses the fraction anyway; the clamp keeps the integer conversion defined
  const float x = fminf(fmaxf(fu * float(lv.width), -1e9f), 1e9f), y = fminf(fmaxf(fv * float(lv.height), -1e9f), 1e9f);
  if (nearest)
    return fetch_texel(tv, lv, wrap_texel(int64_t(floorf(x)), lv.width, d.wrap_s), wrap_texel(int64_t(floorf(y)), lv.height, d.wrap_t), srgb);
  const float xs = x - 0.5f, ys = y - 0.5f;
  const float x0f = floorf(xs), y0f = floorf(ys);
  const float ax = xs - x0f, ay = ys - y0f;
  const int64_t x0 = int64_t(x0f), y0 = int64_t(y0f);
  const uint32_t xa = wrap_texel(x0, lv.width, d.wrap_s), xb = wrap_texel(x0 + 1, lv.width, d.wrap_s);
  const uint32_t ya = wrap_texel(y0, lv.height, d.wrap_t), yb = wrap_texel(y0 + 1, lv.height, d.wrap_t);
  const Vec4f c00 = fetch_texel(tv, lv, xa, ya, srgb), c10 = fetch_texel(tv, lv, xb, ya, srgb);
  const Vec4f c01 = fetch_texel(tv, lv, xa, yb, srgb), c11 = fetch_texel(tv, lv, xb, yb, srgb);
  const float w00 = (1.f - ax) * (1.f - ay), w10 = ax * (1.f - ay), w01 = (1.f - ax) * ay, w11 = ax * ay;
  return Vec4f{c00.x * w00 + c10.x * w10 + c01.x * w01 + c11.x * w11, c00.y * w00 + c10.y * w10 + c01.y * w01 + c11.y * w11,
               c00.z * w00 + c10.z * w10 + c01.z * w01 + c11.z * w11, c00.w * w00 + c10.w * w10 + c01.w * w01 + c11.w * w11};
}

/// The filtered value of texture `tex` at texture coordinates uv ((0, 0): the top-left corner of
/// the image; texel centres at (i + ½) / width) and level of detail `lod` (log2 of texels per
/// footprint). lod ≤ 0 (magnified; also NaN and −∞: no footprint) reads the image with its own
/// filter (bilinear, or nearest for glTF magFilter NEAREST); lod > 0 is trilinear: bilinear in
/// levels ⌊lod⌋ and ⌊lod⌋ + 1, mixed by the fraction, lod clamped to the coarsest level.
CT_HDI Vec4f sample_texture(const TextureView& tv, uint32_t tex, Vec2f uv, bool srgb, float lod = -INFINITY) {
  const TextureDesc& d = tv.textures[tex];
  // non-finite coordinates (degenerate UVs) read texel (0, 0) rather than an arbitrary address
  const float fu = isfinite(uv.x) ? uv.x : 0.f, fv = isfinite(uv.y) ? uv.y : 0.f;
  if (!(lod > 0.f) || d.levels <= 1) return filter_level(tv, d, 0, fu, fv, srgb, d.nearest != 0);
  const float l = fminf(lod, float(d.levels - 1));
  const float lf = floorf(l);
  const uint32_t l0 = uint32_t(lf);
  const float a = l - lf;
  const Vec4f c0 = filter_level(tv, d, l0, fu, fv, srgb, false);
  if (!(a > 0.f)) return c0;
  const Vec4f c1 = filter_level(tv, d, l0 + 1, fu, fv, srgb, false);
  return Vec4f{c0.x + (c1.x - c0.x) * a, c0.y + (c1.y - c0.y) * a, c0.z + (c1.z - c0.z) * a, c0.w + (c1.w - c0.w) * a};
}

/// Level of detail of a slot's texture for a hit whose texture-independent part is `lod_base`
/// (hit_lod_base in render/whitted.h): + ½ log2 of the texels over one unit of the slot's
/// coordinates (width × height × |det| of its transform).
CT_HDI float slot_lod(const TextureView& tv, const TextureSlot& slot, float lod_base) {
  const TextureDesc& d = tv.textures[slot.texture];
  const float det = fabsf(slot.xf[0] * slot.xf[4] - slot.xf[1] * slot.xf[3]);
  return lod_base + 0.5f * log2f(float(d.width) * float(d.height) * det);
}

/// A slot's value at the hit's texture coordinates; `lod_base` −∞ (the default): level 0.
CT_HDI Vec4f sample_slot(const TextureView& tv, const TextureSlot& slot, Vec2f uv, bool srgb, float lod_base = -INFINITY) {
  const float lod = lod_base == -INFINITY ? lod_base : slot_lod(tv, slot, lod_base);
  return sample_texture(tv, slot.texture, slot_uv(slot, uv), srgb, lod);
}

CT_HDI Vec3f rgb(Vec4f c) { return Vec3f(c.x, c.y, c.z); }

/// Coverage of a material at texture coordinates uv: alpha × the base colour map's alpha.
CT_HDI float material_alpha_at(const TextureView& tv, const Material& m, Vec2f uv) {
  float a = m.alpha;
  if (m.base_color_map.used()) a *= sample_slot(tv, m.base_color_map, uv, true).w;
  return a;
}

/// What a material's maps make of it at one hit.
struct TexturedMaterial {
  Material m;                      ///< the material with base colour, metallic, roughness and emission textured
  Vec3f normal_ts{0.f, 0.f, 1.f};  ///< tangent-space shading normal from the normal map (unnormalised; z up)
  float occlusion = 1.f;           ///< ambient occlusion from the occlusion map (1: none)
};

/// The material `m` at texture coordinates uv: base colour (sRGB) × base_color (glTF) or × diffuse
/// (MTL map_Kd); metallic-roughness (linear: G × roughness, B × metallic), then the glTF mapping
/// again (apply_metal_rough); emission × the emissive map (sRGB); the normal map (linear,
/// 2·texel − 1, x and y × normal_scale); occlusion 1 + strength · (R − 1). Every map is read at
/// the level of detail of `lod_base` (hit_lod_base; −∞, the default: level 0).
CT_HDI TexturedMaterial textured_material(const TextureView& tv, const Material& m, Vec2f uv, float lod_base = -INFINITY) {
  TexturedMaterial out;
  out.m = m;
  if (!m.has_textures()) return out;
  Material& t = out.m;
  if (m.metal_rough) {
    Vec3f base = m.base_color;
    float metallic = m.metallic, rough = m.roughness;
    if (m.base_color_map.used()) base *= rgb(sample_slot(tv, m.base_color_map, uv, true, lod_base));
    if (m.metal_rough_map.used()) {
      const Vec4f mr = sample_slot(tv, m.metal_rough_map, uv, false, lod_base);
      rough *= mr.y;
      metallic *= mr.z;
    }
    apply_metal_rough(t, base, metallic, rough);
  } else if (m.base_color_map.used()) {
    t.diffuse *= rgb(sample_slot(tv, m.base_color_map, uv, true, lod_base));
  }
  if (m.emissive_map.used()) t.emission *= rgb(sample_slot(tv, m.emissive_map, uv, true, lod_base));
  if (m.normal_map.used()) {
    const Vec4f n = sample_slot(tv, m.normal_map, uv, false, lod_base);
    out.normal_ts = Vec3f((2.f * n.x - 1.f) * m.normal_scale, (2.f * n.y - 1.f) * m.normal_scale, 2.f * n.z - 1.f);
  }
  if (m.occlusion_map.used())
    out.occlusion = 1.f + m.occlusion_strength * (sample_slot(tv, m.occlusion_map, uv, false, lod_base).x - 1.f);
  return out;
}

}  // namespace cutrace
