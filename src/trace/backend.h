#pragma once
// Internal backend interface behind cutrace::Tracer; one implementation per device.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "cutrace/trace/tracer.h"

namespace cutrace {

class Backend {
 public:
  virtual ~Backend() = default;
  /// Host arrays (the CUDA backend stages them through device buffers).
  virtual void trace(bool any_hit, const Ray* rays, size_t n, Hit* hits, uint8_t* occ, TraversalStats* stats,
                     TraceTiming& timing) = 0;
  /// Device arrays (CUDA only).
  virtual void trace_device(bool any_hit, const Ray* d_rays, size_t n, Hit* d_hits, uint8_t* d_occ,
                            TraversalStats* d_stats, void* stream, TraceTiming& timing) = 0;
  virtual size_t accel_bytes() const = 0;
  virtual const AccelBuildStats& build_stats() const = 0;
  virtual KernelInfo kernel_info(bool any_hit) const = 0;
  /// TraceOptions::image_width for the next queries (the CPU backend ignores it).
  virtual void set_image_width(uint32_t width) = 0;
};

std::unique_ptr<Backend> make_cpu_backend(BuiltAccel built, const TraceOptions& opt);
/// Throws cutrace::Error when CUDA is not usable (or the build has no CUDA).
std::unique_ptr<Backend> make_cuda_backend(BuiltAccel built, const TraceOptions& opt);
/// Builds opt.accel on the GPU (builds_on_device(opt)) over `prims` (id order) and traces there.
std::unique_ptr<Backend> make_cuda_backend_built_on_device(std::vector<PackedPrim> prims, const TraceOptions& opt);

/// Whether a CUDA Tracer builds its structure on the GPU: bvh, bvh-stackless and cwbvh with the
/// lbvh or ploc builder.
inline bool builds_on_device(const TraceOptions& opt) {
  const bool binary = opt.accel == AccelKind::Bvh || opt.accel == AccelKind::BvhStackless || opt.accel == AccelKind::Cwbvh;
  return opt.device == DeviceKind::Cuda && binary && opt.build.bvh_builder != BvhBuilder::Sah;
}

}  // namespace cutrace
