// The cross-structure oracle: every acceleration structure returns, on the CPU, the closest hit
// and the any-hit answer brute force returns, on real and synthetic scenes, for random and
// adversarial rays. CI sizes; the GPU suite repeats it at full size on the device.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "cutrace/accel/structures.h"
#include "cutrace/core/error.h"
#include "cutrace/render/renderer.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/accel/dispatch.h"
#include "cutrace/trace/tracer.h"
#include "oracle_rays.h"
#include "test_util.h"

using namespace cutrace;

namespace {

/// A structure, the builder of its binary BVH (ignored by the structures without one) and the
/// kernel organisation (the CPU runs the wavefront's two stages in turn).
struct Structure {
  AccelKind kind;
  BvhBuilder builder = BvhBuilder::Sah;
  TraceKernel kernel = TraceKernel::Megakernel;
};
/// From the structure table (accel/structures.h): every structure as a megakernel with the SAH
/// build, the other kernel organisations it runs with, and the binary BVH layouts with the linear builders.
std::vector<Structure> oracle_structures() {
  std::vector<Structure> out;
  for (const StructureInfo& row : kStructureTable) {
    if (row.kind == AccelKind::Brute) continue;  // the reference
    out.push_back({row.kind});
    if (row.persistent) out.push_back({row.kind, BvhBuilder::Sah, TraceKernel::Persistent});
    if (row.wavefront) out.push_back({row.kind, BvhBuilder::Sah, TraceKernel::Wavefront});
    if (row.binary_bvh)
      for (BvhBuilder b : {BvhBuilder::Lbvh, BvhBuilder::Ploc}) out.push_back({row.kind, b});
  }
  return out;
}
const std::vector<Structure> kStructures = oracle_structures();

std::string name_of(const Structure& s) {
  std::string n = to_string(s.kind);
  if (s.builder != BvhBuilder::Sah) n += std::string("/") + to_string(s.builder);
  if (s.kernel != TraceKernel::Megakernel) n += std::string(" ") + to_string(s.kernel);
  return n;
}
TraceOptions options_of(const Structure& s) {
  TraceOptions opt;
  opt.accel = s.kind;
  opt.build.bvh_builder = s.builder;
  opt.kernel = s.kernel;
  return opt;
}

Scene synthetic(const std::string& name) {
  if (name == "sphere-far") return make_icosphere(Vec3f(148376.f, 1234.f, -223423.f), 1.f, 4);
  if (name == "teapot-in-stadium") {
    Scene s = make_icosphere(Vec3f(0.f), 1.f, 4);
    Scene wall = make_quad_grid(1, 2e4f);  // a huge sparse floor far away
    for (auto& p : wall.positions) p = Vec3f(p.x - 1e4f, -500.f, p.y - 1e4f);
    s.append(wall);
    return s;
  }
  if (name == "coplanar-sheets") {
    Scene s = make_quad_grid(40, 10.f);
    s.append(make_quad_grid(7, 10.f));  // a second sheet in the same plane, other vertices
    return s;
  }
  if (name == "one-point") {
    Scene s;
    s.add_material("default", Material{});
    for (int i = 0; i < 50; ++i) {
      for (int k = 0; k < 3; ++k) s.positions.push_back(Vec3f(1.f, 2.f, 3.f));
      s.indices.insert(s.indices.end(), {uint32_t(3 * i), uint32_t(3 * i + 1), uint32_t(3 * i + 2)});
      s.tri_material.push_back(0);
    }
    return s;
  }
  if (name == "one-triangle") {
    Scene s;
    s.add_material("default", Material{});
    s.positions = {Vec3f(0, 0, 0), Vec3f(1, 0, 0), Vec3f(0, 1, 0)};
    s.indices = {0, 1, 2};
    s.tri_material = {0};
    return s;
  }
  if (name == "spheres-and-torus") {
    Scene s = make_torus(Vec3f(0.f), 1.f, 0.3f, 32, 16);
    for (int i = 0; i < 20; ++i) {
      s.spheres.push_back({Vec3f(float(i % 5) - 2.f, float(i / 5) - 2.f, 0.5f), 0.3f});
      s.sphere_material.push_back(0);
    }
    return s;
  }
  if (name.rfind("data:", 0) == 0) return load_scene(test::data_path(name.substr(5)));  // tests/data
  return load_scene(test::scene_path(name));
}

struct OracleCase {
  std::string scene;
  size_t rays;
};

class AccelOracle : public ::testing::TestWithParam<OracleCase> {
 protected:
  void SetUp() override {
    CUTRACE_REQUIRE_SCENE_IF_SHARED(GetParam().scene);
  }
};

}  // namespace

