// GPU LBVH and PLOC builds: each step of lbvh.h / ploc.h as a kernel over its elements, CUB for
// the radix sort and the prefix sums. The order of steps is the host build's (lbvh_builder.cpp),
// and every step computes the same values (no fma contraction, exact min/max, integer scans), so
// the nodes are the host's node for node.
#include "builders/cuda/gpu_bvh_builder.h"

#include <cub/cub.cuh>

#include <algorithm>
#include <chrono>
#include <cstdio>

#include "builders/cwbvh_builder.h"
#include "builders/lbvh_builder.h"
#include "cutrace/builders/lbvh.h"
#include "cutrace/builders/ploc.h"

namespace cutrace::cuda {
namespace {

constexpr int kBlock = 256;
constexpr int kPlocTile = kBlock + 2 * int(kPlocRadius);
constexpr int kPlocItersPerCheck = 4;  // clustering iterations between reads of the cluster count

uint32_t blocks_for(size_t n) { return uint32_t((n + kBlock - 1) / kBlock); }

/// Build state in device memory: centroid bounds (order-preserving integer encoding), clustering
/// progress.
struct BuildState {
  uint32_t bounds[6];  ///< min x, y, z, max x, y, z
  uint32_t clusters;   ///< PLOC: clusters left
  uint32_t next_node;  ///< PLOC: next inner node id
  uint32_t iterations; ///< PLOC: iterations that merged
  uint32_t pad;
};

__device__ uint32_t float_to_ordered(float f) {
  const uint32_t u = __float_as_uint(f);
  return (u & 0x80000000u) ? ~u : (u | 0x80000000u);
}
__device__ float ordered_to_float(uint32_t u) { return __uint_as_float((u & 0x80000000u) ? (u & 0x7FFFFFFFu) : ~u); }

__device__ Aabb decode_bounds(const BuildState& s) {
  Aabb b;
  b.lo = Vec3f(ordered_to_float(s.bounds[0]), ordered_to_float(s.bounds[1]), ordered_to_float(s.bounds[2]));
  b.hi = Vec3f(ordered_to_float(s.bounds[3]), ordered_to_float(s.bounds[4]), ordered_to_float(s.bounds[5]));
  return b;
}

__global__ void k_init_state(BuildState* s, uint32_t n) {
  for (int a = 0; a < 3; ++a) {
    s->bounds[a] = float_to_ordered(INFINITY);
    s->bounds[3 + a] = float_to_ordered(-INFINITY);
  }
  s->clusters = n;
  s->next_node = n;
  s->iterations = 0;
  s->pad = 0;
}

/// Primitive boxes, and the bounds of the centroids of the non-empty ones (block reduction, then
/// one atomic per block and component: min/max are exact, so the order does not matter).
__global__ void k_boxes(const PackedPrim* prims, uint32_t n, Aabb* boxes, BuildState* s) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  float v[6] = {INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
  if (i < n) {
    const Aabb b = prim_build_box(prims[i]);
    boxes[i] = b;
    if (!b.empty()) {
      const Vec3f c = b.center();
      for (int a = 0; a < 3; ++a) v[a] = v[3 + a] = c[a];
    }
  }
  for (int off = 16; off > 0; off /= 2)
    for (int a = 0; a < 3; ++a) {
      v[a] = fminf(v[a], __shfl_xor_sync(0xFFFFFFFFu, v[a], off));
      v[3 + a] = fmaxf(v[3 + a], __shfl_xor_sync(0xFFFFFFFFu, v[3 + a], off));
    }
  __shared__ float warp_v[kBlock / 32][6];
  const int lane = threadIdx.x % 32, warp = threadIdx.x / 32;
  if (lane == 0)
    for (int k = 0; k < 6; ++k) warp_v[warp][k] = v[k];
  __syncthreads();
  if (threadIdx.x < 6) {
    const int k = threadIdx.x;
    float r = warp_v[0][k];
    for (int w = 1; w < kBlock / 32; ++w) r = k < 3 ? fminf(r, warp_v[w][k]) : fmaxf(r, warp_v[w][k]);
    if (k < 3) atomicMin(&s->bounds[k], float_to_ordered(r));
    else atomicMax(&s->bounds[k], float_to_ordered(r));
  }
}

__global__ void k_morton(const Aabb* boxes, uint32_t n, const BuildState* s, uint32_t bits, uint64_t* codes, uint32_t* index) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  const MortonFrame f = morton_frame(decode_bounds(*s), bits);
  codes[i] = morton_code(f, boxes[i]);
  index[i] = i;
}

__global__ void k_leaves(const Aabb* boxes, const uint32_t* sorted, uint32_t n, BuildNode* nodes, uint32_t* ids, Aabb* cboxes) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  const Aabb b = boxes[sorted[i]];
  nodes[i] = leaf_build_node(b);
  if (ids) {
    ids[i] = i;
    cboxes[i] = b;
  }
}

