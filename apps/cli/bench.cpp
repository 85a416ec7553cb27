// cutrace bench — rays per second on the standard views, validated against the CPU brute force.
#include "bench.h"
#include "cli_util.h"
#include "commands.h"
#include "views.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>

#include "cutrace/accel/structures.h"
#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/core/rng.h"
#include "cutrace/render/ray_kinds.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/point_queries.h"
#include "cutrace/trace/ray_io.h"
#include "cutrace/trace/tracer.h"

#ifndef CUTRACE_GIT_COMMIT
#define CUTRACE_GIT_COMMIT "unknown"
#endif

namespace cutrace {
namespace {

const char* kind_name(RayKind k) {
  switch (k) {
    case RayKind::Shadow: return "shadow";
    case RayKind::Ao: return "ao";
    case RayKind::Diffuse: return "diffuse";
    case RayKind::Primary: break;
  }
  return "primary";
}
RayKind parse_kind(const std::string& s) {
  for (RayKind k : {RayKind::Primary, RayKind::Shadow, RayKind::Ao, RayKind::Diffuse})
    if (s == kind_name(k)) return k;
  throw Error("unknown ray kind '" + s + "' (choose primary, shadow, ao, diffuse)");
}



/// Rays of `kind` for the view; secondary kinds keep only rays whose primary ray hit.
std::vector<Ray> make_rays(RayKind kind, const View& view, const Scene& scene, const std::vector<Ray>& primary,
                           const std::vector<Hit>& primary_hits, const std::vector<PackedTriangle>& tris) {
  if (kind == RayKind::Primary) return primary;
  const float surface_epsilon = kSurfaceEpsilonRelative * length(scene.bounds().extent());
  std::vector<Ray> out;
  out.reserve(primary.size());
  for (size_t i = 0; i < primary.size(); ++i) {
    const Ray r = secondary_ray(kind, tris.data(), scene.num_triangles(), scene.spheres.data(), primary[i], primary_hits[i],
                                view.light, view.ao_radius, uint32_t(i), 0x5eedu, surface_epsilon);
    if (ray_is_valid(r)) out.push_back(r);
  }
  return out;
}

/// Compares hits of sampled rays with the CPU brute force (instanced scenes: the CPU's scalar
/// instanced BVH traversal). Returns the number of disagreements
/// (hits agree within 1e-5 relative in t, or 1e-4 for a tie another primitive won).
size_t validate(const Scene& scene, const TraceOptions& opt, const std::vector<Ray>& rays, bool any_hit,
                const std::vector<Hit>& hits, const std::vector<uint8_t>& occ, size_t samples, size_t* checked) {
  std::vector<Ray> sample_rays;
  std::vector<size_t> idx;
  Pcg32 rng(12345);
  const size_t n = std::min(samples, rays.size());
  for (size_t k = 0; k < n; ++k) {
    const size_t i = rays.size() == n ? k : size_t(rng.next_u32()) % rays.size();
    idx.push_back(i);
    sample_rays.push_back(rays[i]);
  }
  TraceOptions ref_opt;
  ref_opt.triangle = opt.triangle;
  if (scene.has_instances()) {  // brute force over every instance's triangles is out of reach
    ref_opt.accel = AccelKind::Bvh;
    ref_opt.cpu_traversal = CpuTraversal::Scalar;
  }
  Tracer ref(scene, ref_opt);
  size_t bad = 0;
  if (any_hit) {
    std::vector<uint8_t> r(n);
    ref.any_hit(sample_rays.data(), n, r.data());
    for (size_t k = 0; k < n; ++k) bad += r[k] != occ[idx[k]];
  } else {
    std::vector<Hit> r(n);
    ref.closest_hit(sample_rays.data(), n, r.data());
    for (size_t k = 0; k < n; ++k) {
      const Hit& g = hits[idx[k]];
      const Hit& c = r[k];
      // another primitive within 1e-4 is a tie broken differently (a shared edge, a grazing ray): with
      // refine_t each carries its own triangle's exact t (tests/support/reference.h, same_closest_hit)
      const bool ok = !c.valid() || !g.valid() ? g.prim == c.prim
                                               : std::fabs(g.t - c.t) <= (g.prim == c.prim ? 1e-5f : 1e-4f) * c.t;
      bad += !ok;
    }
  }
  *checked = n;
  return bad;
}

}  // namespace

/// The closest-point query kind: `n` points, half the primary rays' hit points moved off the
/// surface by up to 2 % of the scene's diagonal, half uniform in the scene's box grown by 10 %;
/// timed over the runs, a sample validated against testing every primitive (equal squared
/// distance). Returns the record; `bad` counts the disagreements.
nlohmann::json bench_closest_points(const Scene& scene, const std::vector<Ray>& primary, const std::vector<Hit>& primary_hits,
                                    const BenchOptions& o, DeviceKind device, size_t* bad) {
  const Aabb b = scene.bounds();
  const Vec3f ext = b.extent();
  const float diag = length(ext);
  Pcg32 rng(0xC105E);
  auto u = [&] { return rng.next_float() * 2.f - 1.f; };
  std::vector<Vec3f> near;
  for (size_t i = 0; i < primary.size(); ++i)
    if (!primary_hits.empty() && primary_hits[i].valid()) near.push_back(ray_at(primary[i], primary_hits[i].t));
  std::vector<Vec3f> pts(o.points);
  for (size_t i = 0; i < pts.size(); ++i) {
    if (i % 2 == 0 && !near.empty()) pts[i] = near[rng.next_u32() % near.size()] + Vec3f(u(), u(), u()) * (0.02f * diag);
    else pts[i] = b.center() + ext * Vec3f(u(), u(), u()) * 0.55f;
  }
  TraceOptions opt;
  opt.device = device;
  opt.threads = o.threads;
  opt.build.threads = o.threads;
  const auto t_build = Clock::now();
  PointQueries pq(scene, opt);
  const double setup_ms = ms_since(t_build);
  std::vector<PointHit> hits(pts.size());
  auto once = [&] {
    pq.closest_points(pts.data(), pts.size(), hits.data());
    return pq.last_timing().trace_ms;
  };
  for (int w = 0; w < o.warmup; ++w) once();
  std::vector<double> ms;
  for (int r = 0; r < o.runs; ++r) ms.push_back(once());
  const std::vector<PackedPrim> prims = scene.packed_primitives();
  const size_t checked = std::min(o.validate, pts.size());
  *bad = 0;
  for (size_t k = 0; k < checked; ++k) {
    const size_t i = pts.size() == checked ? k : size_t(rng.next_u32()) % pts.size();
    PointHit want;
    for (const PackedPrim& p : prims) test_closest_point(p, pts[i], want);
    if (want.dist2 != hits[i].dist2) ++*bad;
  }
  const double med = median(ms);
  nlohmann::json rec;
  rec["query"] = "closest-point";
  rec["triangles"] = scene.num_triangles();
  rec["accel"] = "bvh";
  rec["builder"] = "sah";
  rec["device"] = to_string(device);
  rec["points"] = pts.size();
  rec["runs"] = o.runs;
  rec["ms_median"] = med;
  rec["ms_min"] = *std::min_element(ms.begin(), ms.end());
  rec["ms_max"] = *std::max_element(ms.begin(), ms.end());
  rec["mpoints_per_s"] = *bad == 0 ? nlohmann::json(pts.size() / (med * 1e3)) : nlohmann::json(nullptr);
  rec["setup_ms"] = setup_ms;  // BVH build, winding data, uploads
  rec["accel_bytes"] = pq.bytes();
  rec["validated_points"] = checked;
  rec["validation"] = *bad == 0 ? "ok" : "FAILED";
  rec["mismatches"] = *bad;
  return rec;
}

/// The refit query kind: the scene's vertices moved by a smooth wobble of 0.5 % of its diagonal,
/// alternating between two such poses, Tracer::update_vertices timed over the runs (the refit: its
/// kernels on the GPU, host time on the CPU; the rebuild ratio is infinite, so every run refits a
/// structure that refits and rebuilds any other), then the last pose's primary hits validated
/// against the CPU brute force on the moved scene. Returns the record; `bad` counts the disagreements.
nlohmann::json bench_refit(const Scene& scene, const std::vector<Ray>& primary, const BenchOptions& o, DeviceKind device,
                           AccelKind accel, BvhBuilder builder, size_t* bad) {
  const float diag = length(scene.bounds().extent());
  const float amp = 0.005f * diag, k = 6.2831853f * 3.f / (diag > 0.f ? diag : 1.f);
  auto pose = [&](float phase) {
    std::vector<Vec3f> p = scene.positions;
    for (Vec3f& v : p)
      v = v + Vec3f(std::sin(k * v.y + phase), std::sin(k * v.z + phase), std::sin(k * v.x + phase)) * amp;
    return p;
  };
  const std::vector<Vec3f> poses[2] = {pose(0.f), pose(1.f)};
  TraceOptions opt;
  opt.device = device;
  opt.accel = accel;
  opt.build.bvh_builder = builder;
  opt.build.threads = o.threads;
  opt.threads = o.threads;
  opt.rebuild_ratio = INFINITY;
  Tracer tracer(scene, opt);
  int next = 0;
  auto once = [&] {
    const std::vector<Vec3f>& p = poses[next];
    next ^= 1;
    const UpdateStats& u = tracer.update_vertices(p.data(), p.size());
    return u.refit ? u.refit_ms : u.rebuild_ms;
  };
  for (int w = 0; w < o.warmup; ++w) once();
  std::vector<double> ms;
  for (int r = 0; r < o.runs; ++r) ms.push_back(once());
  const UpdateStats last = tracer.last_update();
  Scene moved = scene;
  moved.positions = poses[next ^ 1];
  std::vector<Hit> hits(primary.size());
  tracer.closest_hit(primary.data(), primary.size(), hits.data());
  size_t checked = 0;
  *bad = validate(moved, opt, primary, false, hits, {}, o.validate, &checked);
  nlohmann::json rec;
  rec["query"] = "refit";
  rec["triangles"] = scene.num_triangles();
  rec["accel"] = to_string(accel);
  rec["builder"] = to_string(builder);
  rec["device"] = to_string(device);
  rec["runs"] = o.runs;
  rec["refit"] = last.refit;  // false: this structure is rebuilt on update, the times are rebuilds
  rec["ms_median"] = median(ms);
  rec["ms_min"] = *std::min_element(ms.begin(), ms.end());
  rec["ms_max"] = *std::max_element(ms.begin(), ms.end());
  rec["sah_cost_build"] = last.sah_cost_build;
  rec["sah_cost_refit"] = last.sah_cost_refit;
  rec["validated_rays"] = checked;
  rec["validation"] = *bad == 0 ? "ok" : "FAILED";
  rec["mismatches"] = *bad;
  return rec;
}

/// The instance-update query kind (--instances N): every instance moved by a translation of 0.5 %
/// of the scene's diagonal in a direction of its own, alternating between two such placements,
/// Tracer::update_instances timed over the runs (the top level's rebuild over the new world boxes
/// and, on CUDA, its upload with the instance records; the meshes' structures stay), then the last
/// placement's primary hits validated against the CPU's scalar instanced BVH of the moved scene.
/// Returns the record; `bad` counts the disagreements.
nlohmann::json bench_instance_update(const Scene& scene, const std::vector<Ray>& primary, const BenchOptions& o,
                                     DeviceKind device, AccelKind accel, size_t* bad) {
  const float amp = 0.005f * length(scene.bounds().extent());
  std::vector<Transform3x4> placements[2];
  for (int k = 0; k < 2; ++k)
    for (size_t i = 0; i < scene.instances.size(); ++i) {
      Transform3x4 t = scene.instances[i].transform;
      const float a = float(i) * 2.399963f + float(k);  // golden-angle directions, one per instance and placement
      t.m[0][3] += amp * std::cos(a);
      t.m[1][3] += amp * std::sin(a);
      t.m[2][3] += amp * std::sin(0.5f * a);
      placements[k].push_back(t);
    }
  TraceOptions opt;
  opt.device = device;
  opt.accel = accel;
  opt.build.threads = o.threads;
  opt.threads = o.threads;
  Tracer tracer(scene, opt);
  int next = 0;
  auto once = [&] {
    const std::vector<Transform3x4>& p = placements[next];
    next ^= 1;
    return tracer.update_instances(p.data(), nullptr, p.size()).rebuild_ms;
  };
  for (int w = 0; w < o.warmup; ++w) once();
  std::vector<double> ms;
  for (int r = 0; r < o.runs; ++r) ms.push_back(once());
  Scene moved = scene;
  for (size_t i = 0; i < moved.instances.size(); ++i) moved.instances[i].transform = placements[next ^ 1][i];
  std::vector<Hit> hits(primary.size());
  tracer.closest_hit(primary.data(), primary.size(), hits.data());
  size_t checked = 0;
  *bad = validate(moved, opt, primary, false, hits, {}, o.validate, &checked);
  size_t nhit = 0;
  for (const Hit& h : hits) nhit += h.valid();
  nlohmann::json rec;
  rec["query"] = "instance-update";
  rec["instances"] = scene.instances.size();
  rec["accel"] = to_string(accel);
  rec["device"] = to_string(device);
  rec["runs"] = o.runs;
  rec["ms_median"] = median(ms);
  rec["ms_min"] = *std::min_element(ms.begin(), ms.end());
  rec["ms_max"] = *std::max_element(ms.begin(), ms.end());
  rec["top_sah_cost"] = tracer.build_stats().sah_cost;
  rec["hits"] = nhit;
  rec["validated_rays"] = checked;
  rec["validation"] = *bad == 0 ? "ok" : "FAILED";
  rec["mismatches"] = *bad;
  return rec;
}

int run_bench(const BenchOptions& o) {
  const std::string views_file = o.views_file.empty() ? o.scenes_dir + "/views.json" : o.views_file;
  std::vector<View> views = read_views(views_file);
  const auto wanted = split_list(o.scenes);
  if (!wanted.empty()) {
    std::vector<View> keep;
    for (const auto& w : wanted) {
      auto it = std::find_if(views.begin(), views.end(), [&](const View& v) { return v.name == w; });
      if (it == views.end()) throw Error(views_file, 0, "no view named '" + w + "'");
      keep.push_back(*it);
    }
    views = keep;
  }
  std::vector<RayKind> kinds;
  for (const auto& k : split_list(o.ray_kinds)) kinds.push_back(parse_kind(k));
  std::vector<BruteMapping> mappings;
  for (const auto& v : split_list(o.variants)) mappings.push_back(parse_mapping(v));
  std::vector<AccelKind> accels;
  for (const auto& a : split_list(o.accels)) accels.push_back(parse_accel(a));
  std::vector<BvhBuilder> builders;
  for (const auto& b : split_list(o.builders)) builders.push_back(parse_bvh_builder(b));
  if (builders.empty()) builders.push_back(BvhBuilder::Sah);
  const DeviceKind device = parse_device(o.device);
  std::vector<TraceKernel> kernels;
  for (const auto& k : split_list(o.kernels)) kernels.push_back(parse_trace_kernel(k));
  // (structure, brute-force mapping, BVH builder, kernel organisation): the mapping is a GPU notion
  // of brute force only; the builder one of the structures over a binary BVH; the organisation one
  // of the structures
  struct Variant {
    AccelKind accel;
    BruteMapping mapping;
    BvhBuilder builder;
    TraceKernel kernel;
  };
  std::vector<Variant> variants;
  for (AccelKind a : accels) {
    if (a == AccelKind::Brute) {
      if (device == DeviceKind::Cuda)
        for (BruteMapping m : mappings) variants.push_back({a, m, BvhBuilder::Sah, TraceKernel::Megakernel});
      else
        variants.push_back({a, BruteMapping::RayPerThread, BvhBuilder::Sah, TraceKernel::Megakernel});
      continue;
    }
    const StructureInfo& info = structure_info(a);
    for (BvhBuilder b : info.binary_bvh ? builders : std::vector<BvhBuilder>{BvhBuilder::Sah})
      for (TraceKernel k : kernels) {
        if (k == TraceKernel::Wavefront && !info.wavefront) {
          std::printf("(no wavefront kernels for %s: they exist for %s only)\n", to_string(a),
                      structure_names(", ", &StructureInfo::wavefront).c_str());
          continue;
        }
        variants.push_back({a, BruteMapping::RayPerThread, b, k});
      }
  }
  std::vector<bool> tile_orders;  // per order asked: trace primary rays in 8×4 tiles
  for (const auto& r : split_list(o.ray_orders)) {
    if (r != "tiles" && r != "rows") throw Error("--ray-order: unknown order '" + r + "' (choose tiles, rows)");
    tile_orders.push_back(r == "tiles");
  }
  if (tile_orders.empty()) tile_orders.push_back(true);
  bool query_rays = false, query_points = false, query_refit = false, query_instance_update = false;
  for (const auto& q : split_list(o.queries)) {
    if (q == "rays") query_rays = true;
    else if (q == "closest-point") query_points = true;
    else if (q == "refit") query_refit = true;
    else if (q == "instance-update") query_instance_update = true;
    else throw Error("--query: unknown query kind '" + q + "' (choose rays, closest-point, refit, instance-update)");
  }
  if (!query_rays) variants.clear();
  if (query_points && o.points == 0) throw Error("--points must be at least 1");
  const TriangleAlgo algo = parse_triangle_algo(o.triangle);
  const CpuTraversal cpu_traversal = parse_cpu_traversal(o.cpu_traversal);
  if (o.runs < 1) throw Error("--runs must be at least 1");
  if (o.instances > 0 && (kinds.size() != 1 || kinds[0] != RayKind::Primary || query_points || query_refit))
    throw Error("--instances traces primary rays only (--ray-kind primary, --query rays or instance-update)");
  if (query_instance_update && o.instances == 0)
    throw Error("--query instance-update moves instances: give --instances N");
  const std::string card = device == DeviceKind::Cuda ? cuda_device_description() : cpu_description(o.threads);
  if (device == DeviceKind::Cuda) {
    std::string why;
    if (!cuda_available(&why)) throw Error("CUDA device requested but none is usable: " + why);
  }

  std::filesystem::path out_path = o.out;
  if (out_path.empty()) {
    std::string stamp = utc_now();
    std::replace(stamp.begin(), stamp.end(), ':', '-');
    out_path = std::filesystem::path("bench/results") / ("bench-" + std::string(to_string(device)) + "-" + stamp + ".jsonl");
  }
  if (out_path.has_parent_path()) std::filesystem::create_directories(out_path.parent_path());
  check_output_path(out_path.string());  // before the work, not after it
  const std::filesystem::path save_dir = o.save_rays;
  if (!save_dir.empty()) std::filesystem::create_directories(save_dir);
  std::vector<nlohmann::json> records;
  std::set<std::string> saved_rays;
  int failures = 0;

  for (const View& view : views) {
    const auto t_load = Clock::now();
    Scene scene = load_scene(o.scenes_dir + "/" + view.mesh);
    const double load_ms = std::chrono::duration<double, std::milli>(Clock::now() - t_load).count();
    const uint32_t mesh_triangles = scene.num_triangles();
    if (o.instances > 0) scene = make_instance_grid(scene, o.instances);
    const CameraFrame frame = make_camera_frame(o.instances > 0 ? default_camera(scene) : view.cam, o.width, o.height);
    std::vector<Ray> primary(size_t(o.width) * o.height);
    for (uint32_t j = 0; j < o.height; ++j)
      for (uint32_t i = 0; i < o.width; ++i) primary[size_t(j) * o.width + i] = primary_ray(frame, i, j);
    const auto tris = scene.packed_triangles();
    std::vector<Hit> primary_hits;  // from the first variant's primary pass (validated)
    // each kind's rays and digest, made once per view: every variant traces the same ones
    std::map<RayKind, std::pair<std::vector<Ray>, std::string>> kind_rays;

    for (const auto& [accel, mapping, builder, kernel] : variants) {
      TraceOptions opt;
      opt.kernel = kernel;
      opt.device = device;
      opt.accel = accel;
      opt.triangle = accel == AccelKind::Brute ? algo : TriangleAlgo::Watertight;
      opt.mapping = mapping;
      opt.build.threads = o.threads;
      opt.build.bvh_builder = builder;
      opt.threads = o.threads;
      opt.refine_t = o.refine_t;
      if (device == DeviceKind::Cpu && accel == AccelKind::Bvh && kernel != TraceKernel::Wavefront)
        opt.cpu_traversal = cpu_traversal;
      const auto t_build = Clock::now();
      Tracer tracer(scene, opt);
      const double setup_ms = std::chrono::duration<double, std::milli>(Clock::now() - t_build).count();
      const double build_ms = tracer.build_stats().build_ms;  // GPU builds: the build kernels (CUDA events)
      for (RayKind kind : kinds)
      for (size_t oi = 0; oi < tile_orders.size(); ++oi) {
        // secondary rays keep only pixels whose primary ray hit: not an image, always in rows
        const bool tiled = kind == RayKind::Primary && tile_orders[oi];
        if (kind != RayKind::Primary && oi > 0) break;
        tracer.set_image_width(0);
        if (kind != RayKind::Primary && primary_hits.empty()) {
          primary_hits.resize(primary.size());
          tracer.closest_hit(primary.data(), primary.size(), primary_hits.data());
        }
        auto made = kind_rays.find(kind);
        if (made == kind_rays.end()) {
          std::vector<Ray> r = make_rays(kind, view, scene, primary, primary_hits, tris);
          std::string d = rays_digest(r.data(), r.size());
          made = kind_rays.emplace(kind, std::make_pair(std::move(r), std::move(d))).first;
        }
        const std::vector<Ray>& rays = made->second.first;
        const std::string& digest = made->second.second;
        const bool any = ray_kind_is_any_hit(kind);
        tracer.set_image_width(tiled ? o.width : 0);
        std::vector<Hit> hits(any ? 0 : rays.size());
        std::vector<uint8_t> occ(any ? rays.size() : 0);
        std::vector<double> ms, cpu_ms;  // wall time of the trace, CPU time of the call
        auto once = [&] {
          const double c0 = process_cpu_ms();
          if (any) tracer.any_hit(rays.data(), rays.size(), occ.data());
          else tracer.closest_hit(rays.data(), rays.size(), hits.data());
          cpu_ms.push_back(process_cpu_ms() - c0);
          return tracer.last_timing().trace_ms;
        };
        for (int w = 0; w < o.warmup; ++w) once();
        cpu_ms.clear();
        for (int r = 0; r < o.runs; ++r) ms.push_back(once());
        if (kind == RayKind::Primary && primary_hits.empty()) primary_hits = hits;
        size_t checked = 0;
        const size_t bad = validate(scene, opt, rays, any, hits, occ, o.validate, &checked);
        uint64_t nhit = 0;
        for (size_t i = 0; i < rays.size(); ++i) nhit += any ? occ[i] : hits[i].valid();
        const double med = median(ms);
        // one extra pass with per-ray counters (a separate instantiation: the timed runs count nothing)
        std::vector<TraversalStats> st(rays.size());
        if (any) tracer.any_hit(rays.data(), rays.size(), occ.data(), st.data());
        else tracer.closest_hit(rays.data(), rays.size(), hits.data(), st.data());
        double st_nodes = 0.0, st_prims = 0.0, leaf_cycles = 0.0, total_cycles = 0.0;
        for (const auto& x : st) {
          st_nodes += x.nodes;
          st_prims += x.prims;
          leaf_cycles += x.leaf_cycles;
          total_cycles += x.total_cycles;
        }
        if (!rays.empty()) {
          st_nodes /= rays.size();
          st_prims /= rays.size();
        }
        nlohmann::json rec;
        rec["scene"] = view.name;
        rec["query"] = "rays";
        rec["triangles"] = mesh_triangles;
        if (o.instances > 0) {
          rec["instances"] = o.instances;
          rec["effective_triangles"] = uint64_t(mesh_triangles) * o.instances;
        }
        rec["accel"] = to_string(accel);
        const bool binary = structure_info(accel).binary_bvh;
        rec["builder"] = binary ? nlohmann::json(to_string(builder)) : nlohmann::json(nullptr);
        rec["ray_kind"] = kind_name(kind);
        rec["variant"] = device == DeviceKind::Cpu ? "cpu-threads" : (accel == AccelKind::Brute ? to_string(mapping) : to_string(kernel));
        rec["kernel_variant"] = accel == AccelKind::Brute ? to_string(mapping) : to_string(kernel);
        rec["refine_t"] = o.refine_t;
        rec["triangle_test"] = to_string(opt.triangle);
        rec["ray_order"] = tiled ? "tiles" : "rows";
        rec["device"] = to_string(device);
        if (device == DeviceKind::Cpu) rec["cpu_traversal"] = to_string(opt.cpu_traversal);
        rec["card"] = card;
        rec["width"] = o.width;
        rec["height"] = o.height;
        rec["rays"] = rays.size();
        rec["hits"] = nhit;
        rec["runs"] = o.runs;
        rec["ms_median"] = med;
        rec["ms_min"] = *std::min_element(ms.begin(), ms.end());
        rec["ms_max"] = *std::max_element(ms.begin(), ms.end());
        rec["mrays_per_s"] = bad == 0 ? nlohmann::json(rays.size() / (med * 1e3)) : nlohmann::json(nullptr);
        // CPU time of the process per run (all threads): with --threads 1 on shared cores, the
        // rate that waiting for a core does not lower
        const double cpu_med = median(cpu_ms);
        rec["cpu_ms_median"] = cpu_med;
        rec["cpu_mrays_per_s"] = bad == 0 && cpu_med > 0 ? nlohmann::json(rays.size() / (cpu_med * 1e3)) : nlohmann::json(nullptr);
        rec["build_ms"] = build_ms;
        rec["build_on_gpu"] = device == DeviceKind::Cuda && builder != BvhBuilder::Sah;
        rec["setup_ms"] = setup_ms;  // the Tracer's construction: build, uploads, copies
        rec["build_details"] = tracer.build_stats().details;
        rec["load_ms"] = load_ms;
        rec["accel_bytes"] = tracer.accel_bytes();
        rec["nodes_per_ray"] = st_nodes;
        rec["prims_per_ray"] = st_prims;
        // share of the traversal's SM cycles spent in leaf calls (GPU statistics pass, clock64)
        rec["intersect_share"] = total_cycles > 0 ? nlohmann::json(leaf_cycles / total_cycles) : nlohmann::json(nullptr);
        rec["build_nodes"] = tracer.build_stats().nodes;
        rec["build_depth"] = tracer.build_stats().depth;
        rec["sah_cost"] = tracer.build_stats().sah_cost >= 0 ? nlohmann::json(tracer.build_stats().sah_cost) : nlohmann::json(nullptr);
        if (device == DeviceKind::Cuda) {
          const KernelInfo k = tracer.kernel_info(any);
          rec["kernel"] = {{"name", k.name}, {"registers", k.registers}, {"local_bytes", k.local_bytes},
                           {"shared_bytes", k.shared_bytes}, {"block_threads", k.block_threads},
                           {"active_warps_per_sm", k.active_warps_per_sm}, {"max_warps_per_sm", k.max_warps_per_sm}};
        }
        rec["rays_digest"] = digest;
        if (!save_dir.empty()) {
          // the rays once per scene and kind (every structure traces the same ones), the answers per structure
          const std::string stem = view.name + "-" + kind_name(kind);
          const std::filesystem::path rays_file = save_dir / (stem + ".rays");
          if (saved_rays.insert(rays_file.string()).second) write_rays(rays_file.string(), rays.data(), rays.size());
          const std::string tag = accel == AccelKind::Brute && device == DeviceKind::Cuda
                                      ? std::string("brute-") + to_string(mapping)
                                      : std::string(to_string(accel)) +
                                            (builder == BvhBuilder::Sah ? "" : std::string("-") + to_string(builder)) +
                                            (kernel == TraceKernel::Megakernel ? "" : std::string("-") + to_string(kernel));
          const std::filesystem::path answer = save_dir / (stem + "-" + tag + (any ? ".occ" : ".hits"));
          if (any) write_occlusion(answer.string(), occ.data(), occ.size());
          else write_hits(answer.string(), hits.data(), hits.size());
          rec["rays_file"] = rays_file.filename().string();
          rec["hits_file"] = answer.filename().string();
        }
        rec["validated_rays"] = checked;
        rec["validation"] = bad == 0 ? "ok" : "FAILED";
        rec["mismatches"] = bad;
        rec["commit"] = o.commit.empty() ? CUTRACE_GIT_COMMIT : o.commit;
        rec["date"] = utc_now();
        records.push_back(rec);
        if (bad) ++failures;
        const std::string accel_name =
            std::string(to_string(accel)) + (builder == BvhBuilder::Sah ? "" : std::string("/") + to_string(builder));
        std::printf("%-10s %-8s %-18s %-17s %-6s %9zu rays %10.2f ms %10s Mrays/s %7.1f nodes %8.1f prims  build %9.2f ms  %s (%zu/%zu)\n",
                    view.name.c_str(), kind_name(kind), accel_name.c_str(), (rec["kernel_variant"].get<std::string>() + (tiled ? "+tiles" : "")).c_str(), to_string(device),
                    rays.size(), med,
                    bad ? "-" : std::to_string(rays.size() / (med * 1e3)).c_str(), st_nodes, st_prims, build_ms,
                    bad ? "FAILED" : "ok", checked - bad, checked);
        std::fflush(stdout);
      }
    }
    if (query_points) {
      if (primary_hits.empty()) {  // the near-surface points start at the primary hits
        TraceOptions to;
        to.device = DeviceKind::Cpu;
        to.accel = AccelKind::Bvh;
        Tracer tracer(scene, to);
        primary_hits.resize(primary.size());
        tracer.closest_hit(primary.data(), primary.size(), primary_hits.data());
      }
      size_t bad = 0;
      nlohmann::json rec = bench_closest_points(scene, primary, primary_hits, o, device, &bad);
      rec["scene"] = view.name;
      rec["card"] = card;
      rec["load_ms"] = load_ms;
      rec["commit"] = o.commit.empty() ? CUTRACE_GIT_COMMIT : o.commit;
      rec["date"] = utc_now();
      if (bad) ++failures;
      std::printf("%-10s %-14s %-6s %9zu points %10.2f ms %10s Mpoints/s  setup %9.2f ms  %s (%zu/%zu)\n",
                  view.name.c_str(), "closest-point", to_string(device), o.points, rec["ms_median"].get<double>(),
                  bad ? "-" : std::to_string(rec["mpoints_per_s"].get<double>()).c_str(), rec["setup_ms"].get<double>(),
                  bad ? "FAILED" : "ok", rec["validated_points"].get<size_t>() - bad, rec["validated_points"].get<size_t>());
      std::fflush(stdout);
      records.push_back(rec);
    }
    if (query_refit)
      for (AccelKind accel : accels)
        for (BvhBuilder builder : structure_info(accel).binary_bvh ? builders : std::vector<BvhBuilder>{BvhBuilder::Sah}) {
          size_t bad = 0;
          nlohmann::json rec = bench_refit(scene, primary, o, device, accel, builder, &bad);
          rec["scene"] = view.name;
          rec["card"] = card;
          rec["commit"] = o.commit.empty() ? CUTRACE_GIT_COMMIT : o.commit;
          rec["date"] = utc_now();
          if (bad) ++failures;
          std::printf("%-10s %-14s %-10s %-6s %-6s %10.3f ms  SAH %.2f -> %.2f  %s (%zu/%zu)\n", view.name.c_str(),
                      rec["refit"].get<bool>() ? "refit" : "rebuild", to_string(accel), to_string(builder), to_string(device),
                      rec["ms_median"].get<double>(), rec["sah_cost_build"].get<double>(), rec["sah_cost_refit"].get<double>(),
                      bad ? "FAILED" : "ok", rec["validated_rays"].get<size_t>() - bad, rec["validated_rays"].get<size_t>());
          std::fflush(stdout);
          records.push_back(rec);
        }
    if (query_instance_update)
      for (AccelKind accel : accels) {
        size_t bad = 0;
        nlohmann::json rec = bench_instance_update(scene, primary, o, device, accel, &bad);
        rec["scene"] = view.name;
        rec["triangles"] = mesh_triangles;
        rec["effective_triangles"] = uint64_t(mesh_triangles) * o.instances;
        rec["card"] = card;
        rec["commit"] = o.commit.empty() ? CUTRACE_GIT_COMMIT : o.commit;
        rec["date"] = utc_now();
        if (bad) ++failures;
        std::printf("%-10s %-16s %-10s %-6s %8u instances %10.3f ms  %s (%zu/%zu)\n", view.name.c_str(), "instance-update",
                    to_string(accel), to_string(device), o.instances, rec["ms_median"].get<double>(), bad ? "FAILED" : "ok",
                    rec["validated_rays"].get<size_t>() - bad, rec["validated_rays"].get<size_t>());
        std::fflush(stdout);
        records.push_back(rec);
      }
  }
  // write all records at once, atomically
  std::string lines;
  for (const auto& r : records) lines += r.dump() + "\n";
  write_file_atomic(out_path.string(), lines.data(), lines.size());
  std::printf("results: %s\n", out_path.string().c_str());
  return failures ? 4 : 0;
}

Command add_bench_command(CLI::App& app) {
  auto bo = std::make_shared<BenchOptions>();
  if (const char* env = std::getenv("CUTRACE_SCENES")) bo->scenes_dir = env;
  CLI::App* cmd = app.add_subcommand("bench", "Rays per second on the standard views, validated against the CPU");
  cmd->add_option("--scenes-dir", bo->scenes_dir, "Folder with views.json and the meshes ($CUTRACE_SCENES)")->capture_default_str();
  cmd->add_option("--views", bo->views_file, "views.json to read (default: <scenes-dir>/views.json)");
  cmd->add_option("--scene", bo->scenes, "Comma-separated view names (default: all)");
  cmd->add_option("--ray-kind", bo->ray_kinds, "Comma-separated: primary, shadow, ao, diffuse")->capture_default_str();
  cmd->add_option("--accel", bo->accels, "Comma-separated structures: " + structure_names())
      ->capture_default_str();
  cmd->add_option("--builder", bo->builders, "Comma-separated BVH builders for " + structure_names(", ", &StructureInfo::binary_bvh) + ": sah, lbvh, ploc")
      ->capture_default_str();
  cmd->add_option("--variant", bo->variants, "Comma-separated brute-force GPU thread mappings")->capture_default_str();
  cmd->add_option("--kernel", bo->kernels, "Comma-separated kernel organisations of the structures: megakernel, persistent, wavefront (bvh only)")
      ->capture_default_str();
  cmd->add_option("--ray-order", bo->ray_orders, "Comma-separated orders primary rays are traced in on the GPU: tiles (8x4 pixels per warp), rows")
      ->capture_default_str();
  cmd->add_option("--query", bo->queries, "Comma-separated query kinds: rays (the --ray-kind rays on every --accel), closest-point, "
                  "refit (update_vertices of a moving mesh on every --accel and --builder), instance-update "
                  "(update_instances of the --instances grid on every --accel: the top level rebuilt)")
      ->capture_default_str();
  cmd->add_option("--points", bo->points, "Query points of the closest-point kind")->capture_default_str()->check(number_in(1, 1e9));
  cmd->add_option("--device", bo->device, "cuda or cpu")->capture_default_str();
  cmd->add_flag("!--no-refine-t", bo->refine_t,
                "Ray kinds: return the traversal's t, without the refinement from the triangle's plane (TraceOptions::refine_t)");
  cmd->add_option("--cpu-traversal", bo->cpu_traversal,
                  "CPU traversal of bvh: auto (8-wide SIMD, widest instruction set), scalar (the reference), "
                  "portable, avx2")
      ->capture_default_str();
  cmd->add_option("--triangle", bo->triangle, "ray-triangle test")->capture_default_str();
  cmd->add_option("--width", bo->width, "Image width")->capture_default_str()->check(image_side_range());
  cmd->add_option("--height", bo->height, "Image height")->capture_default_str()->check(image_side_range());
  cmd->add_option("--runs", bo->runs, "Timed runs (median reported)")->capture_default_str()->check(runs_range());
  cmd->add_option("--warmup", bo->warmup, "Untimed warm-up runs")->capture_default_str()->check(number_in(0, 1e6));
  cmd->add_option("--validate", bo->validate, "Rays checked against the CPU brute force")->capture_default_str()->check(number_in(0, 1e12));
  cmd->add_option("--threads", bo->threads, "CPU threads (0 = all)")->check(threads_range());
  cmd->add_option("-o,--out", bo->out, "Result file, JSON lines (default: bench/results/bench-<device>-<date>.jsonl)");
  cmd->add_option("--commit", bo->commit, "Commit id to record (default: the one configured)");
  cmd->add_option("--instances", bo->instances,
                  "Trace each view's mesh as N instances on a grid with random rotations and scales (primary rays, "
                  "the grid's default camera); 0: the mesh itself")
      ->capture_default_str()
      ->check(number_in(0, 1 << 26));
  cmd->add_option("--save-rays", bo->save_rays,
                  "Folder for the rays of each scene and kind (<scene>-<kind>.rays) and each structure's hits "
                  "(<scene>-<kind>-<accel>.hits, .occ for shadow/ao), raw formats of docs/raw_rays.md");
  return {cmd, [bo] { return run_bench(*bo); }};
}

}  // namespace cutrace
