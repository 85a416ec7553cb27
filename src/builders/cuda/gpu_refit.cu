// GPU refit of the binary BVH (gpu_refit.h): the per-element steps of builders/refit.h as kernels.
#include "builders/cuda/gpu_refit.h"

#include <algorithm>

#include "cutrace/builders/refit.h"
#include "cutrace/core/cuda/for_each.cuh"

namespace cutrace::cuda {
namespace {

__global__ void k_gather(uint32_t n, PackedPrim* prims, const PackedPrim* by_id) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i < n) refit_gather(i, prims, by_id);
}

__global__ void k_refit(const uint32_t* leaves, uint32_t m, BvhNode* nodes, const PackedPrim* prims, const uint32_t* parent,
                        uint32_t* arrivals) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i < m) bvh_refit_from_leaf(leaves[i], nodes, prims, parent, ArriveAtomic{arrivals, 0});
}

/// Σ bvh_sah_term over the nodes: a warp sum per 32 nodes, one atomic per warp.
__global__ void k_sah(const BvhNode* nodes, uint32_t n, double* sum) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  double x = i < n ? bvh_sah_term(nodes[i]) : 0.0;
  for (int d = 16; d > 0; d /= 2) x += __shfl_down_sync(0xffffffffu, x, d);
  if ((threadIdx.x & 31u) == 0 && x != 0.0) atomicAdd(sum, x);
}

}  // namespace

DeviceBvhRefit::DeviceBvhRefit(const RefitTopology& topo) {
  parent_ = to_device(topo.parent, "BVH refit: parents");
  leaves_ = to_device(topo.starts, "BVH refit: leaves");
  arrivals_.allocate(std::max<size_t>(1, topo.parent.size()), "BVH refit: arrival counters");
  cost_.allocate(1, "BVH refit: SAH cost");
}

double DeviceBvhRefit::run(BvhNode* d_nodes, uint32_t num_nodes, PackedPrim* d_prims, const std::vector<PackedPrim>& by_id,
                           Aabb* root, double* kernel_ms) {
  *kernel_ms = 0.0;
  *root = Aabb{};
  if (num_nodes == 0) return 0.0;
  const uint32_t n = uint32_t(by_id.size()), m = uint32_t(leaves_.size());
  by_id_.reserve(n, "BVH refit: moved primitives");
  by_id_.upload(by_id.data(), n);
  EventTimer timer;
  timer.start(nullptr);
  if (n) k_gather<<<blocks_for(n), kBlock>>>(n, d_prims, by_id_.get());
  check(cudaMemsetAsync(arrivals_.get(), 0, arrivals_.bytes(), nullptr), "BVH refit: resetting the counters");
  if (m) k_refit<<<blocks_for(m), kBlock>>>(leaves_.get(), m, d_nodes, d_prims, parent_.get(), arrivals_.get());
  check(cudaMemsetAsync(cost_.get(), 0, sizeof(double), nullptr), "BVH refit: resetting the cost");
  k_sah<<<blocks_for(num_nodes), kBlock>>>(d_nodes, num_nodes, cost_.get());
  *kernel_ms = timer.stop(nullptr);
  check_launch("BVH refit");
  double sum = 0.0;
  BvhNode top;
  check(cudaMemcpy(&sum, cost_.get(), sizeof(double), cudaMemcpyDeviceToHost), "BVH refit: reading the cost");
  check(cudaMemcpy(&top, d_nodes, sizeof(BvhNode), cudaMemcpyDeviceToHost), "BVH refit: reading the root");
  *root = top.box();
  const double area = top.box().area();
  return area > 0.0 ? sum / area : 0.0;
}

}  // namespace cutrace::cuda
