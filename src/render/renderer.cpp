// Renderer entry point and the CPU path: the shared Whitted integrator over all cores.
#include "cutrace/render/renderer.h"

#include <atomic>
#include <chrono>
#include <thread>

#include "builders/bvh_wide_cpu_builder.h"
#include "cutrace/core/error.h"
#include "cutrace/trace/dispatch.h"
#include "render/render_setup.h"
#include "cutrace/core/parallel.h"
#include "trace/cpu/wide_kernels.h"

namespace cutrace {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

template <class Accel, TriangleAlgo A>
struct HostTrace {
  typename Accel::View view;
  const PackedPrim* prims;
  RebaseFrame rebase;
  Hit closest(const Ray& r) const { return trace_ray<Accel, A, false, false>(view, prims, rebase, r, nullptr); }
  bool occluded(const Ray& r) const { return trace_ray<Accel, A, true, false>(view, prims, rebase, r, nullptr).valid(); }
};

/// The wide CPU BVH's per-ray queries (src/trace/cpu/wide_kernels.h).
struct WideHostTrace {
  CpuIsa isa;
  WideBvhView view;
  RebaseFrame rebase;
  Hit closest(const Ray& r) const { return wide_trace_ray(isa, view, rebase, false, r); }
  bool occluded(const Ray& r) const { return wide_trace_ray(isa, view, rebase, true, r).valid(); }
};

Image render_cpu(const ShadingData& data, const CameraFrame& frame,
                 const RenderOptions& opt, RenderStats& stats) {
  Image img(frame.width, frame.height);
  const ShadingView view = data.view();
  std::atomic<uint64_t> rays{0};
  std::atomic<uint32_t> rows_done{0};
  const auto caller = std::this_thread::get_id();
  const auto t0 = Clock::now();
  auto render_rows = [&](const auto& tracer) {
    parallel_for(frame.height, 1, opt.trace.threads, [&](size_t y0, size_t y1) {
      for (size_t y = y0; y < y1; ++y) {
        uint32_t count = 0;
        for (uint32_t x = 0; x < frame.width; ++x)
          img.at(x, uint32_t(y)) = whitted_radiance(view, tracer, primary_ray(frame, x, uint32_t(y)), opt.max_depth, &count);
        rays += count;
        const uint32_t done = ++rows_done;
        if (opt.progress && std::this_thread::get_id() == caller) opt.progress(double(done) / frame.height);
      }
    });
  };
  if (data.accel.kind == AccelKind::Bvh && opt.trace.cpu_traversal != CpuTraversal::Scalar) {
    // the CPU backend's default for bvh: the 8-wide SIMD layout (accel/bvh_wide_cpu.h)
    const CpuIsa isa = resolve_cpu_isa(opt.trace.cpu_traversal);
    const WideBvhCpu wide = build_wide_bvh_cpu(data.accel.view_as<BvhView>(data.accel.blob.data()), data.accel.prims.data());
    render_rows(WideHostTrace{isa, wide.view(data.accel.prims.data()), data.accel.rebase});
  } else {
    dispatch_render_tracer(data.accel, opt.trace.triangle, [&](auto accel_tag, auto algo_tag) {
      using Accel = typename decltype(accel_tag)::type;
      render_rows(HostTrace<Accel, decltype(algo_tag)::value>{
          data.accel.view_as<typename Accel::View>(data.accel.blob.data()), data.accel.prims.data(), data.accel.rebase});
    });
  }
  stats.render_ms = ms_since(t0);
  stats.rays = rays.load();
  return img;
}

}  // namespace

ShadingView ShadingData::view() const {
  ShadingView v;
  v.tris = tris.data();
  v.num_tris = static_cast<uint32_t>(tris.size());
  v.spheres = spheres.data();
  v.tri_material = tri_material.data();
  v.normals = normals.empty() ? nullptr : normals.data();
  v.sphere_material = sphere_material.data();
  v.materials = materials.data();
  v.lights = lights.data();
  v.num_lights = static_cast<uint32_t>(lights.size());
  v.ambient = ambient;
  v.background = background;
  v.surface_epsilon = surface_epsilon;
  return v;
}

ShadingData prepare_shading(const Scene& scene, const RenderOptions& opt, Camera* cam_out) {
  if (opt.width == 0 || opt.height == 0 || opt.width > 32768 || opt.height > 32768)
    throw Error("image size " + std::to_string(opt.width) + "x" + std::to_string(opt.height) +
                " is out of range (1..32768 on each side)");
  if (opt.max_depth < 0 || opt.max_depth > kMaxRenderDepth)
    throw Error("max depth " + std::to_string(opt.max_depth) + " is out of range (0.." +
                std::to_string(kMaxRenderDepth) + ")");
  if (scene.num_primitives() == 0) throw Error("scene has no geometry");
  if (scene.materials.empty()) throw Error("scene has no materials");
  const Camera cam = opt.camera ? *opt.camera : (scene.camera ? *scene.camera : default_camera(scene));
  if (!is_finite(cam.eye) || !is_finite(cam.target) || !(length(cam.target - cam.eye) > 0.f) ||
      !(cam.vfov_deg > 0.f && cam.vfov_deg < 180.f) || !(length(cross(cam.target - cam.eye, cam.up)) > 0.f))
    throw Error("camera is degenerate (eye = target, up parallel to the view, or vfov outside (0, 180))");
  *cam_out = cam;
  ShadingData d;
  d.tris = scene.packed_triangles();
  if (opt.trace.accel != AccelKind::Brute && opt.trace.triangle != TriangleAlgo::Watertight)
    throw Error(std::string("the ") + to_string(opt.trace.triangle) + " triangle test is available with --accel brute only; '" +
                to_string(opt.trace.accel) + "' uses the watertight test");
  d.accel = build_accel(opt.trace.accel, scene.packed_primitives(), opt.trace.build);
  d.spheres = scene.spheres;
  d.tri_material = scene.tri_material;
  if (scene.normals.size() == scene.indices.size()) d.normals = scene.normals;
  d.sphere_material = scene.sphere_material;
  d.materials = scene.materials;
  d.lights = !opt.lights.empty() ? opt.lights : (!scene.lights.empty() ? scene.lights : default_lights(scene, cam));
  d.ambient = scene.ambient;
  d.surface_epsilon = kSurfaceEpsilonRelative * length(scene.bounds().extent());
  d.background = scene.background;
  return d;
}

Image render(const Scene& scene, const RenderOptions& opt, RenderStats* stats_out) {
  RenderStats stats;
  const auto t0 = Clock::now();
  Camera cam;
  const ShadingData data = prepare_shading(scene, opt, &cam);
  stats.camera = cam;
  stats.num_lights = static_cast<uint32_t>(data.lights.size());
  const CameraFrame frame = make_camera_frame(cam, opt.width, opt.height);
  stats.setup_ms = ms_since(t0);
  stats.build_ms = data.accel.stats.build_ms;
  Image img = opt.trace.device == DeviceKind::Cuda ? render_cuda(data, frame, opt, stats)
                                                    : render_cpu(data, frame, opt, stats);
  if (opt.progress) opt.progress(1.0);
  if (stats_out) *stats_out = stats;
  return img;
}

}  // namespace cutrace
