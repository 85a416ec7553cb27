// Raw ray / hit / occlusion files: explicit little-endian codecs, size checks, atomic writes.
#include "cutrace/trace/ray_io.h"

#include <cstdio>

#include "cutrace/core/bits.h"
#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/trace/point_queries.h"
#include "cutrace/trace/tracer.h"

namespace cutrace {
namespace {

void put_u32(unsigned char* p, uint32_t x) {
  p[0] = static_cast<unsigned char>(x);
  p[1] = static_cast<unsigned char>(x >> 8);
  p[2] = static_cast<unsigned char>(x >> 16);
  p[3] = static_cast<unsigned char>(x >> 24);
}
uint32_t get_u32(const unsigned char* p) {
  return uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24;
}
void put_f32(unsigned char* p, float x) { put_u32(p, static_cast<uint32_t>(float_as_int(x))); }
float get_f32(const unsigned char* p) { return int_as_float(static_cast<int32_t>(get_u32(p))); }

/// The bytes of `path`, checked to be whole records of `record` bytes.
std::vector<unsigned char> read_records(const std::string& path, size_t record, const char* what) {
  std::vector<unsigned char> bytes = read_file_bytes(path);
  if (bytes.size() % record != 0)
    throw Error(path + ": size " + std::to_string(bytes.size()) + " bytes is not a multiple of " + std::to_string(record) +
                " (one " + what + " record); the file is truncated or not a " + what + " file (docs/raw_rays.md)");
  return bytes;
}

}  // namespace

void encode_rays(const Ray* rays, size_t n, unsigned char* out) {
  for (size_t i = 0; i < n; ++i, out += kRawRayBytes) {
    const Ray& r = rays[i];
    const float f[8] = {r.org.x, r.org.y, r.org.z, r.tmin, r.dir.x, r.dir.y, r.dir.z, r.tmax};
    for (int k = 0; k < 8; ++k) put_f32(out + 4 * k, f[k]);
  }
}

void decode_rays(const unsigned char* in, size_t n, Ray* rays) {
  for (size_t i = 0; i < n; ++i, in += kRawRayBytes) {
    float f[8];
    for (int k = 0; k < 8; ++k) f[k] = get_f32(in + 4 * k);
    rays[i] = Ray{Vec3f(f[0], f[1], f[2]), f[3], Vec3f(f[4], f[5], f[6]), f[7]};
  }
}

void encode_hits(const Hit* hits, size_t n, unsigned char* out) {
  for (size_t i = 0; i < n; ++i, out += kRawHitBytes) {
    put_f32(out, hits[i].t);
    put_u32(out + 4, hits[i].prim);
    put_f32(out + 8, hits[i].u);
    put_f32(out + 12, hits[i].v);
  }
}

void decode_hits(const unsigned char* in, size_t n, Hit* hits) {
  for (size_t i = 0; i < n; ++i, in += kRawHitBytes)
    hits[i] = Hit{get_f32(in), get_u32(in + 4), get_f32(in + 8), get_f32(in + 12)};
}

std::vector<Ray> read_rays(const std::string& path) {
  const auto bytes = read_records(path, kRawRayBytes, "ray");
  std::vector<Ray> rays(bytes.size() / kRawRayBytes);
  decode_rays(bytes.data(), rays.size(), rays.data());
  return rays;
}

std::vector<Hit> read_hits(const std::string& path) {
  const auto bytes = read_records(path, kRawHitBytes, "hit");
  std::vector<Hit> hits(bytes.size() / kRawHitBytes);
  decode_hits(bytes.data(), hits.size(), hits.data());
  return hits;
}

std::vector<uint8_t> read_occlusion(const std::string& path) {
  std::vector<uint8_t> occ = read_file_bytes(path);
  for (size_t i = 0; i < occ.size(); ++i)
    if (occ[i] > 1)
      throw Error(path + ": byte " + std::to_string(i) + " is " + std::to_string(occ[i]) +
                  ", an occlusion file holds only 0 and 1 (docs/raw_rays.md)");
  return occ;
}

void write_rays(const std::string& path, const Ray* rays, size_t n) {
  std::vector<unsigned char> bytes(n * kRawRayBytes);
  encode_rays(rays, n, bytes.data());
  write_file_atomic(path, bytes);
}

void write_hits(const std::string& path, const Hit* hits, size_t n) {
  std::vector<unsigned char> bytes(n * kRawHitBytes);
  encode_hits(hits, n, bytes.data());
  write_file_atomic(path, bytes);
}

void write_occlusion(const std::string& path, const uint8_t* occluded, size_t n) {
  std::vector<unsigned char> bytes(occluded, occluded + n);
  for (auto& b : bytes) b = b != 0;
  write_file_atomic(path, bytes);
}

std::vector<Vec3f> read_points(const std::string& path) {
  const auto bytes = read_records(path, kRawPointBytes, "point");
  std::vector<Vec3f> p(bytes.size() / kRawPointBytes);
  for (size_t i = 0; i < p.size(); ++i) {
    const unsigned char* in = bytes.data() + i * kRawPointBytes;
    p[i] = Vec3f(get_f32(in), get_f32(in + 4), get_f32(in + 8));
  }
  return p;
}

void write_counts(const std::string& path, const uint32_t* counts, size_t n) {
  std::vector<unsigned char> bytes(n * 4);
  for (size_t i = 0; i < n; ++i) put_u32(bytes.data() + 4 * i, counts[i]);
  write_file_atomic(path, bytes);
}

void write_listed_hits(const std::string& path, const ListedHit* hits, size_t n) {
  std::vector<unsigned char> bytes(n * kRawListedBytes);
  for (size_t i = 0; i < n; ++i) {
    put_u32(bytes.data() + i * kRawListedBytes, hits[i].ray);
    encode_hits(&hits[i].hit, 1, bytes.data() + i * kRawListedBytes + 4);
  }
  write_file_atomic(path, bytes);
}

void write_closest_points(const std::string& path, const PointHit* hits, size_t n) {
  std::vector<unsigned char> bytes(n * kRawClosestPointBytes);
  for (size_t i = 0; i < n; ++i) {
    unsigned char* o = bytes.data() + i * kRawClosestPointBytes;
    const PointHit& h = hits[i];
    const bool found = h.prim != kInvalidId;
    const Vec3f p = found ? h.point : Vec3f(INFINITY);
    put_f32(o, p.x);
    put_f32(o + 4, p.y);
    put_f32(o + 8, p.z);
    put_u32(o + 12, h.prim);
    put_f32(o + 16, found ? h.u : 0.f);
    put_f32(o + 20, found ? h.v : 0.f);
  }
  write_file_atomic(path, bytes);
}

void write_floats(const std::string& path, const float* values, size_t n) {
  std::vector<unsigned char> bytes(n * 4);
  for (size_t i = 0; i < n; ++i) put_f32(bytes.data() + 4 * i, values[i]);
  write_file_atomic(path, bytes);
}

std::string rays_digest(const Ray* rays, size_t n) {
  uint64_t h = 0xcbf29ce484222325ull;
  unsigned char rec[kRawRayBytes];
  for (size_t i = 0; i < n; ++i) {
    encode_rays(rays + i, 1, rec);
    for (unsigned char c : rec) h = (h ^ c) * 0x100000001b3ull;
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

}  // namespace cutrace
