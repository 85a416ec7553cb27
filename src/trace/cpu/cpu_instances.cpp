// CPU backend of two-level scenes (accel/instances.h): the top-level BVH with the instance leaf
// over every mesh's structure, one ray per iteration on all cores; bvh meshes in the wide layout
// (accel/bvh_wide_cpu.h) unless the scalar traversal is asked for.
#include <algorithm>
#include <chrono>
#include <type_traits>
#include <vector>

#include "builders/bvh_wide_cpu_builder.h"
#include "cutrace/accel/dispatch.h"
#include "cutrace/trace/instanced_hits.h"
#include "cutrace/core/error.h"
#include "cutrace/core/parallel.h"
#include "trace/backend.h"
#include "trace/cpu/wide_kernels.h"

namespace cutrace {
namespace {

constexpr size_t kRayGrain = 64;

/// A bvh mesh in the CPU's wide layout, as the instance leaf runs it (MeshLevel's interface).
struct WideMeshLevel {
  struct View {
    WideBvhView wide;
    RebaseFrame rebase;
    CpuIsa isa;
  };
  template <bool AnyHit, bool Stats>
  static Hit trace(const View& v, const Ray& ray, TraversalStats* stats) {
    if (!Stats) return wide_trace_ray(v.isa, v.wide, v.rebase, AnyHit, ray);
    Hit h = miss_hit();
    uint8_t occ = 0;
    wide_trace(v.isa, v.wide, v.rebase, AnyHit, &ray, 1, &h, &occ, stats);
    // an any-hit query reports only whether something was hit: a hit at tmin stands for it
    if (AnyHit && occ) h = Hit{ray.tmin, 0u, 0.f, 0.f};
    return h;
  }
};

class CpuInstancesBackend final : public Backend {
 public:
  CpuInstancesBackend(BuiltInstances built, const TraceOptions& opt)
      : opt_(opt), built_(std::move(built)), refine_tables_(InstancesRefineTables::of(built_)) {
    for (size_t m = 0; m < built_.meshes.size(); ++m) {
      const std::vector<uint32_t>& slots = refine_tables_.mesh_slots[m];
      mesh_refine_.push_back(RefineView{built_.meshes[m].prims.data(), slots.empty() ? nullptr : slots.data(),
                                        uint32_t(built_.meshes[m].prims.size())});
    }
    if (built_.kind != AccelKind::Bvh || opt.cpu_traversal == CpuTraversal::Scalar) return;
    isa_ = resolve_cpu_isa(opt.cpu_traversal);
    const auto t0 = std::chrono::steady_clock::now();
    wide_.reserve(built_.meshes.size());
    size_t nodes = 0;
    for (const BuiltAccel& m : built_.meshes) {
      wide_.push_back(build_wide_bvh_cpu(m.view_as<BvhView>(m.blob.data()), m.prims.data()));
      nodes += wide_.back().nodes.size();
    }
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    built_.stats.build_ms += ms;
    built_.stats.details += std::string("; CPU traversal of the meshes: 8-wide ") + to_string(isa_) + " layout, " +
                            std::to_string(nodes) + " nodes, converted in " + std::to_string(ms) + " ms";
  }

  void closest_hit(const Ray* rays, size_t n, Hit* hits, TraversalStats* stats, TraceTiming& timing) override {
    trace_instances({false, rays, n, nullptr, opt_.ray_mask, hits, nullptr, nullptr, stats, false, nullptr}, timing);
  }
  void any_hit(const Ray* rays, size_t n, uint8_t* occ, TraversalStats* stats, TraceTiming& timing) override {
    trace_instances({true, rays, n, nullptr, opt_.ray_mask, nullptr, nullptr, occ, stats, false, nullptr}, timing);
  }
  void closest_hit_device(const Ray*, size_t, Hit*, TraversalStats*, void*, TraceTiming&) override { host_only(); }
  void any_hit_device(const Ray*, size_t, uint8_t*, TraversalStats*, void*, TraceTiming&) override { host_only(); }
  /// Instanced scenes are not refit (Tracer::update_vertices refuses them); their t is refined
  /// through the instance transforms (refine_instanced_hit_t), not by refine_view.
  bool refit(const std::vector<PackedPrim>&, RefitReport&) override { return false; }
  RefineView refine_view() const override { return {}; }
  size_t accel_bytes() const override {
    size_t b = built_.bytes();
    for (const WideBvhCpu& w : wide_) b += w.bytes();
    return b;
  }
  const AccelBuildStats& build_stats() const override { return built_.stats; }
  KernelInfo kernel_info(bool) const override { return KernelInfo{}; }
  void set_image_width(uint32_t) override {}

  InstancedSurfaces instanced_surfaces() const override {
    refine_tables_.require_flat_ids();
    return InstancedSurfaces{refine_view_of_instances(), refine_tables_.first_prim.data(), uint32_t(refine_tables_.flat_prims)};
  }

  void update_instances(const std::vector<Instance>& instances) override {
    built_.set_top_level(build_top_level(built_.meshes, instances, opt_.build), instances);
    refine_tables_.index_records(built_.records);
  }

