// cutrace build — a structure built once and saved (docs/structure_format.md), for render/trace
// --structure and for workers that should not rebuild it.
#include <cstdio>
#include <memory>

#include "commands.h"
#include "cutrace/accel/structures.h"
#include "cutrace/builders/structure_file.h"
#include "cutrace/core/error.h"
#include "cutrace/scene/loaders.h"

namespace cutrace {
namespace {

struct BuildCommand {
  std::string scene, out, accel = "bvh", builder = "sah";
  float grid_lambda = BuildOptions{}.grid_density;
  unsigned threads = 0;
  bool quiet = false;
};

int run_build(const BuildCommand& c) {
  BuildOptions bo;
  bo.bvh_builder = parse_bvh_builder(c.builder);
  bo.threads = c.threads;
  bo.grid_density = c.grid_lambda;
  const AccelKind kind = parse_accel(c.accel);
  const auto t_load = Clock::now();
  const Scene scene = load_scene(c.scene);
  const double load_ms = ms_since(t_load);
  const BuiltAccel built = build_accel(kind, scene.packed_primitives(), bo);
  const auto t_write = Clock::now();
  save_structure(c.out, built, bo.bvh_builder);
  const double write_ms = ms_since(t_write);
  if (!c.quiet)
    std::fprintf(stderr,
                 "cutrace build: %s: %u primitives | accel %s%s%s, %llu nodes, depth %u, %llu bytes\n"
                 "  load %.1f ms, build %.1f ms, write %.1f ms -> %s\n",
                 c.scene.c_str(), scene.num_primitives(), to_string(kind), has_binary_bvh(kind) ? "/" : "",
                 has_binary_bvh(kind) ? to_string(bo.bvh_builder) : "", (unsigned long long)built.stats.nodes,
                 built.stats.depth, (unsigned long long)built.stats.bytes, load_ms, built.stats.build_ms, write_ms,
                 c.out.c_str());
  return 0;
}

}  // namespace

Command add_build_command(CLI::App& app) {
  auto c = std::make_shared<BuildCommand>();
  CLI::App* cmd = app.add_subcommand(
      "build", "Build a scene's acceleration structure on the host and save it (for render/trace --structure)");
  cmd->add_option("scene", c->scene, "Scene file, or 'demo'")->required();
  cmd->add_option("-o,--output", c->out, "Structure file to write (docs/structure_format.md)")->required();
  cmd->add_option("--accel", c->accel, "acceleration structure: " + structure_names())
      ->capture_default_str();
  cmd->add_option("--builder", c->builder, "BVH builder for " + structure_names(", ", &StructureInfo::binary_bvh) + ": sah, lbvh, ploc")->capture_default_str();
  cmd->add_option("--grid-lambda", c->grid_lambda, "grid and hgrid: cells per primitive (the density λ)")
      ->capture_default_str()
      ->check(grid_lambda_range());
  cmd->add_option("--threads", c->threads, "Build threads (0 = all)")->check(threads_range());
  cmd->add_flag("-q,--quiet", c->quiet, "No summary");
  return {cmd, [c] { return run_build(*c); }};
}

}  // namespace cutrace
