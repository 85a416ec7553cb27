// The point-query engine on the GPU: point_query.h / winding_number.h, one thread per point, over
// the BVH uploaded once. Host arrays are staged through device buffers.
#include "cutrace/core/cuda/cuda_util.h"
#include "trace/point_engine.h"

namespace cutrace {
namespace {

using cuda::DeviceBuffer;

constexpr unsigned kPointBlock = 128;

__global__ void closest_point_kernel(BvhView view, const PackedPrim* prims, const Vec3f* p, size_t n, PointHit* out) {
  const size_t i = size_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i >= n) return;
  PointHit h;
  bvh_closest_point(view, prims, p[i], h);
  out[i] = h;
}

__global__ void winding_kernel(BvhView view, const WindingNode* wn, const PackedPrim* prims, const Vec3f* p, size_t n,
                               float beta, float* out) {
  const size_t i = size_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < n) out[i] = bvh_winding_number(view, wn, prims, p[i], beta);
}

class CudaPointEngine final : public PointEngine {
 public:
  CudaPointEngine(PointData d, int device) : d_(std::move(d)), device_(device) {
    const cuda::DeviceScope on(device_);
    prims_ = cuda::to_device(d_.bvh.prims, "point-query primitives");
    blob_.allocate(d_.bvh.blob.size_bytes(), "point-query BVH");
    if (d_.bvh.blob.size_bytes()) blob_.upload(d_.bvh.blob.data(), d_.bvh.blob.size_bytes());
    winding_ = cuda::to_device(d_.winding, "winding-number nodes");
    cuda::check(cudaDeviceSynchronize(), "uploading the point-query BVH");
    view_ = d_.bvh.view_as<BvhView>(blob_.get());
  }
  /// Frees the device memory on the device it lives on.
  ~CudaPointEngine() override {
    const cuda::QuietDeviceScope on(device_);
    prims_.release();
    blob_.release();
    winding_.release();
    points_.release();
    out_.release();
  }

  void closest(const Vec3f* p, size_t n, PointHit* out, bool on_device, void* stream, TraceTiming& t) override {
    run(p, n, out, on_device, stream, t, [&](const Vec3f* dp, PointHit* dout, cudaStream_t s) {
      closest_point_kernel<<<blocks(n), kPointBlock, 0, s>>>(view_, prims_.get(), dp, n, dout);
    });
  }
  void winding(const Vec3f* p, size_t n, float* out, float beta, bool on_device, void* stream, TraceTiming& t) override {
    run(p, n, out, on_device, stream, t, [&](const Vec3f* dp, float* dout, cudaStream_t s) {
      winding_kernel<<<blocks(n), kPointBlock, 0, s>>>(view_, winding_.get(), prims_.get(), dp, n, beta, dout);
    });
  }
  size_t bytes() const override { return blob_.bytes() + prims_.bytes() + winding_.bytes(); }

 private:
  static unsigned blocks(size_t n) { return unsigned((n + kPointBlock - 1) / kPointBlock); }

  /// Times launch(device points, device output, stream); host arrays are staged both ways.
  template <class T, class Launch>
  void run(const Vec3f* p, size_t n, T* out, bool on_device, void* stream, TraceTiming& t, Launch launch) {
    if (n == 0) return;
    const cuda::DeviceScope on(device_);
    const cudaStream_t s = static_cast<cudaStream_t>(stream);
    const Vec3f* dp = p;
    T* dout = out;
    if (!on_device) {
      points_.reserve(n, "query points");
      points_.upload(p, n, s);
      out_.reserve((n * sizeof(T) + 15) / 16, "point-query results");
      dp = points_.get();
      dout = reinterpret_cast<T*>(out_.get());
    }
    cuda::EventTimer timer;
    timer.start(s);
    launch(dp, dout, s);
    cuda::check_launch("point query");
    t.trace_ms = timer.stop(s);
    if (!on_device) {
      cuda::check(cudaMemcpyAsync(out, dout, n * sizeof(T), cudaMemcpyDeviceToHost, s), "cudaMemcpy to host");
      cuda::check(cudaStreamSynchronize(s), "copying results to the host");
    }
  }

  PointData d_;
  int device_;
  DeviceBuffer<PackedPrim> prims_;
  DeviceBuffer<uint8_t> blob_;
  DeviceBuffer<WindingNode> winding_;
  DeviceBuffer<Vec3f> points_;
  DeviceBuffer<float4> out_;
  BvhView view_{};
};

}  // namespace

std::unique_ptr<PointEngine> make_cuda_point_engine(PointData data, int device) {
  return std::make_unique<CudaPointEngine>(std::move(data), device);
}

}  // namespace cutrace
