#pragma once
// Kernel launchers of the CUDA backend, one translation unit per structure (bounded compile time).
#include <cuda_runtime.h>

#include "cutrace/accel/leaf.h"
#include "cutrace/trace/tracer.h"

namespace cutrace::cuda {

/// Arguments every trace launch takes: any_hit says which query, and hits (closest hit) or occ
/// (any hit) is its output.
struct LaunchArgs {
  const PackedPrim* prims;
  uint32_t num_prims;
  const Ray* rays;
  uint32_t n;
  Hit* hits;
  uint8_t* occ;
  TraversalStats* stats;  ///< per-ray counters, or null
  cudaStream_t stream;
  TraceKernel kernel = TraceKernel::Megakernel;  ///< kernel organisation (statistics: always megakernel)
  uint32_t* counter = nullptr;                   ///< persistent kernels: two device words, the 64-bit ray fetch counter
  RebaseFrame rebase;                            ///< far origins are re-based against this box (accel/rebase.h)
  uint32_t image_width = 0;                      ///< TraceOptions::image_width: 8×4 tiles per warp (trace/tile_order.h)
  bool any_hit = false;                          ///< any-hit query (occ) rather than closest hit (hits)
};

/// Blocks of `block` threads that fill the GPU once with `kernel` (SMs × resident blocks per SM).
uint32_t resident_blocks(const void* kernel, int block);

/// The lecture's three brute-force mappings (brute_force_launch.cu), any triangle test. With
/// `info`, nothing is launched: the kernel that would be is described instead.
void launch_brute(BruteMapping mapping, TriangleAlgo algo, const LaunchArgs& a, uint32_t persistent_blocks,
                  KernelInfo* info = nullptr);

/// Structure Accel's traversal (watertight test), one thread per ray: a thread per ray of the
/// batch (megakernel), or persistent threads fetching rays (a.kernel, a.counter). Instantiated in the
/// structure's own .cu file (trace_<structure>.cu). With `info`, describes instead of launching.
template <class Accel>
void launch_accel(const typename Accel::View& view, const LaunchArgs& a, KernelInfo* info = nullptr);

/// Fills `info` from the CUDA attribute and occupancy APIs for `kernel` launched with `block` threads.
void describe_kernel(const void* kernel, int block, const char* name, KernelInfo* info);

}  // namespace cutrace::cuda
