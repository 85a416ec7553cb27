// The multi-hit queries on the GPU: src/trace/walk.h with each per-ray step a kernel on the
// caller's stream, the backend's device closest-hit query underneath. Host arrays are staged
// through device buffers. Scratch is kept between calls (it only grows) and freed with the Tracer.
#include <cub/device/device_scan.cuh>
#include <cuda/std/functional>

#include "cutrace/core/cuda/cuda_util.h"
#include "cutrace/core/cuda/for_each.cuh"
#include "trace/backend.h"
#include "trace/walk.h"

namespace cutrace {
namespace {

using cuda::DeviceBuffer;

using cuda::blocks_for;
using cuda::for_each_kernel;
using cuda::kBlock;

template <class F>
__global__ void any_of_kernel(size_t n, F f, uint32_t* flag) {
  const size_t i = size_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < n && f(i)) *flag = 1;  // every writer stores the same value
}

__global__ void narrow_kernel(const uint64_t* wide, size_t m, uint32_t* out) {
  const size_t i = size_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < m) out[i] = uint32_t(wide[i]);
}

template <class T>
T* reserved(DeviceBuffer<T>& b, size_t n, const char* what) {
  b.reserve(std::max<size_t>(n, 1), what);
  return b.get();
}

/// A flat scene's FaceTable in device memory.
struct DeviceFaces {
  DeviceBuffer<Vec3f> normals;
  DeviceBuffer<Sphere> spheres;
  FaceView view{};

  explicit DeviceFaces(const FaceTable& t) {
    normals = cuda::to_device(t.tri_normal, "triangle normals");
    spheres = cuda::to_device(t.spheres, "spheres");
    cuda::check(cudaDeviceSynchronize(), "uploading the face table");
    view = FaceView{normals.get(), spheres.get(), uint32_t(t.tri_normal.size()), uint32_t(t.tri_normal.size() + t.spheres.size())};
  }
};

/// The executor of walk.h on the device over a flat or a two-level scene (FlatWalk, InstancedWalk;
/// `faces` in device memory).
template <class Walk>
class DeviceExec {
 public:
  using Faces = typename Walk::Faces;
  using Refine = typename Walk::Refine;
  DeviceExec(Backend& b, Faces faces) : backend_(b), faces_(faces) {}
  /// The stream and timing of the next call.
  void bind(cudaStream_t s, TraceTiming& t) {
    s_ = s;
    t.trace_ms = 0.0;
    timing_ = &t;
  }

  Ray* rays(size_t n) { return reserved(rays_, n, "rays"); }
  Hit* hits(size_t n) { return reserved(hits_, n, "hits"); }
  Hit* best(size_t n) { return reserved(best_, n, "hits"); }
  uint32_t* counts(size_t n) { return reserved(counts_, n, "hit counts"); }
  Faces faces() const { return faces_; }
  const Refine* refine() {
    refine_ = Walk::refine(backend_);
    return backend_.refine_t ? &refine_ : nullptr;
  }

  void closest(const Ray* rays, size_t n, Hit* hits) {
    TraceTiming t;
    const QueryScope inner(backend_, false, true);  // unrefined, flattened ids
    backend_.closest_hit_device(rays, n, hits, nullptr, s_, t);
    timing_->trace_ms += t.trace_ms;
  }
  template <class F>
  void for_each(size_t n, F f) {
    if (n == 0) return;
    for_each_kernel<<<blocks_for(n), kBlock, 0, s_>>>(n, f);
    cuda::check_launch("query step");
  }
  template <class F>
  bool any_of(size_t n, F f) {
    if (n == 0) return false;
    uint32_t* flag = reserved(flag_, 1, "flag");
    cuda::check(cudaMemsetAsync(flag, 0, sizeof(uint32_t), s_), "cudaMemsetAsync");
    any_of_kernel<<<blocks_for(n), kBlock, 0, s_>>>(n, f, flag);
    cuda::check_launch("query step");
    uint32_t any = 0;
    cuda::check(cudaMemcpyAsync(&any, flag, sizeof(any), cudaMemcpyDeviceToHost, s_), "cudaMemcpyAsync");
    cuda::check(cudaStreamSynchronize(s_), "query step");
    return any != 0;
  }
  /// In 64 bits, so that a sum past 2^32 is seen (and refused by the caller).
  uint64_t exclusive_scan(const uint32_t* in, size_t m, uint32_t* out) {
    uint64_t* wide = reserved(wide_, m, "offsets");
    size_t temp = 0;
    cuda::check(cub::DeviceScan::ExclusiveScan(nullptr, temp, in, wide, ::cuda::std::plus<>{}, uint64_t(0), m, s_),
                "cub::DeviceScan");
    uint8_t* t = reserved(scan_temp_, temp, "scan scratch");
    cuda::check(cub::DeviceScan::ExclusiveScan(t, temp, in, wide, ::cuda::std::plus<>{}, uint64_t(0), m, s_),
                "cub::DeviceScan");
    narrow_kernel<<<blocks_for(m), kBlock, 0, s_>>>(wide, m, out);
    cuda::check_launch("offsets");
    uint64_t last = 0;
    uint32_t last_in = 0;
    cuda::check(cudaMemcpyAsync(&last, wide + m - 1, sizeof(last), cudaMemcpyDeviceToHost, s_), "cudaMemcpyAsync");
    cuda::check(cudaMemcpyAsync(&last_in, in + m - 1, sizeof(last_in), cudaMemcpyDeviceToHost, s_), "cudaMemcpyAsync");
    cuda::check(cudaStreamSynchronize(s_), "offsets");
    return last + last_in;
  }

