// cutrace render — a scene to a PNG or EXR image.
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>

#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "commands.h"
#include "cutrace/accel/structures.h"
#include "frames.h"
#include "views.h"
#include "cutrace/builders/structure_file.h"
#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/render/renderer.h"
#include "cutrace/render/whitted.h"
#include "cutrace/scene/loaders.h"

#ifndef CUTRACE_GIT_COMMIT
#define CUTRACE_GIT_COMMIT "unknown"
#endif

namespace cutrace {
namespace {

/// The options of `cutrace render`, as parsed.
struct RenderCommand {
  std::string scene, out, device = "auto", camera, up, view, tri = "watertight", accel = "bvh", builder = "sah";
  std::string structure, frames, shard;  ///< --structure FILE, --frames CAMERAS.json, --shard I/N | auto[/N]
  std::string crop;                      ///< --crop X0,Y0,X1,Y1
  std::string integrator = "whitted", pipeline = "megakernel", env, aov;
  std::string record;  ///< --record FILE.jsonl: append a benchmark record of the render
  uint32_t width = 640, height = 480, spp = 0, seed = 0;
  int depth = 5;
  float fov = 0.f, grid_lambda = BuildOptions{}.grid_density, aperture = 0.f, focus_distance = 0.f;
  double time_limit = 0.0;
  unsigned threads = 0;
  bool quiet = false;
  bool no_mipmaps = false;
  std::vector<std::string> lights;
};

/// Path of an AOV image beside the output: out.png → out.albedo.exr.
std::string aov_path(const std::string& out, const char* name) {
  const size_t dot = out.rfind('.');
  const size_t slash = out.find_last_of("/\\");
  const std::string stem = dot != std::string::npos && (slash == std::string::npos || dot > slash) ? out.substr(0, dot) : out;
  return stem + "." + name + ".exr";
}

/// --view FILE:NAME — camera and light of a standard benchmark view (views.json).
void apply_view(const std::string& spec, const Scene& scene, RenderOptions& opt) {
  const size_t colon = spec.rfind(':');
  if (colon == std::string::npos) throw Error("--view: expected FILE:NAME, e.g. scenes/views.json:conference");
  const std::string file = spec.substr(0, colon), name = spec.substr(colon + 1);
  const View v = find_view(file, name);
  opt.camera = v.cam;
  if (opt.lights.empty()) opt.lights.push_back({v.light, Vec3f(default_light_intensity(scene))});
}

/// --crop X0,Y0,X1,Y1: four pixel coordinates, the window inside the width × height image.
CropWindow parse_crop(const std::string& s, uint32_t width, uint32_t height) {
  const std::vector<std::string> parts = split_list(s);
  uint32_t v[4] = {0, 0, 0, 0};
  bool ok = parts.size() == 4;
  for (size_t i = 0; ok && i < 4; ++i) {
    const std::string& p = parts[i];
    ok = !p.empty() && p.size() <= 9 && std::all_of(p.begin(), p.end(), [](char ch) { return ch >= '0' && ch <= '9'; });
    if (ok) v[i] = uint32_t(std::stoul(p));
  }
  if (!ok) throw Error("--crop: expected X0,Y0,X1,Y1 (four pixel coordinates >= 0), got '" + s + "'");
  const CropWindow w{v[0], v[1], v[2], v[3]};
  check_crop_window(w, width, height, "--crop");
  return w;
}

/// Progress on stderr (when a terminal): bar, percentage, samples per second and the time left
/// (the estimate from the rate so far, capped by --time).
struct ProgressBar {
  bool enabled = isatty(STDERR_FILENO) != 0;
  int last = -1;
  double total_samples = 0.0, time_limit_s = 0.0;
  Clock::time_point t0 = Clock::now();
  void operator()(double f) {
    if (!enabled) return;
    const int pct = int(f * 100.0 + 0.5);
    if (pct == last) return;
    last = pct;
    const int w = 30, filled = pct * w / 100;
    const double s = ms_since(t0) * 1e-3;
    const double rate = s > 0.0 ? f * total_samples / s : 0.0;
    double eta = f > 0.0 ? s * (1.0 - f) / f : 0.0;
    if (time_limit_s > 0.0) eta = std::min(eta, std::max(0.0, time_limit_s - s));
    std::fprintf(stderr, "\r[%s%s] %3d%%  %.3g samples/s  ETA %.1f s   ", std::string(filled, '#').c_str(),
                 std::string(w - filled, ' ').c_str(), pct, rate, eta);
    if (pct >= 100) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }
};

/// --frames: every frame of the camera path that `shard` owns and that is not on disk yet, each
/// with the options in `opt` (its camera and, without --light, its light replaced), the structure
/// built or loaded once for all of them.
int render_frames(const RenderCommand& c, const Scene& scene, RenderOptions opt, const std::vector<FrameCamera>& cams,
                  const Shard& shard, double load_ms) {
  double build_ms = 0.0;  // 0 with --structure
  if (!opt.structure) {
    opt.structure = std::make_shared<const BuiltAccel>(build_accel(opt.trace.accel, scene.packed_primitives(), opt.trace.build));
    build_ms = opt.structure->stats.build_ms;
  }
  const std::vector<PointLight> lights = opt.lights;
  std::vector<size_t> todo;
  size_t owned = 0;
  for (size_t i = shard.index; i < cams.size(); i += shard.count, ++owned)
    if (!std::filesystem::exists(frame_path(c.out, i))) todo.push_back(i);  // written atomically: there = complete
  ProgressBar bar;
  double render_ms = 0.0;
  uint64_t rays = 0;
  for (size_t k = 0; k < todo.size(); ++k) {
    const std::string path = frame_path(c.out, todo[k]);
    const std::filesystem::path folder = std::filesystem::path(path).parent_path();
    if (!folder.empty()) std::filesystem::create_directories(folder);
    opt.camera = cams[todo[k]].cam;
    opt.lights = lights;
    if (opt.lights.empty() && cams[todo[k]].light)
      opt.lights.push_back({*cams[todo[k]].light, Vec3f(default_light_intensity(scene))});
    RenderStats st;
    write_image(path, render(scene, opt, &st));
    render_ms += st.render_ms;
    rays += st.rays;
    if (!c.quiet) bar(double(k + 1) / double(todo.size()));
  }
  if (!c.quiet)
    std::fprintf(stderr,
                 "cutrace: %s: %zu frames in %s, shard %u/%u owns %zu: %zu rendered, %zu already there | device %s, "
                 "accel %s | %ux%u\n  load %.1f ms, build %.1f ms, render %.1f ms, %llu rays -> %s\n",
                 c.scene.c_str(), cams.size(), c.frames.c_str(), shard.index, shard.count, owned, todo.size(),
                 owned - todo.size(), device_string(opt.trace.device, opt.trace.device_index).c_str(),
                 to_string(opt.structure->kind), c.width, c.height, load_ms, build_ms, render_ms,
                 static_cast<unsigned long long>(rays), c.out.c_str());
  return 0;
}

/// --record: appends one JSON line describing the render and its rates (samples/s, rays/s: every
/// extension, shadow and alpha re-trace ray counted, over the render time — kernel time on the GPU)
/// to the file, rewriting it atomically.
void append_render_record(const RenderCommand& c, const RenderOptions& opt, const Scene& scene, const RenderStats& st,
                          double samples_per_s) {
  nlohmann::json rec;
  rec["record"] = "render";
  rec["scene"] = std::filesystem::path(c.scene).filename().string();
  rec["view"] = c.view.empty() ? nlohmann::json(nullptr) : nlohmann::json(c.view.substr(c.view.rfind(':') + 1));
  rec["env"] = opt.env_map.empty() ? nlohmann::json(nullptr) : nlohmann::json(std::filesystem::path(opt.env_map).filename().string());
  rec["tris"] = scene.num_triangles();
  rec["device"] = to_string(opt.trace.device);
  rec["card"] = opt.trace.device == DeviceKind::Cuda ? cuda_device_description() : cpu_description(opt.trace.threads);
  rec["accel"] = to_string(opt.structure ? opt.structure->kind : opt.trace.accel);
  rec["builder"] = c.builder;
  rec["integrator"] = to_string(opt.integrator);
  rec["pipeline"] = to_string(opt.pipeline);
  rec["width"] = c.width;
  rec["height"] = c.height;
  rec["spp"] = st.spp;
  rec["max_depth"] = c.depth;
  rec["seed"] = c.seed;
  rec["rays"] = st.rays;
  rec["build_ms"] = st.build_ms;
  rec["setup_ms"] = st.setup_ms;
  rec["render_ms"] = st.render_ms;
  rec["samples_per_s"] = samples_per_s;
  rec["mrays_per_s"] = st.render_ms > 0 ? st.rays / (st.render_ms * 1e3) : 0.0;
  rec["commit"] = CUTRACE_GIT_COMMIT;
  rec["date"] = utc_now();
  std::string lines = std::filesystem::exists(c.record) ? read_file_string(c.record) : std::string();
  if (!lines.empty() && lines.back() != '\n') lines += '\n';
  lines += rec.dump() + "\n";
  write_file_atomic(c.record, lines.data(), lines.size());
}

int run_render(const RenderCommand& c) {
  if (!is_supported_image_path(c.out)) throw Error("output '" + c.out + "': unknown image format (use .png or .exr)");
  const bool frames = !c.frames.empty();
  if (!c.shard.empty() && !frames) throw Error("--shard needs --frames (the camera path whose frames are shared out)");
  if (frames && (!c.camera.empty() || !c.view.empty() || !c.up.empty() || c.fov > 0.f))
    throw Error("--frames gives every frame its camera: drop --camera, --view, --up and --fov");
  // checked before the scene is loaded: fail fast
  const std::vector<FrameCamera> cams = frames ? read_cameras(c.frames) : std::vector<FrameCamera>{};
  const Shard shard = c.shard.empty() ? Shard{} : parse_shard(c.shard, [](const char* v) { return std::getenv(v); });
  if (frames) {
    const std::string first = frame_path(c.out, shard.index);  // also checks the pattern
    const std::filesystem::path folder = std::filesystem::path(first).parent_path();
    if (!folder.empty()) std::filesystem::create_directories(folder);
    check_output_path(first);
  } else {
    check_output_path(c.out);  // before the work, not after it
  }
  RenderOptions opt;
  opt.width = c.width;
  opt.height = c.height;
  opt.max_depth = c.depth;
  opt.integrator = parse_integrator(c.integrator);
  opt.pipeline = parse_pipeline(c.pipeline);
  opt.spp = c.spp;
  opt.time_limit_s = c.time_limit;
  opt.seed = c.seed;
  opt.aperture = c.aperture;
  opt.focus_distance = c.focus_distance;
  opt.mipmaps = !c.no_mipmaps;
  if (!c.env.empty()) {
    // FILE[,INTENSITY]: the intensity is the text after the last comma when that parses as a number
    const size_t comma = c.env.rfind(',');
    opt.env_map = c.env;
    if (comma != std::string::npos) {
      const auto v = parse_floats(c.env.substr(comma + 1), "--env intensity", 1, 1);
      if (!(v[0] >= 0.f)) throw Error("--env: intensity " + c.env.substr(comma + 1) + " must be >= 0");
      opt.env_map = c.env.substr(0, comma);
      opt.env_intensity = v[0];
    }
  }
  if (frames && !c.aov.empty()) throw Error("--aov is not available with --frames (one image per frame only)");
  Image aov_albedo, aov_normal;
  std::vector<float> aov_depth;
  std::vector<std::pair<std::string, int>> aov_files;  // path, which (0 albedo, 1 normal, 2 depth)
  for (const std::string& name : split_list(c.aov)) {
    const int which = name == "albedo" ? 0 : name == "normal" ? 1 : name == "depth" ? 2 : -1;
    if (which < 0) throw Error("--aov: unknown AOV '" + name + "' (choices: albedo, normal, depth)");
    aov_files.push_back({aov_path(c.out, name.c_str()), which});
    if (which == 0) opt.aov_albedo = &aov_albedo;
    if (which == 1) opt.aov_normal = &aov_normal;
    if (which == 2) opt.aov_depth = &aov_depth;
  }
  for (const auto& f : aov_files) check_output_path(f.first);
  if (!c.crop.empty()) opt.crop = parse_crop(c.crop, c.width, c.height);
  const uint32_t out_w = opt.crop ? opt.crop->width() : c.width, out_h = opt.crop ? opt.crop->height() : c.height;
  check_render_options(opt);
  opt.trace.device = resolve_device(c.device, &opt.trace.device_index);
  opt.trace.triangle = parse_triangle_algo(c.tri);
  opt.trace.accel = parse_accel(c.accel);
  opt.trace.build.bvh_builder = parse_bvh_builder(c.builder);
  opt.trace.build.threads = c.threads;
  opt.trace.build.grid_density = c.grid_lambda;
  opt.trace.threads = c.threads;
  const auto t_load = Clock::now();
  const Scene scene = load_scene(c.scene);
  const double load_ms = ms_since(t_load);
  if (!c.structure.empty()) opt.structure = std::make_shared<const BuiltAccel>(load_structure(c.structure, &scene));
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
  if (frames && !c.record.empty()) throw Error("--record is not available with --frames (one record per single render)");
  if (frames) return render_frames(c, scene, opt, cams, shard, load_ms);
  if (!c.record.empty()) check_output_path(c.record);
  ProgressBar bar;
  bar.total_samples = double(out_w) * out_h * (opt.spp ? opt.spp : (opt.integrator == Integrator::Path ? 64 : 1));
  bar.time_limit_s = opt.time_limit_s;
  if (!c.quiet) opt.progress = [&bar](double f) { bar(f); };
  RenderStats st;
  const Image img = render(scene, opt, &st);
  const auto t_write = Clock::now();
  write_image(c.out, img);
  for (const auto& f : aov_files) {
    if (f.second == 2) {
      Image d(out_w, out_h);
      for (size_t i = 0; i < d.pixels.size(); ++i) d.pixels[i] = Vec3f(aov_depth[i]);
      write_image(f.first, d);
    } else {
      write_image(f.first, f.second == 0 ? aov_albedo : aov_normal);
    }
  }
  const double write_ms = ms_since(t_write);
  const double samples_per_s = st.render_ms > 0 ? double(out_w) * out_h * st.spp / (st.render_ms * 1e-3) : 0.0;
  if (!c.record.empty()) append_render_record(c, opt, scene, st, samples_per_s);
  if (!c.quiet) {
    const double mrays = st.render_ms > 0 ? st.rays / (st.render_ms * 1e3) : 0.0;
    std::fprintf(stderr,
                 "cutrace: %s: %u triangles, %u spheres | device %s, accel %s, %s test | %s, %ux%u, %u spp, depth %d, "
                 "%u lights\n"
                 "  load %.1f ms, build %.1f ms, setup %.1f ms, render %.1f ms, write %.1f ms\n"
                 "  %llu rays, %.2f Mrays/s, %.3g samples/s -> %s\n",
                 c.scene.c_str(), scene.num_triangles(), scene.num_spheres(),
                 device_string(opt.trace.device, opt.trace.device_index).c_str(),
                 to_string(opt.structure ? opt.structure->kind : opt.trace.accel), to_string(opt.trace.triangle), to_string(opt.integrator), c.width, c.height,
                 st.spp, c.depth, st.num_lights, load_ms, st.build_ms, st.setup_ms, st.render_ms, write_ms,
                 static_cast<unsigned long long>(st.rays), mrays,
                 samples_per_s, c.out.c_str());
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
  cmd->add_option("--device", c->device, "cpu, cuda, cuda:N, or auto (cuda:0 when a GPU is usable)")->capture_default_str();
  cmd->add_option("--integrator", c->integrator, "whitted (point lights, mirrors, glass) or path (path tracing: NEE + MIS)")
      ->capture_default_str();
  cmd->add_option("--pipeline", c->pipeline,
                  "path: megakernel (one thread per pixel, all bounces) or wavefront (stages over ray queues; the "
                  "same image)")
      ->capture_default_str();
  cmd->add_option("--max-depth", c->depth, "whitted: reflection/refraction depth (0..16); path: bounces (0..1024)")
      ->capture_default_str()->check(number_in(0, kMaxPathDepth));
  cmd->add_option("--spp", c->spp, "samples per pixel (0: whitted 1, the pixel centre; path 64)")->check(number_in(0, 1 << 24));
  cmd->add_option("--time", c->time_limit, "progressive: start no new pass of samples after SECONDS (0: no limit)")
      ->check(number_in(0, 1e7));
  cmd->add_option("--seed", c->seed, "sampler seed (same seed, options and device: same image)")->check(number_in(0, 4294967295.0));
  cmd->add_option("--aperture", c->aperture, "thin lens radius in world units (0: pinhole)")->check(number_in(0, 1e30));
  cmd->add_option("--focus-distance", c->focus_distance, "distance in focus (default: eye to target)")->check(number_in(0, 1e30));
  cmd->add_flag("--no-mipmaps", c->no_mipmaps, "read every texture at full resolution (no mip-mapping; for comparisons)");
  cmd->add_option("--env", c->env, "path: equirectangular .hdr/.exr environment map FILE[,intensity]");
  cmd->add_option("--aov", c->aov, "path: albedo,normal,depth images beside the output (NAME.albedo.exr, ...)");
  cmd->add_option("--camera", c->camera, "eye and target: ex,ey,ez,tx,ty,tz[,vfov]");
  cmd->add_option("--up", c->up, "camera up vector: x,y,z");
  cmd->add_option("--fov", c->fov, "vertical field of view in degrees")->check(number_in(0, 180, true, true));
  cmd->add_option("--light", c->lights, "point light x,y,z[,intensity] (repeatable; replaces the scene's)");
  cmd->add_option("--view", c->view, "standard view FILE:NAME from a views.json (camera and light)");
  cmd->add_option("--triangle", c->tri, "ray-triangle test: lecture, moller-trumbore, watertight")->capture_default_str();
  cmd->add_option("--accel", c->accel, "acceleration structure: " + structure_names())
      ->capture_default_str();
  cmd->add_option("--builder", c->builder, "BVH builder for " + structure_names(", ", &StructureInfo::binary_bvh) + ": sah, lbvh, ploc")->capture_default_str();
  cmd->add_option("--grid-lambda", c->grid_lambda, "grid and hgrid: cells per primitive (the density λ)")->capture_default_str()->check(grid_lambda_range());
  cmd->add_option("--threads", c->threads, "CPU threads (0 = all)")->check(threads_range());
  cmd->add_option("--structure", c->structure, "Structure saved by `cutrace build` for this scene (instead of building --accel)");
  cmd->add_option("--crop", c->crop, "render only the pixels X0 <= x < X1, Y0 <= y < Y1 of the image: X0,Y0,X1,Y1 "
                                      "(each pixel as in the full render)");
  cmd->add_option("--frames", c->frames,
                  "Camera path: a JSON array of {eye, target, vfov[, up][, light]}; -o is then a frame pattern such as "
                  "'out/frame_%05d.exr', and frames already written are skipped");
  cmd->add_option("--shard", c->shard,
                  "With --frames: render frames I, I+N, I+2N, ... (I/N), or take I and N from SLURM_ARRAY_TASK_ID/"
                  "_COUNT or JOB_COMPLETION_INDEX (auto, auto/N)");
  cmd->add_option("--record", c->record,
                  "Append a benchmark record (JSON line: device, card, pipeline, samples/s, rays/s, commit) to this file");
  cmd->add_flag("-q,--quiet", c->quiet, "No progress bar or summary");
  return {cmd, [c] { return run_render(*c); }};
}

}  // namespace cutrace
