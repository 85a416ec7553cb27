// cutrace trace — rays or query points from a raw file (docs/raw_rays.md) → the answers of one
// query (--query) in a raw file.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "cli_util.h"
#include "commands.h"
#include "cutrace/accel/structures.h"
#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/trace/point_queries.h"
#include "cutrace/trace/ray_io.h"

namespace cutrace {
namespace {

/// The options of `cutrace trace`, as parsed.
struct TraceCommand {
  std::string scene, rays, points, out, accel = "bvh", device = "auto", triangle = "watertight", query = "closest",
                                              inside = "parity";
  std::string structure;  ///< --structure FILE (cutrace build) instead of building --accel
  std::string instance_ids;  ///< --instance-ids FILE: closest hit's instance per ray (instanced scenes)
  uint32_t ray_mask = 0xFFFFFFFFu;
  bool keep_instances = false;
  float grid_lambda = BuildOptions{}.grid_density;
  unsigned threads = 0;
  uint32_t nsamples = 1;
  int runs = 1;
  bool any_hit = false, cull = false, quiet = false;
};

enum class Query { Closest, Any, Count, List, ClosestPoint, Distance, SignedDistance, Occupancy };

Query parse_query(const std::string& s) {
  const char* names[] = {"closest", "any", "count", "list", "closest-point", "distance", "signed-distance", "occupancy"};
  for (int k = 0; k < 8; ++k)
    if (s == names[k]) return Query(k);
  throw Error("--query: unknown query '" + s +
              "' (choose closest, any, count, list, closest-point, distance, signed-distance or occupancy)");
}
bool is_point_query(Query q) { return q >= Query::ClosestPoint; }

/// --query closest-point | distance | signed-distance | occupancy: points in, one record per point out.
/// The Tracer options of the command line (device and index, structure, triangle test, threads),
/// the same for ray and point queries.
TraceOptions trace_options(const TraceCommand& c) {
  TraceOptions opt;
  opt.device = resolve_device(c.device, &opt.device_index);
  opt.accel = parse_accel(c.accel);
  opt.triangle = parse_triangle_algo(c.triangle);
  opt.build.threads = c.threads;
  opt.build.grid_density = c.grid_lambda;
  opt.threads = c.threads;
  opt.ray_mask = c.ray_mask;
  return opt;
}

int run_point_query(const TraceCommand& c, Query q) {
  if (c.points.empty()) throw Error("--query " + c.query + " needs --points FILE (float32 [N][3], docs/raw_rays.md)");
  if (!c.rays.empty()) throw Error("--query " + c.query + " reads --points, not --rays");
  if (c.cull) throw Error("--cull-back-faces applies to the ray queries, not --query " + c.query);
  std::error_code ec;
  if (std::filesystem::equivalent(c.points, c.out, ec)) throw Error(c.out + ": the output would overwrite the points file");
  const std::vector<Vec3f> pts = read_points(c.points);
  check_output_path(c.out);
  const InsideTest test = parse_inside_test(c.inside);
  if (c.nsamples == 0 || c.nsamples % 2 == 0) throw Error("--nsamples must be odd, got " + std::to_string(c.nsamples));
  const TraceOptions opt = trace_options(c);
  const auto t_load = Clock::now();
  const Scene scene = load_scene(c.scene);
  const double load_ms = ms_since(t_load);
  const auto t_build = Clock::now();
  PointQueries pq(scene, opt);
  const bool rays_too = (q == Query::SignedDistance || q == Query::Occupancy) && test == InsideTest::Parity;
  std::unique_ptr<Tracer> tracer = rays_too ? std::make_unique<Tracer>(scene, opt) : nullptr;
  const double build_ms = ms_since(t_build);
  const size_t n = pts.size();
  std::vector<PointHit> cp(q == Query::ClosestPoint ? n : 0);
  std::vector<float> values(q == Query::Distance || q == Query::SignedDistance ? n : 0);
  std::vector<uint8_t> occ(q == Query::Occupancy ? n : 0);
  std::vector<double> ms;
  for (int r = 0; r < c.runs && n > 0; ++r) {
    const auto t0 = Clock::now();
    if (q == Query::ClosestPoint) pq.closest_points(pts.data(), n, cp.data());
    else if (q == Query::Distance) distances(pq, pts.data(), n, values.data());
    else if (q == Query::SignedDistance) signed_distances(pq, *tracer, pts.data(), n, test, c.nsamples, values.data());
    else inside(pq, *tracer, pts.data(), n, test, c.nsamples, occ.data());
    ms.push_back(ms_since(t0));
  }
  if (q == Query::ClosestPoint) write_closest_points(c.out, cp.data(), n);
  else if (q == Query::Occupancy) write_occlusion(c.out, occ.data(), n);
  else write_floats(c.out, values.data(), n);
  if (!c.quiet) {
    std::printf("cutrace trace: %s: %u triangles, %u spheres | device %s, %s", c.scene.c_str(), scene.num_triangles(),
                scene.num_spheres(), to_string(opt.device), c.query.c_str());
    if (q == Query::SignedDistance || q == Query::Occupancy)
      std::printf(" (%s%s)", to_string(test), test == InsideTest::Parity ? (", " + std::to_string(c.nsamples) + " rays").c_str() : "");
    const double med = ms.empty() ? 0.0 : median(ms);
    std::printf("\n  points %zu\n  load %.1f ms, build %.1f ms, query %.3f ms (median of %zu), %.2f Mpoints/s -> %s\n", n,
                load_ms, build_ms, med, ms.size(), med > 0.0 ? double(n) / (med * 1e3) : 0.0, c.out.c_str());
  }
  return 0;
}

int run_trace(const TraceCommand& c) {
  const Query q = c.any_hit ? Query::Any : parse_query(c.query);
  if (c.any_hit && c.query != "closest" && c.query != "any") throw Error("--any-hit is --query any; it cannot go with --query " + c.query);
  if (is_point_query(q)) return run_point_query(c, q);
  if (c.rays.empty()) throw Error("--query " + c.query + " needs --rays FILE (float32 [N][8], docs/raw_rays.md)");
  if (!c.points.empty()) throw Error("--points is for the point queries (closest-point, distance, signed-distance, occupancy)");
  std::error_code ec;
  if (std::filesystem::equivalent(c.rays, c.out, ec)) throw Error(c.out + ": the output would overwrite the rays file");
  const std::vector<Ray> rays = read_rays(c.rays);  // checked before the scene is loaded: fail fast
  check_output_path(c.out);
  const TraceOptions opt = trace_options(c);
  if (!c.instance_ids.empty() && (q != Query::Closest || !c.keep_instances || c.cull))
    throw Error("--instance-ids goes with --query closest and --keep-instances, without --cull-back-faces");
  if (!c.instance_ids.empty()) check_output_path(c.instance_ids);
  const auto t_load = Clock::now();
  LoadOptions load;
  load.keep_instances = c.keep_instances;
  const Scene scene = load_scene(c.scene, load);
  const double load_ms = ms_since(t_load);
  if (scene.has_instances() && !c.structure.empty()) throw Error("--structure: saved structures hold one-level scenes, not instances");
  const auto t_build = Clock::now();
  const std::unique_ptr<Tracer> owned =
      c.structure.empty() ? std::make_unique<Tracer>(scene, opt) : Tracer::load(c.structure, opt, &scene);
  Tracer& tracer = *owned;
  const double build_ms = ms_since(t_build);
  const size_t n = rays.size();
  const HitFilter filter{c.cull};
  std::vector<Hit> hits(q == Query::Closest ? n : 0);
  std::vector<uint8_t> occ(q == Query::Any ? n : 0);
  std::vector<uint32_t> counts(q == Query::Count ? n : 0), splits(q == Query::List ? n + 1 : 0);
  std::vector<ListedHit> listed;
  std::vector<uint32_t> instance(c.instance_ids.empty() ? 0 : n);
  std::vector<double> ms;
  for (int r = 0; r < c.runs && n > 0; ++r) {
    if (q == Query::Closest && !instance.empty())
      tracer.closest_hit_instances(rays.data(), n, hits.data(), InstanceArrays{nullptr, instance.data()});
    else if (q == Query::Closest) tracer.closest_hit(rays.data(), n, hits.data(), filter);
    else if (q == Query::Any) tracer.any_hit(rays.data(), n, occ.data(), filter);
    else if (q == Query::Count) tracer.count_hits(rays.data(), n, counts.data(), filter);
    else tracer.list_hits(rays.data(), n, splits.data(), [&](size_t total) {
      listed.resize(total);
      return listed.data();
    }, filter);
    ms.push_back(tracer.last_timing().trace_ms);
  }
  if (q == Query::Closest) write_hits(c.out, hits.data(), n);
  else if (q == Query::Any) write_occlusion(c.out, occ.data(), n);
  else if (q == Query::Count) write_counts(c.out, counts.data(), n);
  else write_listed_hits(c.out, listed.data(), listed.size());
  if (!instance.empty()) write_counts(c.instance_ids, instance.data(), n);
  uint64_t nhit = 0;  // rays that hit (closest, any), or hits (count, list)
  double sum_t = 0.0;
  for (size_t i = 0; i < n; ++i) {
    if (q == Query::Any) {
      nhit += occ[i];
    } else if (q == Query::Count) {
      nhit += counts[i];
    } else if (q == Query::Closest && hits[i].valid()) {
      ++nhit;
      sum_t += hits[i].t;
    }
  }
  if (q == Query::List) nhit = listed.size();
  const double med = ms.empty() ? 0.0 : median(ms);
  if (!c.quiet) {
    const char* kind[] = {"closest hit", "any hit", "count", "list"};
    std::printf("cutrace trace: %s: %u triangles, %u spheres | device %s, accel %s, %s test, %s%s\n", c.scene.c_str(),
                scene.num_triangles(), scene.num_spheres(), device_string(opt.device, opt.device_index).c_str(),
                to_string(tracer.options().accel),
                to_string(opt.triangle), kind[int(q)], c.cull ? ", back faces culled" : "");
    const char* what = q == Query::Any ? "occluded" : "hits";
    std::printf("  rays %zu  %s %llu", n, what, static_cast<unsigned long long>(nhit));
    if (q == Query::Closest || q == Query::Any) std::printf(" (%.2f%%)", n ? 100.0 * double(nhit) / double(n) : 0.0);
    if (q == Query::Closest) std::printf("  mean t %.9g", nhit ? sum_t / double(nhit) : 0.0);
    std::printf("\n  load %.1f ms, build %.1f ms, trace %.3f ms (median of %zu), %.2f Mrays/s -> %s\n", load_ms, build_ms,
                med, ms.size(), med > 0.0 ? double(n) / (med * 1e3) : 0.0, c.out.c_str());
  }
  return 0;
}

}  // namespace

Command add_trace_command(CLI::App& app) {
  auto c = std::make_shared<TraceCommand>();
  CLI::App* cmd = app.add_subcommand("trace", "Answer ray or point queries from a raw file into a raw file (formats: docs/raw_rays.md)");
  cmd->add_option("scene", c->scene, "Scene file, or 'demo'")->required();
  cmd->add_option("--query", c->query,
                  "closest (hits), any (a byte per ray), count (uint32 per ray), list (every hit: uint32 ray + hit), "
                  "closest-point (float xyz, uint32 primitive, float u v per point), distance, signed-distance "
                  "(float32 per point), occupancy (a byte per point)")
      ->capture_default_str();
  cmd->add_option("--rays", c->rays, "Rays (ray queries): little-endian float32 [N][8] = origin xyz, tmin, direction xyz, tmax");
  cmd->add_option("--points", c->points, "Query points (point queries): little-endian float32 [N][3]");
  cmd->add_option("-o,--out", c->out, "Answers, one record per ray or point (formats: docs/raw_rays.md)")->required();
  cmd->add_flag("--cull-back-faces", c->cull, "Ray queries: leave out hits whose geometric normal points along the ray");
  cmd->add_option("--inside", c->inside, "signed-distance, occupancy: parity (ray counting, as Open3D) or winding (winding number)")
      ->capture_default_str();
  cmd->add_option("--nsamples", c->nsamples, "signed-distance, occupancy with --inside parity: rays per point (odd), majority vote")
      ->capture_default_str();
  cmd->add_option("--accel", c->accel, "acceleration structure: " + structure_names())
      ->capture_default_str();
  cmd->add_option("--device", c->device, "cpu, cuda, cuda:N, or auto (cuda:0 when a GPU is usable)")->capture_default_str();
  cmd->add_option("--structure", c->structure, "Structure saved by `cutrace build` for this scene (instead of building --accel)");
  cmd->add_flag("--keep-instances", c->keep_instances,
                "glTF nodes sharing a mesh and JSON mesh instances traced as instances (docs/instancing.md): hits "
                "carry the flattened scene's primitive ids (with --instance-ids: the id within the mesh); ray "
                "queries closest, any, count and list");
  cmd->add_option("--instance-ids", c->instance_ids,
                  "With --keep-instances and --query closest: the instance of each ray's hit, uint32 per ray "
                  "(4294967295 on a miss)");
  cmd->add_option("--ray-mask", c->ray_mask, "Instanced scenes: the rays' visibility mask (an instance is seen when "
                                             "ray mask & instance mask != 0)")
      ->capture_default_str();
  cmd->add_flag("--any-hit", c->any_hit, "The same as --query any: write 1 (something in [tmin, tmax]) or 0 per ray");
  cmd->add_option("--triangle", c->triangle, "ray-triangle test (lecture and moller-trumbore with --accel brute)")
      ->capture_default_str();
  cmd->add_option("--grid-lambda", c->grid_lambda, "grid and hgrid: cells per primitive (the density λ)")->capture_default_str()->check(grid_lambda_range());
  cmd->add_option("--threads", c->threads, "CPU threads (0 = all)")->check(threads_range());
  cmd->add_option("--runs", c->runs, "Trace this many times and report the median time")->capture_default_str()->check(runs_range());
  cmd->add_flag("-q,--quiet", c->quiet, "No summary");
  return {cmd, [c] { return run_trace(*c); }};
}

}  // namespace cutrace
