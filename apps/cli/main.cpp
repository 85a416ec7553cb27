// cutrace — the command-line front end: render | info | bench | trace.
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <new>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "bench.h"
#include "cli_util.h"
#include "views.h"
#include "cutrace/accel/structures.h"
#include "cutrace/builders/builder.h"
#include "cutrace/core/error.h"
#include "cutrace/render/renderer.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/trace/ray_io.h"
#include "cutrace/trace/tracer.h"

namespace {

using namespace cutrace;
using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

/// "a,b,c" → numbers; throws Error naming the option when the count or a number is wrong.
std::vector<float> parse_floats(const std::string& s, const char* option, size_t min_n, size_t max_n) {
  std::vector<float> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      size_t used = 0;
      out.push_back(std::stof(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw Error(std::string(option) + ": '" + item + "' is not a number");
    }
  }
  if (out.size() < min_n || out.size() > max_n)
    throw Error(std::string(option) + ": expected " + std::to_string(min_n) +
                (max_n != min_n ? " to " + std::to_string(max_n) : std::string()) + " comma-separated numbers, got '" + s + "'");
  return out;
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

bool has_binary_bvh(AccelKind k) { return k == AccelKind::Bvh || k == AccelKind::BvhStackless || k == AccelKind::Cwbvh; }

DeviceKind resolve_device(const std::string& s) {
  if (s == "auto") return cuda_available() ? DeviceKind::Cuda : DeviceKind::Cpu;
  return parse_device(s);
}

int cmd_render(const std::string& scene_path, const std::string& out, uint32_t w, uint32_t h, const std::string& device,
               int depth, const std::string& camera, const std::string& up, float fov, const std::vector<std::string>& lights,
               const std::string& view, const std::string& tri, const std::string& accel, const std::string& builder,
               float grid_lambda, unsigned threads, bool quiet) {
  if (!is_supported_image_path(out)) throw Error("output '" + out + "': unknown image format (use .png or .exr)");
  RenderOptions opt;
  opt.width = w;
  opt.height = h;
  opt.max_depth = depth;
  opt.trace.device = resolve_device(device);
  opt.trace.triangle = parse_triangle_algo(tri);
  opt.trace.accel = parse_accel(accel);
  opt.trace.build.bvh_builder = parse_bvh_builder(builder);
  opt.trace.build.threads = threads;
  opt.trace.build.grid_density = grid_lambda;
  opt.trace.threads = threads;
  const auto t_load = Clock::now();
  const Scene scene = load_scene(scene_path);
  const double load_ms = ms_since(t_load);
  if (!view.empty()) apply_view(view, scene, opt);
  if (!camera.empty()) {
    const auto c = parse_floats(camera, "--camera", 6, 7);
    Camera cam = opt.camera ? *opt.camera : (scene.camera ? *scene.camera : default_camera(scene));
    cam.eye = Vec3f(c[0], c[1], c[2]);
    cam.target = Vec3f(c[3], c[4], c[5]);
    if (c.size() == 7) cam.vfov_deg = c[6];
    opt.camera = cam;
  }
  if (!up.empty() || fov > 0.f) {
    Camera cam = opt.camera ? *opt.camera : (scene.camera ? *scene.camera : default_camera(scene));
    if (!up.empty()) {
      const auto u = parse_floats(up, "--up", 3, 3);
      cam.up = Vec3f(u[0], u[1], u[2]);
    }
    if (fov > 0.f) cam.vfov_deg = fov;
    opt.camera = cam;
  }
  for (const auto& l : lights) {
    const auto v = parse_floats(l, "--light", 3, 4);
    opt.lights.push_back({Vec3f(v[0], v[1], v[2]), Vec3f(v.size() == 4 ? v[3] : default_light_intensity(scene))});
  }
  ProgressBar bar;
  if (!quiet) opt.progress = [&bar](double f) { bar(f); };
  RenderStats st;
  const Image img = render(scene, opt, &st);
  const auto t_write = Clock::now();
  write_image(out, img);
  const double write_ms = ms_since(t_write);
  if (!quiet) {
    const double mrays = st.render_ms > 0 ? st.rays / (st.render_ms * 1e3) : 0.0;
    std::fprintf(stderr,
                 "cutrace: %s: %u triangles, %u spheres | device %s, accel %s, %s test | %ux%u, depth %d, %u lights\n"
                 "  load %.1f ms, build %.1f ms, setup %.1f ms, render %.1f ms, write %.1f ms\n"
                 "  %llu rays, %.2f Mrays/s -> %s\n",
                 scene_path.c_str(), scene.num_triangles(), scene.num_spheres(), to_string(opt.trace.device),
                 to_string(opt.trace.accel), to_string(opt.trace.triangle), w, h, depth, st.num_lights, load_ms, st.build_ms,
                 st.setup_ms, st.render_ms, write_ms,
                 static_cast<unsigned long long>(st.rays), mrays, out.c_str());
  }
  return 0;
}

const char* material_kind(const Material& m) {
  if (m.is_glass()) return "glass";
  if (m.is_mirror()) return "mirror";
  if (max_component(m.emission) > 0.f) return "emissive";
  return max_component(m.specular) > 0.f ? "phong" : "diffuse";
}

nlohmann::json accel_json(const AccelBuildStats& b, AccelKind kind, BvhBuilder builder, uint32_t triangles) {
  nlohmann::json a;
  a["accel"] = to_string(kind);
  a["builder"] = has_binary_bvh(kind) ? to_string(builder) : "";
  a["build_ms"] = b.build_ms;
  a["nodes"] = b.nodes;
  a["leaves"] = b.leaves;
  a["depth"] = b.depth;
  a["bytes"] = b.bytes;
  a["bytes_per_triangle"] = triangles ? double(b.bytes) / triangles : 0.0;
  a["prim_refs"] = b.prim_refs;
  a["sah_cost"] = b.sah_cost >= 0.0 ? nlohmann::json(b.sah_cost) : nlohmann::json(nullptr);
  a["details"] = b.details;
  return a;
}

int cmd_info(const std::string& scene_path, bool as_json, const std::vector<std::string>& accels, const std::string& builders,
             const std::string& device, float grid_lambda, unsigned threads) {
  const auto t0 = Clock::now();
  const Scene s = load_scene(scene_path);
  const double load_ms = ms_since(t0);
  const Aabb b = s.bounds();
  nlohmann::json j;
  j["scene"] = scene_path;
  j["triangles"] = s.num_triangles();
  j["spheres"] = s.num_spheres();
  j["vertices"] = s.positions.size();
  j["bounds"] = {{"min", {b.lo.x, b.lo.y, b.lo.z}}, {"max", {b.hi.x, b.hi.y, b.hi.z}}};
  j["memory_bytes"] = s.memory_bytes();
  j["load_ms"] = load_ms;
  j["lights"] = s.lights.size();
  j["has_camera"] = s.camera.has_value();
  j["dropped_triangles"] = s.stats.dropped_triangles;
  j["nonfinite_vertices"] = s.stats.nonfinite_vertices;
  j["degenerate_triangles"] = s.stats.degenerate_triangles;
  j["polygons_triangulated"] = s.stats.polygons_triangulated;
  std::vector<size_t> use(s.materials.size(), 0);
  for (uint32_t m : s.tri_material) ++use[m];
  for (uint32_t m : s.sphere_material) ++use[m];
  for (size_t m = 0; m < s.materials.size(); ++m)
    j["materials"].push_back({{"name", s.material_names[m]}, {"kind", material_kind(s.materials[m])}, {"primitives", use[m]}});
  TraceOptions topt;
  topt.device = resolve_device(device);
  topt.threads = threads;
  topt.build.threads = threads;
  topt.build.grid_density = grid_lambda;
  std::vector<std::string> names;  // repeatable, each comma-separated
  for (const auto& a : accels)
    for (const auto& name : split_list(a)) names.push_back(name);
  for (const auto& name : names) {
    topt.accel = parse_accel(name);
    for (const auto& b : split_list(builders)) {
      topt.build.bvh_builder = parse_bvh_builder(b);
      if (topt.device == DeviceKind::Cuda) {  // built as the Tracer builds it (lbvh/ploc on the GPU)
        const Tracer tracer(s, topt);
        j["accels"].push_back(accel_json(tracer.build_stats(), topt.accel, topt.build.bvh_builder, s.num_triangles()));
      } else {
        const BuiltAccel built = build_accel(topt.accel, s.packed_primitives(), topt.build);
        j["accels"].push_back(accel_json(built.stats, topt.accel, topt.build.bvh_builder, s.num_triangles()));
      }
      if (!has_binary_bvh(topt.accel)) break;  // the builder is a BVH notion
    }
  }
  if (as_json) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("scene        %s\n", scene_path.c_str());
  std::printf("triangles    %u\nspheres      %u\nvertices     %zu\n", s.num_triangles(), s.num_spheres(), s.positions.size());
  std::printf("bounds       [%g %g %g] .. [%g %g %g]\n", b.lo.x, b.lo.y, b.lo.z, b.hi.x, b.hi.y, b.hi.z);
  std::printf("memory       %.2f MiB (%zu bytes)\n", s.memory_bytes() / 1048576.0, s.memory_bytes());
  std::printf("load time    %.1f ms\n", load_ms);
  std::printf("lights       %zu%s\ncamera       %s\n", s.lights.size(), s.lights.empty() ? " (defaults will be placed)" : "",
              s.camera ? "from the scene" : "default (framing the bounds)");
  std::printf("dropped      %llu triangles with non-finite vertices (%llu vertices)\n",
              (unsigned long long)s.stats.dropped_triangles, (unsigned long long)s.stats.nonfinite_vertices);
  std::printf("degenerate   %llu zero-area triangles\n", (unsigned long long)s.stats.degenerate_triangles);
  std::printf("polygons     %llu triangulated\n", (unsigned long long)s.stats.polygons_triangulated);
  std::printf("materials    %zu\n", s.materials.size());
  for (size_t m = 0; m < s.materials.size(); ++m)
    std::printf("  %-24s %-9s %zu primitives\n", s.material_names[m].c_str(), material_kind(s.materials[m]), use[m]);
  if (j.contains("accels")) {
    std::printf("%-19s %10s %10s %10s %6s %12s %8s %10s %9s  %s\n", "accel", "build ms", "nodes", "leaves", "depth",
                "bytes", "B/tri", "refs", "SAH", "details");
    for (const auto& a : j["accels"])
      std::printf("%-19s %10.1f %10llu %10llu %6u %12llu %8.1f %10llu %9s  %s\n",
                  (a["accel"].get<std::string>() + (a["builder"].get<std::string>().empty() ? "" : "/" + a["builder"].get<std::string>())).c_str(),
                  a["build_ms"].get<double>(), (unsigned long long)a["nodes"].get<uint64_t>(),
                  (unsigned long long)a["leaves"].get<uint64_t>(), a["depth"].get<uint32_t>(),
                  (unsigned long long)a["bytes"].get<uint64_t>(), a["bytes_per_triangle"].get<double>(),
                  (unsigned long long)a["prim_refs"].get<uint64_t>(),
                  a["sah_cost"].is_null() ? "-" : std::to_string(a["sah_cost"].get<double>()).c_str(),
                  a["details"].get<std::string>().c_str());
  }
  return 0;
}

struct TraceCommand {
  std::string scene, rays, out, accel = "bvh", device = "auto", triangle = "watertight";
  float grid_lambda = BuildOptions{}.grid_density;
  unsigned threads = 0;
  int runs = 1;
  bool any_hit = false, quiet = false;
};

/// cutrace trace: rays from a raw file (docs/raw_rays.md) → hits (or occlusion bytes) in a raw file.
int cmd_trace(const TraceCommand& c) {
  if (c.runs < 1) throw Error("--runs must be at least 1");
  std::error_code ec;
  if (std::filesystem::equivalent(c.rays, c.out, ec)) throw Error(c.out + ": the output would overwrite the rays file");
  const std::vector<Ray> rays = read_rays(c.rays);  // checked before the scene is loaded: fail fast
  const std::filesystem::path out_dir = std::filesystem::path(c.out).parent_path();
  if (!out_dir.empty() && !std::filesystem::is_directory(out_dir))
    throw Error(c.out + ": cannot write: folder " + out_dir.string() + " does not exist");
  TraceOptions opt;
  opt.device = resolve_device(c.device);
  opt.accel = parse_accel(c.accel);
  opt.triangle = parse_triangle_algo(c.triangle);
  opt.build.threads = c.threads;
  opt.build.grid_density = c.grid_lambda;
  opt.threads = c.threads;
  const auto t_load = Clock::now();
  const Scene scene = load_scene(c.scene);
  const double load_ms = ms_since(t_load);
  const auto t_build = Clock::now();
  Tracer tracer(scene, opt);
  const double build_ms = ms_since(t_build);
  const size_t n = rays.size();
  std::vector<Hit> hits(c.any_hit ? 0 : n);
  std::vector<uint8_t> occ(c.any_hit ? n : 0);
  std::vector<double> ms;
  for (int r = 0; r < c.runs && n > 0; ++r) {
    if (c.any_hit) tracer.any_hit(rays.data(), n, occ.data());
    else tracer.closest_hit(rays.data(), n, hits.data());
    ms.push_back(tracer.last_timing().trace_ms);
  }
  if (c.any_hit) write_occlusion(c.out, occ.data(), n);
  else write_hits(c.out, hits.data(), n);
  uint64_t nhit = 0;
  double sum_t = 0.0;
  for (size_t i = 0; i < n; ++i) {
    if (c.any_hit) {
      nhit += occ[i];
    } else if (hits[i].valid()) {
      ++nhit;
      sum_t += hits[i].t;
    }
  }
  std::sort(ms.begin(), ms.end());
  const double med = ms.empty() ? 0.0 : (ms.size() % 2 ? ms[ms.size() / 2] : 0.5 * (ms[ms.size() / 2 - 1] + ms[ms.size() / 2]));
  if (!c.quiet) {
    std::printf("cutrace trace: %s: %u triangles, %u spheres | device %s, accel %s, %s test, %s\n", c.scene.c_str(),
                scene.num_triangles(), scene.num_spheres(), to_string(opt.device), to_string(opt.accel),
                to_string(opt.triangle), c.any_hit ? "any hit" : "closest hit");
    std::printf("  rays %zu  %s %llu (%.2f%%)", n, c.any_hit ? "occluded" : "hits", static_cast<unsigned long long>(nhit),
                n ? 100.0 * double(nhit) / double(n) : 0.0);
    if (!c.any_hit) std::printf("  mean t %.9g", nhit ? sum_t / double(nhit) : 0.0);
    std::printf("\n  load %.1f ms, build %.1f ms, trace %.3f ms (median of %zu), %.2f Mrays/s -> %s\n", load_ms, build_ms,
                med, ms.size(), med > 0.0 ? double(n) / (med * 1e3) : 0.0, c.out.c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"cutrace — a ray tracing engine for CPUs and CUDA GPUs"};
  app.name("cutrace");
  app.require_subcommand(1);
  app.set_version_flag("--version", "cutrace 0.1.0");
  const std::string kBinaryBvhNames = structure_names(", ", &StructureInfo::binary_bvh);

  std::string scene, out, device = "auto", camera, up, view, tri = "watertight", accel = "bvh", builder = "sah";
  std::string info_device = "cpu";
  std::vector<std::string> info_accels;
  uint32_t width = 640, height = 480;
  int depth = 5;
  float fov = 0.f, grid_lambda = BuildOptions{}.grid_density;
  unsigned threads = 0;
  bool quiet = false, as_json = false;
  std::vector<std::string> lights;

  CLI::App* render_cmd = app.add_subcommand("render", "Render a scene (OBJ, PLY, glTF, JSON scene, or 'demo') to PNG/EXR");
  render_cmd->add_option("scene", scene, "Scene file, or 'demo' for the built-in scene")->required();
  render_cmd->add_option("-o,--output", out, "Output image: .png (8-bit sRGB) or .exr (linear float)")->required();
  render_cmd->add_option("--width", width, "Image width in pixels")->capture_default_str();
  render_cmd->add_option("--height", height, "Image height in pixels")->capture_default_str();
  render_cmd->add_option("--device", device, "cpu, cuda, or auto (cuda when a GPU is usable)")->capture_default_str();
  render_cmd->add_option("--max-depth", depth, "Reflection/refraction depth (0..16)")->capture_default_str();
  render_cmd->add_option("--camera", camera, "eye and target: ex,ey,ez,tx,ty,tz[,vfov]");
  render_cmd->add_option("--up", up, "camera up vector: x,y,z");
  render_cmd->add_option("--fov", fov, "vertical field of view in degrees");
  render_cmd->add_option("--light", lights, "point light x,y,z[,intensity] (repeatable; replaces the scene's)");
  render_cmd->add_option("--view", view, "standard view FILE:NAME from a views.json (camera and light)");
  render_cmd->add_option("--triangle", tri, "ray-triangle test: lecture, moller-trumbore, watertight")->capture_default_str();
  render_cmd->add_option("--accel", accel, "acceleration structure: " + structure_names())
      ->capture_default_str();
  render_cmd->add_option("--builder", builder, "BVH builder for " + kBinaryBvhNames + ": sah, lbvh, ploc")->capture_default_str();
  render_cmd->add_option("--grid-lambda", grid_lambda, "grid and hgrid: cells per primitive (the density λ)")->capture_default_str();
  render_cmd->add_option("--threads", threads, "CPU threads (0 = all)");
  render_cmd->add_flag("-q,--quiet", quiet, "No progress bar or summary");

  CLI::App* info_cmd = app.add_subcommand("info", "Print what a scene holds: triangles, bounds, materials, memory");
  info_cmd->add_option("scene", scene, "Scene file, or 'demo'")->required();
  info_cmd->add_flag("--json", as_json, "Print JSON");
  info_cmd->add_option("--accel", info_accels, "Build these structures and print their statistics (repeatable or comma-separated, or 'all')");
  info_cmd->add_option("--builder", builder, "BVH builders for " + kBinaryBvhNames + " (comma-separated): sah, lbvh, ploc")
      ->capture_default_str();
  info_cmd->add_option("--device", info_device, "where to build: cpu, or cuda (lbvh and ploc then build on the GPU)")
      ->capture_default_str();
  info_cmd->add_option("--grid-lambda", grid_lambda, "grid and hgrid: cells per primitive (the density λ)")->capture_default_str();
  info_cmd->add_option("--threads", threads, "Build threads (0 = all)");

  BenchOptions bo;
  if (const char* env = std::getenv("CUTRACE_SCENES")) bo.scenes_dir = env;
  CLI::App* bench_cmd = app.add_subcommand("bench", "Rays per second on the standard views, validated against the CPU");
  bench_cmd->add_option("--scenes-dir", bo.scenes_dir, "Folder with views.json and the meshes ($CUTRACE_SCENES)")->capture_default_str();
  bench_cmd->add_option("--views", bo.views_file, "views.json to read (default: <scenes-dir>/views.json)");
  bench_cmd->add_option("--scene", bo.scenes, "Comma-separated view names (default: all)");
  bench_cmd->add_option("--ray-kind", bo.ray_kinds, "Comma-separated: primary, shadow, ao, diffuse")->capture_default_str();
  bench_cmd->add_option("--accel", bo.accels, "Comma-separated structures: " + structure_names())
      ->capture_default_str();
  bench_cmd->add_option("--builder", bo.builders, "Comma-separated BVH builders for " + kBinaryBvhNames + ": sah, lbvh, ploc")
      ->capture_default_str();
  bench_cmd->add_option("--variant", bo.variants, "Comma-separated brute-force GPU thread mappings")->capture_default_str();
  bench_cmd->add_option("--kernel", bo.kernels, "Comma-separated kernel organisations of the structures: megakernel, persistent, wavefront (bvh only)")
      ->capture_default_str();
  bench_cmd->add_option("--device", bo.device, "cuda or cpu")->capture_default_str();
  bench_cmd->add_option("--triangle", bo.triangle, "ray-triangle test")->capture_default_str();
  bench_cmd->add_option("--width", bo.width, "Image width")->capture_default_str();
  bench_cmd->add_option("--height", bo.height, "Image height")->capture_default_str();
  bench_cmd->add_option("--runs", bo.runs, "Timed runs (median reported)")->capture_default_str();
  bench_cmd->add_option("--warmup", bo.warmup, "Untimed warm-up runs")->capture_default_str();
  bench_cmd->add_option("--validate", bo.validate, "Rays checked against the CPU brute force")->capture_default_str();
  bench_cmd->add_option("--threads", bo.threads, "CPU threads (0 = all)");
  bench_cmd->add_option("-o,--out", bo.out, "Result file, JSON lines (default: bench/results/bench-<device>-<date>.jsonl)");
  bench_cmd->add_option("--commit", bo.commit, "Commit id to record (default: the one configured)");
  bench_cmd->add_option("--save-rays", bo.save_rays,
                        "Folder for the rays of each scene and kind (<scene>-<kind>.rays) and each structure's hits "
                        "(<scene>-<kind>-<accel>.hits, .occ for shadow/ao), raw formats of docs/raw_rays.md");

  TraceCommand tc;
  CLI::App* trace_cmd = app.add_subcommand(
      "trace", "Trace rays from a raw file and write the hits to a raw file (formats: docs/raw_rays.md)");
  trace_cmd->add_option("scene", tc.scene, "Scene file, or 'demo'")->required();
  trace_cmd->add_option("--rays", tc.rays, "Rays: little-endian float32 [N][8] = origin xyz, tmin, direction xyz, tmax")
      ->required();
  trace_cmd->add_option("-o,--out", tc.out,
                        "Hits: [N] × (float t, uint32 primitive id, float u, float v); with --any-hit one byte per ray")
      ->required();
  trace_cmd->add_option("--accel", tc.accel, "acceleration structure: " + structure_names())
      ->capture_default_str();
  trace_cmd->add_option("--device", tc.device, "cpu, cuda, or auto (cuda when a GPU is usable)")->capture_default_str();
  trace_cmd->add_flag("--any-hit", tc.any_hit, "Occlusion queries: write 1 (something in [tmin, tmax]) or 0 per ray");
  trace_cmd->add_option("--triangle", tc.triangle, "ray-triangle test (lecture and moller-trumbore with --accel brute)")
      ->capture_default_str();
  trace_cmd->add_option("--grid-lambda", tc.grid_lambda, "grid and hgrid: cells per primitive (the density λ)")->capture_default_str();
  trace_cmd->add_option("--threads", tc.threads, "CPU threads (0 = all)");
  trace_cmd->add_option("--runs", tc.runs, "Trace this many times and report the median time")->capture_default_str();
  trace_cmd->add_flag("-q,--quiet", tc.quiet, "No summary");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }
  try {
    if (*bench_cmd) return run_bench(bo);
    if (*trace_cmd) return cmd_trace(tc);
    if (*render_cmd)
      return cmd_render(scene, out, width, height, device, depth, camera, up, fov, lights, view, tri, accel, builder, grid_lambda,
                        threads, quiet);
    if (info_accels.size() == 1 && info_accels[0] == "all")
      info_accels = split_list(structure_names(","));
    return cmd_info(scene, as_json, info_accels, builder, info_device, grid_lambda, threads);
  } catch (const OutOfMemoryError& e) {
    std::fprintf(stderr, "cutrace: error: %s\n", e.what());
    return 3;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "cutrace: error: out of host memory (an allocation failed; nothing was written)\n");
    return 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cutrace: error: %s\n", e.what());
    return 1;
  }
}
