// cutrace render — a scene to a PNG or EXR image.
#include <unistd.h>

#include <cstdio>
#include <memory>

#include "commands.h"
#include "views.h"
#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/render/renderer.h"
#include "cutrace/render/whitted.h"
#include "cutrace/scene/loaders.h"

namespace cutrace {
namespace {

/// The options of `cutrace render`, as parsed.
struct RenderCommand {
  std::string scene, out, device = "auto", camera, up, view, tri = "watertight", accel = "bvh", builder = "sah";
  uint32_t width = 640, height = 480;
  int depth = 5;
  float fov = 0.f, grid_lambda = BuildOptions{}.grid_density;
  unsigned threads = 0;
  bool quiet = false;
  std::vector<std::string> lights;
};

/// --view FILE:NAME — camera and light of a standard benchmark view (views.json).
void apply_view(const std::string& spec, const Scene& scene, RenderOptions& opt) {
  const size_t colon = spec.rfind(':');
  if (colon == std::string::npos) throw Error("--view: expected FILE:NAME, e.g. scenes/views.json:conference");
  const std::string file = spec.substr(0, colon), name = spec.substr(colon + 1);
  const View v = find_view(file, name);
  opt.camera = v.cam;
  if (opt.lights.empty()) opt.lights.push_back({v.light, Vec3f(default_light_intensity(scene))});
}

struct ProgressBar {
  bool enabled = isatty(STDERR_FILENO) != 0;
  int last = -1;
  void operator()(double f) {
    if (!enabled) return;
    const int pct = int(f * 100.0 + 0.5);
    if (pct == last) return;
    last = pct;
    const int w = 40, filled = pct * w / 100;
    std::fprintf(stderr, "\r[%s%s] %3d%%", std::string(filled, '#').c_str(), std::string(w - filled, ' ').c_str(), pct);
    if (pct >= 100) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }
};

int run_render(const RenderCommand& c) {
  if (!is_supported_image_path(c.out)) throw Error("output '" + c.out + "': unknown image format (use .png or .exr)");
  check_output_path(c.out);  // before the work, not after it
  RenderOptions opt;
  opt.width = c.width;
  opt.height = c.height;
  opt.max_depth = c.depth;
  opt.trace.device = resolve_device(c.device);
  opt.trace.triangle = parse_triangle_algo(c.tri);
  opt.trace.accel = parse_accel(c.accel);
  opt.trace.build.bvh_builder = parse_bvh_builder(c.builder);
  opt.trace.build.threads = c.threads;
  opt.trace.build.grid_density = c.grid_lambda;
  opt.trace.threads = c.threads;
  const auto t_load = Clock::now();
  const Scene scene = load_scene(c.scene);
  const double load_ms = ms_since(t_load);
  if (!c.view.empty()) apply_view(c.view, scene, opt);
  if (!c.camera.empty()) {
    const auto v = parse_floats(c.camera, "--camera", 6, 7);
    Camera cam = opt.camera ? *opt.camera : (scene.camera ? *scene.camera : default_camera(scene));
    cam.eye = Vec3f(v[0], v[1], v[2]);
    cam.target = Vec3f(v[3], v[4], v[5]);
    if (v.size() == 7) cam.vfov_deg = v[6];
    opt.camera = cam;
  }
  if (!c.up.empty() || c.fov > 0.f) {
    Camera cam = opt.camera ? *opt.camera : (scene.camera ? *scene.camera : default_camera(scene));
    if (!c.up.empty()) {
      const auto u = parse_floats(c.up, "--up", 3, 3);
      cam.up = Vec3f(u[0], u[1], u[2]);
    }
    if (c.fov > 0.f) cam.vfov_deg = c.fov;
    opt.camera = cam;
  }
  if (opt.camera) {
    const std::string problem = camera_problem(*opt.camera);
    if (!problem.empty()) throw Error("camera (--camera, --up, --fov, --view): " + problem);
  }
  for (const auto& l : c.lights) {
    const auto v = parse_floats(l, "--light", 3, 4);
    if (v.size() == 4 && v[3] < 0.f) throw Error("--light: intensity " + l.substr(l.rfind(',') + 1) + " is negative");
    opt.lights.push_back({Vec3f(v[0], v[1], v[2]), Vec3f(v.size() == 4 ? v[3] : default_light_intensity(scene))});
  }
  ProgressBar bar;
  if (!c.quiet) opt.progress = [&bar](double f) { bar(f); };
  RenderStats st;
  const Image img = render(scene, opt, &st);
  const auto t_write = Clock::now();
  write_image(c.out, img);
  const double write_ms = ms_since(t_write);
  if (!c.quiet) {
    const double mrays = st.render_ms > 0 ? st.rays / (st.render_ms * 1e3) : 0.0;
    std::fprintf(stderr,
                 "cutrace: %s: %u triangles, %u spheres | device %s, accel %s, %s test | %ux%u, depth %d, %u lights\n"
                 "  load %.1f ms, build %.1f ms, setup %.1f ms, render %.1f ms, write %.1f ms\n"
                 "  %llu rays, %.2f Mrays/s -> %s\n",
                 c.scene.c_str(), scene.num_triangles(), scene.num_spheres(), to_string(opt.trace.device),
                 to_string(opt.trace.accel), to_string(opt.trace.triangle), c.width, c.height, c.depth, st.num_lights, load_ms,
                 st.build_ms, st.setup_ms, st.render_ms, write_ms, static_cast<unsigned long long>(st.rays), mrays,
                 c.out.c_str());
  }
  return 0;
}

}  // namespace

Command add_render_command(CLI::App& app) {
  auto c = std::make_shared<RenderCommand>();
  CLI::App* cmd = app.add_subcommand("render", "Render a scene (OBJ, PLY, glTF, JSON scene, or 'demo') to PNG/EXR");
  cmd->add_option("scene", c->scene, "Scene file, or 'demo' for the built-in scene")->required();
  cmd->add_option("-o,--output", c->out, "Output image: .png (8-bit sRGB) or .exr (linear float)")->required();
  cmd->add_option("--width", c->width, "Image width in pixels")->capture_default_str()->check(image_side_range());
  cmd->add_option("--height", c->height, "Image height in pixels")->capture_default_str()->check(image_side_range());
  cmd->add_option("--device", c->device, "cpu, cuda, or auto (cuda when a GPU is usable)")->capture_default_str();
  cmd->add_option("--max-depth", c->depth, "Reflection/refraction depth")->capture_default_str()->check(number_in(0, kMaxRenderDepth));
  cmd->add_option("--camera", c->camera, "eye and target: ex,ey,ez,tx,ty,tz[,vfov]");
  cmd->add_option("--up", c->up, "camera up vector: x,y,z");
  cmd->add_option("--fov", c->fov, "vertical field of view in degrees")->check(number_in(0, 180, true, true));
  cmd->add_option("--light", c->lights, "point light x,y,z[,intensity] (repeatable; replaces the scene's)");
  cmd->add_option("--view", c->view, "standard view FILE:NAME from a views.json (camera and light)");
  cmd->add_option("--triangle", c->tri, "ray-triangle test: lecture, moller-trumbore, watertight")->capture_default_str();
  cmd->add_option("--accel", c->accel, "acceleration structure: brute, grid, hgrid, bvh, bvh-stackless, kdtree, cwbvh")
      ->capture_default_str();
  cmd->add_option("--builder", c->builder, "BVH builder for bvh, bvh-stackless, cwbvh: sah, lbvh, ploc")->capture_default_str();
  cmd->add_option("--grid-lambda", c->grid_lambda, "grid and hgrid: cells per primitive (the density λ)")->capture_default_str()->check(grid_lambda_range());
  cmd->add_option("--threads", c->threads, "CPU threads (0 = all)")->check(threads_range());
  cmd->add_flag("-q,--quiet", c->quiet, "No progress bar or summary");
  return {cmd, [c] { return run_render(*c); }};
}

}  // namespace cutrace