TEST_P(AccelOracle, EveryStructureMatchesBruteForce) {
  const OracleCase c = GetParam();
  const Scene s = synthetic(c.scene);
  const auto rays = test::oracle_rays(s, c.rays, 0xC0FFEE);
  const test::Answers ref = test::brute_force_reference(s, rays);
  size_t ref_hits = 0;
  for (const Hit& h : ref.hits) ref_hits += h.valid();
  if (c.scene != "one-point") {  // degenerate triangles never hit
    EXPECT_GT(ref_hits, 0u);
  }
  for (const Structure& st : kStructures) {
    Tracer tracer(s, options_of(st));
    EXPECT_TRUE(test::matches(test::answers(tracer, rays), ref, rays)) << name_of(st) << " on " << c.scene;
  }
}

TEST(TraceKernels, WavefrontIsBvhOnlyAndNotForBruteForce) {
  const Scene s = make_icosphere(Vec3f(0.f), 1.f, 2);
  TraceOptions opt;
  opt.kernel = TraceKernel::Wavefront;
  opt.accel = AccelKind::Grid;
  EXPECT_THROW(Tracer(s, opt), Error);
  opt.accel = AccelKind::Brute;
  EXPECT_THROW(Tracer(s, opt), Error);
  EXPECT_EQ(parse_trace_kernel("wavefront"), TraceKernel::Wavefront);
  EXPECT_STREQ(to_string(TraceKernel::Persistent), "persistent");
  EXPECT_THROW(parse_trace_kernel("fast"), Error);
}

INSTANTIATE_TEST_SUITE_P(
    Scenes, AccelOracle,
    ::testing::Values(OracleCase{"teapot.ply", 20000}, OracleCase{"bunny.ply", 10000}, OracleCase{"dragon/dragon_res4_ascii.ply", 10000},
                      OracleCase{"cornell_box/CornellBox-Sphere.obj", 10000}, OracleCase{"cornell_box/CornellBox-Water.obj", 10000},
                      OracleCase{"cornell_box/CornellBox-Original.obj", 3000}, OracleCase{"cornell_box/CornellBox-Mirror.obj", 3000},
                      OracleCase{"cornell_box/CornellBox-Glossy.obj", 3000}, OracleCase{"cornell_box/CornellBox-Glossy-Floor.obj", 3000},
                      OracleCase{"cornell_box/CornellBox-Empty-CO.obj", 3000}, OracleCase{"cornell_box/CornellBox-Empty-RG.obj", 3000},
                      OracleCase{"cornell_box/CornellBox-Empty-Squashed.obj", 3000},
                      OracleCase{"cornell_box/CornellBox-Empty-White.obj", 3000}, OracleCase{"cornell_box/water.obj", 3000},
                      OracleCase{"teapot/teapot.obj", 3000}, OracleCase{"bunny/bun_zipper.ply", 3000},
                      OracleCase{"conference.ply", 3000}, OracleCase{"sponza.ply", 3000}, OracleCase{"sphere-far", 10000},
                      OracleCase{"teapot-in-stadium", 10000}, OracleCase{"coplanar-sheets", 10000}, OracleCase{"one-point", 2000},
                      OracleCase{"one-triangle", 2000}, OracleCase{"spheres-and-torus", 10000},
                      OracleCase{"data:meshes/knot.ply", 10000}, OracleCase{"data:meshes/stairs.obj", 10000}),
    [](const ::testing::TestParamInfo<OracleCase>& info) {
      std::string n = info.param.scene;
      for (char& ch : n)
        if (!isalnum(static_cast<unsigned char>(ch))) ch = '_';
      return n;
    });

