// The scene's texture store: PNG/JPEG images decoded once with stb_image into one RGBA8 array.
#include <stb/stb_image.h>  // configured and implemented in src/third_party/implementations.cpp

#include <climits>
#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "cutrace/core/error.h"
#include "cutrace/scene/texture.h"

namespace cutrace {
namespace {

struct StbFree {
  void operator()(stbi_uc* p) const { stbi_image_free(p); }
};

/// The RGBA8 texels of a PNG or JPEG, its size checked before anything is decoded.
std::unique_ptr<stbi_uc, StbFree> decode_rgba(std::string_view bytes, const std::string& name, uint32_t* width,
                                              uint32_t* height) {
  const auto fail = [&name](const std::string& what) { throw Error(name + ": texture: " + what); };
  if (bytes.empty()) fail("the file is empty");
  if (bytes.size() > size_t(INT_MAX)) fail("the file is larger than 2 GiB");
  const auto* data = reinterpret_cast<const stbi_uc*>(bytes.data());
  const int size = static_cast<int>(bytes.size());
  int w = 0, h = 0, channels = 0;
  if (!stbi_info_from_memory(data, size, &w, &h, &channels))
    fail(std::string("not a PNG or JPEG image that can be decoded (") + stbi_failure_reason() + ")");
  if (w <= 0 || h <= 0) fail("the image is empty");
  if (uint64_t(w) * uint64_t(h) > kMaxTextureTexels)
    fail(std::to_string(w) + "x" + std::to_string(h) + " texels, more than the " + std::to_string(kMaxTextureTexels) +
         " allowed");
  std::unique_ptr<stbi_uc, StbFree> px(stbi_load_from_memory(data, size, &w, &h, &channels, 4));
  if (!px) fail(std::string("cannot decode the image (") + stbi_failure_reason() + ")");
  *width = uint32_t(w);
  *height = uint32_t(h);
  return px;
}

uint8_t to_unorm8(float x) { return uint8_t(std::lround(std::fmin(1.f, std::fmax(0.f, x)) * 255.f)); }

float srgb_decode(float c) { return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f); }
float srgb_encode(float l) { return l <= 0.0031308f ? l * 12.92f : 1.055f * std::pow(l, 1.f / 2.4f) - 0.055f; }

/// Source texels j of a side of n texels and their weights for destination texel i of m: the
/// overlap of [i n / m, (i + 1) n / m) with [j, j + 1), normalised (the box filter of any ratio).
struct BoxTap {
  uint32_t j;
  float w;
};
void box_taps(uint32_t n, uint32_t m, uint32_t i, std::vector<BoxTap>* taps) {
  taps->clear();
  const double a = double(i) * n / m, b = double(i + 1) * n / m;
  for (uint32_t j = uint32_t(a); j < n && double(j) < b; ++j) {
    const double w = std::fmin(b, j + 1.0) - std::fmax(a, double(j));
    if (w > 0.0) taps->push_back(BoxTap{j, float(w / (b - a))});
  }
}

/// One mip level from the level above (w × h RGBA floats, linear values): w2 × h2 RGBA floats, the
/// rows filtered first, then the columns.
std::vector<float> box_downsample(const std::vector<float>& src, uint32_t w, uint32_t h, uint32_t w2, uint32_t h2) {
  std::vector<float> rows(size_t(w2) * h * 4, 0.f), out(size_t(w2) * h2 * 4, 0.f);
  std::vector<BoxTap> taps;
  for (uint32_t x = 0; x < w2; ++x) {
    box_taps(w, w2, x, &taps);
    for (uint32_t y = 0; y < h; ++y)
      for (const BoxTap& t : taps)
        for (int c = 0; c < 4; ++c) rows[(size_t(y) * w2 + x) * 4 + c] += t.w * src[(size_t(y) * w + t.j) * 4 + c];
  }
  for (uint32_t y = 0; y < h2; ++y) {
    box_taps(h, h2, y, &taps);
    for (const BoxTap& t : taps)
      for (size_t k = 0; k < size_t(w2) * 4; ++k) out[size_t(y) * w2 * 4 + k] += t.w * rows[size_t(t.j) * w2 * 4 + k];
  }
  return out;
}

}  // namespace

