// Uniform grid and two-level grid: agreement with brute force on synthetic and real scenes for
// random, adversarial and grid-aligned rays (cell boundaries, cell corners); termination on
// pathological rays; mailboxing; the resolution heuristic; build statistics; and the "teapot in a
// stadium" that the two-level grid exists for.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <set>

#include "builders/grid_builder.h"
#include "cutrace/accel/hierarchical_grid.h"
#include "cutrace/accel/uniform_grid.h"
#include "cutrace/core/error.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"
#include "oracle_rays.h"
#include "test_util.h"

using namespace cutrace;

namespace {

const AccelKind kGrids[] = {AccelKind::Grid, AccelKind::HGrid};

Scene triangle_soup(uint32_t n, float spread, float size, uint32_t spheres, uint64_t seed) {
  Scene s;
  s.add_material("default", Material{});
  Pcg32 rng(seed);
  auto r = [&] { return rng.next_float() * 2.f - 1.f; };
  for (uint32_t t = 0; t < n; ++t) {
    const Vec3f c(r() * spread, r() * spread, r() * spread);
    for (int k = 0; k < 3; ++k) {
      s.positions.push_back(c + Vec3f(r(), r(), r()) * size);
      s.indices.push_back(uint32_t(s.positions.size() - 1));
    }
    s.tri_material.push_back(0);
  }
  for (uint32_t k = 0; k < spheres; ++k) {
    s.spheres.push_back({Vec3f(r() * spread, r() * spread, r() * spread), 0.05f + 0.2f * rng.next_float()});
    s.sphere_material.push_back(0);
  }
  return s;
}

/// A 10k-triangle unit icosphere in a 2·10^4-wide box whose only other primitives are the two
/// triangles of a floor 10^4 units away.
Scene teapot_in_stadium() {
  Scene s = make_icosphere(Vec3f(0.f), 1.f, 5);  // 20480 triangles
  Scene floor = make_quad_grid(1, 2e4f);
  for (Vec3f& p : floor.positions) p = Vec3f(p.x - 1e4f, -1e4f, p.y - 1e4f);
  s.append(floor);
  return s;
}

Scene scene_named(const std::string& name) {
  if (name == "soup") return triangle_soup(3000, 4.f, 0.5f, 30, 11);
  if (name == "big-soup") return triangle_soup(200, 2.f, 2.5f, 0, 12);  // triangles spanning many cells
  if (name == "sphere-far") return make_icosphere(Vec3f(148376.f, 1234.f, -223423.f), 1.f, 4);
  if (name == "coplanar") {
    Scene s = make_quad_grid(40, 10.f);
    s.append(make_quad_grid(7, 10.f));
    Scene soup = triangle_soup(300, 5.f, 0.7f, 0, 13);
    for (Vec3f& p : soup.positions) p = Vec3f(p.x + 5.f, p.y + 5.f, 0.f);
    s.append(soup);
    return s;
  }
  if (name == "one-point" || name == "one-triangle") {
    Scene s;
    s.add_material("default", Material{});
    const uint32_t n = name == "one-point" ? 40 : 1;
    for (uint32_t i = 0; i < n; ++i) {
      if (n == 1) s.positions.insert(s.positions.end(), {Vec3f(0, 0, 0), Vec3f(1, 0, 0), Vec3f(0, 1, 0)});
      else s.positions.insert(s.positions.end(), 3, Vec3f(1.f, 2.f, 3.f));
      s.indices.insert(s.indices.end(), {3 * i, 3 * i + 1, 3 * i + 2});
      s.tri_material.push_back(0);
    }
    return s;
  }
  if (name == "stadium") return teapot_in_stadium();
  return load_scene(test::scene_path(name));
}

/// Rays aligned with the grid's own cells: along cell boundary planes, through cell corners and
/// edges, axis-parallel on boundary lines, from inside cells, with zero direction components.
std::vector<Ray> grid_aligned_rays(const GridFrame& g, size_t n, uint64_t seed) {
  std::vector<Ray> rays;
  if (g.res[0] == 0) return rays;
  Pcg32 rng(seed);
  auto u = [&] { return rng.next_float(); };
  auto boundary = [&](int a) { return g.lo[a] + g.cell[a] * float(rng.next_u32() % (g.res[a] + 1)); };
  auto anywhere = [&](int a) { return g.lo[a] + (g.hi[a] - g.lo[a]) * u(); };
  const float diag = length(g.hi - g.lo);
  while (rays.size() < n) {
    Ray ray{Vec3f(), 0.f, Vec3f(), INFINITY};
    Vec3f target;
    const uint32_t kind = rng.next_u32() % 4;
    for (int a = 0; a < 3; ++a) target[a] = (kind == 0 || rng.next_u32() % 2) ? boundary(a) : anywhere(a);
    Vec3f d(u() * 2.f - 1.f, u() * 2.f - 1.f, u() * 2.f - 1.f);
    if (kind == 1) {  // axis-parallel along a boundary line
      d = Vec3f();
      d[int(rng.next_u32() % 3)] = (rng.next_u32() & 1) ? 1.f : -1.f;
    } else if (kind == 2) {  // inside a boundary plane (one zero component)
      d[int(rng.next_u32() % 3)] = 0.f;
    }
    if (!(length(d) > 0.f)) d = Vec3f(0.f, 0.f, 1.f);
    ray.dir = normalize(d);
    ray.org = kind == 3 ? target : target - ray.dir * (diag * (0.5f + u()));
    rays.push_back(ray);
  }
  return rays;
}

GridFrame frame_of(const Scene& s, AccelKind kind) {
  const BuiltAccel b = build_accel(kind, s.packed_primitives());
  if (kind == AccelKind::Grid) return b.view_as<UniformGridView>(b.blob.data()).grid;
  return b.view_as<HierarchicalGridView>(b.blob.data()).top_grid;
}

struct Comparison {
  size_t rays = 0, hits = 0, exact = 0, bad = 0, bad_occ = 0;
};

/// Closest and any hit of `kind` against the brute-force reference on the same rays.
Comparison compare(const Scene& s, AccelKind kind, const std::vector<Ray>& rays, const test::Answers& ref,
                   const std::string& what) {
  TraceOptions opt;
  opt.accel = kind;
  Tracer grid(s, opt);
  const test::Answers got = test::answers(grid, rays);
  const test::Mismatches m = test::count_mismatches(got, ref, rays);
  if (m.closest) ADD_FAILURE() << to_string(kind) << " on " << what << ": " << m.closest << " closest hits differ, first " << m.first;
  Comparison c;
  c.rays = rays.size();
  c.bad = m.closest;
  c.bad_occ = m.any;
  for (size_t i = 0; i < rays.size(); ++i) {
    c.hits += ref.hits[i].valid();
    c.exact += got.hits[i].prim == ref.hits[i].prim && got.hits[i].t == ref.hits[i].t;
  }
  return c;
}

struct GridCase {
  std::string scene;
  size_t oracle_rays, aligned_rays;
};

class GridOracle : public ::testing::TestWithParam<GridCase> {};

}  // namespace

