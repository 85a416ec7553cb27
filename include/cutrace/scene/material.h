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

namespace cutrace {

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

  CT_HDI bool is_glass() const { return max_component(transmission) > 0.f; }
  CT_HDI bool is_mirror() const { return max_component(mirror) > 0.f; }
};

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
