// CUDA backend of two-level scenes (accel/instances.h): every mesh's structure and primitives, the
// top-level BVH and the instance records in device memory; one thread per ray runs
// trace_instanced_ray, the same code the CPU backend runs (megakernel organisation).
#include <type_traits>
#include <vector>

#include "cutrace/accel/dispatch.h"
#include "cutrace/trace/instanced_hits.h"
#include "cutrace/core/cuda/cuda_util.h"
#include "trace/backend.h"
#include "trace/cuda/launch.h"

namespace cutrace {
namespace {

using cuda::DeviceBuffer;

constexpr int kInstanceBlock = 128;

template <class Mesh, bool AnyHit, bool Stats>
__global__ void __launch_bounds__(kInstanceBlock)
    trace_instances_kernel(InstancesView<Mesh> v, const Ray* rays, uint32_t n, const uint32_t* ray_masks, uint32_t ray_mask,
                           Hit* hits, uint32_t* instance_ids, uint8_t* occ, TraversalStats* stats) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  const InstanceHit h = trace_instanced_ray<Mesh, AnyHit, Stats>(v, rays[i], ray_masks ? ray_masks[i] : ray_mask,
                                                                  Stats ? stats + i : nullptr);
  if (AnyHit) {
    occ[i] = h.hit.valid() ? 1 : 0;
  } else {
    hits[i] = h.hit;
    if (instance_ids) instance_ids[i] = h.instance;
  }
}

/// After the traversal, a pass of its own (as the flat scenes' refine_hit_t kernel), one thread per
/// closest hit: t refined through the instance transforms (`refine`), then (first_prim not null)
/// the primitive id made the flattened scene's (Backend::flat_ids).
__global__ void __launch_bounds__(kInstanceBlock)
    finish_instances_kernel(InstancesRefineView v, bool refine, const uint32_t* first_prim, const Ray* rays, uint32_t n,
                            Hit* hits, const uint32_t* instance_ids) {
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  Hit h = hits[i];
  if (refine) refine_instanced_hit_t(v, rays[i], instance_ids[i], h);
  if (first_prim && h.valid()) h.prim += first_prim[instance_ids[i]];
  hits[i] = h;
}

class CudaInstancesBackend final : public Backend {
 public:
  CudaInstancesBackend(BuiltInstances built, const TraceOptions& opt) : opt_(opt), built_(std::move(built)) {
    const cuda::DeviceScope on(opt_.device_index);
    top_ = cuda::to_device(built_.top, "top-level BVH");
    records_ = cuda::to_device(built_.records, "instance records");
    prims_.resize(built_.meshes.size());
    blobs_.resize(built_.meshes.size());
    for (size_t m = 0; m < built_.meshes.size(); ++m) {
      const BuiltAccel& mesh = built_.meshes[m];
      prims_[m] = cuda::to_device(mesh.prims, "mesh primitives");
      blobs_[m].allocate(mesh.blob.size_bytes(), "mesh acceleration structure");
      if (mesh.blob.size_bytes()) blobs_[m].upload(mesh.blob.data(), mesh.blob.size_bytes());
    }
    with_mesh_level([&](auto tag) {
      using Accel = typename decltype(tag)::type;
      std::vector<typename MeshLevel<Accel>::View> views;
      for (size_t m = 0; m < built_.meshes.size(); ++m) {
        const BuiltAccel& mesh = built_.meshes[m];
        views.push_back({mesh.view_as<typename Accel::View>(blobs_[m].get()), prims_[m].get(), mesh.rebase});
      }
      mesh_views_.allocate(views.size() * sizeof(views[0]), "mesh views");
      mesh_views_.upload(reinterpret_cast<const uint8_t*>(views.data()), views.size() * sizeof(views[0]));
    });
    tables_ = InstancesRefineTables::of(built_);
    const InstancesRefineTables& tables = tables_;
    std::vector<RefineView> refine(built_.meshes.size());
    slots_.resize(built_.meshes.size());
    for (size_t m = 0; m < built_.meshes.size(); ++m) {
      if (!tables.mesh_slots[m].empty()) slots_[m] = cuda::to_device(tables.mesh_slots[m], "primitive slots");
      refine[m] = RefineView{prims_[m].get(), slots_[m].get(), uint32_t(built_.meshes[m].prims.size())};
    }
    mesh_refine_ = cuda::to_device(refine, "mesh refinement views");
    record_of_id_ = cuda::to_device(tables.record_of_id, "instance record slots");
    first_prim_ = cuda::to_device(tables.first_prim, "instances' first primitive ids");
    cuda::check(cudaDeviceSynchronize(), "uploading the instanced scene");
  }