TEST_P(GridOracle, MatchesBruteForce) {
  const GridCase gc = GetParam();
  CUTRACE_REQUIRE_SCENE_IF_SHARED(gc.scene);
  const Scene s = scene_named(gc.scene);
  // random and adversarial rays, plus rays along the cells of both grids
  std::vector<Ray> rays = test::oracle_rays(s, gc.oracle_rays, 0x6D1D);
  for (AccelKind kind : kGrids) {
    const std::vector<Ray> aligned = grid_aligned_rays(frame_of(s, kind), gc.aligned_rays / 2, 0xA11C);
    rays.insert(rays.end(), aligned.begin(), aligned.end());
  }
  const test::Answers ref = test::brute_force_reference(s, rays);
  for (AccelKind kind : kGrids) {
    const Comparison c = compare(s, kind, rays, ref, gc.scene);
    EXPECT_EQ(c.bad, 0u) << to_string(kind) << " on " << gc.scene;
    EXPECT_EQ(c.bad_occ, 0u) << to_string(kind) << " any hit on " << gc.scene;
    if (gc.scene != "one-point") {
      EXPECT_GT(c.hits, c.rays / 50) << gc.scene;  // the rays do hit things
    }
    std::printf("[ grid     ] %-5s %-12s %6zu rays, %6zu hits, %6zu identical to brute force\n", to_string(kind),
                gc.scene.c_str(), c.rays, c.hits, c.exact);
  }
}

