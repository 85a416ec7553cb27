// GPU render path (megakernel): one thread per pixel runs the shared per-sample function
// (pixel_sample: Whitted or path tracing, render/path.h) for a pass of samples and adds them to the
// pixel's sums, in sample order as the CPU does. Passes of 1, 1, 2, 4, … samples, each launched in
// bands of rows so progress can be shown and the time limit checked.
#include <algorithm>

#include "cutrace/accel/dispatch.h"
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
__global__ void __launch_bounds__(kTileX * kTileY) render_kernel(PixelParams params, DeviceTrace<Accel, A> tracer,
                                                                 CropWindow win, uint32_t y_begin, uint32_t y_end,
                                                                 uint32_t s0, uint32_t s1,
                                                                 Vec3f* sum, Vec3f* albedo, Vec3f* normal, float* depth,
                                                                 uint32_t* depth_hits, unsigned long long* ray_counts) {
  const uint32_t x = win.x0 + blockIdx.x * kTileX + threadIdx.x;
  const uint32_t y = y_begin + blockIdx.y * kTileY + threadIdx.y;
  if (x >= win.x1 || y >= y_end) return;
  const size_t idx = size_t(y - win.y0) * win.width() + (x - win.x0);  // the sums cover the window
  uint32_t count = 0;
  Vec3f l = sum[idx];
  for (uint32_t k = s0; k < s1; ++k) {
    PathAov a;
    l += pixel_sample(params, tracer, x, y, k, &count, albedo ? &a : nullptr);
    if (albedo) {
      albedo[idx] += a.albedo;
      normal[idx] += a.normal;
      if (isfinite(a.depth)) {
        depth[idx] += a.depth;
        ++depth_hits[idx];
      }
    }
  }
  sum[idx] = l;
  ray_counts[idx] += count;
}

}  // namespace

