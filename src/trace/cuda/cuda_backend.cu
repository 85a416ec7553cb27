// CUDA backend: the built structure in device memory (one blob + the primitive records), host and
// device entry points, kernel timing with events. Every entry point runs on the Tracer's own
// device (opt.device_index) through a DeviceScope, so backends on several devices share a process.
#include <algorithm>

#include <chrono>
#include <memory>

#include "builders/accel_refit.h"
#include "builders/cuda/gpu_bvh_builder.h"
#include "builders/cuda/gpu_refit.h"
#include "cutrace/core/cuda/for_each.cuh"
#include "cutrace/accel/bvh_wavefront.h"
#include "cutrace/accel/dispatch.h"
#include "trace/backend.h"
#include "cutrace/core/cuda/cuda_util.h"
#include "trace/cuda/launch.h"
#include "trace/cuda/wavefront.h"

namespace cutrace {
namespace {

using cuda::DeviceBuffer;

/// refine_hit_t over n closest hits: a pass of its own after the traversal (trace/refine_t.h).
void refine_hits(RefineView view, const Ray* d_rays, size_t n, Hit* d_hits, cudaStream_t s) {
  cuda::for_each_kernel<<<cuda::blocks_for(n), cuda::kBlock, 0, s>>>(
      n, [=] CT_HD(size_t i) { refine_hit_t(view, d_rays[i], d_hits[i]); });
}

class CudaBackend final : public Backend {
 public:
  CudaBackend(BuiltAccel built, const TraceOptions& opt) : opt_(opt), built_(std::move(built)) {
    const cuda::DeviceScope on(opt_.device_index);
    prims_ = cuda::to_device(built_.prims, "primitives");
    blob_.allocate(built_.blob.size_bytes(), "acceleration structure");
    if (built_.blob.size_bytes()) blob_.upload(built_.blob.data(), built_.blob.size_bytes());
    upload_slots();
    cuda::check(cudaDeviceSynchronize(), "uploading the scene");
    count_persistent_blocks();
  }
  /// A structure built on the device (build/cuda/gpu_bvh_builder.h): its arrays are used in place.
  CudaBackend(cuda::DeviceBuiltAccel built, const TraceOptions& opt)
      : opt_(opt), built_(std::move(built.host)), prims_(std::move(built.prims)), blob_(std::move(built.blob)) {
    const cuda::DeviceScope on(opt_.device_index);
    upload_slots();
    cuda::check(cudaDeviceSynchronize(), "uploading the primitive slots");
    count_persistent_blocks();
  }
  /// Frees the device memory on the device it lives on (no throwing here: plain calls).
  ~CudaBackend() override {
    const cuda::QuietDeviceScope on(opt_.device_index);
    prims_.release();
    blob_.release();
    d_rays_.release();
    d_hits_.release();
    d_occ_.release();
    d_stats_.release();
    counter_.release();
    slot_of_id_.release();
    refit_.reset();
    wavefront_ = cuda::WavefrontBuffers{};
  }

  void closest_hit(const Ray* rays, size_t n, Hit* hits, TraversalStats* stats, TraceTiming& timing) override {
    trace(false, rays, n, hits, nullptr, stats, timing);
  }
  void any_hit(const Ray* rays, size_t n, uint8_t* occ, TraversalStats* stats, TraceTiming& timing) override {
    trace(true, rays, n, nullptr, occ, stats, timing);
  }
  void closest_hit_device(const Ray* d_rays, size_t n, Hit* d_hits, TraversalStats* d_stats, void* stream,
                          TraceTiming& timing) override {
    trace_device(false, d_rays, n, d_hits, nullptr, d_stats, stream, timing);
  }
  void any_hit_device(const Ray* d_rays, size_t n, uint8_t* d_occ, TraversalStats* d_stats, void* stream,
                      TraceTiming& timing) override {
    trace_device(true, d_rays, n, nullptr, d_occ, d_stats, stream, timing);
  }

