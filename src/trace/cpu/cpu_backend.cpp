// CPU backend: the shared header-only traversal of any structure, run over all cores; for bvh by
// default the 8-wide SIMD layout converted from the binary tree (accel/bvh_wide_cpu.h).
#include <chrono>
#include <vector>

#include "builders/accel_refit.h"
#include "builders/bvh_wide_cpu_builder.h"
#include "trace/cpu/wide_kernels.h"

#include "cutrace/accel/bvh_wavefront.h"
#include "cutrace/core/error.h"
#include "cutrace/accel/dispatch.h"
#include "trace/backend.h"
#include "cutrace/core/parallel.h"

namespace cutrace {
namespace {

constexpr size_t kRefineGrain = 4096;  // hits per work item of the refinement pass
constexpr size_t kRayGrain = 64;  // rays per work item: small enough to balance, large enough to amortize

class CpuBackend final : public Backend {
 public:
  CpuBackend(BuiltAccel built, const TraceOptions& opt)
      : opt_(opt), built_(std::move(built)), slot_of_id_(slots_of_ids(built_.prims)) {
    const bool wide = built_.kind == AccelKind::Bvh && opt.cpu_traversal != CpuTraversal::Scalar &&
                      opt.kernel != TraceKernel::Wavefront;
    if (!wide) return;
    isa_ = resolve_cpu_isa(opt.cpu_traversal);
    const auto t0 = std::chrono::steady_clock::now();
    convert_wide();
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    built_.stats.build_ms += ms;
    built_.stats.details += std::string(built_.stats.details.empty() ? "" : "; ") + "CPU traversal: 8-wide " +
                            to_string(isa_) + " layout, " + std::to_string(wide_.nodes.size()) + " nodes, " +
                            std::to_string(wide_.depth) + " levels, " + std::to_string(wide_.blocks.size()) + " triangle blocks (" +
                            std::to_string(wide_.lane_fill_percent()) + "% of lanes used), converted in " +
                            std::to_string(ms) + " ms";
    use_wide_ = true;
  }

  void closest_hit(const Ray* rays, size_t n, Hit* hits, TraversalStats* stats, TraceTiming& timing) override {
    trace(false, rays, n, hits, nullptr, stats, timing);
  }
  void any_hit(const Ray* rays, size_t n, uint8_t* occ, TraversalStats* stats, TraceTiming& timing) override {
    trace(true, rays, n, nullptr, occ, stats, timing);
  }
  void closest_hit_device(const Ray*, size_t, Hit*, TraversalStats*, void*, TraceTiming&) override { host_only(); }
  void any_hit_device(const Ray*, size_t, uint8_t*, TraversalStats*, void*, TraceTiming&) override { host_only(); }
  /// Everything a query reads: the structure, the primitives, and the wide layout when in use.
  size_t accel_bytes() const override {
    return built_.blob.size_bytes() + built_.prims.size() * sizeof(PackedPrim) + (use_wide_ ? wide_.bytes() : 0);
  }
  const AccelBuildStats& build_stats() const override { return built_.stats; }
  KernelInfo kernel_info(bool) const override { return KernelInfo{}; }
  void set_image_width(uint32_t) override {}  // CPU workers take contiguous chunks either way

  RefineView refine_view() const override {
    return {built_.prims.data(), slot_of_id_.empty() ? nullptr : slot_of_id_.data(), uint32_t(built_.prims.size())};
  }

  TraceView trace_view() const override {
    TraceView v;
    v.kind = built_.kind;
    v.built = &built_;
    v.blob = built_.blob.data();
    v.records = refine_view();
    v.wide = use_wide_;
    if (use_wide_) v.wide_view = wide_.view(built_.prims.data());
    v.wide_isa = isa_;
    return v;
  }

