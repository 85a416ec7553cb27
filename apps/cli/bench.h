#pragma once
// Options and entry point of `cutrace bench`.
#include <cstdint>
#include <string>

namespace cutrace {

struct BenchOptions {
  std::string scenes_dir = "../shared/scenes";  ///< folder with views.json and the meshes
  std::string views_file;                       ///< default: <scenes_dir>/views.json
  std::string scenes;                           ///< comma-separated view names (default: all)
  std::string ray_kinds = "primary";            ///< comma-separated: primary, shadow, ao, diffuse
  std::string accels = "bvh";                   ///< comma-separated structures
  std::string builders = "sah";                 ///< comma-separated BVH builders (bvh, bvh-stackless, cwbvh)
  std::string variants = "ray-per-thread,shared-triangles,ray-per-block";  ///< brute-force GPU mappings
  std::string kernels = "megakernel";  ///< kernel organisations of the structures (TraceKernel)
  /// comma-separated orders primary rays are traced in: `tiles` (an 8×4 pixel tile per warp,
  /// TraceOptions::image_width) or `rows` (ray i on thread i); other kinds are not images: rows
  std::string ray_orders = "tiles";
  std::string cpu_traversal = "auto";  ///< CPU traversal of bvh (CpuTraversal)
  bool refine_t = true;  ///< TraceOptions::refine_t of the ray kinds (--no-refine-t: the traversal's t)
  /// comma-separated query kinds: rays (the ray kinds above, on every structure) and/or
  /// closest-point (PointQueries on points near and around the surface, docs/queries.md) and/or
  /// refit (Tracer::update_vertices of the scene under a wobble, on every structure and builder)
  /// and/or instance-update (Tracer::update_instances of the --instances grid, on every structure)
  std::string queries = "rays";
  size_t points = 1000000;  ///< query points of the closest-point kind
  std::string device = "cuda";
  std::string triangle = "watertight";
  uint32_t width = 1920, height = 1080;
  int runs = 10, warmup = 1;
  size_t validate = 2000;  ///< rays checked against the CPU brute force
  unsigned threads = 0;
  std::string out;         ///< result file (JSON lines); default bench/results/bench-<device>-<date>.jsonl
  std::string commit;      ///< overrides the commit baked in at configure time
  /// When set, a folder that receives the rays each kind traced (`<scene>-<kind>.rays`) and each
  /// structure's answers (`<scene>-<kind>-<accel>.hits`, or `.occ` for any-hit kinds), in the raw
  /// formats of docs/raw_rays.md, so other engines can be measured and checked on the same rays.
  std::string save_rays;
  /// Nonzero: each view's mesh is traced as this many instances (Scene::instances) on a grid with
  /// random rotations and scales (make_instance_grid), seen by the default camera of the grid;
  /// primary rays only, validated against the CPU's scalar instanced BVH (docs/instancing.md).
  uint32_t instances = 0;
};

/// Runs the benchmark, prints a table, writes the records. Returns 0, or 4 when a validation failed.
int run_bench(const BenchOptions& o);

}  // namespace cutrace
