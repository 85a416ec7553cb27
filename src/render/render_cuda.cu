// GPU render path, through the Tracer's device copy of the structure and primitive records (no
// second copy of the geometry; only shading data — materials, normals, texture coordinates,
// textures, lights — is uploaded here). Two pipelines:
// - megakernel: one thread per pixel runs the shared per-sample function (pixel_sample: Whitted or
//   path tracing, render/path.h) for a pass of samples, tracing with the Tracer's structure view,
//   and adds them to the pixel's sums in sample order as the CPU does; passes of 1, 1, 2, 4, …
//   samples, each launched in bands of rows so progress can be shown and the time limit checked;
// - wavefront: the stages of render/wavefront.h, one kernel each (src/render/wavefront_driver.h),
//   the extension and shadow queues traced by Tracer::closest_hit_device / any_hit_device.
#include <algorithm>

#include "cutrace/accel/dispatch.h"
#include "render/render_setup.h"
#include "render/wavefront_driver.h"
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
                                                                 uint32_t s0, uint32_t s1, FilmView film) {
  const uint32_t x = win.x0 + blockIdx.x * kTileX + threadIdx.x;
  const uint32_t y = y_begin + blockIdx.y * kTileY + threadIdx.y;
  if (x >= win.x1 || y >= y_end) return;
  const size_t idx = size_t(y - win.y0) * win.width() + (x - win.x0);  // the film covers the window
  for (uint32_t k = s0; k < s1; ++k) {
    PathAov a;
    uint32_t count = 0;
    const Vec3f l = pixel_sample(params, tracer, x, y, k, &count, film.albedo ? &a : nullptr);
    film_add(film, idx, l, a, count);
  }
}

constexpr uint32_t kStageBlock = 256;

/// One wavefront stage: stage(i) for every queue entry i < n.
template <class Stage>
__global__ void __launch_bounds__(kStageBlock) stage_kernel(Stage stage, uint32_t n) {
  const uint32_t i = blockIdx.x * kStageBlock + threadIdx.x;
  if (i < n) stage(i);
}

/// The wavefront's device executor (render/wavefront_driver.h): a kernel per stage, the Tracer's
/// device-pointer queries, queue counters read back once per stage that needs them.
struct DeviceExec {
  Tracer& tracer;
  template <class T>
  using Buffer = cuda::DeviceBuffer<T>;
  template <class T>
  cuda::DeviceBuffer<T> alloc(size_t n) {
    return cuda::DeviceBuffer<T>(n, "wavefront queues");
  }
  template <class T>
  static T* ptr(cuda::DeviceBuffer<T>& b) {
    return b.get();
  }
  template <class Stage>
  void run(uint32_t n, const Stage& stage) {
    if (n == 0) return;
    stage_kernel<<<(n + kStageBlock - 1) / kStageBlock, kStageBlock>>>(stage, n);
    cuda::check_launch("wavefront stage");
  }
  void closest(const Ray* rays, uint32_t n, Hit* hits) { tracer.closest_hit_device(rays, n, hits); }
  void any(const Ray* rays, uint32_t n, uint8_t* occluded) { tracer.any_hit_device(rays, n, occluded); }
  uint32_t read(const uint32_t* counter) {
    uint32_t v = 0;
    cuda::check(cudaMemcpy(&v, counter, sizeof v, cudaMemcpyDeviceToHost), "reading a wavefront queue count");
    return v;
  }
  void write(uint32_t* counter, uint32_t v) {
    cuda::check(cudaMemcpy(counter, &v, sizeof v, cudaMemcpyHostToDevice), "setting a wavefront queue count");
  }
};

/// Paths per wave on the GPU: a 1920 × 1080 image's sample in one wave (memory per path:
/// wavefront_bytes_per_path; fewer where half the free memory holds fewer).
constexpr uint32_t kDeviceWavePaths = 1u << 21;

}  // namespace