INSTANTIATE_TEST_SUITE_P(Scenes, GridOracle,
                         ::testing::Values(GridCase{"soup", 20000, 20000}, GridCase{"big-soup", 10000, 10000},
                                           GridCase{"sphere-far", 20000, 20000}, GridCase{"coplanar", 20000, 20000},
                                           GridCase{"one-point", 2000, 2000}, GridCase{"one-triangle", 5000, 5000},
                                           GridCase{"stadium", 6000, 4000}, GridCase{"teapot.ply", 8000, 4000}),
                         [](const ::testing::TestParamInfo<GridCase>& info) {
                           std::string n = info.param.scene;
                           for (char& ch : n)
                             if (!isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return n;
                         });

TEST(Grid, EmptySceneMisses) {
  const Scene empty;
  const std::vector<Ray> rays = {{Vec3f(0.f), 0.f, Vec3f(0.f, 0.f, 1.f), INFINITY},
                                 {Vec3f(1.f, 2.f, 3.f), 0.f, Vec3f(-1.f, 0.f, 0.f), 10.f}};
  for (AccelKind kind : kGrids) {
    TraceOptions opt;
    opt.accel = kind;
    Tracer tracer(empty, opt);
    std::vector<Hit> hits(rays.size());
    std::vector<uint8_t> occ(rays.size(), 7);
    std::vector<TraversalStats> stats(rays.size());
    tracer.closest_hit(rays.data(), rays.size(), hits.data(), stats.data());
    tracer.any_hit(rays.data(), rays.size(), occ.data());
    for (size_t i = 0; i < rays.size(); ++i) {
      EXPECT_EQ(hits[i].prim, kInvalidId) << to_string(kind);
      EXPECT_TRUE(std::isinf(hits[i].t));
      EXPECT_EQ(occ[i], 0);
      EXPECT_EQ(stats[i].prims, 0u);
    }
    EXPECT_EQ(tracer.build_stats().prim_refs, 0u);
  }
}

// Rays that stress termination: origins at huge coordinates, denormal and zero direction
// components, unbounded tmin, rays starting on the bounds. They must return, and visit no more
// cells than the hard bound allows.
TEST(Grid, PathologicalRaysTerminate) {
  const Scene s = triangle_soup(2000, 3.f, 0.4f, 0, 21);
  const float big = 1e30f, denorm = std::numeric_limits<float>::denorm_min();
  const Aabb b = s.bounds();
  std::vector<Ray> rays = {
      {Vec3f(big, 0.f, 0.f), 0.f, Vec3f(-1.f, 0.f, 0.f), INFINITY},
      {Vec3f(-big, -big, -big), 0.f, normalize(Vec3f(1.f, 1.f, 1.f)), INFINITY},
      {Vec3f(0.f, 0.f, 0.f), -INFINITY, Vec3f(0.f, 1.f, 0.f), INFINITY},
      {Vec3f(0.f, 0.f, 0.f), -INFINITY, Vec3f(denorm, 1.f, -denorm), INFINITY},
      {Vec3f(0.f, 0.f, 0.f), 0.f, Vec3f(denorm, denorm, denorm), INFINITY},
      {Vec3f(0.f, 0.f, 0.f), 0.f, Vec3f(1e-30f, 1e-30f, 1.f), INFINITY},
      {Vec3f(0.f, 0.f, 0.f), 0.f, Vec3f(0.f, 0.f, 1e-30f), INFINITY},
      {b.lo, 0.f, Vec3f(1.f, 0.f, 0.f), INFINITY},
      {b.hi, 0.f, Vec3f(-1.f, -1.f, -1.f), INFINITY},
      {Vec3f(b.lo.x, 0.f, 0.f), 0.f, Vec3f(0.f, 0.f, -1.f), INFINITY},
      {Vec3f(0.f, 0.f, 0.f), 1e30f, Vec3f(1.f, 0.f, 0.f), INFINITY},
      {Vec3f(0.f, 0.f, 0.f), 0.f, Vec3f(big, big, 1.f), INFINITY},
  };
  for (AccelKind kind : kGrids) {
    TraceOptions opt;
    opt.accel = kind;
    Tracer tracer(s, opt);
    std::vector<Hit> hits(rays.size());
    std::vector<TraversalStats> stats(rays.size());
    tracer.closest_hit(rays.data(), rays.size(), hits.data(), stats.data());
    const GridFrame g = frame_of(s, kind);
    const uint32_t bound = g.res[0] + g.res[1] + g.res[2] + 3;
    for (size_t i = 0; i < rays.size(); ++i) {
      if (kind == AccelKind::Grid) {
        EXPECT_LE(stats[i].nodes, bound) << i;
      }
      EXPECT_LE(stats[i].prims, s.num_primitives()) << i;  // mailboxing: never more tests than primitives here
      EXPECT_TRUE(hits[i].valid() || std::isinf(hits[i].t)) << i;
    }
  }
}

// Mailboxing: a ray tests each primitive at most once, even where few large triangles overlap
// hundreds of cells (8 triangles: the mailbox holds them all, so the bound is exact).
TEST(Grid, MailboxTestsEachPrimitiveOnce) {
  const Scene s = triangle_soup(8, 1.f, 3.f, 0, 31);
  Pcg32 rng(5);
  std::vector<Ray> rays(4000);
  for (Ray& r : rays) {
    const Vec3f o(rng.next_float() * 8.f - 4.f, rng.next_float() * 8.f - 4.f, -6.f);
    r = Ray{o, 0.f, normalize(Vec3f(rng.next_float() - 0.5f, rng.next_float() - 0.5f, 1.f)), INFINITY};
  }
  for (AccelKind kind : kGrids) {
    TraceOptions opt;
    opt.accel = kind;
    opt.build.grid_density = 4000.f;  // ≈ 32000 cells: every triangle spans many
    Tracer tracer(s, opt);
    EXPECT_GT(tracer.build_stats().prim_refs, 50u * s.num_primitives()) << to_string(kind);
    std::vector<Hit> hits(rays.size());
    std::vector<uint8_t> occ(rays.size());
    std::vector<TraversalStats> stats(rays.size()), any_stats(rays.size());
    tracer.any_hit(rays.data(), rays.size(), occ.data(), any_stats.data());
    tracer.closest_hit(rays.data(), rays.size(), hits.data(), stats.data());
    uint64_t nodes = 0, prims = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      ASSERT_LE(stats[i].prims, s.num_primitives()) << to_string(kind) << " ray " << i;
      ASSERT_LE(any_stats[i].prims, s.num_primitives()) << to_string(kind) << " ray " << i;
      nodes += stats[i].nodes;
      prims += stats[i].prims;
    }
    EXPECT_GT(nodes, 4 * prims) << "the rays cross many cells per primitive";
    const Comparison c = compare(s, kind, rays, test::brute_force_reference(s, rays), "big triangles");
    EXPECT_EQ(c.bad + c.bad_occ, 0u);
  }
}

