// Image output (host only): PNG through stb_image_write / stb_image, EXR through tinyexr, both
// encoded in memory and then written atomically (core/file_io.h: temporary file + rename).

#include <cctype>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/render/image.h"

// The codecs, configured (no stdio: files are read and written here; PNG and Radiance HDR only from
// stb_image) and implemented in src/third_party/implementations.cpp.
#include <stb/stb_image_write.h>
#include <stb/stb_image.h>
#include <tinyexr.h>

namespace cutrace {
namespace {

enum class ImageFormat { Png, Exr, Unknown };

std::string lower_extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

ImageFormat format_of(const std::string& path) {
  const std::string ext = lower_extension(path);
  if (ext == ".png") return ImageFormat::Png;
  if (ext == ".exr") return ImageFormat::Exr;
  return ImageFormat::Unknown;
}

[[noreturn]] void fail(const std::string& path, const std::string& reason) { throw Error(path + ": " + reason); }

/// sRGB-encoded 8-bit value → linear (IEC 61966-2-1), the inverse of linear_to_srgb8.
float srgb8_to_linear(uint8_t v) {
  const float c = static_cast<float>(v) / 255.f;
  return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
}

void append_bytes(void* context, void* data, int size) {
  auto* out = static_cast<std::vector<unsigned char>*>(context);
  const auto* p = static_cast<const unsigned char*>(data);
  out->insert(out->end(), p, p + size);
}

std::vector<unsigned char> encode_png(const std::string& path, const Image& img) {
  if (img.width > static_cast<uint32_t>(INT_MAX / 3) || img.height > static_cast<uint32_t>(INT_MAX))
    fail(path, "image too large for PNG output");
  std::vector<unsigned char> rgb(img.pixels.size() * 3);
  for (size_t i = 0; i < img.pixels.size(); ++i)
    for (int c = 0; c < 3; ++c) rgb[3 * i + c] = linear_to_srgb8(img.pixels[i][c]);
  std::vector<unsigned char> out;
  const int w = static_cast<int>(img.width), h = static_cast<int>(img.height);
  if (!stbi_write_png_to_func(append_bytes, &out, w, h, 3, rgb.data(), 3 * w)) fail(path, "PNG encoder failed");
  return out;
}

/// float32 RGB, ZIP-compressed; channels stored B, G, R (the alphabetical order EXR requires).
std::vector<unsigned char> encode_exr(const std::string& path, const Image& img) {
  if (img.width > static_cast<uint32_t>(INT_MAX) || img.height > static_cast<uint32_t>(INT_MAX))
    fail(path, "image too large for EXR output");
  std::vector<float> planes[3];  // B, G, R
  for (int c = 0; c < 3; ++c) {
    planes[c].resize(img.pixels.size());
    for (size_t i = 0; i < img.pixels.size(); ++i) planes[c][i] = img.pixels[i][2 - c];
  }
  unsigned char* plane_ptrs[3] = {reinterpret_cast<unsigned char*>(planes[0].data()),
                                  reinterpret_cast<unsigned char*>(planes[1].data()),
                                  reinterpret_cast<unsigned char*>(planes[2].data())};
  EXRImage image;
  InitEXRImage(&image);
  image.images = plane_ptrs;
  image.width = static_cast<int>(img.width);
  image.height = static_cast<int>(img.height);
  image.num_channels = 3;

  EXRChannelInfo channels[3] = {};
  int pixel_types[3], requested_types[3];
  const char* names[3] = {"B", "G", "R"};
  for (int c = 0; c < 3; ++c) {
    std::strcpy(channels[c].name, names[c]);
    pixel_types[c] = TINYEXR_PIXELTYPE_FLOAT;
    requested_types[c] = TINYEXR_PIXELTYPE_FLOAT;
  }
  EXRHeader header;
  InitEXRHeader(&header);
  header.num_channels = 3;
  header.channels = channels;
  header.pixel_types = pixel_types;
  header.requested_pixel_types = requested_types;
  header.compression_type = TINYEXR_COMPRESSIONTYPE_ZIP;

  unsigned char* memory = nullptr;
  const char* err = nullptr;
  const size_t size = SaveEXRImageToMemory(&image, &header, &memory, &err);
  if (size == 0) {
    const std::string reason = err ? err : "unknown error";
    FreeEXRErrorMessage(err);
    fail(path, "EXR encoder failed: " + reason);
  }
  std::vector<unsigned char> out(memory, memory + size);
  std::free(memory);
  return out;
}

}  // namespace

uint8_t linear_to_srgb8(float v) {
  if (!(v > 0.f)) return 0;  // also NaN
  if (v >= 1.f) return 255;
  const float s = v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1.f / 2.4f) - 0.055f;
  return static_cast<uint8_t>(s * 255.f + 0.5f);
}

