#pragma once
// Internal: the point-query engines behind cutrace::PointQueries, one per device, over the same
// BVH and winding data (built on the host).
#include <memory>
#include <vector>

#include "cutrace/accel/winding_number.h"
#include "cutrace/builders/builder.h"
#include "cutrace/trace/point_queries.h"

namespace cutrace {

/// A built point BVH (binary, depth-first, bvh.h) and its winding-number nodes.
struct PointData {
  BuiltAccel bvh;
  std::vector<WindingNode> winding;
};

class PointEngine {
 public:
  virtual ~PointEngine() = default;
  /// on_device: the arrays are device memory (CUDA only); otherwise host memory.
  virtual void closest(const Vec3f* p, size_t n, PointHit* out, bool on_device, void* stream, TraceTiming& t) = 0;
  virtual void winding(const Vec3f* p, size_t n, float* out, float beta, bool on_device, void* stream,
                       TraceTiming& t) = 0;
  virtual size_t bytes() const = 0;
};

std::unique_ptr<PointEngine> make_cpu_point_engine(PointData data, unsigned threads);
/// Throws cutrace::Error in a build without CUDA.
std::unique_ptr<PointEngine> make_cuda_point_engine(PointData data, int device);

}  // namespace cutrace