// The lecture's "teapot in a stadium": nearly every primitive falls into one uniform-grid cell,
// while the two-level grid resolves the dense object in its own sub-grid.
TEST(Grid, HierarchicalGridSolvesTeapotInStadium) {
  const Scene s = teapot_in_stadium();
  Pcg32 rng(8);
  auto r = [&] { return rng.next_float() * 2.f - 1.f; };
  std::vector<Ray> rays(2000);
  for (Ray& ray : rays) {  // from around the sphere towards it, and a few out into the stadium
    ray.org = normalize(Vec3f(r(), r(), r())) * 4.f;
    const Vec3f target = Vec3f(r(), r(), r()) * 0.5f;
    ray.dir = normalize(rng.next_float() < 0.9f ? target - ray.org : ray.org - target);
    ray.tmin = 0.f;
    ray.tmax = INFINITY;
  }
  double per_ray[2] = {};
  for (int k = 0; k < 2; ++k) {
    TraceOptions opt;
    opt.accel = kGrids[k];
    Tracer tracer(s, opt);
    std::vector<Hit> hits(rays.size());
    std::vector<TraversalStats> stats(rays.size());
    tracer.closest_hit(rays.data(), rays.size(), hits.data(), stats.data());
    uint64_t prims = 0, nodes = 0, hit_count = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      prims += stats[i].prims;
      nodes += stats[i].nodes;
      hit_count += hits[i].valid();
    }
    per_ray[k] = double(prims) / double(rays.size());
    EXPECT_GT(hit_count, rays.size() / 2);
    std::printf("[ grid     ] teapot in a stadium, %-5s: %.1f prims/ray, %.1f cells/ray (%s)\n", to_string(kGrids[k]),
                per_ray[k], double(nodes) / double(rays.size()), tracer.build_stats().details.c_str());
    ::testing::Test::RecordProperty(std::string(to_string(kGrids[k])) + "_prims_per_ray", std::to_string(per_ray[k]));
  }
  EXPECT_LT(per_ray[1], per_ray[0] / 10.0);
}

