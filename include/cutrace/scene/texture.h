#pragma once
/// \file texture.h
/// Texture images of a scene, decoded once when the scene is loaded: every image's texels in one
/// flat RGBA8 array, and per texture a POD descriptor (where its texels start, size, wrap modes,
/// filter, mip levels) that the header-only sampler (render/texture.h) reads on the CPU and on the
/// GPU. Colour space is a property of the use, not of the image: base colour and emission are
/// decoded from sRGB, data maps (metallic-roughness, normal, occlusion, alpha) are read as linear;
/// a texture's mip levels are averaged in the colour space of its use (add_texture).

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "cutrace/core/vec.h"

namespace cutrace {

/// Texture index of an unused material slot.
constexpr uint32_t kNoTexture = 0xFFFFFFFFu;

/// How texture coordinates outside [0, 1] map into the image (glTF sampler wrapS / wrapT).
enum class TextureWrap : uint32_t { Repeat = 0, ClampToEdge = 1, MirroredRepeat = 2 };

/// One texture: an image of the store, its mip levels and how it is sampled. Level l (0: the
/// image) is max(1, width >> l) × max(1, height >> l) texels; levels 1 .. levels − 1 lie one after
/// the other from mip_offset.
struct TextureDesc {
  uint64_t offset = 0;            ///< first texel in TextureStore::texels (texels of 4 bytes, row-major, row 0 = top)
  uint32_t width = 0, height = 0;
  TextureWrap wrap_s = TextureWrap::Repeat, wrap_t = TextureWrap::Repeat;
  uint32_t nearest = 0;           ///< 1: nearest texel (glTF magFilter NEAREST), 0: bilinear
  uint32_t levels = 1;            ///< mip levels, the image included (1: no mip-map)
  uint64_t mip_offset = 0;        ///< first texel of level 1 in TextureStore::texels
};

/// Number of mip levels of a width × height image: down to 1 × 1 (floor(log2(max side)) + 1).
CT_HDI uint32_t mip_level_count(uint32_t width, uint32_t height) {
  uint32_t n = 1;
  for (uint32_t m = width > height ? width : height; m > 1; m >>= 1) ++n;
  return n;
}

/// Side of mip level `level` of a side of n texels (at least 1).
CT_HDI uint32_t mip_side(uint32_t n, uint32_t level) { return (n >> level) > 0 ? n >> level : 1u; }

/// A material's reference to a texture, with the affine map of its coordinates
/// (KHR_texture_transform; MTL -o / -s): uv' = (xf[0] u + xf[1] v + xf[2], xf[3] u + xf[4] v + xf[5]).
struct TextureSlot {
  uint32_t texture = kNoTexture;
  float xf[6] = {1.f, 0.f, 0.f, 0.f, 1.f, 0.f};

  CT_HDI bool used() const { return texture != kNoTexture; }
};

/// Limit on the texels of one image (2^27: 512 MiB as RGBA8); larger images are refused.
constexpr uint64_t kMaxTextureTexels = uint64_t(1) << 27;

/// The decoded images and textures of a scene (host side).
struct TextureStore {
  std::vector<uint8_t> texels;        ///< RGBA8 texels of every image, one after the other
  std::vector<TextureDesc> textures;  ///< indexed by TextureSlot::texture
  std::vector<std::string> names;     ///< per texture: the image it came from (for messages and `info`)

  size_t size() const { return textures.size(); }
  /// Decodes a PNG or JPEG image (`bytes`, named `name` in errors) and appends its texels; returns the
  /// offset (in texels) of its first texel. Throws Error("<name>: texture: <what was wrong>") for
  /// data that is not a decodable PNG/JPEG, an empty image, or one over kMaxTextureTexels texels.
  /// The image is read as RGBA (grey → r = g = b, missing alpha → 1).
  uint64_t add_image(std::string_view bytes, const std::string& name, uint32_t* width, uint32_t* height);
  /// As add_image, for a height (bump) map: the image's first channel is read as height h in
  /// [0, 1], and the stored texels are the tangent-space normal map of the surface h · scale (in
  /// units of the texture's width; central differences, wrapping), so bump maps shade through the
  /// same normal-map path as normal maps.
  uint64_t add_bump_image(std::string_view bytes, const std::string& name, float scale, uint32_t* width,
                          uint32_t* height);
  /// Appends a texture over texels at `offset` (an image added before) and its mip levels, made
  /// once here: each level a box filter of the one above (every destination texel the area-weighted
  /// mean of the source texels it covers, so odd sides lose nothing and every level keeps the
  /// image's mean), computed in floats from the unrounded level above, each stored rounded to 8 bits. With
  /// `srgb` (the texture is read as colour: base colour, emission) rgb is averaged in linear values
  /// (decoded, averaged, re-encoded with the exact curve); otherwise the stored values are
  /// averaged; alpha is always linear. Returns the texture's index.
  uint32_t add_texture(uint64_t offset, uint32_t width, uint32_t height, TextureWrap wrap_s, TextureWrap wrap_t,
                       bool nearest, const std::string& name, bool srgb);
  /// Appends another store's images and textures; returns the index its first texture gets.
  uint32_t append(const TextureStore& other);
  size_t memory_bytes() const { return texels.size() + textures.size() * sizeof(TextureDesc); }
};

}  // namespace cutrace
