// The brute-force launches: the lecture's three thread mappings, and the per-ray statistics path.
#include "cutrace/accel/dispatch.h"
#include "trace/cuda/brute_force_kernels.cuh"
#include "trace/cuda/trace_kernel.cuh"

namespace cutrace::cuda {

void launch_brute(BruteMapping mapping, TriangleAlgo algo, const LaunchArgs& a, uint32_t persistent_blocks,
                  KernelInfo* info) {
  const PrimitiveView view{a.prims, a.num_prims, a.rebase};
  dispatch_triangle_algo(algo, [&](auto tag) {
    constexpr TriangleAlgo A = decltype(tag)::value;
    if (a.stats) {  // statistics are counted on the one-thread-per-ray mapping
      launch_trace_kernel<BruteForceAccel, A>(BruteForceAccel::View{a.num_prims}, a, info);
      return;
    }
    const uint32_t blocks = (a.n + kBruteBlock - 1) / kBruteBlock;
    auto go = [&](auto any_tag) {
      constexpr bool AnyHit = decltype(any_tag)::value;
      if (info) {
        const void* k = mapping == BruteMapping::RayPerThread ? reinterpret_cast<const void*>(brute_ray_per_thread<A, AnyHit>)
                      : mapping == BruteMapping::SharedTriangles ? reinterpret_cast<const void*>(brute_shared_triangles<A, AnyHit>)
                                                                 : reinterpret_cast<const void*>(brute_ray_per_block<A, AnyHit>);
        return describe_kernel(k, kBruteBlock, to_string(mapping), info);
      }
      switch (mapping) {
        case BruteMapping::RayPerThread:
          brute_ray_per_thread<A, AnyHit><<<blocks, kBruteBlock, 0, a.stream>>>(view, a.rays, a.n, a.hits, a.occ);
          break;
        case BruteMapping::SharedTriangles:
          brute_shared_triangles<A, AnyHit><<<blocks, kBruteBlock, 0, a.stream>>>(view, a.rays, a.n, a.hits, a.occ);
          break;
        case BruteMapping::RayPerBlock:
          brute_ray_per_block<A, AnyHit><<<std::min(a.n, persistent_blocks), kBruteBlock, 0, a.stream>>>(view, a.rays, a.n,
                                                                                                          a.hits, a.occ);
          break;
      }
    };
    if (a.any_hit) go(std::true_type{});
    else go(std::false_type{});
    if (!info) check_launch("brute-force trace kernel");
  });
}

}  // namespace cutrace::cuda