TEST(GridBuild, StatisticsAndLayout) {
  CUTRACE_REQUIRE_SCENE("teapot.ply");
  const Scene s = load_scene(test::scene_path("teapot.ply"));
  for (AccelKind kind : kGrids) {
    const BuiltAccel b = build_accel(kind, s.packed_primitives());
    EXPECT_EQ(b.prims.size(), s.num_primitives());
    for (uint32_t i = 0; i < b.prims.size(); ++i) ASSERT_EQ(b.prims[i].id, i) << "grids keep the id order";
    EXPECT_GE(b.stats.prim_refs, s.num_primitives());
    EXPECT_GT(b.stats.leaves, 0u);
    EXPECT_LE(b.stats.leaves, b.stats.nodes);
    EXPECT_GT(b.stats.bytes, 4 * b.stats.prim_refs);
    EXPECT_LE(b.stats.bytes, b.blob.size_bytes());
    EXPECT_EQ(b.stats.depth, kind == AccelKind::Grid ? 1u : 2u);
    EXPECT_FALSE(b.stats.details.empty());
    std::printf("[ grid     ] teapot.ply %-5s: %.1f ms, %llu bytes (%.1f B/prim), %llu refs, %s\n", to_string(kind),
                b.stats.build_ms, (unsigned long long)b.stats.bytes, double(b.stats.bytes) / s.num_primitives(),
                (unsigned long long)b.stats.prim_refs, b.stats.details.c_str());
  }
  // the uniform grid's cells follow the density: ≈ λ·N, each reference in its cell's range
  BuildOptions opt;
  opt.grid_density = 2.f;
  const BuiltAccel g = build_accel(AccelKind::Grid, s.packed_primitives(), opt);
  const UniformGridView v = g.view_as<UniformGridView>(g.blob.data());
  EXPECT_NEAR(double(v.grid.num_cells()), 2.0 * s.num_primitives(), 0.25 * 2.0 * s.num_primitives());
  EXPECT_EQ(v.cell_begin[0], 0u);
  EXPECT_EQ(v.cell_begin[v.grid.num_cells()], g.stats.prim_refs);
  for (uint32_t c = 0; c < v.grid.num_cells(); ++c) ASSERT_LE(v.cell_begin[c], v.cell_begin[c + 1]);
  opt.grid_max_cells = 1000;
  EXPECT_LE(build_accel(AccelKind::Grid, s.packed_primitives(), opt).stats.nodes, 1000u);
}

