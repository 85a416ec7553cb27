// The wavefront organisation of a BVH query: traversal and intersection as separate kernels with
// ray queues between them (accel/bvh_wavefront.h holds the two stages, shared with the CPU).
//
//   init:          every ray's state (resume at the root, empty stack, running hit); all rays active
//   traverse k:    each active ray advances to its next leaf → leaf queue, or finishes → its result
//   intersect k:   each queued ray tests its leaf's primitives → active again (any hit: done on a hit)
//
// Queue counts stay on the device: stage kernels run a grid-stride loop up to the count they read,
// and appends are warp-aggregated (one atomic per warp). Counter use is staggered so no kernel
// clears a count another kernel of the same step still reads: traverse k reads active[k%2] and
// clears active[(k+1)%2]; intersect k reads leaf[k%2], appends to active[(k+1)%2] and clears
// leaf[(k+1)%2]. The host checks the active count every kCheckEvery steps.
#include <algorithm>

#include "cutrace/accel/bvh_wavefront.h"
#include "trace/cuda/wavefront.h"

namespace cutrace::cuda {
namespace {

constexpr int kWfBlock = 128;
constexpr int kCheckEvery = 8;

/// Slot for this thread in a queue when `pred`; every lane of the warp must call it together.
__device__ __forceinline__ uint32_t warp_append(uint32_t* counter, bool pred) {
  const uint32_t lane = threadIdx.x & 31u;
  const uint32_t ballot = __ballot_sync(0xffffffffu, pred);
  uint32_t base = 0;
  if (lane == 0 && ballot) base = atomicAdd(counter, uint32_t(__popc(ballot)));
  base = __shfl_sync(0xffffffffu, base, 0);
  return base + uint32_t(__popc(ballot & ((1u << lane) - 1u)));
}

struct WfState {
  uint32_t* node;
  uint32_t* sp;
  uint32_t* leaf;
  WavefrontStack stack;
};

template <bool AnyHit>
__global__ void __launch_bounds__(kWfBlock) wf_init(RebaseFrame rebase, const Ray* rays, uint32_t n, Hit* hits, WfState st,
                                                     uint32_t* active, uint32_t* counters) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i == 0) {
    counters[0] = n;
    counters[1] = counters[2] = counters[3] = 0;
  }
  if (i >= n) return;
  st.node[i] = kWavefrontStart;
  st.sp[i] = 0;
  active[i] = i;
  if (!AnyHit) {
    Hit h = miss_hit();
    float shift;
    h.t = rebased(rebase, rays[i], &shift).tmax;
    hits[i] = h;
  }
}

template <bool AnyHit>
__global__ void __launch_bounds__(kWfBlock) wf_traverse(BvhView view, RebaseFrame rebase, const Ray* rays, Hit* hits, uint8_t* occ, WfState st,
                                                         const uint32_t* in, const uint32_t* in_count, uint32_t* out,
                                                         uint32_t* out_count, uint32_t* clear) {
  if (blockIdx.x == 0 && threadIdx.x == 0) *clear = 0;
  const uint32_t count = *in_count;
  for (uint32_t base = blockIdx.x * blockDim.x; base < count; base += gridDim.x * blockDim.x) {
    const uint32_t k = base + threadIdx.x;
    bool at_leaf = false;
    uint32_t r = 0;
    if (k < count) {
      r = in[k];
      float shift;
      const Ray ray = rebased(rebase, rays[r], &shift);
      if (!ray_is_valid(ray)) {
        if (AnyHit) occ[r] = 0;
        else hits[r] = miss_hit();
      } else {
        uint32_t node = st.node[r], sp = st.sp[r], leaf = 0;
        const float t = AnyHit ? ray.tmax : hits[r].t;
        at_leaf = bvh_wavefront_traverse(view, ray, t, r, node, sp, st.stack, &leaf);
        if (at_leaf) {
          st.node[r] = node;
          st.sp[r] = sp;
          st.leaf[r] = leaf;
        } else if (AnyHit) {
          occ[r] = 0;
        } else {
          Hit h = hits[r];
          h.t = h.valid() ? unrebase_t(h.t, shift) : INFINITY;
          hits[r] = h;
        }
      }
    }
    const uint32_t slot = warp_append(out_count, at_leaf);
    if (at_leaf) out[slot] = r;
  }
}