  KernelInfo kernel_info(bool any_hit) const override {
    const cuda::DeviceScope on(opt_.device_index);
    KernelInfo info;
    cuda::LaunchArgs args{prims_.get(), uint32_t(built_.prims.size()), nullptr, 0, nullptr, nullptr, nullptr, nullptr,
                          opt_.kernel, nullptr, built_.rebase};
    args.any_hit = any_hit;
    launch(args, &info);
    return info;
  }

  void set_image_width(uint32_t width) override { opt_.image_width = width; }

  RefineView refine_view() const override { return {prims_.get(), slot_of_id_.get(), uint32_t(built_.prims.size())}; }

  TraceView trace_view() const override {
    TraceView v;
    v.kind = built_.kind;
    v.built = &built_;
    v.blob = reinterpret_cast<const uint8_t*>(blob_.get());
    v.records = refine_view();
    return v;
  }

  /// bvh, bvh-stackless: the refit kernels on the device arrays (gpu_refit.h; the host copy of the
  /// nodes stays as built, for statistics). cwbvh: refit and requantized on the host copy, then
  /// uploaded (its quantization is host code; report.ms includes the upload).
  bool refit(const std::vector<PackedPrim>& by_id, RefitReport& report) override {
    if (!refits(built_.kind)) return false;
    if (!topology_) topology_ = std::make_unique<RefitTopology>(refit_topology(built_));
    if (!topology_->complete) return false;
    const cuda::DeviceScope on(opt_.device_index);
    if (built_.kind == AccelKind::Cwbvh) {
      const auto t0 = std::chrono::steady_clock::now();
      report.sah_cost = refit_accel(built_, *topology_, by_id, opt_.threads);
      prims_.upload(built_.prims.data(), built_.prims.size());
      blob_.upload(built_.blob.data(), built_.blob.size_bytes());
      cuda::check(cudaStreamSynchronize(nullptr), "uploading the refit structure");
      report.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      return true;
    }
    if (!refit_) refit_ = std::make_unique<cuda::DeviceBvhRefit>(*topology_);
    const BvhView v = built_.view_as<BvhView>(reinterpret_cast<const uint8_t*>(blob_.get()));
    Aabb root;
    report.sah_cost = refit_->run(const_cast<BvhNode*>(v.nodes), v.num_nodes, prims_.get(), by_id, &root, &report.ms);
    built_.rebase = RebaseFrame::around(root);
    return true;
  }
  size_t accel_bytes() const override { return blob_.bytes() + prims_.bytes(); }
  const AccelBuildStats& build_stats() const override { return built_.stats; }

 private:
  /// Host arrays, staged through the device buffers: closest hit into `hits`, or any hit into `occ`.
  void trace(bool any_hit, const Ray* rays, size_t n, Hit* hits, uint8_t* occ, TraversalStats* stats,
             TraceTiming& timing) {
    if (n == 0) return;
    if (n > 0xFFFFFFFFull) throw Error("at most 2^32-1 rays per call");
    const cuda::DeviceScope on(opt_.device_index);
    d_rays_.reserve(n, "rays");
    d_rays_.upload(rays, n);
    if (any_hit) d_occ_.reserve(n, "occlusion flags");
    else d_hits_.reserve(n, "hits");
    if (stats) d_stats_.reserve(n, "traversal statistics");
    trace_device(any_hit, d_rays_.get(), n, any_hit ? nullptr : d_hits_.get(), any_hit ? d_occ_.get() : nullptr,
                 stats ? d_stats_.get() : nullptr, nullptr, timing);
    if (any_hit) d_occ_.download(occ, n);
    else d_hits_.download(hits, n);
    if (stats) d_stats_.download(stats, n);
    cuda::check(cudaStreamSynchronize(nullptr), "copying results to the host");
  }