  void closest_hit(const Ray* rays, size_t n, Hit* hits, TraversalStats* stats, TraceTiming& timing) override {
    trace_instances({false, rays, n, nullptr, opt_.ray_mask, hits, nullptr, nullptr, stats, false, nullptr}, timing);
  }
  void any_hit(const Ray* rays, size_t n, uint8_t* occ, TraversalStats* stats, TraceTiming& timing) override {
    trace_instances({true, rays, n, nullptr, opt_.ray_mask, nullptr, nullptr, occ, stats, false, nullptr}, timing);
  }
  void closest_hit_device(const Ray* d_rays, size_t n, Hit* d_hits, TraversalStats* d_stats, void* stream,
                          TraceTiming& timing) override {
    trace_instances({false, d_rays, n, nullptr, opt_.ray_mask, d_hits, nullptr, nullptr, d_stats, true, stream}, timing);
  }
  void any_hit_device(const Ray* d_rays, size_t n, uint8_t* d_occ, TraversalStats* d_stats, void* stream,
                      TraceTiming& timing) override {
    trace_instances({true, d_rays, n, nullptr, opt_.ray_mask, nullptr, nullptr, d_occ, d_stats, true, stream}, timing);
  }
  /// Instanced scenes are not refit (Tracer::update_vertices refuses them); their t is refined
  /// through the instance transforms (finish_instances_kernel), not by refine_view.
  bool refit(const std::vector<PackedPrim>&, RefitReport&) override { return false; }
  RefineView refine_view() const override { return {}; }
  size_t accel_bytes() const override {
    size_t b = top_.bytes() + records_.bytes() + mesh_views_.bytes();
    for (size_t m = 0; m < prims_.size(); ++m) b += prims_[m].bytes() + blobs_[m].bytes();
    return b;
  }
  const AccelBuildStats& build_stats() const override { return built_.stats; }
  KernelInfo kernel_info(bool any_hit) const override {
    const cuda::DeviceScope on(opt_.device_index);
    KernelInfo info;
    with_mesh_level([&](auto tag) {
      using Mesh = MeshLevel<typename decltype(tag)::type>;
      const void* k = any_hit ? reinterpret_cast<const void*>(trace_instances_kernel<Mesh, true, false>)
                              : reinterpret_cast<const void*>(trace_instances_kernel<Mesh, false, false>);
      cuda::describe_kernel(k, kInstanceBlock, any_hit ? "instances, any hit, thread per ray" : "instances, closest hit, thread per ray", &info);
    });
    return info;
  }
  void set_image_width(uint32_t) override {}  // rays are taken in the order given

  InstancedSurfaces instanced_surfaces() const override {
    tables_.require_flat_ids();
    return InstancedSurfaces{refine_view_of_instances(), first_prim_.get(), uint32_t(tables_.flat_prims)};
  }

  void update_instances(const std::vector<Instance>& instances) override {
    TopLevel t = build_top_level(built_.meshes, instances, opt_.build);
    const cuda::DeviceScope on(opt_.device_index);
    DeviceBuffer<BvhNode> top = cuda::to_device(t.nodes, "top-level BVH");
    DeviceBuffer<InstanceRecord> records = cuda::to_device(t.records, "instance records");
    InstancesRefineTables tables = tables_;
    tables.index_records(t.records);
    DeviceBuffer<uint32_t> record_of_id = cuda::to_device(tables.record_of_id, "instance record slots");
    // every stream of the device drained: no query still reads the arrays replaced here
    cuda::check(cudaDeviceSynchronize(), "uploading the instances' top level");
    top_ = std::move(top);
    records_ = std::move(records);
    record_of_id_ = std::move(record_of_id);
    tables_ = std::move(tables);
    built_.set_top_level(std::move(t), instances);
  }

  void trace_instances(const InstanceCall& c, TraceTiming& timing) override {
    if (c.n == 0) return;
    if (c.n > 0xFFFFFFFFull) throw Error("at most 2^32-1 rays per call");
    const cuda::DeviceScope on(opt_.device_index);
    if (c.on_device) {
      InstanceCall d = c;
      if (finishes(c) && !c.instance_ids) {
        d_ids_.reserve(c.n, "instance ids");
        d.instance_ids = d_ids_.get();
      }
      return launch(d, static_cast<cudaStream_t>(c.stream), timing);
    }
    // host arrays: staged through device buffers
    d_rays_.reserve(c.n, "rays");
    d_rays_.upload(c.rays, c.n);
    InstanceCall d = c;
    d.rays = d_rays_.get();
    if (c.ray_masks) {
      d_masks_.reserve(c.n, "ray masks");
      d_masks_.upload(c.ray_masks, c.n);
      d.ray_masks = d_masks_.get();
    }
    if (c.any_hit) {
      d_occ_.reserve(c.n, "occlusion flags");
      d.occ = d_occ_.get();
    } else {
      d_hits_.reserve(c.n, "hits");
      d.hits = d_hits_.get();
    }
    if (c.instance_ids || finishes(c)) {
      d_ids_.reserve(c.n, "instance ids");
      d.instance_ids = d_ids_.get();
    }
    if (c.stats) {
      d_stats_.reserve(c.n, "traversal statistics");
      d.stats = d_stats_.get();
    }
    launch(d, nullptr, timing);
    if (c.any_hit) d_occ_.download(c.occ, c.n);
    else d_hits_.download(c.hits, c.n);
    if (c.instance_ids) d_ids_.download(c.instance_ids, c.n);
    if (c.stats) d_stats_.download(c.stats, c.n);
    cuda::check(cudaStreamSynchronize(nullptr), "copying results to the host");
  }