// ---- LBVH

__global__ void k_link(const uint64_t* codes, uint32_t n, BuildNode* nodes, uint32_t* parent) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i + 1 < n) lbvh_link(i, codes, n, nodes, parent);
}

__global__ void k_refit(BuildNode* nodes, const uint32_t* parent, uint32_t n, uint32_t* counters, CollapseRule rule) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i < n) lbvh_refit_from(i, nodes, parent, rule, ArriveAtomic{counters, n});
}

// ---- PLOC

/// Cluster boxes staged in shared memory: tile[t] is cluster base + t.
struct TileBoxes {
  const Aabb* tile;
  int base;
  CT_HDI Aabb operator()(uint32_t j) const { return tile[int(j) - base]; }
};

__global__ void __launch_bounds__(kBlock) k_ploc_nearest(const Aabb* cboxes, const BuildState* s, uint32_t* neighbor) {
  __shared__ alignas(16) unsigned char raw[kPlocTile * sizeof(Aabb)];
  Aabb* tile = reinterpret_cast<Aabb*>(raw);
  const uint32_t n = s->clusters;
  const uint32_t b0 = blockIdx.x * kBlock;
  if (b0 >= n) return;  // the whole block
  const int base = int(b0) - int(kPlocRadius);
  for (int t = threadIdx.x; t < kPlocTile; t += kBlock) {
    const int p = base + t;
    if (p >= 0 && p < int(n)) tile[t] = cboxes[p];
  }
  __syncthreads();
  const uint32_t i = b0 + threadIdx.x;
  if (i < n) neighbor[i] = ploc_nearest(i, n, kPlocRadius, TileBoxes{tile, base});
}

__global__ void k_ploc_flags(const uint32_t* neighbor, const BuildState* s, uint32_t m, uint64_t* flags) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i < m) flags[i] = ploc_flags(i, s->clusters, neighbor);
}

__global__ void k_ploc_merge(const BuildState* s, const uint32_t* neighbor, const uint64_t* flags, const uint64_t* scan,
                             const uint32_t* ids, const Aabb* cboxes, uint32_t* ids_out, Aabb* cboxes_out, BuildNode* nodes,
                             uint32_t* parent, CollapseRule rule) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i < s->clusters)
    ploc_merge(i, s->next_node, neighbor, flags, scan, ids, cboxes, ids_out, cboxes_out, nodes, parent, rule);
}

__global__ void k_ploc_advance(const uint64_t* flags, const uint64_t* scan, uint32_t m, BuildState* s) {
  const uint64_t total = scan[m - 1] + flags[m - 1];
  if (s->clusters > 1) ++s->iterations;
  s->next_node += uint32_t(total >> 32);
  s->clusters = uint32_t(total);
}

// ---- output

__global__ void k_emit(uint32_t count, uint32_t root, uint32_t n, const BuildNode* nodes, const uint32_t* parent,
                       const uint32_t* sorted, BvhNode* out, uint32_t* order) {
  const uint32_t k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k < count) emit_bvh_node(k, root, n, nodes, parent, sorted, out, order);
}

__global__ void k_gather(const PackedPrim* in, const uint32_t* order, uint32_t n, PackedPrim* out) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i < n) out[i] = in[order[i]];
}

template <class T>
void copy_to_host(T* host, const T* device, size_t count) {
  check(cudaMemcpyAsync(host, device, count * sizeof(T), cudaMemcpyDeviceToHost, nullptr), "cudaMemcpy to host");
  check(cudaStreamSynchronize(nullptr), "cudaStreamSynchronize");
}

/// The scratch arrays of one build, allocated before the timed kernels.
struct Scratch {
  DeviceBuffer<Aabb> boxes;
  DeviceBuffer<uint64_t> codes, codes_sorted;
  DeviceBuffer<uint32_t> index, sorted;
  DeviceBuffer<BuildNode> nodes;
  DeviceBuffer<uint32_t> parent, counters;
  DeviceBuffer<BuildState> state;
  DeviceBuffer<uint32_t> ids, ids_out, neighbor;
  DeviceBuffer<Aabb> cboxes, cboxes_out;
  DeviceBuffer<uint64_t> flags, scan;
  DeviceBuffer<uint8_t> cub_temp;
  size_t sort_bytes = 0, scan_bytes = 0;