void render_cuda(const ShadingData& data, Tracer& tracer, const PixelParams& host_params, const RenderOptions& opt,
                 uint32_t spp, FilmData& film_data, RenderStats& stats) {
  const cuda::DeviceScope on(opt.trace.device_index);  // the render's device, the caller's restored after
  cuda::EventTimer setup_timer;
  setup_timer.start(nullptr);
  auto tri_mat = cuda::to_device(data.tri_material, "triangle materials");
  auto normals = cuda::to_device(data.normals, "shading normals");
  auto uvs = cuda::to_device(data.uvs, "texture coordinates");
  auto tangents = cuda::to_device(data.tangents, "tangents");
  auto texels = cuda::to_device(data.texels, "texture texels");
  auto textures = cuda::to_device(data.textures, "texture descriptors");
  auto sph_mat = cuda::to_device(data.sphere_material, "sphere materials");
  auto mats = cuda::to_device(data.materials, "materials");
  auto ggx_albedo = cuda::to_device(data.ggx_albedo, "GGX albedo table");
  auto lights = cuda::to_device(data.lights, "lights");
  auto render_lights = cuda::to_device(data.render_lights, "path tracer lights");
  auto alias = cuda::to_device(data.alias, "light alias table");
  auto tri_pdf = cuda::to_device(data.tri_area_pdf, "light densities");
  auto env_texels = cuda::to_device(data.env_texels, "environment map");
  auto env_marginal = cuda::to_device(data.env_marginal, "environment CDF");
  auto env_conditional = cuda::to_device(data.env_conditional, "environment CDF");
  auto env_rows = cuda::to_device(data.env_rows, "environment CDF");
  const CropWindow win = render_window(opt);  // the whole image unless RenderOptions::crop
  const size_t npix = size_t(win.width()) * win.height();
  const bool aov = !film_data.albedo.empty();
  auto d_sum = cuda::to_device(film_data.sum, "image");
  auto d_rays = cuda::to_device(film_data.rays, "ray counters");
  auto d_albedo = cuda::to_device(film_data.albedo, "albedo AOV");
  auto d_normal = cuda::to_device(film_data.normal, "normal AOV");
  auto d_depth = cuda::to_device(film_data.depth, "depth AOV");
  auto d_depth_hits = cuda::to_device(film_data.depth_hits, "depth AOV");
  stats.setup_ms += setup_timer.stop(nullptr);
  FilmView film;
  film.sum = d_sum.get();
  film.rays = d_rays.get();
  if (aov) {
    film.albedo = d_albedo.get();
    film.normal = d_normal.get();
    film.depth = d_depth.get();
    film.depth_hits = d_depth_hits.get();
  }

  // host_params.shade already points at the Tracer's device records (TraceView::records)
  PixelParams params = host_params;
  ShadingView& shade = params.shade;
  shade.tri_material = tri_mat.get();
  shade.normals = data.normals.empty() ? nullptr : normals.get();
  shade.uvs = data.uvs.empty() ? nullptr : uvs.get();
  shade.tangents = data.tangents.empty() ? nullptr : tangents.get();
  shade.textures.texels = data.texels.empty() ? nullptr : texels.get();
  shade.textures.textures = data.textures.empty() ? nullptr : textures.get();
  shade.sphere_material = sph_mat.get();
  shade.materials = mats.get();
  shade.ggx_albedo = data.ggx_albedo.empty() ? nullptr : ggx_albedo.get();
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
  double kernel_ms = 0.0;
  cuda::EventTimer timer;
  uint32_t done = 0;
  const auto passes = [&](const auto& pass) {
    while (done < spp) {
      const uint32_t n = next_pass_samples(done, spp);
      pass(n);
      done += n;
      if (opt.time_limit_s > 0.0 && kernel_ms >= opt.time_limit_s * 1e3) break;
    }
  };
  if (opt.pipeline == RenderPipeline::Wavefront) {
    const uint32_t np = uint32_t(npix);
    // waves of at most kDeviceWavePaths, and of no more than half the free memory
    size_t free_bytes = 0, total_bytes = 0;
    cuda::check(cudaMemGetInfo(&free_bytes, &total_bytes), "querying free device memory");
    const size_t fit = free_bytes / 2 / wavefront_bytes_per_path(params.shade.alpha_tested != 0);
    const uint32_t capacity = uint32_t(std::max<size_t>(1, std::min<size_t>({np, kDeviceWavePaths, fit})));
    DeviceExec ex{tracer};
    WavefrontTracer<DeviceExec> wf(ex, params, win, aov, capacity);
    passes([&](uint32_t n) {
      for (uint32_t k = done; k < done + n; ++k)
        for (uint32_t p0 = 0; p0 < np; p0 += capacity) {
          const uint32_t m = std::min(capacity, np - p0);
          timer.start(nullptr);
          wf.run_wave(p0, m, k, film);
          kernel_ms += timer.stop(nullptr);
          if (opt.progress) opt.progress((double(k - done) * np + p0 + m) / np / spp + double(done) / spp);
        }
    });
  } else {
    const TraceView tv = tracer.trace_view();
    // bands of rows: about 1/32 of the window each, whole tiles
    const uint32_t band = std::max<uint32_t>(kTileY, (height / 32 + kTileY - 1) / kTileY * kTileY);
    passes([&](uint32_t n) {
      for (uint32_t y0 = 0; y0 < height; y0 += band) {  // rows of the window
        const uint32_t y1 = std::min(height, y0 + band);
        const dim3 block(kTileX, kTileY);
        const dim3 grid((width + kTileX - 1) / kTileX, (y1 - y0 + kTileY - 1) / kTileY);
        timer.start(nullptr);
        dispatch_render_tracer(tv.kind, opt.trace.triangle, [&](auto accel_tag, auto algo_tag) {
          using Accel = typename decltype(accel_tag)::type;
          const DeviceTrace<Accel, decltype(algo_tag)::value> tracer_view{
              tv.built->view_as<typename Accel::View>(tv.blob), tv.records.prims, tv.built->rebase};
          render_kernel<<<grid, block>>>(params, tracer_view, win, win.y0 + y0, win.y0 + y1, done, done + n, film);
        });
        cuda::check_launch("render kernel");
        kernel_ms += timer.stop(nullptr);
        cuda::check(cudaGetLastError(), "render kernel");
        if (opt.progress) opt.progress((double(done) + double(n) * y1 / height) / spp);
      }
    });
  }
  stats.render_ms = kernel_ms;
  stats.spp = done;

  d_sum.download(film_data.sum.data(), npix);
  if (aov) {
    d_albedo.download(film_data.albedo.data(), npix);
    d_normal.download(film_data.normal.data(), npix);
    d_depth.download(film_data.depth.data(), npix);
    d_depth_hits.download(film_data.depth_hits.data(), npix);
  }
  d_rays.download(film_data.rays.data(), npix);
  cuda::check(cudaDeviceSynchronize(), "copying the image to the host");
  stats.rays = 0;
  for (unsigned long long c : film_data.rays) stats.rays += c;
}

}  // namespace cutrace
