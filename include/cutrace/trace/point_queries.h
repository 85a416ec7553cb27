#pragma once
/// \file point_queries.h
/// Point queries over a scene (host API): closest points, distances, generalized winding
/// numbers, and inside tests by winding number or by ray parity.
///
///   cutrace::PointQueries pq(scene, {cutrace::DeviceKind::Cuda});
///   pq.closest_points(points.data(), points.size(), result.data());
///
/// The queries traverse a binary BVH of their own (SAH build on the host, accel/point_query.h and
/// accel/winding_number.h), on all CPU cores or as CUDA kernels (device arrays through the
/// *_device calls).

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "cutrace/accel/point_query.h"
#include "cutrace/trace/tracer.h"

namespace cutrace {

class PointEngine;

class PointQueries {
 public:
  /// Builds the BVH and the winding-number data of `scene` on `opt.device` (opt.threads CPU
  /// workers). Throws cutrace::Error, or OutOfMemoryError.
  PointQueries(const Scene& scene, const TraceOptions& opt = {});
  ~PointQueries();
  PointQueries(const PointQueries&) = delete;
  PointQueries& operator=(const PointQueries&) = delete;

  /// The closest surface point of each of n points (host arrays). A non-finite point, or an empty
  /// scene, gives prim = kInvalidId and dist2 = inf.
  void closest_points(const Vec3f* points, size_t n, PointHit* out);
  /// Generalized winding number of each point (winding_number.h); `beta` ≥ 1 is the far-field
  /// accuracy (Barill et al. 2018; larger is more exact, INFINITY sums every triangle exactly).
  void winding_numbers(const Vec3f* points, size_t n, float* out, float beta = kDefaultBeta);
  void closest_points_device(const Vec3f* d_points, size_t n, PointHit* d_out, void* stream = nullptr);
  void winding_numbers_device(const Vec3f* d_points, size_t n, float* d_out, float beta = kDefaultBeta,
                              void* stream = nullptr);

  /// β = 2: Barill et al.'s choice; with the first-order (dipole) far field, within 0.05 of the
  /// exact sum in the unit tests (far from the 0.5 an inside test thresholds at).
  static constexpr float kDefaultBeta = 2.f;
  /// Bytes of the BVH, primitives and winding data on the device (or host).
  size_t bytes() const;
  const TraceTiming& last_timing() const { return timing_; }

 private:
  TraceTiming timing_;
  std::unique_ptr<PointEngine> engine_;
};

/// How a point query decides whether a point is inside.
enum class InsideTest : uint8_t {
  Parity,   ///< parity_occupancy: Open3D's ray counting (closed, non-intersecting meshes)
  Winding,  ///< generalized winding number > 1/2 (PointQueries::winding_numbers, β = kDefaultBeta)
};
const char* to_string(InsideTest t);
/// "parity", "winding"; throws cutrace::Error listing the choices otherwise.
InsideTest parse_inside_test(const std::string& s);

/// out[i] = |points[i] − closest surface point| (inf for an empty scene).
void distances(PointQueries& pq, const Vec3f* points, size_t n, float* out);
/// out[i] = 1 where points[i] is inside by `test` (nsamples: the parity test's rays, odd).
void inside(PointQueries& pq, Tracer& tracer, const Vec3f* points, size_t n, InsideTest test, uint32_t nsamples,
            uint8_t* out);
/// Distances, negative inside (Open3D's compute_signed_distance with the parity test).
void signed_distances(PointQueries& pq, Tracer& tracer, const Vec3f* points, size_t n, InsideTest test,
                      uint32_t nsamples, float* out);

/// Inside test by ray parity, as Open3D's compute_occupancy: from each point, `nsamples` rays (odd;
/// the first along a fixed skew direction, the others in directions drawn from a fixed seed) count
/// their crossings with `tracer`'s scene (Tracer::count_hits); a point is inside (1) when most
/// rays cross an odd number of times. Host arrays. Right for closed, non-intersecting meshes;
/// the winding number (PointQueries::winding_numbers > 0.5) also is for open or overlapping ones.
/// Throws cutrace::Error when nsamples is even or 0.
void parity_occupancy(Tracer& tracer, const Vec3f* points, size_t n, uint32_t nsamples, uint8_t* out);

}  // namespace cutrace
