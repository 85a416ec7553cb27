// Moving geometry (Tracer::update_vertices) on the CPU: after an update every structure answers as
// brute force does on the moved mesh (random and adversarial rays), a refit tree answers as a fresh
// build does, the rebuild ratio decides between refit and rebuild, and bad input is refused with
// nothing changed. The refit passes themselves (builders/refit.h) are the code the GPU runs.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "cutrace/accel/structures.h"
#include "cutrace/core/error.h"
#include "cutrace/core/rng.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"
#include "support/oracle_rays.h"
#include "support/reference.h"

using namespace cutrace;

namespace {

/// A torus around a sphere mesh, plus an analytic sphere (spheres stay where they are).
Scene base_scene() {
  Scene s = make_torus(Vec3f(0.f), 2.f, 0.6f, 32, 16);
  const Scene ball = make_uv_sphere(Vec3f(0.f, 0.f, 0.f), 1.f, 12, 24);
  const uint32_t base = uint32_t(s.positions.size());
  s.positions.insert(s.positions.end(), ball.positions.begin(), ball.positions.end());
  for (uint32_t i : ball.indices) s.indices.push_back(base + i);
  s.tri_material.resize(s.num_triangles(), 0);
  s.spheres.push_back({Vec3f(3.5f, 0.f, 0.f), 0.4f});
  s.sphere_material.resize(s.spheres.size(), 0);
  return s;
}

/// A smooth deformation (twist about z, a bulge, a shift) plus per-vertex noise of `noise`.
std::vector<Vec3f> deformed(const std::vector<Vec3f>& p, float amount, float noise, uint64_t seed) {
  std::vector<Vec3f> out(p.size());
  Pcg32 rng(seed);
  for (size_t i = 0; i < p.size(); ++i) {
    const Vec3f v = p[i];
    const float a = amount * v.z, c = std::cos(a), s = std::sin(a);
    Vec3f w(c * v.x - s * v.y, s * v.x + c * v.y, v.z * (1.f + 0.3f * amount));
    w = w + Vec3f(0.5f * amount, 0.f, 0.2f * amount * v.x);
    w = w + Vec3f(rng.next_float() - 0.5f, rng.next_float() - 0.5f, rng.next_float() - 0.5f) * noise;
    out[i] = w;
  }
  return out;
}

Scene with_positions(Scene s, const std::vector<Vec3f>& p) {
  s.positions = p;
  return s;
}

TraceOptions options_for(AccelKind kind, BvhBuilder builder = BvhBuilder::Sah) {
  TraceOptions o;
  o.accel = kind;
  o.build.bvh_builder = builder;
  return o;
}

std::vector<TraceOptions> every_structure() {
  std::vector<TraceOptions> all;
  for (const StructureInfo& row : kStructureTable) {
    all.push_back(options_for(row.kind));
    if (row.binary_bvh) all.push_back(options_for(row.kind, BvhBuilder::Lbvh));
  }
  TraceOptions scalar = options_for(AccelKind::Bvh);
  scalar.cpu_traversal = CpuTraversal::Scalar;
  all.push_back(scalar);
  return all;
}

std::string name_of(const TraceOptions& o) {
  return std::string(to_string(o.accel)) + "/" + to_string(o.build.bvh_builder) +
         (o.cpu_traversal == CpuTraversal::Scalar ? "/scalar" : "");
}

}  // namespace

TEST(Refit, EveryStructureMatchesBruteForceOnTheMovedMesh) {
  const Scene s = base_scene();
  for (TraceOptions opt : every_structure()) {
    SCOPED_TRACE(name_of(opt));
    opt.rebuild_ratio = std::numeric_limits<double>::infinity();  // refit whatever the cost
    Tracer tracer(s, opt);
    for (int step = 1; step <= 2; ++step) {  // two updates in a row: the second refits the first's result
      const std::vector<Vec3f> moved = deformed(s.positions, 0.35f * float(step), 0.05f, 7 + step);
      const UpdateStats& u = tracer.update_vertices(moved.data(), moved.size());
      const bool refits = opt.accel == AccelKind::Bvh || opt.accel == AccelKind::BvhStackless || opt.accel == AccelKind::Cwbvh;
      EXPECT_EQ(u.refit, refits);
      EXPECT_EQ(u.rebuilt, !refits);
      const Scene m = with_positions(s, moved);
      const std::vector<Ray> rays = test::oracle_rays(m, 3000, 100 + step);
      EXPECT_TRUE(test::matches(test::answers(tracer, rays), test::brute_force_reference(m, rays), rays)) << "step " << step;
    }
  }
}

