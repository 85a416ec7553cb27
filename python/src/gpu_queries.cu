// The CUDA query backend: query_pipeline.h with each per-ray step a kernel on the caller's
// stream and the Tracer's device API underneath (its multi-hit walks are the engine's kernels). Device rays are read in place (the step that
// loads them writes cutrace's 8-float rays into a scratch buffer, as the traversal reads them);
// host rays and results are staged through device buffers. Scratch buffers are kept by the scene
// between queries (they only grow) and freed with it.
#include "query_pipeline.h"
#include "cutrace/core/cuda/cuda_util.h"
#include "cutrace/core/cuda/for_each.cuh"

namespace cutrace::py {
namespace gpu {

using cuda::DeviceBuffer;

using cuda::blocks_for;
using cuda::for_each_kernel;
using cuda::kBlock;

/// Device copies of the primitive tables and the scratch of the queries.
struct Workspace {
  DeviceBuffer<uint32_t> geometry_id, local_id;
  DeviceBuffer<Vec3f> tri_normal;
  DeviceBuffer<Sphere> spheres;
  PrimTables tables{};

  DeviceBuffer<Ray> rays;
  DeviceBuffer<Hit> hits;
  DeviceBuffer<ListedHit> listed;
  DeviceBuffer<float> staged_rays;                 // host rays, uploaded
  DeviceBuffer<uint8_t> staged_out, staged_hits;   // results for the host, before the download
};

template <class T>
T* reserved(DeviceBuffer<T>& b, size_t n, const char* what) {
  b.reserve(std::max<size_t>(n, 1), what);
  return b.get();
}

class GpuExec {
 public:
  GpuExec(Tracer& tracer, Workspace& ws, cudaStream_t stream) : tracer_(tracer), ws_(ws), s_(stream) {}

  Ray* rays(size_t n) { return reserved(ws_.rays, n, "rays"); }
  Hit* hits(size_t n) { return reserved(ws_.hits, n, "hits"); }
  ListedHit* listed(size_t n) { return reserved(ws_.listed, n, "listed hits"); }
  const PrimTables& tables() const { return ws_.tables; }
  Tracer& tracer() { return tracer_; }
  static bool on_device() { return true; }
  void* stream() const { return s_; }

  template <class F>
  void for_each(size_t n, F f) {
    if (n == 0) return;
    for_each_kernel<<<blocks_for(n), kBlock, 0, s_>>>(n, f);
    cuda::check_launch("query step");
  }

 private:
  Tracer& tracer_;
  Workspace& ws_;
  cudaStream_t s_;
};

class GpuQueries final : public QueryBackend {
 public:
  GpuQueries(Tracer& tracer, const HostTables& t) : tracer_(tracer) {
    ws_.geometry_id = cuda::to_device(t.geometry_id, "primitive tables");
    ws_.local_id = cuda::to_device(t.local_id, "primitive tables");
    ws_.tri_normal = cuda::to_device(t.tri_normal, "primitive tables");
    ws_.spheres = cuda::to_device(t.spheres, "primitive tables");
    cuda::check(cudaDeviceSynchronize(), "uploading the primitive tables");
    ws_.tables = {ws_.geometry_id.get(), ws_.local_id.get(),
                  FaceView{ws_.tri_normal.get(), ws_.spheres.get(), t.num_triangles, uint32_t(t.geometry_id.size())}};
  }

