#pragma once
// The lecture's three brute-force thread mappings as CUDA kernels. Each writes either Hit
// records (closest hit) or occlusion bytes (any hit). The per-primitive test is the shared leaf
// functor (accel/leaf.h); only the distribution of work over threads differs.
#include <cuda_runtime.h>

#include "cutrace/accel/brute_force.h"

namespace cutrace::cuda {

/// Threads per block for the brute-force kernels (the tile of SharedTriangles is one block).
constexpr int kBruteBlock = 128;

template <bool AnyHit>
__device__ __forceinline__ void write_result(const Hit& h, uint32_t i, Hit* hits, uint8_t* occ) {
  if (AnyHit) occ[i] = h.valid() ? 1 : 0;
  else hits[i] = h;
}

/// 1. Own ray, own triangle loop: thread i traces ray i against every primitive.
template <TriangleAlgo A, bool AnyHit>
__global__ void __launch_bounds__(kBruteBlock) brute_ray_per_thread(PrimitiveView p, const Ray* rays, uint32_t n, Hit* hits, uint8_t* occ) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  write_result<AnyHit>(brute_force_trace<A, AnyHit>(p, rays[i]), i, hits, occ);
}

/// 2. Own ray, shared triangles: the block loads a tile of kBruteBlock primitives into shared
/// memory, synchronises, and every thread tests its ray against the whole tile.
template <TriangleAlgo A, bool AnyHit>
__global__ void __launch_bounds__(kBruteBlock) brute_shared_triangles(PrimitiveView p, const Ray* rays, uint32_t n, Hit* hits, uint8_t* occ) {
  __shared__ float4 tile_words[kBruteBlock * 3];  // raw words: PackedPrim has constructors
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  Ray ray{Vec3f(), 1.f, Vec3f(0.f, 0.f, 1.f), 0.f};  // inactive threads: an invalid ray
  if (i < n) ray = rays[i];
  const bool active = ray_is_valid(ray);
  const float shift = active ? rebase_ray(p.rebase, ray) : 0.f;
  PrimLeaf<A, AnyHit, false> leaf(reinterpret_cast<const PackedPrim*>(tile_words), ray);
  Hit hit = miss_hit();
  hit.t = active ? ray.tmax : 0.f;
  bool done = !active;
  for (uint32_t base = 0; base < p.num_prims; base += kBruteBlock) {
    if (__syncthreads_and(done)) break;  // every ray of the block has its answer
    const uint32_t k = base + threadIdx.x;
    if (k < p.num_prims) {
      const float4* src = reinterpret_cast<const float4*>(p.prims + k);
      for (int w = 0; w < 3; ++w) tile_words[threadIdx.x * 3 + w] = __ldg(src + w);
    }
    __syncthreads();
    if (!done && leaf.range(0, min(uint32_t(kBruteBlock), p.num_prims - base), hit) && AnyHit) done = true;
  }
  if (i >= n) return;
  if (!hit.valid()) hit = miss_hit();
  else hit.t = unrebase_t(hit.t, shift);
  write_result<AnyHit>(hit, i, hits, occ);
}

__device__ __forceinline__ void hit_min(Hit& a, const Hit& b) {
  if (hit_is_closer(b.t, b.prim, a)) a = b;
}

/// 3. Shared ray, own triangle: a block takes one ray at a time (grid-stride over rays), thread
/// k tests primitives k, k + blockDim, …, and a warp-shuffle + shared-memory min-reduction over
/// (t, prim) gives the nearest hit. Any-hit blocks stop as soon as one thread hits.
template <TriangleAlgo A, bool AnyHit>
__global__ void __launch_bounds__(kBruteBlock) brute_ray_per_block(PrimitiveView p, const Ray* rays, uint32_t n, Hit* hits, uint8_t* occ) {
  __shared__ Hit warp_best[kBruteBlock / 32];
  constexpr uint32_t kAnyHitPoll = 16;  // primitives per thread between block-wide "anyone hit?" votes
  for (uint32_t r = blockIdx.x; r < n; r += gridDim.x) {
    Ray ray = rays[r];
    Hit hit = miss_hit();
    float shift = 0.f;
    if (ray_is_valid(ray)) {  // uniform over the block
      shift = rebase_ray(p.rebase, ray);
      hit.t = ray.tmax;
      PrimLeaf<A, AnyHit, false> leaf(p.prims, ray);
      constexpr uint32_t kChunk = AnyHit ? kBruteBlock * kAnyHitPoll : 0xFFFFFFFFu;
      bool found = false;
      for (uint32_t base = 0; base < p.num_prims; base += kChunk) {
        const uint32_t end = AnyHit ? min(p.num_prims, base + kChunk) : p.num_prims;
        for (uint32_t k = base + threadIdx.x; k < end && !(AnyHit && found); k += kBruteBlock)
          found |= leaf.test(load_prim(p.prims, k), hit);
        if (AnyHit && __syncthreads_or(found)) break;
        if (!AnyHit) break;
      }
    }
    if (!hit.valid()) hit = miss_hit();
    // block min-reduction over (t, prim): shuffle within warps, then across warps
    for (int off = 16; off > 0; off >>= 1) {
      Hit o;
      o.t = __shfl_down_sync(0xffffffffu, hit.t, off);
      o.prim = __shfl_down_sync(0xffffffffu, hit.prim, off);
      o.u = __shfl_down_sync(0xffffffffu, hit.u, off);
      o.v = __shfl_down_sync(0xffffffffu, hit.v, off);
      hit_min(hit, o);
    }
    if ((threadIdx.x & 31) == 0) warp_best[threadIdx.x >> 5] = hit;
    __syncthreads();
    if (threadIdx.x == 0) {
      Hit best = warp_best[0];
      for (int w = 1; w < kBruteBlock / 32; ++w) hit_min(best, warp_best[w]);
      if (best.valid()) best.t = unrebase_t(best.t, shift);
      write_result<AnyHit>(best, r, hits, occ);
    }
    __syncthreads();
  }
}

}  // namespace cutrace::cuda
