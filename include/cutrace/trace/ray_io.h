#pragma once
/// \file ray_io.h
/// The raw ray and hit files of `cutrace trace` and `cutrace bench --save-rays` (host only),
/// documented in docs/raw_rays.md. Every value is little-endian, whatever the host:
///
///   .rays  N records of 32 bytes: float32 origin x, y, z, tmin, direction x, y, z, tmax
///   .hits  N records of 16 bytes: float32 t (+inf on a miss), uint32 primitive id (0xFFFFFFFF on
///          a miss), float32 u, v (barycentric weights of vertices 1 and 2; 0 on a miss)
///   .occ   N bytes: 1 when the ray hits anything in [tmin, tmax] (any-hit queries), else 0
///   .count N uint32: hits of each ray (count queries)
///   .list  records of 20 bytes, ray by ray, each ray's hits in t order: uint32 ray index, then a
///          hit record (list queries)
///   .points N records of 12 bytes: float32 x, y, z (query points of the point queries)
///   .cpts  N records of 24 bytes: float32 closest point x, y, z, uint32 primitive id, float32 u, v
///   .f32   N float32: a distance, signed distance or winding number per point
///
/// Record i of a hits/occ file answers ray i of the rays file. The field order is that of
/// cutrace::Ray and cutrace::Hit, but the codecs below write field by field, so the files do not
/// depend on the host's byte order or struct padding.
///
/// Readers check the size (a multiple of the record size) and throw cutrace::Error naming the
/// file and its size; writers are atomic (core/file_io.h): a failed write leaves no file.

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "cutrace/core/ray.h"

namespace cutrace {

struct ListedHit;
struct PointHit;

constexpr size_t kRawRayBytes = 32;  ///< one ray record
constexpr size_t kRawHitBytes = 16;  ///< one hit record
constexpr size_t kRawOccBytes = 1;   ///< one occlusion record
constexpr size_t kRawListedBytes = 20;        ///< one list record
constexpr size_t kRawPointBytes = 12;         ///< one query point
constexpr size_t kRawClosestPointBytes = 24;  ///< one closest-point record

/// Encode / decode n records to / from little-endian bytes (out and in hold n × record size).
void encode_rays(const Ray* rays, size_t n, unsigned char* out);
void decode_rays(const unsigned char* in, size_t n, Ray* rays);
void encode_hits(const Hit* hits, size_t n, unsigned char* out);
void decode_hits(const unsigned char* in, size_t n, Hit* hits);

/// Reads a rays file. An empty file is zero rays; a size that is not a multiple of 32 bytes is an
/// error naming the file and the size.
std::vector<Ray> read_rays(const std::string& path);
/// Reads a hits file (size a multiple of 16 bytes).
std::vector<Hit> read_hits(const std::string& path);
/// Reads an occlusion file (one byte per ray, each 0 or 1; any other byte is an error).
std::vector<uint8_t> read_occlusion(const std::string& path);

/// Reads a points file (size a multiple of 12 bytes).
std::vector<Vec3f> read_points(const std::string& path);

/// Write the files atomically.
void write_counts(const std::string& path, const uint32_t* counts, size_t n);
void write_listed_hits(const std::string& path, const ListedHit* hits, size_t n);
/// point, prim, u, v of each PointHit (its dist2 is not written: |point − query| gives it).
void write_closest_points(const std::string& path, const PointHit* hits, size_t n);
void write_floats(const std::string& path, const float* values, size_t n);
void write_rays(const std::string& path, const Ray* rays, size_t n);
void write_hits(const std::string& path, const Hit* hits, size_t n);
void write_occlusion(const std::string& path, const uint8_t* occluded, size_t n);

/// FNV-1a 64 of the encoded rays (the bytes a rays file would hold), as 16 hex digits: records
/// that carry it name their rays exactly, so results of different engines can be matched.
std::string rays_digest(const Ray* rays, size_t n);

}  // namespace cutrace
