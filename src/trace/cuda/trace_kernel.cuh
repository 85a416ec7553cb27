#pragma once
// The generic trace kernels of every structure: thread i traces ray i (megakernel), or a GPU-filling
// grid of persistent threads whose warps fetch 32 rays at a time from a global counter (Aila &
// Laine 2009); and the launcher that picks the organisation and the any-hit / statistics
// instantiation.
#include "cutrace/accel/leaf.h"
#include "cutrace/core/cuda/cuda_util.h"
#include "trace/cuda/launch.h"

namespace cutrace::cuda {

constexpr int kTraceBlock = 128;

template <class Accel, TriangleAlgo A, bool AnyHit, bool Stats>
__global__ void __launch_bounds__(kTraceBlock) trace_kernel(typename Accel::View view, const PackedPrim* prims, RebaseFrame rebase,
                                                             const Ray* rays, uint32_t n, Hit* hits, uint8_t* occ,
                                                             TraversalStats* stats) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  const Hit h = trace_ray<Accel, A, AnyHit, Stats>(view, prims, rebase, rays[i], Stats ? stats + i : nullptr);
  if (AnyHit) occ[i] = h.valid() ? 1 : 0;
  else hits[i] = h;
}

/// Persistent threads: each warp takes the next 32 rays (one atomic per warp) until none are left.
/// `next` must be 0 at launch.
template <class Accel, TriangleAlgo A, bool AnyHit>
__global__ void __launch_bounds__(kTraceBlock) trace_persistent_kernel(typename Accel::View view, const PackedPrim* prims,
                                                                        RebaseFrame rebase, const Ray* rays, uint32_t n, Hit* hits, uint8_t* occ,
                                                                        uint32_t* next) {
  const uint32_t lane = threadIdx.x & 31u;
  for (;;) {
    uint32_t base = 0;
    if (lane == 0) base = atomicAdd(next, 32u);
    base = __shfl_sync(0xffffffffu, base, 0);
    if (base >= n) return;
    const uint32_t i = base + lane;
    if (i < n) {
      const Hit h = trace_ray<Accel, A, AnyHit, false>(view, prims, rebase, rays[i], nullptr);
      if (AnyHit) occ[i] = h.valid() ? 1 : 0;
      else hits[i] = h;
    }
  }
}

template <class Accel, TriangleAlgo A>
void launch_trace_kernel(const typename Accel::View& view, const LaunchArgs& a, KernelInfo* info = nullptr) {
  const uint32_t blocks = (a.n + kTraceBlock - 1) / kTraceBlock;
  const bool any = a.occ != nullptr;
  const bool persistent = a.kernel == TraceKernel::Persistent && !a.stats;
  if (persistent) {
    const void* k = any ? reinterpret_cast<const void*>(trace_persistent_kernel<Accel, A, true>)
                        : reinterpret_cast<const void*>(trace_persistent_kernel<Accel, A, false>);
    if (info) return describe_kernel(k, kTraceBlock, any ? "trace, any hit, persistent threads" : "trace, closest hit, persistent threads", info);
    static const uint32_t grid = resident_blocks(k, kTraceBlock);
    check(cudaMemsetAsync(a.counter, 0, sizeof(uint32_t), a.stream), "resetting the ray counter");
    if (any) trace_persistent_kernel<Accel, A, true><<<grid, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.hits, a.occ, a.counter);
    else trace_persistent_kernel<Accel, A, false><<<grid, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.hits, a.occ, a.counter);
    check_launch("persistent trace kernel");
    return;
  }
  if (info) {
    const void* k = any ? reinterpret_cast<const void*>(trace_kernel<Accel, A, true, false>)
                        : reinterpret_cast<const void*>(trace_kernel<Accel, A, false, false>);
    return describe_kernel(k, kTraceBlock, any ? "trace, any hit, thread per ray" : "trace, closest hit, thread per ray", info);
  }
  if (any && a.stats) trace_kernel<Accel, A, true, true><<<blocks, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.hits, a.occ, a.stats);
  else if (any) trace_kernel<Accel, A, true, false><<<blocks, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.hits, a.occ, a.stats);
  else if (a.stats) trace_kernel<Accel, A, false, true><<<blocks, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.hits, a.occ, a.stats);
  else trace_kernel<Accel, A, false, false><<<blocks, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.hits, a.occ, a.stats);
  check_launch("trace kernel");
}

}  // namespace cutrace::cuda