  /// The host refit (builders/accel_refit.h); the wide layout is converted again from the refit
  /// binary tree (its collapse depends on the boxes).
  bool refit(const std::vector<PackedPrim>& by_id, RefitReport& report) override {
    if (!refits(built_.kind)) return false;
    if (!topology_) topology_ = std::make_unique<RefitTopology>(refit_topology(built_));
    if (!topology_->complete) return false;
    const auto t0 = std::chrono::steady_clock::now();
    report.sah_cost = refit_accel(built_, *topology_, by_id, opt_.threads);
    if (use_wide_) convert_wide();
    report.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return true;
  }

 private:
  /// refine_hit_t over hits [b, e). The records a hit's t is refined from are cold (the wide
  /// traversal reads its own copy of the vertices), so their slots and then the records are
  /// prefetched for the whole range first: the misses overlap instead of queueing one per hit.
  static void refine_hits(const RefineView& v, const Ray* rays, Hit* hits, size_t b, size_t e) {
    if (v.slot_of_id)
      for (size_t i = b; i < e; ++i)
        if (hits[i].valid() && hits[i].prim < v.num_prims) __builtin_prefetch(v.slot_of_id + hits[i].prim);
    for (size_t i = b; i < e; ++i)
      if (hits[i].valid() && hits[i].prim < v.num_prims)
        __builtin_prefetch(v.prims + (v.slot_of_id ? v.slot_of_id[hits[i].prim] : hits[i].prim));
    for (size_t i = b; i < e; ++i) refine_hit_t(v, rays[i], hits[i]);
  }

  void convert_wide() { wide_ = build_wide_bvh_cpu(built_.view_as<BvhView>(built_.blob.data()), built_.prims.data()); }

  [[noreturn]] static void host_only() {
    throw Error("the CPU backend takes host arrays; the *_device queries need the CUDA backend");
  }