  void trace_device(bool any_hit, const Ray* d_rays, size_t n, Hit* d_hits, uint8_t* d_occ, TraversalStats* d_stats,
                    void* stream, TraceTiming& timing) {
    if (n == 0) return;
    if (n > 0xFFFFFFFFull) throw Error("at most 2^32-1 rays per call");
    const cuda::DeviceScope on(opt_.device_index);
    const cudaStream_t s = static_cast<cudaStream_t>(stream);
    cuda::LaunchArgs args{prims_.get(), uint32_t(built_.prims.size()), d_rays, uint32_t(n),
                          any_hit ? nullptr : d_hits, any_hit ? d_occ : nullptr, d_stats, s, opt_.kernel, counter_.get(), built_.rebase};
    args.any_hit = any_hit;
    args.image_width = opt_.image_width;
    cuda::EventTimer timer;
    timer.start(s);
    launch(args, nullptr);
    if (!any_hit && refine_t) refine_hits(refine_view(), d_rays, n, d_hits, s);
    timing.trace_ms = timer.stop(s);
    cuda::check(cudaGetLastError(), "trace kernel");
  }

  /// refine_view's id → slot map on the device (null when every primitive sits at its id).
  void upload_slots() {
    const std::vector<uint32_t> slots = slots_of_ids(built_.prims);
    slot_of_id_ = cuda::to_device(slots, "primitive slots");
  }

  void count_persistent_blocks() {
    int sms = 0;
    cuda::check(cudaDeviceGetAttribute(&sms, cudaDevAttrMultiProcessorCount, opt_.device_index), "cudaDeviceGetAttribute");
    persistent_blocks_ = uint32_t(sms) * 16u;
    counter_.allocate(2, "ray fetch counter");  // one 64-bit word
  }

  /// Launches the query's kernel, or with `info` describes it.
  void launch(const cuda::LaunchArgs& args, KernelInfo* info) const {
    if (built_.kind == AccelKind::Brute) return cuda::launch_brute(opt_.mapping, opt_.triangle, args, persistent_blocks_, info);
    if (opt_.kernel == TraceKernel::Wavefront && !args.stats)  // statistics: counted by the megakernel
      return cuda::launch_bvh_wavefront(built_.view_as<BvhView>(reinterpret_cast<const uint8_t*>(blob_.get())), args,
                                        wavefront_, wavefront_stack_entries(built_.stats.depth), info);
    dispatch_accel(built_.kind, [&](auto tag) {
      using Accel = typename decltype(tag)::type;
      if constexpr (!std::is_same<Accel, BruteForceAccel>::value)
        cuda::launch_accel<Accel>(built_.view_as<typename Accel::View>(reinterpret_cast<const uint8_t*>(blob_.get())), args, info);
    });
  }

  TraceOptions opt_;
  BuiltAccel built_;
  DeviceBuffer<PackedPrim> prims_;
  DeviceBuffer<uint8_t> blob_;
  DeviceBuffer<Ray> d_rays_;
  DeviceBuffer<Hit> d_hits_;
  DeviceBuffer<uint8_t> d_occ_;
  DeviceBuffer<TraversalStats> d_stats_;
  DeviceBuffer<uint32_t> counter_;
  DeviceBuffer<uint32_t> slot_of_id_;
  std::unique_ptr<RefitTopology> topology_;     ///< made on the first refit
  std::unique_ptr<cuda::DeviceBvhRefit> refit_;  ///< its device copy and scratch
  mutable cuda::WavefrontBuffers wavefront_;
  uint32_t persistent_blocks_ = 0;
};

}  // namespace

std::unique_ptr<Backend> make_cuda_backend(BuiltAccel built, const TraceOptions& opt) {
  return std::make_unique<CudaBackend>(std::move(built), opt);
}

std::unique_ptr<Backend> make_cuda_backend_built_on_device(std::vector<PackedPrim> prims, const TraceOptions& opt) {
  const cuda::DeviceScope on(opt.device_index);
  return std::make_unique<CudaBackend>(cuda::build_accel_on_device(opt.accel, std::move(prims), opt.build), opt);
}

}  // namespace cutrace