TEST(AccelOracle, EmptySceneMissesEverywhere) {
  const Scene s;
  const std::vector<Ray> rays = {{Vec3f(0.f), 0.f, Vec3f(0.f, 0.f, 1.f), INFINITY}};
  for (const Structure& st : kStructures) {
    Tracer tracer(s, options_of(st));
    Hit h;
    uint8_t o = 7;
    tracer.closest_hit(rays.data(), 1, &h);
    tracer.any_hit(rays.data(), 1, &o);
    EXPECT_EQ(h.prim, kInvalidId) << name_of(st);
    EXPECT_EQ(o, 0) << name_of(st);
  }
}

TEST(AccelOracle, TriangleTestOtherThanWatertightIsRejectedForStructures) {
  const Scene s = make_icosphere(Vec3f(0.f), 1.f, 1);
  TraceOptions opt;
  opt.accel = AccelKind::Bvh;
  opt.triangle = TriangleAlgo::MollerTrumbore;
  EXPECT_THROW(Tracer(s, opt), Error);
}

TEST(AccelOracle, ParsesEveryName) {
  for (const StructureInfo& row : kStructureTable) {
    EXPECT_EQ(parse_accel(row.name), row.kind);
    EXPECT_STREQ(to_string(row.kind), row.name);
  }
  EXPECT_THROW(parse_accel("octree"), Error);
  for (BvhBuilder b : {BvhBuilder::Sah, BvhBuilder::Lbvh, BvhBuilder::Ploc}) EXPECT_EQ(parse_bvh_builder(to_string(b)), b);
  EXPECT_THROW(parse_bvh_builder("median"), Error);
}

// The lecture's stackless walk and the stack walk visit the same leaves: with a leaf that never
// reports a hit (so tmax never shrinks), both see exactly the leaves whose boxes the ray crosses.
namespace {
struct RecordingLeaf {
  std::set<uint32_t>* leaves;
  bool range(uint32_t begin, uint32_t, Hit&) {
    leaves->insert(begin);
    return false;
  }
  void count_node() {}
};
}  // namespace

// The stack traversal tests boxes in the padded FMA form (box.h), so it may also reach a leaf whose
// box the ray only grazes within the pad; the stackless walk tests the exact boxes.
TEST(BvhTraversal, StackVisitsTheStacklessLeavesAndAtMostAFewMore) {
  CUTRACE_REQUIRE_SCENE("bunny.ply");
  const Scene s = load_scene(test::scene_path("bunny.ply"));
  const BuiltAccel built = build_accel(AccelKind::Bvh, s.packed_primitives());
  const BvhView view = built.view_as<BvhView>(built.blob.data());
  const auto rays = test::oracle_rays(s, 3000, 77);
  size_t visited = 0, extra = 0;
  for (const Ray& ray : rays) {
    std::set<uint32_t> a, b;
    RecordingLeaf la{&a}, lb{&b};
    Hit ha = miss_hit(), hb = miss_hit();
    ha.t = hb.t = ray.tmax;
    Bvh::traverse<false>(view, ray, la, ha);
    BvhStackless::traverse<false>(view, ray, lb, hb);
    for (uint32_t leaf : b) ASSERT_TRUE(a.count(leaf)) << "the stack traversal skipped leaf " << leaf;
    visited += b.size();
    extra += a.size() - b.size();
  }
  EXPECT_GT(visited, rays.size());  // rays do reach leaves
  EXPECT_LE(extra * 100, visited) << "the padded box test reached " << extra << " more leaves than " << visited;
}