  Scratch(uint32_t n, uint32_t key_bits, bool ploc) {
    boxes.allocate(n, "BVH build: primitive boxes");
    codes.allocate(n, "BVH build: Morton codes");
    codes_sorted.allocate(n, "BVH build: Morton codes");
    index.allocate(n, "BVH build: primitive indices");
    sorted.allocate(n, "BVH build: primitive indices");
    nodes.allocate(2 * size_t(n) - 1, "BVH build: build nodes");
    parent.allocate(2 * size_t(n) - 1, "BVH build: parent links");
    counters.allocate(std::max<uint32_t>(1, n - 1), "BVH build: arrival counters");
    state.allocate(1, "BVH build: state");
    check(cub::DeviceRadixSort::SortPairs(nullptr, sort_bytes, codes.get(), codes_sorted.get(), index.get(), sorted.get(),
                                          int(n), 0, int(key_bits)),
          "cub::DeviceRadixSort (size query)");
    if (ploc) {
      ids.allocate(n, "PLOC: cluster ids");
      ids_out.allocate(n, "PLOC: cluster ids");
      neighbor.allocate(n, "PLOC: nearest neighbours");
      cboxes.allocate(n, "PLOC: cluster boxes");
      cboxes_out.allocate(n, "PLOC: cluster boxes");
      flags.allocate(n, "PLOC: merge flags");
      scan.allocate(n, "PLOC: prefix sums");
      check(cub::DeviceScan::ExclusiveSum(nullptr, scan_bytes, flags.get(), scan.get(), int(n)), "cub::DeviceScan (size query)");
    }
    cub_temp.allocate(std::max<size_t>(1, std::max(sort_bytes, scan_bytes)), "BVH build: CUB temporary storage");
  }
};

/// One build on the device: the binary tree, then its depth-first output.
class GpuBuild {
 public:
  GpuBuild(const PackedPrim* prims, uint32_t n, const BuildOptions& opt)
      : prims_(prims), n_(n), opt_(opt), rule_(collapse_rule(opt)), bits_(lbvh_morton_bits(n, opt)),
        ploc_(opt.bvh_builder == BvhBuilder::Ploc), s_(n, 3 * bits_, ploc_) {}

  /// Boxes → sorted codes → binary tree (+ collapse). Returns the root's record.
  BuildNode build_tree(BvhBuildResult& r) {
    k_init_state<<<1, 1>>>(s_.state.get(), n_);
    check_launch("BVH build: init");
    k_boxes<<<blocks_for(n_), kBlock>>>(prims_, n_, s_.boxes.get(), s_.state.get());
    check_launch("BVH build: boxes");
    k_morton<<<blocks_for(n_), kBlock>>>(s_.boxes.get(), n_, s_.state.get(), bits_, s_.codes.get(), s_.index.get());
    check_launch("BVH build: Morton codes");
    size_t bytes = s_.sort_bytes;
    check(cub::DeviceRadixSort::SortPairs(s_.cub_temp.get(), bytes, s_.codes.get(), s_.codes_sorted.get(), s_.index.get(),
                                          s_.sorted.get(), int(n_), 0, int(3 * bits_)),
          "cub::DeviceRadixSort");
    check(cudaMemsetAsync(s_.parent.get(), 0xFF, s_.parent.bytes()), "cudaMemset");
    k_leaves<<<blocks_for(n_), kBlock>>>(s_.boxes.get(), s_.sorted.get(), n_, s_.nodes.get(), ploc_ ? s_.ids.get() : nullptr,
                                         ploc_ ? s_.cboxes.get() : nullptr);
    check_launch("BVH build: leaves");
    if (n_ == 1) return root_record(0);
    if (ploc_) {
      cluster();
      BuildState st;
      copy_to_host(&st, s_.state.get(), 1);
      r.iterations = st.iterations;
      const BuildNode root = root_record(2 * n_ - 2);
      if (root.out_height <= opt_.max_depth) {
        root_ = 2 * n_ - 2;
        return root;
      }
      r.depth_fallback = true;  // the leaves stay; the inner nodes are rebuilt as the radix tree
    }
    radix_tree();
    root_ = n_;
    return root_record(n_);
  }

  /// The depth-first nodes and the order (and the reordered primitives) from the tree.
  void emit(BvhNode* out, uint32_t* order, PackedPrim* reordered) {
    const uint32_t count = 2 * n_ - 1;
    k_emit<<<blocks_for(count), kBlock>>>(count, root_, n_, s_.nodes.get(), s_.parent.get(), s_.sorted.get(), out, order);
    check_launch("BVH build: depth-first output");
    if (reordered) {
      k_gather<<<blocks_for(n_), kBlock>>>(prims_, order, n_, reordered);
      check_launch("BVH build: primitive reordering");
    }
  }