 private:
  /// Calls fn(AccelTag<Accel>{}) for the meshes' structure (the kinds the Tracer lets through).
  template <class Fn>
  void with_mesh_level(Fn&& fn) const {
    switch (built_.kind) {
      case AccelKind::Bvh: return fn(AccelTag<Bvh>{});
      case AccelKind::BvhStackless: return fn(AccelTag<BvhStackless>{});
      case AccelKind::Cwbvh: return fn(AccelTag<Cwbvh>{});
      default: break;
    }
    throw Error(std::string("instanced scenes on CUDA take --accel bvh, bvh-stackless or cwbvh, not '") +
                to_string(built_.kind) + "'");
  }

  /// Whether a closest-hit call needs finish_instances_kernel (which reads the instance ids).
  bool finishes(const InstanceCall& c) const { return !c.any_hit && (refine_t || flat_ids); }
  InstancesRefineView refine_view_of_instances() const {
    return InstancesRefineView{records_.get(), record_of_id_.get(), mesh_refine_.get(), uint32_t(built_.records.size())};
  }

  /// The kernel over device arrays.
  void launch(const InstanceCall& c, cudaStream_t s, TraceTiming& timing) {
    const uint32_t n = uint32_t(c.n);
    const uint32_t blocks = (n + kInstanceBlock - 1) / kInstanceBlock;
    cuda::EventTimer timer;
    timer.start(s);
    with_mesh_level([&](auto tag) {
      using Mesh = MeshLevel<typename decltype(tag)::type>;
      const InstancesView<Mesh> v{BvhView{top_.get(), uint32_t(built_.top.size())}, records_.get(),
                                  reinterpret_cast<const typename Mesh::View*>(mesh_views_.get()), built_.rebase};
      auto go = [&](auto any_tag, auto stats_tag) {
        trace_instances_kernel<Mesh, decltype(any_tag)::value, decltype(stats_tag)::value><<<blocks, kInstanceBlock, 0, s>>>(
            v, c.rays, n, c.ray_masks, c.ray_mask, c.hits, c.instance_ids, c.occ, c.stats);
      };
      using T = std::true_type;
      using F = std::false_type;
      if (c.any_hit) c.stats ? go(T{}, T{}) : go(T{}, F{});
      else c.stats ? go(F{}, T{}) : go(F{}, F{});
    });
    cuda::check_launch("instances trace kernel");
    if (finishes(c)) {
      const uint32_t* first = flat_ids ? instanced_surfaces().first_prim : nullptr;
      finish_instances_kernel<<<blocks, kInstanceBlock, 0, s>>>(refine_view_of_instances(), refine_t, first, c.rays, n, c.hits,
                                                                 c.instance_ids);
      cuda::check_launch("instances refine kernel");
    }
    timing.trace_ms = timer.stop(s);
  }

  TraceOptions opt_;
  BuiltInstances built_;
  DeviceBuffer<BvhNode> top_;
  DeviceBuffer<InstanceRecord> records_;
  std::vector<DeviceBuffer<PackedPrim>> prims_;
  std::vector<DeviceBuffer<uint8_t>> blobs_;
  DeviceBuffer<uint8_t> mesh_views_;  ///< MeshLevel<Accel>::View per mesh (device pointers)
  std::vector<DeviceBuffer<uint32_t>> slots_;  ///< per mesh: id → slot of its primitives (empty: the same)
  DeviceBuffer<RefineView> mesh_refine_;      ///< per mesh, over prims_ and slots_
  DeviceBuffer<uint32_t> record_of_id_;       ///< instance id → index into records_
  DeviceBuffer<uint32_t> first_prim_;         ///< InstancesRefineTables::first_prim
  InstancesRefineTables tables_;              ///< the host copies
  DeviceBuffer<Ray> d_rays_;
  DeviceBuffer<uint32_t> d_masks_;
  DeviceBuffer<Hit> d_hits_;
  DeviceBuffer<uint32_t> d_ids_;
  DeviceBuffer<uint8_t> d_occ_;
  DeviceBuffer<TraversalStats> d_stats_;
};

}  // namespace

std::unique_ptr<Backend> make_cuda_instances_backend(BuiltInstances built, const TraceOptions& opt) {
  return std::make_unique<CudaInstancesBackend>(std::move(built), opt);
}

}  // namespace cutrace