  /// The query over all cores: closest hit into `hits`, or any hit into `occ`. Closest hits are
  /// refined (refine_t) chunk by chunk right after the chunk's traversal, while the hit triangles
  /// are still in cache; the traversal loops themselves are untouched.
  void trace(bool any_hit, const Ray* rays, size_t n, Hit* hits, uint8_t* occ, TraversalStats* stats,
             TraceTiming& timing) {
    const auto t0 = std::chrono::steady_clock::now();
    const PackedPrim* prims = built_.prims.data();
    const bool refine = refine_t && !any_hit;
    const RefineView rview = refine_view();
    auto refine_chunk = [&](size_t b, size_t e) {
      if (refine) refine_hits(rview, rays, hits, b, e);
    };
    if (opt_.kernel == TraceKernel::Wavefront && !stats) {
      trace_wavefront(any_hit, rays, n, hits, occ);
      parallel_for(n, kRefineGrain, opt_.threads, refine_chunk);
      timing.trace_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      return;
    }
    if (use_wide_) {
      const WideBvhView view = wide_.view(prims);
      parallel_for(n, kRayGrain, opt_.threads, [&](size_t b, size_t e) {
        wide_trace(isa_, view, built_.rebase, any_hit, rays + b, e - b, any_hit ? nullptr : hits + b,
                   any_hit ? occ + b : nullptr, stats ? stats + b : nullptr);
        refine_chunk(b, e);
      });
      timing.trace_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      return;
    }
    dispatch_accel(built_.kind, [&](auto accel_tag) {
      using Accel = typename decltype(accel_tag)::type;
      const typename Accel::View view = built_.view_as<typename Accel::View>(built_.blob.data());
      auto run = [&](auto algo_tag, auto any_tag, auto stats_tag) {
        constexpr TriangleAlgo A = decltype(algo_tag)::value;
        constexpr bool AnyHit = decltype(any_tag)::value, Stats = decltype(stats_tag)::value;
        parallel_for(n, kRayGrain, opt_.threads, [&](size_t b, size_t e) {
          for (size_t i = b; i < e; ++i) {
            const Hit h = trace_ray<Accel, A, AnyHit, Stats>(view, prims, built_.rebase, rays[i], Stats ? stats + i : nullptr);
            if (AnyHit) occ[i] = h.valid();
            else hits[i] = h;
          }
          refine_chunk(b, e);
        });
      };
      auto with_flags = [&](auto algo_tag) {
        using T = std::true_type;
        using F = std::false_type;
        if (any_hit) stats ? run(algo_tag, T{}, T{}) : run(algo_tag, T{}, F{});
        else stats ? run(algo_tag, F{}, T{}) : run(algo_tag, F{}, F{});
      };
      if constexpr (std::is_same<Accel, BruteForceAccel>::value) dispatch_triangle_algo(opt_.triangle, with_flags);
      else with_flags(AlgoTag<TriangleAlgo::Watertight>{});
    });
    timing.trace_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  }
  /// The wavefront organisation on the host: the traversal stage over every active ray, then the
  /// intersection stage over the rays that reached a leaf, until no ray is active (bvh only).
  void trace_wavefront(bool any_hit, const Ray* rays, size_t n, Hit* hits, uint8_t* occ) const {
    if (n > 0xFFFFFFFFull) throw Error("at most 2^32-1 rays per call");
    const BvhView view = built_.view_as<BvhView>(built_.blob.data());
    const PackedPrim* prims = built_.prims.data();
    const uint32_t entries = wavefront_stack_entries(built_.stats.depth);
    std::vector<uint32_t> node(n, kWavefrontStart), sp(n, 0), leaf(n), stack_nodes(size_t(entries) * n);
    std::vector<float> stack_ts(size_t(entries) * n);
    const WavefrontStack stack{stack_nodes.data(), stack_ts.data(), uint32_t(n)};
    std::vector<Hit> run(n);
    std::vector<Ray> ray(n);  // re-based once (accel/rebase.h); the GPU stages re-base on every read
    std::vector<float> shift(n);
    std::vector<uint32_t> active, queue(n);
    active.reserve(n);
    for (size_t i = 0; i < n; ++i) {
      run[i] = miss_hit();
      ray[i] = rebased(built_.rebase, rays[i], &shift[i]);
      if (ray_is_valid(rays[i])) {
        run[i].t = ray[i].tmax;
        active.push_back(uint32_t(i));
      } else if (any_hit) {
        occ[i] = 0;
      } else {
        hits[i] = miss_hit();
      }
    }
    auto finish = [&](uint32_t r) {
      if (any_hit) {
        occ[r] = 0;
      } else {
        Hit h = run[r];
        h.t = h.valid() ? unrebase_t(h.t, shift[r]) : INFINITY;
        hits[r] = h;
      }
    };
    while (!active.empty()) {
      std::atomic<size_t> queued{0};
      parallel_for(active.size(), kRayGrain, opt_.threads, [&](size_t b, size_t e) {
        for (size_t k = b; k < e; ++k) {
          const uint32_t r = active[k];
          if (bvh_wavefront_traverse(view, ray[r], run[r].t, r, node[r], sp[r], stack, &leaf[r])) queue[queued++] = r;
          else finish(r);
        }
      });
      std::atomic<size_t> kept{0};
      parallel_for(queued.load(), kRayGrain, opt_.threads, [&](size_t b, size_t e) {
        for (size_t k = b; k < e; ++k) {
          const uint32_t r = queue[k];
          if (any_hit) {
            Hit h = run[r];
            if (bvh_wavefront_intersect<true>(view, prims, ray[r], leaf[r], h)) {
              occ[r] = 1;
              continue;
            }
          } else {
            bvh_wavefront_intersect<false>(view, prims, ray[r], leaf[r], run[r]);
          }
          active[kept++] = r;
        }
      });
      active.resize(kept.load());
    }
  }

  TraceOptions opt_;
  BuiltAccel built_;
  std::vector<uint32_t> slot_of_id_;  ///< refine_view: id → slot (empty: the same)
  std::unique_ptr<RefitTopology> topology_;  ///< made on the first refit
  bool use_wide_ = false;
  CpuIsa isa_ = CpuIsa::Portable;
  WideBvhCpu wide_;
};

}  // namespace

std::unique_ptr<Backend> make_cpu_backend(BuiltAccel built, const TraceOptions& opt) {
  return std::make_unique<CpuBackend>(std::move(built), opt);
}

}  // namespace cutrace