 private:
  BuildNode root_record(uint32_t root) {
    BuildNode r;
    copy_to_host(&r, s_.nodes.get() + root, 1);
    root_ = root;
    return r;
  }

  void radix_tree() {
    if (ploc_) check(cudaMemsetAsync(s_.parent.get(), 0xFF, s_.parent.bytes()), "cudaMemset");  // after a PLOC tree
    k_link<<<blocks_for(n_ - 1), kBlock>>>(s_.codes_sorted.get(), n_, s_.nodes.get(), s_.parent.get());
    check_launch("LBVH: radix tree");
    check(cudaMemsetAsync(s_.counters.get(), 0, s_.counters.bytes()), "cudaMemset");
    k_refit<<<blocks_for(n_), kBlock>>>(s_.nodes.get(), s_.parent.get(), n_, s_.counters.get(), rule_);
    check_launch("LBVH: bottom-up pass");
  }

  /// PLOC iterations until one cluster; the launches are sized by the last count read back, the
  /// kernels read the current count on the device (iterations after the last merge change nothing).
  void cluster() {
    uint32_t m = n_;
    while (m > 1) {
      for (int it = 0; it < kPlocItersPerCheck; ++it) {
        k_ploc_nearest<<<blocks_for(m), kBlock>>>(s_.cboxes.get(), s_.state.get(), s_.neighbor.get());
        check_launch("PLOC: nearest neighbours");
        k_ploc_flags<<<blocks_for(m), kBlock>>>(s_.neighbor.get(), s_.state.get(), m, s_.flags.get());
        check_launch("PLOC: merge flags");
        size_t bytes = s_.scan_bytes;
        check(cub::DeviceScan::ExclusiveSum(s_.cub_temp.get(), bytes, s_.flags.get(), s_.scan.get(), int(m)), "cub::DeviceScan");
        k_ploc_merge<<<blocks_for(m), kBlock>>>(s_.state.get(), s_.neighbor.get(), s_.flags.get(), s_.scan.get(), s_.ids.get(),
                                                s_.cboxes.get(), s_.ids_out.get(), s_.cboxes_out.get(), s_.nodes.get(),
                                                s_.parent.get(), rule_);
        check_launch("PLOC: merge and compaction");
        k_ploc_advance<<<1, 1>>>(s_.flags.get(), s_.scan.get(), m, s_.state.get());
        check_launch("PLOC: advance");
        std::swap(s_.ids, s_.ids_out);
        std::swap(s_.cboxes, s_.cboxes_out);
      }
      BuildState st;
      copy_to_host(&st, s_.state.get(), 1);
      if (st.clusters >= m && m > 1) throw Error("PLOC: no mutual nearest neighbours (internal error)");
      m = st.clusters;
    }
  }

  const PackedPrim* prims_;
  uint32_t n_;
  const BuildOptions& opt_;
  CollapseRule rule_;
  uint32_t bits_;
  bool ploc_;
  Scratch s_;
  uint32_t root_ = 0;
};

/// The first build in a process loads its kernels (lazy module loading); a small build first
/// keeps that out of the timed one.
void warm_up(const BuildOptions& opt) {
  static bool done[3] = {false, false, false};
  bool& d = done[int(opt.bvh_builder)];
  if (d) return;
  d = true;
  std::vector<PackedPrim> tris;
  for (uint32_t i = 0; i < 64; ++i) {
    const float x = float(i % 4), y = float(i / 4 % 4), z = float(i / 16);
    tris.push_back(pack_triangle(Vec3f(x, y, z), Vec3f(x + 1.f, y, z), Vec3f(x, y + 1.f, z), i));
  }
  DeviceBuffer<PackedPrim> d_tris = to_device(tris, "BVH build warm-up");
  DeviceBuffer<PackedPrim> out(tris.size(), "BVH build warm-up");
  build_bvh_on_device(d_tris.get(), uint32_t(tris.size()), opt, out.get());
}

}  // namespace