uint64_t TextureStore::add_image(std::string_view bytes, const std::string& name, uint32_t* width, uint32_t* height) {
  const auto px = decode_rgba(bytes, name, width, height);
  const uint64_t offset = texels.size() / 4;
  const size_t n = size_t(*width) * *height * 4;
  texels.insert(texels.end(), px.get(), px.get() + n);
  return offset;
}

uint64_t TextureStore::add_bump_image(std::string_view bytes, const std::string& name, float scale, uint32_t* width,
                                      uint32_t* height) {
  if (!std::isfinite(scale)) throw Error(name + ": texture: bump multiplier must be finite");
  const auto px = decode_rgba(bytes, name, width, height);
  const uint32_t w = *width, h = *height;
  const auto height_at = [&](int64_t x, int64_t y) {  // wrapping, as the texture repeats
    x = ((x % w) + w) % w;
    y = ((y % h) + h) % h;
    return px.get()[(size_t(y) * w + size_t(x)) * 4] / 255.f;
  };
  const uint64_t offset = texels.size() / 4;
  texels.resize(texels.size() + size_t(w) * h * 4);
  uint8_t* out = texels.data() + offset * 4;
  // surface z = h(u, v) · scale · w over the unit texture: slopes per texel × w; the tangent frame's
  // y axis points up the image (decreasing v), as in glTF normal maps
  for (uint32_t y = 0; y < h; ++y)
    for (uint32_t x = 0; x < w; ++x) {
      const float dhdx = 0.5f * (height_at(x + 1, y) - height_at(int64_t(x) - 1, y)) * scale;
      const float dhdy = 0.5f * (height_at(x, int64_t(y) - 1) - height_at(x, y + 1)) * scale;
      const float inv = 1.f / std::sqrt(dhdx * dhdx + dhdy * dhdy + 1.f);
      uint8_t* t = out + (size_t(y) * w + x) * 4;
      t[0] = to_unorm8(0.5f - 0.5f * dhdx * inv);
      t[1] = to_unorm8(0.5f - 0.5f * dhdy * inv);
      t[2] = to_unorm8(0.5f + 0.5f * inv);
      t[3] = 255;
    }
  return offset;
}

uint32_t TextureStore::add_texture(uint64_t offset, uint32_t width, uint32_t height, TextureWrap wrap_s,
                                   TextureWrap wrap_t, bool nearest, const std::string& name, bool srgb) {
  if (textures.size() >= kNoTexture - 1) throw Error(name + ": texture: too many textures");
  if (width == 0 || height == 0 || offset + uint64_t(width) * height > texels.size() / 4)
    throw Error(name + ": texture: " + std::to_string(width) + "x" + std::to_string(height) + " texels at texel " +
                std::to_string(offset) + " lie outside the store");
  TextureDesc d;
  d.levels = mip_level_count(width, height);
  d.mip_offset = texels.size() / 4;
  // level 0 as linear floats, then each level from the one above, stored as it is made
  std::vector<float> level(size_t(width) * height * 4);
  const uint8_t* base = texels.data() + offset * 4;
  for (size_t k = 0; k < level.size(); ++k) {
    const float v = base[k] / 255.f;
    level[k] = srgb && k % 4 != 3 ? srgb_decode(v) : v;
  }
  uint32_t w = width, h = height;
  for (uint32_t l = 1; l < d.levels; ++l) {
    const uint32_t w2 = mip_side(width, l), h2 = mip_side(height, l);
    level = box_downsample(level, w, h, w2, h2);
    w = w2;
    h = h2;
    for (size_t k = 0; k < level.size(); ++k)
      texels.push_back(to_unorm8(srgb && k % 4 != 3 ? srgb_encode(level[k]) : level[k]));
  }
  d.offset = offset;
  d.width = width;
  d.height = height;
  d.wrap_s = wrap_s;
  d.wrap_t = wrap_t;
  d.nearest = nearest ? 1u : 0u;
  textures.push_back(d);
  names.push_back(name);
  return static_cast<uint32_t>(textures.size() - 1);
}

uint32_t TextureStore::append(const TextureStore& other) {
  const uint32_t first = static_cast<uint32_t>(textures.size());
  const uint64_t base = texels.size() / 4;
  texels.insert(texels.end(), other.texels.begin(), other.texels.end());
  for (TextureDesc d : other.textures) {
    d.offset += base;
    d.mip_offset += base;
    textures.push_back(d);
  }
  names.insert(names.end(), other.names.begin(), other.names.end());
  return first;
}

}  // namespace cutrace
