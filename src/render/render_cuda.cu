// GPU render path: one thread per pixel runs the shared Whitted integrator over brute-force
// traversal (own ray, own triangle loop). Rows are launched in bands so progress can be shown.
#include <algorithm>

#include "cutrace/trace/dispatch.h"
#include "render/render_setup.h"
#include "cutrace/core/cuda/cuda_util.h"

namespace cutrace {
namespace {

template <class Accel, TriangleAlgo A>
struct DeviceTrace {
  typename Accel::View view;
  const PackedPrim* prims;
  RebaseFrame rebase;
  __device__ Hit closest(const Ray& r) const { return trace_ray<Accel, A, false, false>(view, prims, rebase, r, nullptr); }
  __device__ bool occluded(const Ray& r) const { return trace_ray<Accel, A, true, false>(view, prims, rebase, r, nullptr).valid(); }
};

constexpr int kTileX = 16, kTileY = 8;

template <class Accel, TriangleAlgo A>
__global__ void __launch_bounds__(kTileX * kTileY) whitted_kernel(ShadingView shade, DeviceTrace<Accel, A> tracer, CameraFrame frame,
                                                                  uint32_t y_begin, uint32_t y_end, int max_depth,
                                                                  Vec3f* pixels, uint32_t* ray_counts) {
  const uint32_t x = blockIdx.x * kTileX + threadIdx.x;
  const uint32_t y = y_begin + blockIdx.y * kTileY + threadIdx.y;
  if (x >= frame.width || y >= y_end) return;
  uint32_t count = 0;
  const Vec3f l = whitted_radiance(shade, tracer, primary_ray(frame, x, y), max_depth, &count);
  const size_t idx = size_t(y) * frame.width + x;
  pixels[idx] = l;
  ray_counts[idx] = count;
}

}  // namespace

Image render_cuda(const ShadingData& data, const CameraFrame& frame, const RenderOptions& opt,
                  RenderStats& stats) {
  cuda::require_device();
  cuda::EventTimer setup_timer;
  setup_timer.start(nullptr);
  auto tris = cuda::to_device(data.tris, "triangles");
  auto packed = cuda::to_device(data.accel.prims, "primitives");
  cuda::DeviceBuffer<uint8_t> blob(data.accel.blob.size_bytes(), "acceleration structure");
  if (data.accel.blob.size_bytes()) blob.upload(data.accel.blob.data(), data.accel.blob.size_bytes());
  auto spheres = cuda::to_device(data.spheres, "spheres");
  auto tri_mat = cuda::to_device(data.tri_material, "triangle materials");
  auto normals = cuda::to_device(data.normals, "shading normals");
  auto sph_mat = cuda::to_device(data.sphere_material, "sphere materials");
  auto mats = cuda::to_device(data.materials, "materials");
  auto lights = cuda::to_device(data.lights, "lights");
  const size_t npix = size_t(frame.width) * frame.height;
  cuda::DeviceBuffer<Vec3f> pixels(npix, "image");
  cuda::DeviceBuffer<uint32_t> counts(npix, "ray counters");
  stats.setup_ms += setup_timer.stop(nullptr);

  ShadingView shade = data.view();
  shade.tris = tris.get();
  shade.spheres = spheres.get();
  shade.tri_material = tri_mat.get();
  shade.normals = data.normals.empty() ? nullptr : normals.get();
  shade.sphere_material = sph_mat.get();
  shade.materials = mats.get();
  shade.lights = lights.get();

  // bands of rows: about 1/32 of the image each, whole tiles
  const uint32_t band = std::max<uint32_t>(kTileY, (frame.height / 32 + kTileY - 1) / kTileY * kTileY);
  double kernel_ms = 0.0;
  cuda::EventTimer timer;
  for (uint32_t y0 = 0; y0 < frame.height; y0 += band) {
    const uint32_t y1 = std::min(frame.height, y0 + band);
    const dim3 block(kTileX, kTileY);
    const dim3 grid((frame.width + kTileX - 1) / kTileX, (y1 - y0 + kTileY - 1) / kTileY);
    timer.start(nullptr);
    dispatch_render_tracer(data.accel, opt.trace.triangle, [&](auto accel_tag, auto algo_tag) {
      using Accel = typename decltype(accel_tag)::type;
      const DeviceTrace<Accel, decltype(algo_tag)::value> tracer{
          data.accel.view_as<typename Accel::View>(reinterpret_cast<const uint8_t*>(blob.get())), packed.get(), data.accel.rebase};
      whitted_kernel<<<grid, block>>>(shade, tracer, frame, y0, y1, opt.max_depth, pixels.get(), counts.get());
    });
    cuda::check_launch("whitted render kernel");
    kernel_ms += timer.stop(nullptr);
    cuda::check(cudaGetLastError(), "whitted render kernel");
    if (opt.progress) opt.progress(double(y1) / frame.height);
  }
  stats.render_ms = kernel_ms;

  Image img(frame.width, frame.height);
  pixels.download(img.pixels.data(), npix);
  std::vector<uint32_t> host_counts(npix);
  counts.download(host_counts.data(), npix);
  cuda::check(cudaDeviceSynchronize(), "copying the image to the host");
  stats.rays = 0;
  for (uint32_t c : host_counts) stats.rays += c;
  return img;
}

}  // namespace cutrace