DeviceBvh build_bvh_on_device(const PackedPrim* d_prims, uint32_t n, const BuildOptions& opt, PackedPrim* reordered) {
  check_bvh_options(opt, n);
  if (opt.bvh_builder == BvhBuilder::Sah) throw Error("the GPU builds the BVH with lbvh or ploc only (sah is a host build)");
  DeviceBvh out;
  if (n == 0) return out;
  warm_up(opt);
  GpuBuild b(d_prims, n, opt);
  EventTimer t_tree, t_emit;
  t_tree.start(nullptr);
  const BuildNode root = b.build_tree(out.host);
  out.kernel_ms = t_tree.stop(nullptr);
  if (root.out_height > opt.max_depth)  // the Morton bits bound the radix tree's depth
    throw Error("LBVH: tree depth " + std::to_string(root.out_height) + " exceeds the limit " + std::to_string(opt.max_depth) +
                " (internal error)");
  const uint32_t num_out = root.out_nodes;
  out.nodes.allocate(size_t(num_out) * sizeof(BvhNode), "BVH nodes");
  DeviceBuffer<uint32_t> order(n, "BVH primitive order");
  t_emit.start(nullptr);
  b.emit(reinterpret_cast<BvhNode*>(out.nodes.get()), order.get(), reordered);
  out.kernel_ms += t_emit.stop(nullptr);

  const auto t0 = std::chrono::steady_clock::now();
  out.host.nodes.resize(num_out);
  out.host.order.resize(n);
  check(cudaMemcpy(out.host.nodes.data(), out.nodes.get(), out.nodes.bytes(), cudaMemcpyDeviceToHost), "copying BVH nodes to the host");
  check(cudaMemcpy(out.host.order.data(), order.get(), order.bytes(), cudaMemcpyDeviceToHost), "copying the primitive order to the host");
  out.download_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  out.host.depth = root.out_height;
  out.host.leaves = (uint64_t(num_out) + 1) / 2;
  out.host.sah_cost = bvh_sah_cost(out.host.nodes);
  return out;
}

DeviceBuiltAccel build_accel_on_device(AccelKind kind, std::vector<PackedPrim> prims, const BuildOptions& opt) {
  if (!(kind == AccelKind::Bvh || kind == AccelKind::BvhStackless || kind == AccelKind::Cwbvh) || opt.bvh_builder == BvhBuilder::Sah)
    throw Error(std::string("no GPU build of '") + to_string(kind) + "' with the " + to_string(opt.bvh_builder) + " builder");
  require_device();
  DeviceBuiltAccel out;
  if (prims.empty()) {
    out.host = build_accel(kind, std::move(prims), opt);
    return out;
  }
  const uint32_t n = uint32_t(prims.size());
  check_bvh_options(opt, n);
  EventTimer t_up;
  t_up.start(nullptr);
  DeviceBuffer<PackedPrim> d_prims = to_device(prims, "primitives");
  const double upload_ms = t_up.stop(nullptr);
  out.host.kind = kind;
  char timing[200];
  if (kind != AccelKind::Cwbvh) {
    out.prims.allocate(n, "primitives (leaf order)");
    DeviceBvh bvh = build_bvh_on_device(d_prims.get(), n, opt, out.prims.get());
    out.host.prims = std::move(prims);
    reorder_prims(out.host, bvh.host.order);
    set_bvh_accel(out.host, bvh.host, opt);
    out.blob = std::move(bvh.nodes);
    out.host.stats.build_ms = bvh.kernel_ms;
    std::snprintf(timing, sizeof timing, "; built on the GPU: kernels %.3f ms, upload %.3f ms, host copy %.3f ms", bvh.kernel_ms,
                  upload_ms, bvh.download_ms);
  } else {
    DeviceBvh bvh = build_bvh_on_device(d_prims.get(), n, cwbvh_binary_options(opt), nullptr);
    const auto t0 = std::chrono::steady_clock::now();
    const CwbvhBuildResult r = cwbvh_from_binary(prim_boxes(prims), std::move(bvh.host));
    out.host.prims = std::move(prims);
    reorder_prims(out.host, r.order);
    set_cwbvh_accel(out.host, r, opt);
    const double collapse_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    out.prims = std::move(d_prims);
    out.prims.upload(out.host.prims.data(), n);
    out.blob.allocate(out.host.blob.size_bytes(), "acceleration structure");
    if (out.host.blob.size_bytes()) out.blob.upload(out.host.blob.data(), out.host.blob.size_bytes());
    check(cudaDeviceSynchronize(), "uploading the wide BVH");
    out.host.stats.build_ms = bvh.kernel_ms + collapse_ms;
    std::snprintf(timing, sizeof timing, "; binary BVH built on the GPU: kernels %.3f ms, upload %.3f ms, host copy %.3f ms, "
                  "host collapse %.3f ms", bvh.kernel_ms, upload_ms, bvh.download_ms, collapse_ms);
  }
  out.host.stats.details += timing;
  out.host.rebase = make_rebase_frame(out.host.prims);
  return out;
}

}  // namespace cutrace::cuda
