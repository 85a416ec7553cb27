#pragma once
// The wavefront organisation of a BVH query (wavefront.cu): per-ray state and ray queues in device
// memory, kept by the backend between queries and grown as needed.
#include <cstdint>

#include "cutrace/accel/bvh.h"
#include "cutrace/core/cuda/cuda_util.h"
#include "trace/cuda/launch.h"

namespace cutrace::cuda {

struct WavefrontBuffers {
  DeviceBuffer<uint32_t> node, sp, leaf;        ///< per ray: resume node, stack size, leaf to intersect
  DeviceBuffer<uint32_t> stack_nodes;           ///< entries × rays (entry-major)
  DeviceBuffer<float> stack_ts;
  DeviceBuffer<uint32_t> active[2], leaf_queue; ///< ray queues: active rays (ping-pong), rays at a leaf
  DeviceBuffer<uint32_t> counters;              ///< [0..1] active counts, [2..3] leaf-queue counts, [4] scratch
  size_t rays = 0;
  uint32_t entries = 0;
  /// Room for `n` rays with `stack_entries` entries each (OutOfMemoryError when it does not fit).
  void reserve(size_t n, uint32_t stack_entries);
};

/// Runs the query as alternating traversal and intersection kernels until no ray is active. With
/// `info`, describes the traversal kernel instead of launching.
void launch_bvh_wavefront(const BvhView& view, const LaunchArgs& a, WavefrontBuffers& buf, uint32_t stack_entries,
                          KernelInfo* info = nullptr);

}  // namespace cutrace::cuda