TEST(Refit, RefitTreeAnswersAsAFreshBuild) {
  const Scene s = base_scene();
  const std::vector<Vec3f> moved = deformed(s.positions, 0.6f, 0.1f, 3);
  const Scene m = with_positions(s, moved);
  const std::vector<Ray> rays = test::oracle_rays(m, 4000, 5);
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::BvhStackless, AccelKind::Cwbvh}) {
    SCOPED_TRACE(to_string(kind));
    TraceOptions opt = options_for(kind);
    opt.rebuild_ratio = std::numeric_limits<double>::infinity();
    Tracer refit(s, opt);
    ASSERT_TRUE(refit.update_vertices(moved.data(), moved.size()).refit);
    ASSERT_FALSE(refit.last_update().rebuilt);
    Tracer fresh(m, opt);
    const test::Answers a = test::answers(refit, rays), b = test::answers(fresh, rays);
    EXPECT_TRUE(test::matches(a, b, rays));
    // the refit tree's cost is its own, computed as the build computes it
    EXPECT_GT(refit.last_update().sah_cost_refit, 0.0);
    EXPECT_DOUBLE_EQ(refit.last_update().sah_cost_build, Tracer(s, opt).build_stats().sah_cost);
  }
}

TEST(Refit, RebuildRatioDecides) {
  const Scene s = base_scene();
  // the vertices as built: the refit tree is the built one, at the built cost
  const std::vector<Vec3f>& same = s.positions;
  // a mild deformation: a refit stays
  const std::vector<Vec3f> mild = deformed(s.positions, 0.2f, 0.02f, 5);
  // scattering the vertices stretches every triangle across the scene: the cost explodes
  std::vector<Vec3f> scattered = s.positions;
  Pcg32 rng(9);
  for (Vec3f& p : scattered) p = Vec3f(rng.next_float(), rng.next_float(), rng.next_float()) * 6.f - Vec3f(3.f);
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::Cwbvh}) {
    SCOPED_TRACE(to_string(kind));
    TraceOptions opt = options_for(kind);  // default ratio 1.5
    Tracer tracer(s, opt);
    const double built = tracer.build_stats().sah_cost;
    const UpdateStats a = tracer.update_vertices(same.data(), same.size());
    EXPECT_TRUE(a.refit);
    EXPECT_FALSE(a.rebuilt);
    EXPECT_NEAR(a.sah_cost_refit, built, 1e-9 * built);
    const UpdateStats a2 = tracer.update_vertices(mild.data(), mild.size());
    EXPECT_TRUE(a2.refit);
    EXPECT_FALSE(a2.rebuilt);
    EXPECT_LE(a2.sah_cost_refit, 1.5 * built);
    const UpdateStats b = tracer.update_vertices(scattered.data(), scattered.size());
    EXPECT_TRUE(b.refit);
    EXPECT_GT(b.sah_cost_refit, 1.5 * b.sah_cost_build);
    EXPECT_TRUE(b.rebuilt);
    const Scene m = with_positions(s, scattered);
    const std::vector<Ray> rays = test::oracle_rays(m, 2000, 4);
    EXPECT_TRUE(test::matches(test::answers(tracer, rays), test::brute_force_reference(m, rays), rays));
    // after the rebuild, the cost to beat is the new build's
    const UpdateStats c = tracer.update_vertices(scattered.data(), scattered.size());
    EXPECT_FALSE(c.rebuilt);
    EXPECT_NEAR(c.sah_cost_build, tracer.build_stats().sah_cost, 1e-12);
    // a ratio of infinity never rebuilds
    opt.rebuild_ratio = std::numeric_limits<double>::infinity();
    Tracer never(s, opt);
    EXPECT_FALSE(never.update_vertices(scattered.data(), scattered.size()).rebuilt);
  }
  TraceOptions bad = options_for(AccelKind::Bvh);
  bad.rebuild_ratio = 0.5;
  EXPECT_THROW(Tracer(s, bad), Error);
  bad.rebuild_ratio = NAN;
  EXPECT_THROW(Tracer(s, bad), Error);
}