TEST(BvhBuild, StatisticsAndDepthLimit) {
  CUTRACE_REQUIRE_SCENE("teapot.ply");
  const Scene s = load_scene(test::scene_path("teapot.ply"));
  const BuiltAccel built = build_accel(AccelKind::Bvh, s.packed_primitives());
  EXPECT_EQ(built.stats.prim_refs, s.num_primitives());
  EXPECT_EQ(built.stats.nodes, 2 * built.stats.leaves - 1);
  EXPECT_GT(built.stats.sah_cost, 1.0);
  EXPECT_LE(built.stats.depth, kBvhMaxDepth);
  // 2000 coincident triangles: no centroid split exists; median splits keep the depth bounded
  Scene same;
  same.add_material("default", Material{});
  for (uint32_t i = 0; i < 2000; ++i) {
    same.positions.insert(same.positions.end(), {Vec3f(0, 0, 0), Vec3f(1, 0, 0), Vec3f(0, 1, 0)});
    same.indices.insert(same.indices.end(), {3 * i, 3 * i + 1, 3 * i + 2});
    same.tri_material.push_back(0);
  }
  const BuiltAccel b2 = build_accel(AccelKind::Bvh, same.packed_primitives());
  EXPECT_LE(b2.stats.depth, kBvhMaxDepth);
  EXPECT_EQ(b2.stats.prim_refs, 2000u);
  BuildOptions bad;
  bad.bvh_leaf_size = 16;
  EXPECT_THROW(build_accel(AccelKind::Bvh, same.packed_primitives(), bad), Error);
}

TEST(TraversalStats, CountNodesAndPrimitives) {
  CUTRACE_REQUIRE_SCENE("teapot.ply");
  const Scene s = load_scene(test::scene_path("teapot.ply"));
  const auto rays = test::oracle_rays(s, 2000, 5);
  TraceOptions opt;
  opt.accel = AccelKind::Bvh;
  Tracer bvh(s, opt);
  std::vector<Hit> hits(rays.size()), hits2(rays.size());
  std::vector<TraversalStats> st(rays.size());
  bvh.closest_hit(rays.data(), rays.size(), hits.data(), st.data());
  bvh.closest_hit(rays.data(), rays.size(), hits2.data());
  double nodes = 0, prims = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    ASSERT_EQ(hits[i].prim, hits2[i].prim);  // counting does not change results
    nodes += st[i].nodes;
    prims += st[i].prims;
  }
  EXPECT_GT(nodes / rays.size(), 1.0);
  EXPECT_LT(prims / rays.size(), 0.05 * s.num_triangles());  // far fewer tests than brute force
  Tracer brute(s, TraceOptions{});
  brute.closest_hit(rays.data(), rays.size(), hits2.data(), st.data());
  EXPECT_EQ(st[0].prims, s.num_primitives());
}

TEST(AccelOracle, ConferenceRenderIsIdenticalWithEveryStructure) {
  CUTRACE_REQUIRE_SCENE("conference.ply");
  const Scene s = load_scene(test::scene_path("conference.ply"));
  RenderOptions opt;
  opt.width = 48;
  opt.height = 27;
  Camera cam;  // the standard conference view (views.json)
  cam.eye = Vec3f(1500, 500, 500);
  cam.target = Vec3f(300, 100, -300);
  cam.vfov_deg = 60.f;
  opt.camera = cam;
  opt.lights = {{Vec3f(300, 600, -200), Vec3f(2e5f)}};
  const Image ref = render(s, opt);
  for (const Structure& st : kStructures) {
    if (st.kernel != TraceKernel::Megakernel) continue;  // the renderer traces per ray, one organisation
    opt.trace.accel = st.kind;
    opt.trace.build.bvh_builder = st.builder;
    const Image img = render(s, opt);
    for (size_t i = 0; i < img.pixels.size(); ++i) {
      ASSERT_EQ(img.pixels[i].x, ref.pixels[i].x) << name_of(st) << " pixel " << i;
      ASSERT_EQ(img.pixels[i].y, ref.pixels[i].y) << name_of(st) << " pixel " << i;
      ASSERT_EQ(img.pixels[i].z, ref.pixels[i].z) << name_of(st) << " pixel " << i;
    }
  }
}