TEST(GridBuild, ResolutionHeuristic) {
  using grid_build::resolution;
  // a cube: cbrt(λN) per axis
  auto r = resolution(Vec3f(2.f, 2.f, 2.f), 8000.0, 1u << 24, 1024);
  EXPECT_EQ(r[0], 20u);
  EXPECT_EQ(r[1], 20u);
  EXPECT_EQ(r[2], 20u);
  // proportional to the extent
  r = resolution(Vec3f(4.f, 2.f, 1.f), 8000.0, 1u << 24, 1024);
  EXPECT_EQ(r[0], 40u);
  EXPECT_EQ(r[1], 20u);
  EXPECT_EQ(r[2], 10u);
  // flat: one cell across, the cells spread over the plane
  r = resolution(Vec3f(1.f, 1.f, 1e-6f), 10000.0, 1u << 24, 1024);
  EXPECT_EQ(r[2], 1u);
  EXPECT_EQ(r[0], 100u);
  EXPECT_EQ(r[1], 100u);
  // a line
  r = resolution(Vec3f(1e-6f, 5.f, 1e-6f), 300.0, 1u << 24, 1024);
  EXPECT_EQ(r[0], 1u);
  EXPECT_EQ(r[1], 300u);
  EXPECT_EQ(r[2], 1u);
  // capped
  r = resolution(Vec3f(1.f, 1.f, 1.f), 1e9, 1000, 1024);
  EXPECT_LE(uint64_t(r[0]) * r[1] * r[2], 1000u);
  EXPECT_GE(uint64_t(r[0]) * r[1] * r[2], 500u);
  r = resolution(Vec3f(1.f, 1.f, 1.f), 1e9, 1u << 30, 1024);
  EXPECT_EQ(r[0], 1000u);
  r = resolution(Vec3f(1.f, 1.f, 1.f), 0.01, 1u << 24, 1024);  // fewer cells than one
  EXPECT_EQ(uint64_t(r[0]) * r[1] * r[2], 1u);
}

TEST(GridBuild, RejectsBadOptions) {
  const auto prims = make_icosphere(Vec3f(0.f), 1.f, 1).packed_primitives();
  for (AccelKind kind : kGrids) {
    BuildOptions opt;
    opt.grid_density = 0.f;
    EXPECT_THROW(build_accel(kind, prims, opt), Error);
    opt.grid_density = NAN;
    EXPECT_THROW(build_accel(kind, prims, opt), Error);
    opt.grid_density = 5.f;
    opt.grid_max_cells = 0;
    EXPECT_THROW(build_accel(kind, prims, opt), Error);
    opt.grid_max_cells = (1u << 30) + 1u;  // above the 1024^3 cap
    EXPECT_THROW(build_accel(kind, prims, opt), Error);
    opt.grid_max_cells = 1u << 30;  // the cap itself is fine
    EXPECT_NO_THROW(build_accel(kind, prims, opt));
  }
}