void render_cuda(const ShadingData& data, const PixelParams& host_params, const RenderOptions& opt, uint32_t spp, bool aov,
                 std::vector<Vec3f>& sum, std::vector<Vec3f>& albedo, std::vector<Vec3f>& normal, std::vector<float>& depth,
                 std::vector<uint32_t>& depth_hits, RenderStats& stats) {
  const cuda::DeviceScope on(opt.trace.device_index);  // the render's device, the caller's restored after
  cuda::EventTimer setup_timer;
  setup_timer.start(nullptr);
  auto tris = cuda::to_device(data.tris, "triangles");
  auto packed = cuda::to_device(data.accel.prims, "primitives");
  cuda::DeviceBuffer<uint8_t> blob(data.accel.blob.size_bytes(), "acceleration structure");
  if (data.accel.blob.size_bytes()) blob.upload(data.accel.blob.data(), data.accel.blob.size_bytes());
  auto spheres = cuda::to_device(data.spheres, "spheres");
  auto tri_mat = cuda::to_device(data.tri_material, "triangle materials");
  auto normals = cuda::to_device(data.normals, "shading normals");
  auto uvs = cuda::to_device(data.uvs, "texture coordinates");
  auto tangents = cuda::to_device(data.tangents, "tangents");
  auto texels = cuda::to_device(data.texels, "texture texels");
  auto textures = cuda::to_device(data.textures, "texture descriptors");
  auto sph_mat = cuda::to_device(data.sphere_material, "sphere materials");
  auto mats = cuda::to_device(data.materials, "materials");
  auto lights = cuda::to_device(data.lights, "lights");
  auto render_lights = cuda::to_device(data.render_lights, "path tracer lights");
  auto alias = cuda::to_device(data.alias, "light alias table");
  auto tri_pdf = cuda::to_device(data.tri_area_pdf, "light densities");
  auto env_texels = cuda::to_device(data.env_texels, "environment map");
  auto env_marginal = cuda::to_device(data.env_marginal, "environment CDF");
  auto env_conditional = cuda::to_device(data.env_conditional, "environment CDF");
  auto env_rows = cuda::to_device(data.env_rows, "environment CDF");
  const CropWindow win = render_window(opt);
  const size_t npix = size_t(win.width()) * win.height();
  auto d_sum = cuda::to_device(sum, "image");
  std::vector<unsigned long long> zero_counts(npix, 0ull);
  auto counts = cuda::to_device(zero_counts, "ray counters");
  std::vector<Vec3f> none3;
  std::vector<float> none1;
  std::vector<uint32_t> none_u;
  auto d_albedo = cuda::to_device(aov ? albedo : none3, "albedo AOV");
  auto d_normal = cuda::to_device(aov ? normal : none3, "normal AOV");
  auto d_depth = cuda::to_device(aov ? depth : none1, "depth AOV");
  auto d_depth_hits = cuda::to_device(aov ? depth_hits : none_u, "depth AOV");
  stats.setup_ms += setup_timer.stop(nullptr);

  PixelParams params = host_params;
  ShadingView& shade = params.shade;
  shade.tris = tris.get();
  shade.spheres = spheres.get();
  shade.tri_material = tri_mat.get();
  shade.normals = data.normals.empty() ? nullptr : normals.get();
  shade.uvs = data.uvs.empty() ? nullptr : uvs.get();
  shade.tangents = data.tangents.empty() ? nullptr : tangents.get();
  shade.textures.texels = data.texels.empty() ? nullptr : texels.get();
  shade.textures.textures = data.textures.empty() ? nullptr : textures.get();
  shade.sphere_material = sph_mat.get();
  shade.materials = mats.get();
  shade.lights = lights.get();
  LightView& L = params.lights;
  L.lights = render_lights.get();
  L.alias = alias.get();
  L.tri_area_pdf = data.tri_area_pdf.empty() ? nullptr : tri_pdf.get();
  if (!data.env_texels.empty()) {
    L.env.texels = env_texels.get();
    L.env.marginal = env_marginal.get();
    L.env.conditional = env_conditional.get();
    L.env.row_integral = env_rows.get();
  }

  const uint32_t width = win.width(), height = win.height();
  // bands of rows: about 1/32 of the window each, whole tiles
  const uint32_t band = std::max<uint32_t>(kTileY, (height / 32 + kTileY - 1) / kTileY * kTileY);
  double kernel_ms = 0.0;
  cuda::EventTimer timer;
  uint32_t done = 0;
  while (done < spp) {
    const uint32_t n = next_pass_samples(done, spp);
    for (uint32_t y0 = 0; y0 < height; y0 += band) {  // rows of the window
      const uint32_t y1 = std::min(height, y0 + band);
      const dim3 block(kTileX, kTileY);
      const dim3 grid((width + kTileX - 1) / kTileX, (y1 - y0 + kTileY - 1) / kTileY);
      timer.start(nullptr);
      dispatch_render_tracer(data.accel, opt.trace.triangle, [&](auto accel_tag, auto algo_tag) {
        using Accel = typename decltype(accel_tag)::type;
        const DeviceTrace<Accel, decltype(algo_tag)::value> tracer{
            data.accel.view_as<typename Accel::View>(reinterpret_cast<const uint8_t*>(blob.get())), packed.get(), data.accel.rebase};
        render_kernel<<<grid, block>>>(params, tracer, win, win.y0 + y0, win.y0 + y1, done, done + n, d_sum.get(),
                                       aov ? d_albedo.get() : nullptr, aov ? d_normal.get() : nullptr, aov ? d_depth.get() : nullptr,
                                       aov ? d_depth_hits.get() : nullptr, counts.get());
      });
      cuda::check_launch("render kernel");
      kernel_ms += timer.stop(nullptr);
      cuda::check(cudaGetLastError(), "render kernel");
      if (opt.progress) opt.progress((double(done) + double(n) * y1 / height) / spp);
    }
    done += n;
    if (opt.time_limit_s > 0.0 && kernel_ms >= opt.time_limit_s * 1e3) break;
  }
  stats.render_ms = kernel_ms;
  stats.spp = done;

  d_sum.download(sum.data(), npix);
  if (aov) {
    d_albedo.download(albedo.data(), npix);
    d_normal.download(normal.data(), npix);
    d_depth.download(depth.data(), npix);
    d_depth_hits.download(depth_hits.data(), npix);
  }
  std::vector<unsigned long long> host_counts(npix);
  counts.download(host_counts.data(), npix);
  cuda::check(cudaDeviceSynchronize(), "copying the image to the host");
  stats.rays = 0;
  for (unsigned long long c : host_counts) stats.rays += c;
}

}  // namespace cutrace
