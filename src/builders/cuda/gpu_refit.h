#pragma once
// GPU refit of the binary BVH (bvh, bvh-stackless) in device memory: builders/refit.h's steps as
// kernels — the gather of the moved records, one thread per leaf going up with an arrival counter
// per node (the LBVH builder's pass), and the SAH cost summed on the device.
#include <vector>

#include "builders/accel_refit.h"
#include "cutrace/accel/bvh.h"
#include "cutrace/core/cuda/cuda_util.h"

namespace cutrace::cuda {

/// The topology on the device (uploaded once) and the scratch of the refits of one structure.
class DeviceBvhRefit {
 public:
  explicit DeviceBvhRefit(const RefitTopology& topo);

  /// Refits the `num_nodes` nodes at d_nodes over the records at d_prims (both device memory,
  /// the structure's order) after uploading `by_id` (id order) and gathering it into d_prims.
  /// Returns the SAH cost (normalised as at build); *root is the root's new box, *kernel_ms the
  /// time of the refit kernels (CUDA events; the upload of by_id is not counted).
  double run(BvhNode* d_nodes, uint32_t num_nodes, PackedPrim* d_prims, const std::vector<PackedPrim>& by_id, Aabb* root,
             double* kernel_ms);

 private:
  DeviceBuffer<uint32_t> parent_, leaves_, arrivals_;
  DeviceBuffer<PackedPrim> by_id_;
  DeviceBuffer<double> cost_;
};

}  // namespace cutrace::cuda