  void trace_instances(const InstanceCall& c, TraceTiming& timing) override {
    if (c.on_device) host_only();
    const auto t0 = std::chrono::steady_clock::now();
    if (!wide_.empty()) {
      std::vector<WideMeshLevel::View> views;
      for (size_t m = 0; m < wide_.size(); ++m)
        views.push_back({wide_[m].view(built_.meshes[m].prims.data()), built_.meshes[m].rebase, isa_});
      run<WideMeshLevel>(views, c);
    } else {
      dispatch_accel(built_.kind, [&](auto tag) {
        using Accel = typename decltype(tag)::type;
        std::vector<typename MeshLevel<Accel>::View> views;
        for (const BuiltAccel& m : built_.meshes)
          views.push_back({m.view_as<typename Accel::View>(m.blob.data()), m.prims.data(), m.rebase});
        run<MeshLevel<Accel>>(views, c);
      });
    }
    timing.trace_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  }

 private:
  InstancesRefineView refine_view_of_instances() const {
    return InstancesRefineView{built_.records.data(), refine_tables_.record_of_id.data(), mesh_refine_.data(),
                               uint32_t(built_.records.size())};
  }

  /// refine_instanced_hit_t over m hits of instances `instance`. The records it reads are cold
  /// (the traversal read the wide layout's copy of the vertices): the instance records, then the
  /// slots and then the primitive records are prefetched for the whole chunk first, so the misses
  /// overlap instead of queueing one per hit (as the flat backend's refine_hits).
  static void refine_chunk(const InstancesRefineView& v, const Ray* rays, Hit* hits, const uint32_t* instance, size_t m) {
    auto record = [&](size_t i) -> const InstanceRecord* {
      return hits[i].valid() && instance[i] < v.num_instances ? &v.records[v.record_of_id[instance[i]]] : nullptr;
    };
    for (size_t i = 0; i < m; ++i)
      if (const InstanceRecord* r = record(i)) __builtin_prefetch(r);
    for (size_t i = 0; i < m; ++i)
      if (const InstanceRecord* r = record(i)) {
        const RefineView& mesh = v.meshes[r->mesh];
        if (mesh.slot_of_id && hits[i].prim < mesh.num_prims) __builtin_prefetch(mesh.slot_of_id + hits[i].prim);
      }
    for (size_t i = 0; i < m; ++i)
      if (const InstanceRecord* r = record(i)) {
        const RefineView& mesh = v.meshes[r->mesh];
        if (hits[i].prim < mesh.num_prims)
          __builtin_prefetch(mesh.prims + (mesh.slot_of_id ? mesh.slot_of_id[hits[i].prim] : hits[i].prim));
      }
    for (size_t i = 0; i < m; ++i) refine_instanced_hit_t(v, rays[i], instance[i], hits[i]);
  }

  [[noreturn]] static void host_only() {
    throw Error("the CPU backend takes host arrays; the *_device queries need the CUDA backend");
  }

  template <class Mesh>
  void run(const std::vector<typename Mesh::View>& views, const InstanceCall& c) const {
    const InstancesView<Mesh> v{built_.top_view(), built_.records.data(), views.data(), built_.rebase};
    const InstancesRefineView rv = refine_view_of_instances();
    const bool refine = refine_t;
    const uint32_t* first_prim = flat_ids ? instanced_surfaces().first_prim : nullptr;
    auto loop = [&](auto any_tag, auto stats_tag) {
      constexpr bool AnyHit = decltype(any_tag)::value, Stats = decltype(stats_tag)::value;
      parallel_for(c.n, kRayGrain, opt_.threads, [&](size_t b, size_t e) {
        for (size_t s = b; s < e; s += kRayGrain) {  // chunks: traversal, then its hits finished together
          const size_t t = std::min(e, s + kRayGrain);
          uint32_t instance[kRayGrain];
          for (size_t i = s; i < t; ++i) {
            const uint32_t mask = c.ray_masks ? c.ray_masks[i] : c.ray_mask;
            const InstanceHit h = trace_instanced_ray<Mesh, AnyHit, Stats>(v, c.rays[i], mask, Stats ? c.stats + i : nullptr);
            if (AnyHit) {
              c.occ[i] = h.hit.valid();
            } else {
              c.hits[i] = h.hit;
              instance[i - s] = h.instance;
              if (c.instance_ids) c.instance_ids[i] = h.instance;
            }
          }
          if (AnyHit) continue;
          if (refine) refine_chunk(rv, c.rays + s, c.hits + s, instance, t - s);
          if (first_prim)
            for (size_t i = s; i < t; ++i)
              if (c.hits[i].valid()) c.hits[i].prim += first_prim[instance[i - s]];
        }
      });
    };
    using T = std::true_type;
    using F = std::false_type;
    if (c.any_hit) c.stats ? loop(T{}, T{}) : loop(T{}, F{});
    else c.stats ? loop(F{}, T{}) : loop(F{}, F{});
  }

  TraceOptions opt_;
  BuiltInstances built_;
  CpuIsa isa_ = CpuIsa::Portable;
  std::vector<WideBvhCpu> wide_;  ///< bvh meshes in the wide layout (empty: the structures' own traversal)
  InstancesRefineTables refine_tables_;
  std::vector<RefineView> mesh_refine_;  ///< per mesh, over built_.meshes[m].prims
};

}  // namespace

std::unique_ptr<Backend> make_cpu_instances_backend(BuiltInstances built, const TraceOptions& opt) {
  return std::make_unique<CpuInstancesBackend>(std::move(built), opt);
}

}  // namespace cutrace