  // staging of host arrays
  const Ray* upload_rays(const Ray* host, size_t n) {
    Ray* d = reserved(staged_rays_, n, "rays");
    if (n) cuda::check(cudaMemcpyAsync(d, host, n * sizeof(Ray), cudaMemcpyHostToDevice, s_), "cudaMemcpy to device");
    return d;
  }
  uint8_t* staged_out(size_t bytes) { return reserved(staged_out_, bytes, "results"); }
  ListedHit* staged_list(size_t n) { return reserved(staged_list_, n, "listed hits"); }
  void download(void* host, const void* dev, size_t bytes) {
    if (bytes) cuda::check(cudaMemcpyAsync(host, dev, bytes, cudaMemcpyDeviceToHost, s_), "cudaMemcpy to host");
    cuda::check(cudaStreamSynchronize(s_), "copying results to the host");
  }

 private:
  Backend& backend_;
  Faces faces_;
  Refine refine_;
  cudaStream_t s_ = nullptr;
  TraceTiming* timing_ = nullptr;
  DeviceBuffer<Ray> rays_, staged_rays_;
  DeviceBuffer<Hit> hits_, best_;
  DeviceBuffer<uint32_t> counts_, flag_;
  DeviceBuffer<uint64_t> wide_;
  DeviceBuffer<uint8_t> scan_temp_, staged_out_;
  DeviceBuffer<ListedHit> staged_list_;
};

template <class Walk>
class DeviceWalker final : public Walker {
 public:
  /// `owned`: the faces' device arrays when the walker made them (flat scenes), else null.
  DeviceWalker(Backend& b, typename Walk::Faces faces, std::unique_ptr<DeviceFaces> owned)
      : owned_(std::move(owned)), ex_(b, faces) {}

  void closest(const WalkCall& c, Hit* out, TraceTiming& t) override {
    run<Hit>(c, out, c.n, t, [&](const Ray* r, Hit* o) { walk::closest_culled(ex_, r, c.n, o); });
  }
  void any(const WalkCall& c, uint8_t* out, TraceTiming& t) override {
    run<uint8_t>(c, out, c.n, t, [&](const Ray* r, uint8_t* o) { walk::any_culled(ex_, r, c.n, o); });
  }
  void count(const WalkCall& c, uint32_t* out, TraceTiming& t) override {
    run<uint32_t>(c, out, c.n, t, [&](const Ray* r, uint32_t* o) { walk::count(ex_, r, c.n, c.cull, o); });
  }
  void list(const WalkCall& c, uint32_t* splits, const std::function<ListedHit*(size_t)>& allocate, TraceTiming& t) override {
    ListedHit* host_hits = nullptr;
    size_t total = 0;
    run<uint32_t>(c, splits, c.n + 1, t, [&](const Ray* r, uint32_t* d_splits) {
      const std::function<ListedHit*(size_t)> staged = [&](size_t m) {
        ListedHit* block = allocate(m);
        if (c.on_device) return block;
        host_hits = block;
        total = m;
        return ex_.staged_list(m);
      };
      walk::list(ex_, r, c.n, c.cull, d_splits, staged);
    });
    if (host_hits) ex_.download(host_hits, ex_.staged_list(total), total * sizeof(ListedHit));
  }

 private:
  /// Runs body(device rays, device output of `count` T) and, for host arrays, stages both ways.
  template <class T, class Body>
  void run(const WalkCall& c, T* out, size_t count, TraceTiming& t, Body body) {
    if (c.n > 0xFFFFFFFFull) throw Error("at most 2^32-1 rays per call");
    ex_.bind(static_cast<cudaStream_t>(c.stream), t);
    if (c.on_device) return body(c.rays, out);
    T* d_out = reinterpret_cast<T*>(ex_.staged_out(count * sizeof(T)));
    body(ex_.upload_rays(c.rays, c.n), d_out);
    ex_.download(out, d_out, count * sizeof(T));
  }

  std::unique_ptr<DeviceFaces> owned_;
  DeviceExec<Walk> ex_;
};

}  // namespace

std::unique_ptr<Walker> make_device_walker(Backend& backend, const FaceTable& faces) {
  auto owned = std::make_unique<DeviceFaces>(faces);
  const FaceView view = owned->view;
  return std::make_unique<DeviceWalker<FlatWalk>>(backend, view, std::move(owned));
}
std::unique_ptr<Walker> make_instanced_device_walker(Backend& backend) {
  return std::make_unique<DeviceWalker<InstancedWalk>>(backend, backend.instanced_surfaces(), nullptr);
}

}  // namespace cutrace