template <bool AnyHit>
__global__ void __launch_bounds__(kWfBlock) wf_intersect(BvhView view, const PackedPrim* prims, RebaseFrame rebase, const Ray* rays, Hit* hits,
                                                          uint8_t* occ, WfState st, const uint32_t* in, const uint32_t* in_count,
                                                          uint32_t* out, uint32_t* out_count, uint32_t* clear) {
  if (blockIdx.x == 0 && threadIdx.x == 0) *clear = 0;
  const uint32_t count = *in_count;
  for (uint32_t base = blockIdx.x * blockDim.x; base < count; base += gridDim.x * blockDim.x) {
    const uint32_t k = base + threadIdx.x;
    bool again = false;
    uint32_t r = 0;
    if (k < count) {
      r = in[k];
      float shift;
      const Ray ray = rebased(rebase, rays[r], &shift);
      if (AnyHit) {
        Hit h = miss_hit();
        h.t = ray.tmax;
        if (bvh_wavefront_intersect<true>(view, prims, ray, st.leaf[r], h)) occ[r] = 1;
        else again = true;
      } else {
        Hit h = hits[r];
        if (bvh_wavefront_intersect<false>(view, prims, ray, st.leaf[r], h)) hits[r] = h;
        again = true;
      }
    }
    const uint32_t slot = warp_append(out_count, again);
    if (again) out[slot] = r;
  }
}

template <bool AnyHit>
void run(const BvhView& view, const LaunchArgs& a, WavefrontBuffers& b) {
  const WfState st{b.node.get(), b.sp.get(), b.leaf.get(), WavefrontStack{b.stack_nodes.get(), b.stack_ts.get(), a.n}};
  uint32_t* c = b.counters.get();
  wf_init<AnyHit><<<(a.n + kWfBlock - 1) / kWfBlock, kWfBlock, 0, a.stream>>>(a.rebase, a.rays, a.n, a.hits, st, b.active[0].get(), c);
  check_launch("wavefront init kernel");
  static const uint32_t grid_t = resident_blocks(reinterpret_cast<const void*>(wf_traverse<AnyHit>), kWfBlock);
  static const uint32_t grid_i = resident_blocks(reinterpret_cast<const void*>(wf_intersect<AnyHit>), kWfBlock);
  for (uint32_t step = 0;; ++step) {
    const uint32_t p = step & 1u, q = p ^ 1u;
    wf_traverse<AnyHit><<<grid_t, kWfBlock, 0, a.stream>>>(view, a.rebase, a.rays, a.hits, a.occ, st, b.active[p].get(), c + p,
                                                           b.leaf_queue.get(), c + 2 + p, c + q);
    wf_intersect<AnyHit><<<grid_i, kWfBlock, 0, a.stream>>>(view, a.prims, a.rebase, a.rays, a.hits, a.occ, st, b.leaf_queue.get(),
                                                            c + 2 + p, b.active[q].get(), c + q, c + 2 + q);
    if ((step + 1) % kCheckEvery == 0) {
      check_launch("wavefront stage kernels");
      uint32_t left = 0;
      check(cudaMemcpyAsync(&left, c + q, sizeof left, cudaMemcpyDeviceToHost, a.stream), "reading the active-ray count");
      check(cudaStreamSynchronize(a.stream), "wavefront step");
      if (left == 0) break;
    }
  }
}

}  // namespace

void WavefrontBuffers::reserve(size_t n, uint32_t stack_entries) {
  if (n <= rays && stack_entries <= entries) return;
  const size_t m = std::max(n, rays);
  const uint32_t e = std::max(stack_entries, entries);
  node.allocate(m, "wavefront ray states");
  sp.allocate(m, "wavefront ray states");
  leaf.allocate(m, "wavefront ray states");
  stack_nodes.allocate(m * e, "wavefront traversal stacks");
  stack_ts.allocate(m * e, "wavefront traversal stacks");
  active[0].allocate(m, "wavefront ray queues");
  active[1].allocate(m, "wavefront ray queues");
  leaf_queue.allocate(m, "wavefront ray queues");
  counters.allocate(8, "wavefront queue counters");
  rays = m;
  entries = e;
}

void launch_bvh_wavefront(const BvhView& view, const LaunchArgs& a, WavefrontBuffers& buf, uint32_t stack_entries,
                          KernelInfo* info) {
  const bool any = a.any_hit;
  if (info) {
    const void* k = any ? reinterpret_cast<const void*>(wf_traverse<true>) : reinterpret_cast<const void*>(wf_traverse<false>);
    return describe_kernel(k, kWfBlock, any ? "wavefront traversal stage, any hit (+ intersection stage)"
                                            : "wavefront traversal stage, closest hit (+ intersection stage)", info);
  }
  if (a.n == 0) return;
  buf.reserve(a.n, stack_entries);
  if (any) run<true>(view, a, buf);
  else run<false>(view, a, buf);
  check_launch("wavefront stage kernels");
}

}  // namespace cutrace::cuda