TEST(Refit, BadInputIsRefusedAndChangesNothing) {
  const Scene s = base_scene();
  const std::vector<Ray> rays = test::oracle_rays(s, 1500, 8);
  const test::Answers ref = test::brute_force_reference(s, rays);
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::Grid, AccelKind::Cwbvh}) {
    SCOPED_TRACE(to_string(kind));
    Tracer tracer(s, options_for(kind));
    std::vector<Vec3f> p = deformed(s.positions, 1.f, 0.f, 1);
    try {
      tracer.update_vertices(p.data(), p.size() - 1);
      ADD_FAILURE() << "a short array was taken";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("positions given, but the scene has"), std::string::npos) << e.what();
    }
    p[17].y = NAN;
    try {
      tracer.update_vertices(p.data(), p.size());
      ADD_FAILURE() << "a NaN vertex was taken";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("position 17 is not finite"), std::string::npos) << e.what();
    }
    p[17].y = INFINITY;
    EXPECT_THROW(tracer.update_vertices(p.data(), p.size()), Error);
    EXPECT_TRUE(test::matches(test::answers(tracer, rays), ref, rays));  // still the scene as built
  }
  BuiltAccel built = build_accel(AccelKind::Bvh, s.packed_primitives());
  Tracer from_structure(std::move(built), options_for(AccelKind::Bvh));
  EXPECT_THROW(from_structure.update_vertices(s.positions.data(), s.positions.size()), Error);
}

TEST(Refit, PrimitivesNeverHitAtBuildCanBeMovedIntoView) {
  // the ball's vertices are NaN at build: never hit. The binary BVH keeps its triangles in leaves
  // with empty boxes and refits them into place; the CWBVH leaves all-NaN children out of its
  // nodes, so its update must rebuild
  Scene s = base_scene();
  const std::vector<Vec3f> good = s.positions;
  const size_t ball_first = make_torus(Vec3f(0.f), 2.f, 0.6f, 32, 16).positions.size();
  for (size_t v = ball_first; v < s.positions.size(); ++v) s.positions[v] = Vec3f(NAN, 0.f, 0.f);
  const Scene m = with_positions(s, good);
  const std::vector<Ray> rays = test::oracle_rays(m, 2000, 12);
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::Cwbvh}) {
    SCOPED_TRACE(to_string(kind));
    Tracer tracer(s, options_for(kind));
    const UpdateStats& u = tracer.update_vertices(good.data(), good.size());
    EXPECT_EQ(u.refit, kind == AccelKind::Bvh);
    EXPECT_EQ(u.rebuilt, kind == AccelKind::Cwbvh || u.sah_cost_refit > 1.5 * u.sah_cost_build);
    EXPECT_TRUE(test::matches(test::answers(tracer, rays), test::brute_force_reference(m, rays), rays));
  }
}

TEST(Refit, MultiHitQueriesSeeTheMovedMesh) {
  const Scene s = base_scene();
  const std::vector<Vec3f> moved = deformed(s.positions, 0.8f, 0.02f, 2);
  const Scene m = with_positions(s, moved);
  const std::vector<Ray> rays = test::oracle_rays(m, 1000, 3);
  TraceOptions opt = options_for(AccelKind::Bvh);
  opt.rebuild_ratio = std::numeric_limits<double>::infinity();
  Tracer tracer(s, opt), fresh(m, opt);
  std::vector<uint32_t> c(rays.size());
  tracer.count_hits(rays.data(), rays.size(), c.data(), HitFilter{true});  // a walk before the update
  tracer.update_vertices(moved.data(), moved.size());
  std::vector<uint32_t> got(rays.size()), want(rays.size());
  tracer.count_hits(rays.data(), rays.size(), got.data(), HitFilter{true});
  fresh.count_hits(rays.data(), rays.size(), want.data(), HitFilter{true});
  EXPECT_EQ(got, want);
}