  void cast_rays(const RaysView& r, const QueryOptions& o, uint8_t* out) override {
    run(r, o, out, BlockLayout(kClosestFields, r.n).bytes,
        [&](GpuExec& ex, const RaysView& dr, uint8_t* d_out) { py::cast_rays(ex, dr, o, ClosestOut::at(d_out, r.n)); });
  }
  void test_occlusions(const RaysView& r, const QueryOptions& o, uint8_t* out) override {
    run(r, o, out, BlockLayout(kOcclusionFields, r.n).bytes,
        [&](GpuExec& ex, const RaysView& dr, uint8_t* d_out) { py::test_occlusions(ex, dr, o, d_out); });
  }
  void count_intersections(const RaysView& r, const QueryOptions& o, uint8_t* out) override {
    run(r, o, out, BlockLayout(kCountFields, r.n).bytes, [&](GpuExec& ex, const RaysView& dr, uint8_t* d_out) {
      py::count_intersections(ex, dr, o, reinterpret_cast<int32_t*>(d_out));
    });
  }
  void list_intersections(const RaysView& r, const QueryOptions& o, uint8_t* splits,
                          const std::function<uint8_t*(size_t)>& allocate) override {
    uint8_t* host_hits = nullptr;
    size_t hits_bytes = 0;
    run(r, o, splits, BlockLayout(kSplitFields, r.n + 1).bytes, [&](GpuExec& ex, const RaysView& dr, uint8_t* d_splits) {
      const std::function<uint8_t*(size_t)> staged_allocate = [&](size_t total) {
        uint8_t* block = allocate(total);
        if (r.on_device) return block;
        host_hits = block;
        hits_bytes = BlockLayout(kListFields, total).bytes;
        return reserved(ws_.staged_hits, hits_bytes, "results");
      };
      py::list_intersections(ex, dr, o, reinterpret_cast<uint32_t*>(d_splits), staged_allocate);
    });
    if (hits_bytes) copy_device_to_host(host_hits, ws_.staged_hits.get(), hits_bytes, o.stream);
  }
  void closest_hit_raw(const Ray* rays, size_t n, bool on_device, Hit* hits, void* stream) override {
    if (on_device) tracer_.closest_hit_device(rays, n, hits, stream);
    else tracer_.closest_hit(rays, n, hits);
  }

 private:
  /// Runs body(exec, device rays, device output block) and, for host rays, stages both ways.
  template <class Body>
  void run(const RaysView& r, const QueryOptions& o, uint8_t* out, size_t out_bytes, Body body) {
    const cudaStream_t s = static_cast<cudaStream_t>(o.stream);
    GpuExec ex(tracer_, ws_, s);
    if (r.on_device) {
      body(ex, r, out);
      return;
    }
    body(ex, upload(r, s), reserved(ws_.staged_out, out_bytes, "results"));
    copy_device_to_host(out, ws_.staged_out.get(), out_bytes, o.stream);
  }
  RaysView upload(const RaysView& r, cudaStream_t s) {
    std::vector<float> packed(r.n * 6);
    for (size_t i = 0; i < r.n; ++i)
      for (int c = 0; c < 6; ++c) packed[i * 6 + c] = r.data[int64_t(i) * r.ray_stride + c * r.comp_stride];
    float* d = reserved(ws_.staged_rays, packed.size(), "rays");
    cuda::check(cudaMemcpyAsync(d, packed.data(), packed.size() * sizeof(float), cudaMemcpyHostToDevice, s),
                "cudaMemcpy to device");
    cuda::check(cudaStreamSynchronize(s), "uploading rays");
    return RaysView{d, r.n, 6, 1, true};
  }

  Tracer& tracer_;
  Workspace ws_;
};

}  // namespace gpu

std::unique_ptr<QueryBackend> make_gpu_queries(Tracer& tracer, const HostTables& tables) {
  return std::make_unique<gpu::GpuQueries>(tracer, tables);
}

void* device_alloc(size_t bytes, const char* what) { return cuda::device_malloc(std::max<size_t>(bytes, 1), what); }
void device_free(void* p) noexcept { cudaFree(p); }

void copy_device_to_host(void* dst, const void* src, size_t bytes, void* stream) {
  if (stream) cuda::check(cudaStreamSynchronize(static_cast<cudaStream_t>(stream)), "cudaStreamSynchronize");
  if (bytes) cuda::check(cudaMemcpy(dst, src, bytes, cudaMemcpyDeviceToHost), "cudaMemcpy to host");
}
void copy_host_to_device(void* dst, const void* src, size_t bytes) {
  if (bytes) cuda::check(cudaMemcpy(dst, src, bytes, cudaMemcpyHostToDevice), "cudaMemcpy to device");
}

}  // namespace cutrace::py