TEST(GridBuild, CoincidentTrianglesKeepReferencesWithinBudget) {
  // 20k copies of one triangle (plus a small sphere beside it): the density heuristic alone gives
  // ≈ N × cells references; the budget lowers the resolution instead
  Scene s;
  s.add_material("default", Material{});
  const uint32_t n = 20000;
  for (uint32_t i = 0; i < n; ++i) {
    s.positions.insert(s.positions.end(), {Vec3f(0.f, 0.f, 0.f), Vec3f(1.f, 0.f, 0.f), Vec3f(0.f, 1.f, 0.5f)});
    s.indices.insert(s.indices.end(), {3 * i, 3 * i + 1, 3 * i + 2});
    s.tri_material.push_back(0);
  }
  s.spheres.push_back({Vec3f(0.8f, 0.8f, 0.2f), 0.1f});
  s.sphere_material.push_back(0);
  const uint64_t budget = grid_build::reference_budget(s.num_primitives());
  EXPECT_EQ(budget, std::max<uint64_t>(64 * uint64_t(s.num_primitives()), uint64_t(1) << 20));
  std::vector<Ray> rays = test::oracle_rays(s, 1500, 0xC0C0);
  Pcg32 rng(5);
  for (int i = 0; i < 500; ++i) {  // straight down onto the triangle
    const float u = rng.next_float(), v = (1.f - u) * rng.next_float();
    rays.push_back(Ray{Vec3f(u, v, 2.f), 0.f, Vec3f(0.f, 0.f, -1.f), INFINITY});
  }
  const test::Answers ref = test::brute_force_reference(s, rays);
  for (AccelKind kind : kGrids) {
    const BuiltAccel b = build_accel(kind, s.packed_primitives());
    EXPECT_LE(b.stats.prim_refs, budget) << to_string(kind);
    EXPECT_GE(b.stats.prim_refs, s.num_primitives()) << to_string(kind);
    EXPECT_NE(b.stats.details.find("reduced"), std::string::npos) << to_string(kind) << ": " << b.stats.details;
    std::printf("[ grid     ] coincident %-5s: %.1f ms, %llu refs (budget %llu), %s\n", to_string(kind), b.stats.build_ms,
                (unsigned long long)b.stats.prim_refs, (unsigned long long)budget, b.stats.details.c_str());
    const Comparison c = compare(s, kind, rays, ref, "coincident triangles");
    EXPECT_EQ(c.bad, 0u) << to_string(kind);
    EXPECT_EQ(c.bad_occ, 0u) << to_string(kind);
    EXPECT_GT(c.hits, size_t(500)) << to_string(kind);
  }
  // an ordinary scene keeps the uniform grid's density resolution (the two-level grid may lower a
  // few sub-grids whose share of the budget is small) and stays within the budget
  CUTRACE_REQUIRE_SCENE("teapot.ply");
  const Scene teapot = load_scene(test::scene_path("teapot.ply"));
  EXPECT_EQ(build_accel(AccelKind::Grid, teapot.packed_primitives()).stats.details.find("reduced"), std::string::npos);
  EXPECT_LE(build_accel(AccelKind::HGrid, teapot.packed_primitives()).stats.prim_refs,
            grid_build::reference_budget(teapot.num_primitives()));
}

TEST(GridBuild, TriangleCellOverlap) {
  using grid_build::TriangleCellTest;
  const PackedPrim tri = pack_triangle(Vec3f(0.f, 0.f, 0.f), Vec3f(4.f, 0.f, 0.f), Vec3f(0.f, 4.f, 0.f), 0);
  const TriangleCellTest test(tri, {0.5, 0.5, 0.5});
  EXPECT_TRUE(test.overlaps({1.0, 1.0, 0.0}));    // inside
  EXPECT_TRUE(test.overlaps({1.0, 1.0, 0.49}));   // the plane cuts the box
  EXPECT_FALSE(test.overlaps({1.0, 1.0, 0.51}));  // above the plane: the normal separates
  EXPECT_TRUE(test.overlaps({2.4, 2.4, 0.0}));    // straddles the hypotenuse
  EXPECT_FALSE(test.overlaps({2.6, 2.6, 0.0}));   // beyond it: only an edge × axis separates
  EXPECT_FALSE(test.overlaps({-0.6, 1.0, 0.0}));  // beside it: a face normal separates
  // a triangle whose box covers the cell although the triangle does not (the case the test exists for)
  const PackedPrim diag = pack_triangle(Vec3f(0.f, 0.f, 0.f), Vec3f(4.f, 4.f, 0.f), Vec3f(4.f, 4.f, 4.f), 1);
  const TriangleCellTest d(diag, {0.5, 0.5, 0.5});
  EXPECT_TRUE(d.overlaps({2.0, 2.0, 1.0}));
  EXPECT_FALSE(d.overlaps({3.5, 0.5, 0.5}));
  EXPECT_TRUE(TriangleCellTest().overlaps({1e9, 1e9, 1e9}));  // no axes: no rejection
}