bool is_supported_image_path(const std::string& path) { return format_of(path) != ImageFormat::Unknown; }

void write_image(const std::string& path, const Image& img) {
  const ImageFormat format = format_of(path);
  if (format == ImageFormat::Unknown)
    fail(path, "unsupported image extension '" + lower_extension(path) + "' (supported: .png, .exr)");
  if (img.width == 0 || img.height == 0)
    fail(path, "image is empty (" + std::to_string(img.width) + "x" + std::to_string(img.height) + ")");
  if (img.pixels.size() != size_t(img.width) * img.height)
    fail(path, "image has " + std::to_string(img.pixels.size()) + " pixels, expected " +
                   std::to_string(size_t(img.width) * img.height));
  write_file_atomic(path, format == ImageFormat::Png ? encode_png(path, img) : encode_exr(path, img));
}

Image read_png(const std::string& path) {
  const std::vector<unsigned char> bytes = read_file_bytes(path);
  if (bytes.size() > static_cast<size_t>(INT_MAX)) fail(path, "file too large");
  int w = 0, h = 0, channels = 0;
  stbi_uc* data = stbi_load_from_memory(bytes.data(), static_cast<int>(bytes.size()), &w, &h, &channels, 3);
  if (!data) fail(path, std::string("cannot decode PNG: ") + stbi_failure_reason());
  Image img(static_cast<uint32_t>(w), static_cast<uint32_t>(h));
  for (size_t i = 0; i < img.pixels.size(); ++i)
    img.pixels[i] = Vec3f(srgb8_to_linear(data[3 * i]), srgb8_to_linear(data[3 * i + 1]),
                          srgb8_to_linear(data[3 * i + 2]));
  stbi_image_free(data);
  return img;
}

Image read_exr(const std::string& path) {
  const std::vector<unsigned char> bytes = read_file_bytes(path);
  float* rgba = nullptr;
  int w = 0, h = 0;
  const char* err = nullptr;
  if (LoadEXRFromMemory(&rgba, &w, &h, bytes.data(), bytes.size(), &err) != TINYEXR_SUCCESS) {
    const std::string reason = err ? err : "unknown error";
    FreeEXRErrorMessage(err);
    fail(path, "cannot decode EXR: " + reason);
  }
  Image img(static_cast<uint32_t>(w), static_cast<uint32_t>(h));
  for (size_t i = 0; i < img.pixels.size(); ++i)
    img.pixels[i] = Vec3f(rgba[4 * i], rgba[4 * i + 1], rgba[4 * i + 2]);
  std::free(rgba);
  return img;
}

Image read_hdr(const std::string& path) {
  const std::vector<unsigned char> bytes = read_file_bytes(path);
  if (bytes.size() > static_cast<size_t>(INT_MAX)) fail(path, "file too large");
  if (!stbi_is_hdr_from_memory(bytes.data(), static_cast<int>(bytes.size()))) fail(path, "not a Radiance HDR file");
  int w = 0, h = 0, channels = 0;
  float* data = stbi_loadf_from_memory(bytes.data(), static_cast<int>(bytes.size()), &w, &h, &channels, 3);
  if (!data) fail(path, std::string("cannot decode HDR: ") + stbi_failure_reason());
  Image img(static_cast<uint32_t>(w), static_cast<uint32_t>(h));
  for (size_t i = 0; i < img.pixels.size(); ++i) img.pixels[i] = Vec3f(data[3 * i], data[3 * i + 1], data[3 * i + 2]);
  stbi_image_free(data);
  return img;
}

Image read_environment(const std::string& path) {
  const std::string ext = lower_extension(path);
  if (ext == ".hdr") return read_hdr(path);
  if (ext == ".exr") return read_exr(path);
  fail(path, "unknown environment map format (use .hdr or .exr)");
}

}  // namespace cutrace
