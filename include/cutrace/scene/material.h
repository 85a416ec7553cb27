#pragma once
/// \file material.h
/// Whitted-style material (host and device): Lambert diffuse + Blinn–Phong specular lobe for
/// direct light, plus perfect mirror reflection and Fresnel-weighted refraction for the recursive
/// rays. Maps onto MTL's Kd/Ks/Ns/Ke/Ni/Tf/illum.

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

  CT_HDI bool is_glass() const { return max_component(transmission) > 0.f; }
  CT_HDI bool is_mirror() const { return max_component(mirror) > 0.f; }
};

/// A point light: radiant intensity `intensity` at `position`, falling off with 1/d².
struct PointLight {
  Vec3f position;
  Vec3f intensity{1.f, 1.f, 1.f};
};

}  // namespace cutrace
