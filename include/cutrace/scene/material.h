#pragma once
/// \file material.h
/// The material of both integrators (host and device). Whitted reads it as Lambert diffuse +
/// Blinn–Phong for direct light, plus perfect mirror reflection and Fresnel-weighted refraction.
/// The path tracer reads the same fields as a physically based model (render/bsdf.h): Lambert
/// diffuse under a GGX specular lobe (F0 = specular, Schlick's Fresnel), or a GGX conductor
/// (mirror), or a GGX dielectric (transmission, ior), rough or smooth by `roughness`.
/// Maps onto MTL's Kd/Ks/Ns/Ke/Ni/Tf/illum and glTF's metallic-roughness model.

#include <cstdint>

#include "cutrace/core/vec.h"
#include "cutrace/scene/texture.h"

namespace cutrace {

/// glTF alphaMode: OPAQUE ignores alpha; MASK makes a hit whose alpha is below the cutoff
/// transparent (the ray goes on); BLEND is read as stochastic coverage: a hit counts with
/// probability alpha (render/texture.h, alpha_passes).
enum class AlphaMode : uint32_t { Opaque = 0, Mask = 1, Blend = 2 };

struct Material {
  Vec3f diffuse{0.8f, 0.8f, 0.8f};  ///< Kd: Lambert albedo
  Vec3f specular{0.f, 0.f, 0.f};    ///< Ks: Blinn–Phong highlight colour
  float shininess = 32.f;           ///< Ns: Blinn–Phong exponent
  Vec3f emission{0.f, 0.f, 0.f};    ///< Ke: added to the surface's radiance
  Vec3f mirror{0.f, 0.f, 0.f};      ///< reflectance of the perfect mirror ray (0 = none)
  Vec3f transmission{0.f, 0.f, 0.f};///< filter of the refracted ray (0 = opaque); enables glass
  float ior = 1.5f;                 ///< index of refraction (glass), Ni
  uint32_t fresnel_mirror = 0;      ///< 1: mirror reflectance scaled by Schlick's Fresnel term
  /// Perceptual roughness r of the path tracer's specular, mirror and glass lobes (GGX α = r²).
  /// Negative: the specular lobe's α follows the Phong exponent (α = sqrt(2 / (Ns + 2))) and
  /// mirror and glass are smooth. Whitted ignores it.
  float roughness = -1.f;

  /// \name glTF metallic-roughness parameters
  /// When `metal_rough` is 1, the fields above were derived from these by apply_metal_rough(), and
  /// textures re-derive them per hit from the textured base colour, metallic and roughness.
  /// @{
  uint32_t metal_rough = 0;
  Vec3f base_color{1.f, 1.f, 1.f};
  float metallic = 0.f;
  float transmission_factor = 0.f;  ///< KHR_materials_transmission
  /// @}
  float alpha = 1.f;                ///< coverage factor (glTF baseColorFactor's alpha)
  AlphaMode alpha_mode = AlphaMode::Opaque;
  float alpha_cutoff = 0.5f;        ///< MASK: alpha below this is transparent
  float normal_scale = 1.f;         ///< scales the normal map's x and y (glTF normalTexture.scale)
  float occlusion_strength = 1.f;   ///< glTF occlusionTexture.strength

  /// \name Texture maps (TextureStore indices; kNoTexture: none)
  /// @{
  TextureSlot base_color_map;  ///< glTF baseColorTexture (sRGB, × base_color and alpha), MTL map_Kd (× Kd)
  TextureSlot metal_rough_map; ///< glTF metallicRoughnessTexture (linear; G × roughness, B × metallic)
  TextureSlot normal_map;      ///< tangent-space normals (linear; glTF normalTexture, MTL norm / bump via a derived map)
  TextureSlot emissive_map;    ///< sRGB, × emission
  TextureSlot occlusion_map;   ///< linear, R: ambient occlusion (Whitted's ambient term only)
  /// @}

  CT_HDI bool is_glass() const { return max_component(transmission) > 0.f; }
  CT_HDI bool is_mirror() const { return max_component(mirror) > 0.f; }
  CT_HDI bool has_textures() const {
    return base_color_map.used() || metal_rough_map.used() || normal_map.used() || emissive_map.used() ||
           occlusion_map.used();
  }
};

/// glTF metallic-roughness onto the fields both integrators read: diffuse = base colour ×
/// (1 − metallic); a metal (metallic > 0.5) reflects its base colour with Schlick's Fresnel — a
/// mirror when smooth (roughness < 0.5, as Whitted can show it), else the specular lobe —, a
/// dielectric reflects F0 = 0.04; roughness = the perceptual roughness (the path tracer's GGX
/// α = r²; the Phong exponent follows for Whitted); transmission > 0 makes it glass tinted by the
/// base colour (ior kept). Used by the glTF loader and, per hit, by textured materials.
CT_HDI void apply_metal_rough(Material& m, Vec3f base, float metallic, float rough) {
  metallic = fminf(1.f, fmaxf(0.f, metallic));
  rough = fminf(1.f, fmaxf(0.f, rough));
  m.diffuse = base * (1.f - metallic);
  m.roughness = rough;
  const float alpha = fmaxf(rough * rough, 1e-3f);
  m.shininess = fminf(1e4f, 2.f / (alpha * alpha) - 2.f);
  m.mirror = Vec3f(0.f);
  m.specular = Vec3f(0.f);
  m.fresnel_mirror = 0;
  if (metallic > 0.5f && rough < 0.5f) {
    m.mirror = base;
    m.fresnel_mirror = 1;
  } else {
    m.specular = metallic > 0.5f ? base : Vec3f(0.04f);
  }
  if (m.transmission_factor > 0.f) {
    m.transmission = base * fminf(1.f, m.transmission_factor);
    m.mirror = Vec3f(0.f);
    m.diffuse = Vec3f(0.f);
  }
}

/// A point light: radiant intensity `intensity` at `position`, falling off with 1/d².
struct PointLight {
  Vec3f position;
  Vec3f intensity{1.f, 1.f, 1.f};
};

/// A spot light (scene JSON "spot" lights, glTF KHR_lights_punctual "spot"), read by the path tracer.
struct SpotLight {
  Vec3f position;
  Vec3f direction{0.f, -1.f, 0.f};
  Vec3f intensity{1.f, 1.f, 1.f};  ///< radiant intensity on the axis
  float inner_deg = 30.f, outer_deg = 45.f;  ///< half angles: full intensity inside, none outside
};

/// A directional light (glTF KHR_lights_punctual "directional"), read by the path tracer.
struct DirectionalLight {
  Vec3f direction{0.f, -1.f, 0.f};   ///< where the light travels
  Vec3f irradiance{1.f, 1.f, 1.f};   ///< on a surface facing it
};

}  // namespace cutrace
