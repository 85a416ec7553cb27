#pragma once
/// \file image.h
/// A linear-RGB float image and its writers (host only). The format follows the extension:
/// .png (8-bit sRGB, clamped) or .exr (linear float32, RGB). Files are written atomically: to a
/// temporary file in the same folder, then renamed, so a failure never leaves a partial file.

#include <cstdint>
#include <string>
#include <vector>

#include "cutrace/core/vec.h"

namespace cutrace {

struct Image {
  uint32_t width = 0, height = 0;
  std::vector<Vec3f> pixels;  ///< row-major, row 0 at the top, linear radiance

  Image() = default;
  Image(uint32_t w, uint32_t h) : width(w), height(h), pixels(size_t(w) * h) {}
  Vec3f& at(uint32_t x, uint32_t y) { return pixels[size_t(y) * width + x]; }
  const Vec3f& at(uint32_t x, uint32_t y) const { return pixels[size_t(y) * width + x]; }
};

/// Linear → sRGB-encoded 8-bit value (IEC 61966-2-1), clamped to [0, 1] first.
uint8_t linear_to_srgb8(float v);
/// True if `path` has an extension write_image knows (.png, .exr; case-insensitive).
bool is_supported_image_path(const std::string& path);
/// Writes `img` to `path` by extension, atomically; throws cutrace::Error on failure (unknown
/// extension, unwritable folder, encoder failure), leaving no file behind.
void write_image(const std::string& path, const Image& img);
/// Reads an 8-bit PNG back as linear RGB (for tests and image comparisons).
Image read_png(const std::string& path);
/// Reads an RGB(A) EXR back as linear RGB.
Image read_exr(const std::string& path);
/// Reads a Radiance .hdr (RGBE) as linear RGB.
Image read_hdr(const std::string& path);
/// Reads an environment map by extension: .hdr (Radiance) or .exr; throws cutrace::Error for
/// anything else or a file that does not decode.
Image read_environment(const std::string& path);

}  // namespace cutrace
