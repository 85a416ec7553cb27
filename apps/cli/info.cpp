// cutrace info — what a scene holds (triangles, bounds, materials, memory) and, on request, the
// statistics of its acceleration structures.
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "commands.h"
#include "cutrace/accel/structures.h"
#include "cutrace/scene/loaders.h"

namespace cutrace {
namespace {

/// The options of `cutrace info`, as parsed.
struct InfoCommand {
  std::string scene, builders = "sah", device = "cpu";
  std::vector<std::string> accels;
  float grid_lambda = BuildOptions{}.grid_density;
  unsigned threads = 0;
  bool as_json = false;
};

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

int run_info(const InfoCommand& c) {
  const auto t0 = Clock::now();
  const Scene s = load_scene(c.scene);
  const double load_ms = ms_since(t0);
  const Aabb b = s.bounds();
  nlohmann::json j;
  j["scene"] = c.scene;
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
  j["textures"] = nlohmann::json::array();
  for (size_t t = 0; t < s.textures.size(); ++t)
    j["textures"].push_back({{"image", s.textures.names[t]}, {"width", s.textures.textures[t].width},
                             {"height", s.textures.textures[t].height}});
  TraceOptions topt;
  topt.device = resolve_device(c.device);
  topt.threads = c.threads;
  topt.build.threads = c.threads;
  topt.build.grid_density = c.grid_lambda;
  std::vector<std::string> names;  // repeatable, each comma-separated
  if (c.accels.size() == 1 && c.accels[0] == "all") for (const StructureInfo& si : kStructureTable) names.push_back(si.name);
  else
    for (const auto& a : c.accels)
      for (const auto& name : split_list(a)) names.push_back(name);
  for (const auto& name : names) {
    topt.accel = parse_accel(name);
    for (const auto& bname : split_list(c.builders)) {
      topt.build.bvh_builder = parse_bvh_builder(bname);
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
  if (c.as_json) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("scene        %s\n", c.scene.c_str());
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
  std::printf("textures     %zu (%.2f MiB of texels)\n", s.textures.size(), s.textures.texels.size() / 1048576.0);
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

}  // namespace

Command add_info_command(CLI::App& app) {
  auto c = std::make_shared<InfoCommand>();
  CLI::App* cmd = app.add_subcommand("info", "Print what a scene holds: triangles, bounds, materials, memory");
  cmd->add_option("scene", c->scene, "Scene file, or 'demo'")->required();
  cmd->add_flag("--json", c->as_json, "Print JSON");
  cmd->add_option("--accel", c->accels, "Build these structures and print their statistics (repeatable or comma-separated, or 'all')");
  cmd->add_option("--builder", c->builders, "BVH builders for " + structure_names(", ", &StructureInfo::binary_bvh) + " (comma-separated): sah, lbvh, ploc")
      ->capture_default_str();
  cmd->add_option("--device", c->device, "where to build: cpu, or cuda (lbvh and ploc then build on the GPU)")
      ->capture_default_str();
  cmd->add_option("--grid-lambda", c->grid_lambda, "grid and hgrid: cells per primitive (the density λ)")->capture_default_str()->check(grid_lambda_range());
  cmd->add_option("--threads", c->threads, "Build threads (0 = all)")->check(threads_range());
  return {cmd, [c] { return run_info(*c); }};
}

}  // namespace cutrace
