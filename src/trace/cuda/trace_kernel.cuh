#pragma once
// The generic trace kernels of every structure: thread i traces ray i (megakernel), or a GPU-filling
// grid of persistent threads whose warps fetch 32 rays at a time from a global counter (Aila &
// Laine 2009); and the launcher that picks the organisation and the any-hit / statistics
// instantiation.
#include "cutrace/accel/leaf.h"
#include "cutrace/trace/tile_order.h"
#include "cutrace/core/cuda/cuda_util.h"
#include "trace/cuda/launch.h"

namespace cutrace::cuda {

constexpr int kTraceBlock = 128;
/// The trace kernels' `__launch_bounds__`: the block size only, unless a build sets
/// -DCUTRACE_TRACE_MIN_BLOCKS=N (resident blocks per SM; ptxas caps registers to fit) to measure
/// an occupancy/register trade (docs/benchmarks.md). Not `(kTraceBlock, 1)` by default: naming a
/// minimum of one block tells ptxas occupancy does not matter, and it spent 96 registers on the
/// CWBVH kernels and 64 on the BVH ones where the block size alone gives 64–72 and 54–56 (ptxas -v, sm_90).
#ifdef CUTRACE_TRACE_MIN_BLOCKS
#define CUTRACE_TRACE_BOUNDS __launch_bounds__(kTraceBlock, CUTRACE_TRACE_MIN_BLOCKS)
#else
#define CUTRACE_TRACE_BOUNDS __launch_bounds__(kTraceBlock)
#endif

template <class Accel, TriangleAlgo A, bool AnyHit, bool Stats>
__global__ void CUTRACE_TRACE_BOUNDS trace_kernel(typename Accel::View view, const PackedPrim* prims, RebaseFrame rebase,
                                                             const Ray* rays, uint32_t n, uint32_t image_width, Hit* hits,
                                                             uint8_t* occ, TraversalStats* stats) {
  uint32_t i;
  if (!tile_order_ray(uint64_t(blockIdx.x) * blockDim.x + threadIdx.x, n, image_width, &i)) return;
  const Hit h = trace_ray<Accel, A, AnyHit, Stats>(view, prims, rebase, rays[i], Stats ? stats + i : nullptr);
  if (AnyHit) occ[i] = h.valid() ? 1 : 0;
  else hits[i] = h;
}

/// Persistent threads: each warp takes the next 32 rays (one atomic per warp) until none are left.
/// `next` must be 0 at launch.
template <class Accel, TriangleAlgo A, bool AnyHit>
__global__ void CUTRACE_TRACE_BOUNDS trace_persistent_kernel(typename Accel::View view, const PackedPrim* prims,
                                                                        RebaseFrame rebase, const Ray* rays, uint32_t n, uint32_t image_width,
                                                                        Hit* hits, uint8_t* occ, unsigned long long* next) {
  const uint32_t lane = threadIdx.x & 31u;
  const uint64_t slots = tile_order_slots(n, image_width);
  for (;;) {
    unsigned long long base = 0;
    if (lane == 0) base = atomicAdd(next, 32ull);
    base = __shfl_sync(0xffffffffu, base, 0);
    if (base >= slots) return;
    uint32_t i;
    if (tile_order_ray(base + lane, n, image_width, &i)) {
      const Hit h = trace_ray<Accel, A, AnyHit, false>(view, prims, rebase, rays[i], nullptr);
      if (AnyHit) occ[i] = h.valid() ? 1 : 0;
      else hits[i] = h;
    }
  }
}

template <class Accel, TriangleAlgo A>
void launch_trace_kernel(const typename Accel::View& view, const LaunchArgs& a, KernelInfo* info = nullptr) {
  const uint32_t blocks = uint32_t((tile_order_slots(a.n, a.image_width) + kTraceBlock - 1) / kTraceBlock);
  const bool any = a.any_hit;
  const bool persistent = a.kernel == TraceKernel::Persistent && !a.stats;
  if (persistent) {
    const void* k = any ? reinterpret_cast<const void*>(trace_persistent_kernel<Accel, A, true>)
                        : reinterpret_cast<const void*>(trace_persistent_kernel<Accel, A, false>);
    if (info) return describe_kernel(k, kTraceBlock, any ? "trace, any hit, persistent threads" : "trace, closest hit, persistent threads", info);
    static const uint32_t grid = resident_blocks(k, kTraceBlock);
    auto* counter = reinterpret_cast<unsigned long long*>(a.counter);
    check(cudaMemsetAsync(counter, 0, sizeof(*counter), a.stream), "resetting the ray counter");
    if (any) trace_persistent_kernel<Accel, A, true><<<grid, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.image_width, a.hits, a.occ, counter);
    else trace_persistent_kernel<Accel, A, false><<<grid, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.image_width, a.hits, a.occ, counter);
    check_launch("persistent trace kernel");
    return;
  }
  if (info) {
    const void* k = any ? reinterpret_cast<const void*>(trace_kernel<Accel, A, true, false>)
                        : reinterpret_cast<const void*>(trace_kernel<Accel, A, false, false>);
    return describe_kernel(k, kTraceBlock, any ? "trace, any hit, thread per ray" : "trace, closest hit, thread per ray", info);
  }
  if (any && a.stats) trace_kernel<Accel, A, true, true><<<blocks, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.image_width, a.hits, a.occ, a.stats);
  else if (any) trace_kernel<Accel, A, true, false><<<blocks, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.image_width, a.hits, a.occ, a.stats);
  else if (a.stats) trace_kernel<Accel, A, false, true><<<blocks, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.image_width, a.hits, a.occ, a.stats);
  else trace_kernel<Accel, A, false, false><<<blocks, kTraceBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.n, a.image_width, a.hits, a.occ, a.stats);
  check_launch("trace kernel");
}

}  // namespace cutrace::cuda
