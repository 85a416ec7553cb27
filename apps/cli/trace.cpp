// cutrace trace — rays from a raw file (docs/raw_rays.md) → hits (or occlusion bytes) in a raw file.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "commands.h"
#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/trace/ray_io.h"

namespace cutrace {
namespace {

/// The options of `cutrace trace`, as parsed.
struct TraceCommand {
  std::string scene, rays, out, accel = "bvh", device = "auto", triangle = "watertight";
  float grid_lambda = BuildOptions{}.grid_density;
  unsigned threads = 0;
  int runs = 1;
  bool any_hit = false, quiet = false;
};

int run_trace(const TraceCommand& c) {
  std::error_code ec;
  if (std::filesystem::equivalent(c.rays, c.out, ec)) throw Error(c.out + ": the output would overwrite the rays file");
  const std::vector<Ray> rays = read_rays(c.rays);  // checked before the scene is loaded: fail fast
  check_output_path(c.out);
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

Command add_trace_command(CLI::App& app) {
  auto c = std::make_shared<TraceCommand>();
  CLI::App* cmd = app.add_subcommand("trace", "Trace rays from a raw file and write the hits to a raw file (formats: docs/raw_rays.md)");
  cmd->add_option("scene", c->scene, "Scene file, or 'demo'")->required();
  cmd->add_option("--rays", c->rays, "Rays: little-endian float32 [N][8] = origin xyz, tmin, direction xyz, tmax")->required();
  cmd->add_option("-o,--out", c->out, "Hits: [N] × (float t, uint32 primitive id, float u, float v); with --any-hit one byte per ray")
      ->required();
  cmd->add_option("--accel", c->accel, "acceleration structure: brute, grid, hgrid, bvh, bvh-stackless, kdtree, cwbvh")
      ->capture_default_str();
  cmd->add_option("--device", c->device, "cpu, cuda, or auto (cuda when a GPU is usable)")->capture_default_str();
  cmd->add_flag("--any-hit", c->any_hit, "Occlusion queries: write 1 (something in [tmin, tmax]) or 0 per ray");
  cmd->add_option("--triangle", c->triangle, "ray-triangle test (lecture and moller-trumbore with --accel brute)")
      ->capture_default_str();
  cmd->add_option("--grid-lambda", c->grid_lambda, "grid and hgrid: cells per primitive (the density λ)")->capture_default_str()->check(grid_lambda_range());
  cmd->add_option("--threads", c->threads, "CPU threads (0 = all)")->check(threads_range());
  cmd->add_option("--runs", c->runs, "Trace this many times and report the median time")->capture_default_str()->check(runs_range());
  cmd->add_flag("-q,--quiet", c->quiet, "No summary");
  return {cmd, [c] { return run_trace(*c); }};
}

}  // namespace cutrace
