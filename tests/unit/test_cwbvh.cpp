// 8-wide compressed BVH (cwbvh.h, cwbvh_builder.cpp): the quantized child boxes enclose the exact
// ones, the node arrays are well formed (every node reached once, inner children contiguous, leaves
// covering every primitive once with 1..3 each), and closest / any hit equal brute force on the
// teapot, bunny, conference and synthetic scenes for random and adversarial rays, with every leaf
// size option. The shared oracle (test_accel_oracle.cpp) covers the remaining scenes.
#include <gtest/gtest.h>

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "builders/cwbvh_builder.h"
#include "cutrace/accel/bvh.h"
#include "cutrace/accel/cwbvh.h"
#include "cutrace/accel/leaf.h"
#include "cutrace/core/rng.h"
#include "cutrace/scene/camera.h"
#include "cutrace/render/ray_kinds.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"
#include "oracle_rays.h"
#include "test_util.h"

using namespace cutrace;

namespace {

Scene random_soup(uint32_t ntri, uint32_t nsph, uint64_t seed) {
  Pcg32 rng(seed);
  auto r = [&] { return rng.next_float() * 2.f - 1.f; };
  Scene s;
  s.add_material("default", Material{});
  for (uint32_t t = 0; t < ntri; ++t) {
    const Vec3f c(r() * 4.f, r() * 4.f, r() * 4.f);
    for (int k = 0; k < 3; ++k) {
      s.positions.push_back(c + Vec3f(r(), r(), r()) * 0.6f);
      s.indices.push_back(uint32_t(s.positions.size() - 1));
    }
  }
  s.tri_material.assign(s.num_triangles(), 0);
  for (uint32_t k = 0; k < nsph; ++k) {
    s.spheres.push_back({Vec3f(r() * 4.f, r() * 4.f, r() * 4.f), 0.2f + 0.3f * rng.next_float()});
    s.sphere_material.push_back(0);
  }
  return s;
}

Scene scene_named(const std::string& name) {
  if (name == "soup") return random_soup(3000, 40, 5);
  if (name == "sphere-far") return make_icosphere(Vec3f(148376.f, 1234.f, -223423.f), 1.f, 4);
  if (name == "tiny") return random_soup(2, 1, 9);
  return load_scene(test::scene_path(name));
}

bool contains(const Aabb& outer, const Aabb& inner) {
  for (int a = 0; a < 3; ++a)
    if (!(outer.lo[a] <= inner.lo[a] && inner.hi[a] <= outer.hi[a])) return false;
  return true;
}

/// Walks the tree from the root; checks layout invariants and quantization, returns the exact
/// box of node `w` (union of its primitives' boxes).
struct Checker {
  const BuiltAccel& built;
  const CwbvhView view;
  std::vector<int> node_seen, prim_seen;
  size_t loose_children = 0, children = 0;

  explicit Checker(const BuiltAccel& b)
      : built(b), view(b.view_as<CwbvhView>(b.blob.data())), node_seen(view.num_nodes), prim_seen(b.prims.size()) {}

  Aabb check(uint32_t w, uint32_t depth) {
    EXPECT_LT(w, view.num_nodes);
    EXPECT_LE(depth, kCwbvhMaxDepth);
    if (w >= view.num_nodes) return Aabb{};
    ++node_seen[w];
    const CwbvhNode& n = view.nodes[w];
    Aabb box;
    uint32_t inner = 0, prims = 0;
    for (uint32_t s = 0; s < kCwbvhWidth; ++s) {
      const uint32_t meta = n.meta[s];
      const bool is_inner = (n.imask >> s) & 1u;
      if (meta == 0) {
        EXPECT_FALSE(is_inner);
        continue;
      }
      Aabb exact;
      if (is_inner) {
        EXPECT_EQ(meta, uint32_t(kCwbvhMetaInner) | (24 + s));
        exact = check(n.child_base + inner++, depth + 1);
      } else {
        const uint32_t count = cwbvh_popc(meta >> 5);
        EXPECT_GE(count, 1u);
        EXPECT_LE(count, kCwbvhMaxLeafSize);
        EXPECT_EQ(meta >> 5, (1u << count) - 1u) << "unary count";
        EXPECT_EQ(meta & 31u, prims) << "leaf primitives contiguous in slot order";
        for (uint32_t i = 0; i < count; ++i) {
          const uint32_t k = n.tri_base + (meta & 31u) + i;
          EXPECT_LT(k, built.prims.size());
          if (k >= built.prims.size()) continue;
          ++prim_seen[k];
          exact.extend(prim_boxes({built.prims[k]})[0]);  // empty for a never-hit (non-finite) one
        }
        prims += count;
      }
      const Aabb q = cwbvh_child_box(n, cwbvh_scales(n), s);
      EXPECT_TRUE(contains(q, exact)) << "node " << w << " slot " << s;
      if (!exact.empty()) {  // the exact planes p + q·s too (the FMA form of traversal relies on them)
        const uint8_t qlo[3] = {n.q_lo_x[s], n.q_lo_y[s], n.q_lo_z[s]}, qhi[3] = {n.q_hi_x[s], n.q_hi_y[s], n.q_hi_z[s]};
        for (int a = 0; a < 3; ++a) {
          const long double st = cwbvh_scale(n.e[a]);
          EXPECT_LE((long double)n.p[a] + qlo[a] * st, (long double)exact.lo[a]) << "node " << w << " slot " << s << " axis " << a;
          EXPECT_GE((long double)n.p[a] + qhi[a] * st, (long double)exact.hi[a]) << "node " << w << " slot " << s << " axis " << a;
        }
      }
      ++children;
      const Vec3f ext = exact.extent();
      for (int a = 0; a < 3; ++a) {  // within one grid step of the exact box on each side
        const float step = cwbvh_scale(n.e[a]);
        if (exact.lo[a] - q.lo[a] > step || q.hi[a] - exact.hi[a] > step || !(ext[a] >= 0.f)) {
          ++loose_children;
          break;
        }
      }
      box.extend(exact);
    }
    EXPECT_EQ(cwbvh_popc(n.imask), inner);
    EXPECT_GE(inner + prims, 1u);
    return box;
  }
};

class CwbvhScene : public ::testing::TestWithParam<std::string> {};

}  // namespace

TEST(CwbvhLayout, NodeIsEightyBytesAndPlanesAreExact) {
  static_assert(sizeof(CwbvhNode) == 80, "");
  static_assert(alignof(CwbvhNode) == 16, "five 16-byte loads");
  EXPECT_EQ(cwbvh_scale(127), 1.f);
  EXPECT_EQ(cwbvh_scale(120), 1.f / 128.f);
  EXPECT_EQ(cwbvh_plane(1.f, 0.25f, 3), 1.75f);
  EXPECT_EQ(cwbvh_octant(Vec3f(-1.f, 2.f, -0.5f)), 5u);
}

TEST_P(CwbvhScene, QuantizationIsConservativeAndLayoutIsWellFormed) {
  CUTRACE_REQUIRE_SCENE_IF_SHARED(GetParam());
  const Scene s = scene_named(GetParam());
  const BuiltAccel built = build_accel(AccelKind::Cwbvh, s.packed_primitives());
  ASSERT_EQ(built.prims.size(), s.num_primitives());
  Checker c(built);
  ASSERT_GT(c.view.num_nodes, 0u);
  c.check(0, 1);
  for (size_t w = 0; w < c.node_seen.size(); ++w) ASSERT_EQ(c.node_seen[w], 1) << "node " << w;
  for (size_t k = 0; k < c.prim_seen.size(); ++k) ASSERT_EQ(c.prim_seen[k], 1) << "primitive slot " << k;
  EXPECT_EQ(c.loose_children, 0u) << "quantized boxes are at most one grid step larger";
  std::vector<int> ids(built.prims.size());
  for (const PackedPrim& p : built.prims) ++ids.at(p.id);
  for (int n : ids) EXPECT_EQ(n, 1);

  EXPECT_EQ(built.stats.nodes, c.view.num_nodes);
  EXPECT_EQ(built.stats.bytes, uint64_t(c.view.num_nodes) * 80u);
  EXPECT_EQ(built.stats.prim_refs, s.num_primitives());
  EXPECT_EQ(built.stats.leaves + built.stats.nodes - 1, c.children) << "every child but the root is counted";
  EXPECT_LE(built.stats.depth, kCwbvhMaxDepth);
  if (s.num_primitives() > 1000) {  // the collapse pays: far fewer and shallower nodes than binary
    const BuiltAccel bvh = build_accel(AccelKind::Bvh, s.packed_primitives());
    EXPECT_LT(built.stats.nodes * 3, bvh.stats.nodes);
    EXPECT_LT(built.stats.depth, bvh.stats.depth);
  }
}

TEST_P(CwbvhScene, MatchesBruteForceWithEveryLeafSize) {
  CUTRACE_REQUIRE_SCENE_IF_SHARED(GetParam());
  const Scene s = scene_named(GetParam());
  const auto rays = test::oracle_rays(s, 4000, 0xC3B);
  const test::Answers ref = test::brute_force_reference(s, rays);
  for (uint32_t leaf_size : {1u, 2u, 3u, 8u}) {
    TraceOptions opt;
    opt.accel = AccelKind::Cwbvh;
    opt.build.bvh_leaf_size = leaf_size;
    Tracer tracer(s, opt);
    EXPECT_TRUE(test::matches(test::answers(tracer, rays), ref, rays)) << GetParam() << ", leaf size " << leaf_size;
  }
}

INSTANTIATE_TEST_SUITE_P(Scenes, CwbvhScene,
                         ::testing::Values("teapot.ply", "bunny.ply", "conference.ply", "soup", "sphere-far", "tiny"),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           std::string n = info.param;
                           for (char& ch : n)
                             if (!isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return n;
                         });

namespace {

/// Appends triangle (a, b, c) with its own vertices.
void add_tri(Scene& s, Vec3f a, Vec3f b, Vec3f c) {
  const uint32_t base = uint32_t(s.positions.size());
  s.positions.insert(s.positions.end(), {a, b, c});
  s.indices.insert(s.indices.end(), {base, base + 1, base + 2});
  s.tri_material.push_back(0);
}

/// Triangles with NaN/Inf vertices, `n` of each kind, interleaved with the scene's.
void add_non_finite(Scene& s, uint32_t n, uint64_t seed) {
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  Pcg32 rng(seed);
  for (uint32_t i = 0; i < n; ++i) {
    const Vec3f c(rng.next_float() * 4.f - 2.f, rng.next_float() * 4.f - 2.f, rng.next_float() * 4.f - 2.f);
    add_tri(s, Vec3f(nan, c.y, c.z), c + Vec3f(0.3f, 0.f, 0.f), c + Vec3f(0.f, 0.3f, 0.f));
    add_tri(s, c, Vec3f(inf, c.y, c.z), c + Vec3f(0.f, 0.3f, 0.f));
    add_tri(s, Vec3f(-inf), Vec3f(inf), Vec3f(c.x, nan, c.z));
    add_tri(s, Vec3f(nan), Vec3f(nan), Vec3f(nan));
  }
}

/// Closest and any hit of the CWBVH over `s` equal brute force; no primitive is lost or doubled.
void expect_cwbvh_matches_brute(const Scene& s, const std::vector<Ray>& rays) {
  const BuiltAccel built = build_accel(AccelKind::Cwbvh, s.packed_primitives());
  ASSERT_EQ(built.prims.size(), s.num_primitives());
  std::vector<int> ids(built.prims.size());
  for (const PackedPrim& p : built.prims) ++ids.at(p.id);
  for (int n : ids) EXPECT_EQ(n, 1);
  if (built.view_as<CwbvhView>(built.blob.data()).num_nodes > 0) {
    Checker c(built);
    c.check(0, 1);
    for (size_t w = 0; w < c.node_seen.size(); ++w) ASSERT_EQ(c.node_seen[w], 1) << "node " << w;
    for (size_t k = 0; k < c.prim_seen.size(); ++k) {  // referenced once, or never if it cannot be hit
      if (!prim_boxes({built.prims[k]})[0].empty()) EXPECT_EQ(c.prim_seen[k], 1) << "primitive slot " << k;
      else EXPECT_LE(c.prim_seen[k], 1) << "primitive slot " << k;
    }
  }
  const test::Answers ref = test::brute_force_reference(s, rays);
  TraceOptions opt;
  opt.accel = AccelKind::Cwbvh;
  Tracer tracer(s, opt);
  EXPECT_TRUE(test::matches(test::answers(tracer, rays), ref, rays));
  size_t hit_count = 0;
  for (const Hit& h : ref.hits) hit_count += h.valid();
  if (s.num_primitives() > 0 && hit_count == 0) ADD_FAILURE() << "the rays should hit something";
}

}  // namespace

TEST(CwbvhNonFinite, NanAndInfTrianglesAmongNormalOnesMatchBruteForce) {
  const Scene clean = make_icosphere(Vec3f(0.f), 1.f, 3);
  const auto rays = test::oracle_rays(clean, 4000, 0x4A4);
  for (uint32_t n : {1u, 5u, 200u}) {  // a few (in mixed leaves), and enough to fill whole subtrees
    Scene s = clean;
    if (s.materials.empty()) s.add_material("default", Material{});
    add_non_finite(s, n, n);
    const float den = 1e-40f;  // denormal, but finite: a real, tiny triangle
    add_tri(s, Vec3f(-den, -den, 0.f), Vec3f(den, -den, 0.f), Vec3f(0.f, den, 0.f));
    SCOPED_TRACE(n);
    expect_cwbvh_matches_brute(s, rays);
  }
}

TEST(CwbvhNonFinite, OnlyNonFiniteTrianglesBuildAnEmptyTreeThatKeepsThem) {
  Scene s;
  s.add_material("default", Material{});
  add_non_finite(s, 10, 3);
  const BuiltAccel built = build_accel(AccelKind::Cwbvh, s.packed_primitives());
  EXPECT_EQ(built.prims.size(), s.num_primitives());
  std::vector<Ray> rays;
  Pcg32 rng(7);
  for (int i = 0; i < 500; ++i) {
    const Vec3f o(rng.next_float() * 8.f - 4.f, rng.next_float() * 8.f - 4.f, 5.f);
    rays.push_back(Ray{o, 0.f, Vec3f(rng.next_float() - 0.5f, rng.next_float() - 0.5f, -1.f), INFINITY});
  }
  TraceOptions opt;
  opt.accel = AccelKind::Cwbvh;
  Tracer tracer(s, opt);
  std::vector<Hit> hits(rays.size());
  std::vector<uint8_t> occ(rays.size());
  tracer.closest_hit(rays.data(), rays.size(), hits.data());
  tracer.any_hit(rays.data(), rays.size(), occ.data());
  for (size_t i = 0; i < rays.size(); ++i) {
    EXPECT_FALSE(hits[i].valid()) << i;
    EXPECT_EQ(occ[i], 0) << i;
  }
}

TEST(CwbvhTraversal, VisitsFewerNodesThanTheBinaryBvh) {
  CUTRACE_REQUIRE_SCENE("bunny.ply");
  CUTRACE_REQUIRE_SCENE("bunny.ply");
  const Scene s = load_scene(test::scene_path("bunny.ply"));
  const auto rays = test::oracle_rays(s, 3000, 11);
  auto nodes_visited = [&](AccelKind kind) {
    const BuiltAccel built = build_accel(kind, s.packed_primitives());
    uint64_t total = 0;
    for (const Ray& r : rays) {
      TraversalStats st;
      if (kind == AccelKind::Cwbvh)
        trace_ray<Cwbvh, TriangleAlgo::Watertight, false, true>(built.view_as<CwbvhView>(built.blob.data()),
                                                                built.prims.data(), built.rebase, r, &st);
      else
        trace_ray<Bvh, TriangleAlgo::Watertight, false, true>(built.view_as<BvhView>(built.blob.data()),
                                                              built.prims.data(), built.rebase, r, &st);
      total += st.nodes;
    }
    return total;
  };
  const uint64_t wide = nodes_visited(AccelKind::Cwbvh), binary = nodes_visited(AccelKind::Bvh);
  EXPECT_GT(wide, 0u);
  EXPECT_LT(wide * 2, binary);
}

// Regression: secondary rays spawned from surfaces (bench's shadow / ao / diffuse kinds, origin
// offset_ray_origin(p, n) off a primary hit, finite tmax for shadow and ao). The CWBVH gave wrong
// any-hit answers for them (conference: ~2% of shadow and ao rays) while random rays passed. Every
// structure is checked, so surface-spawned rays are in the oracle for all of them.
//
// Secondary rays start as the renderer's do (spawn_origin: the rounding-error offset plus the
// scene-relative surface epsilon). Without the epsilon, rays leaving the Conference floor start
// within rounding distance of the nearly coplanar carpet triangles, brute force reports t = -0 /
// 6e-5 self-hits there, and whether a structure sees them depends on its box thickness (the
// compressed BVH's flat 1..3-primitive leaves culled them: 16/27/30 of 1500 rays) — an artifact of
// the rays, not a traversal error.
namespace {

struct SurfaceView {
  const char* mesh;
  Camera cam;
  Vec3f light;
  float ao_radius;
  uint32_t rays;  // primary rays sampled (brute force on conference is slow)
};

}  // namespace

TEST(CwbvhOracle, SurfaceSpawnedSecondaryRaysMatchBruteForceForEveryStructure) {
  const SurfaceView views[] = {  // ../shared/scenes/views.json
      {"teapot.ply", Camera{Vec3f(5.f, 80.f, 250.f), Vec3f(5.f, 35.f, 0.f), Vec3f(0.f, 1.f, 0.f), 45.f},
       Vec3f(100.f, 200.f, 200.f), 10.f, 8000},
      {"conference.ply", Camera{Vec3f(1500.f, 500.f, 500.f), Vec3f(300.f, 100.f, -300.f), Vec3f(0.f, 1.f, 0.f), 60.f},
       Vec3f(300.f, 600.f, -200.f), 150.f, 1000},
  };
  const AccelKind kinds[] = {AccelKind::Grid, AccelKind::HGrid, AccelKind::Bvh,
                             AccelKind::BvhStackless, AccelKind::KdTree, AccelKind::Cwbvh};
  for (const SurfaceView& view : views) {
    CUTRACE_REQUIRE_SCENE(view.mesh);
    const Scene s = load_scene(test::scene_path(view.mesh));
    const uint32_t w = 192, h = 108;
    const CameraFrame frame = make_camera_frame(view.cam, w, h);
    std::vector<Ray> primary;
    Pcg32 rng(0x5AD0);
    for (uint32_t k = 0; k < view.rays; ++k) {
      const uint32_t i = rng.next_u32() % w, j = rng.next_u32() % h;
      primary.push_back(primary_ray(frame, i, j));
    }
    Tracer brute(s, TraceOptions{});
    std::vector<Hit> primary_hits(primary.size());
    brute.closest_hit(primary.data(), primary.size(), primary_hits.data());
    const auto tris = s.packed_triangles();
    const float surface_epsilon = kSurfaceEpsilonRelative * length(s.bounds().extent());
    std::vector<std::unique_ptr<Tracer>> tracers;
    for (AccelKind accel : kinds) {
      TraceOptions opt;
      opt.accel = accel;
      tracers.push_back(std::make_unique<Tracer>(s, opt));
    }
    for (RayKind kind : {RayKind::Shadow, RayKind::Ao, RayKind::Diffuse}) {
      std::vector<Ray> rays;
      for (size_t i = 0; i < primary.size(); ++i) {
        const Ray r = secondary_ray(kind, tris.data(), s.num_triangles(), s.spheres.data(), primary[i], primary_hits[i],
                                    view.light, view.ao_radius, uint32_t(i), 0x5eedu, surface_epsilon);
        if (ray_is_valid(r)) rays.push_back(r);
      }
      ASSERT_GT(rays.size(), 500u) << view.mesh << ": too few primary hits";
      const bool any = ray_kind_is_any_hit(kind);
      std::vector<Hit> ref(rays.size());
      std::vector<uint8_t> ref_occ(rays.size());
      if (any) brute.any_hit(rays.data(), rays.size(), ref_occ.data());
      else brute.closest_hit(rays.data(), rays.size(), ref.data());
      size_t occluded = 0;
      for (uint8_t o : ref_occ) occluded += o;
      for (size_t a = 0; a < tracers.size(); ++a) {
        const AccelKind accel = kinds[a];
        Tracer& tracer = *tracers[a];
        std::vector<Hit> hits(rays.size());
        std::vector<uint8_t> occ(rays.size());
        size_t bad = 0;
        if (any) {
          tracer.any_hit(rays.data(), rays.size(), occ.data());
          for (size_t i = 0; i < rays.size(); ++i) bad += occ[i] != ref_occ[i];
        } else {
          tracer.closest_hit(rays.data(), rays.size(), hits.data());
          for (size_t i = 0; i < rays.size(); ++i) bad += !test::same_closest_hit(hits[i], ref[i]);
        }
        EXPECT_EQ(bad, 0u) << view.mesh << ", " << to_string(accel) << ", ray kind " << int(kind) << " ("
                           << rays.size() << " rays, " << occluded << " occluded)";
      }
    }
  }
}

// The FMA form of the child box test (CwbvhNodeRay) accepts every child whose exact box (planes
// p + q·s in real arithmetic) the ray's exact line overlaps within [tmin, tmax], on random nodes
// and rays from near and far, and rejects nearly all that it clearly misses (a test that can fail
// both ways). The reference is the slab test in double on the same float ray.
TEST(Cwbvh, FmaFormBoxTestIsConservative) {
  Pcg32 rng(1234);
  auto uni = [&](float a, float b) { return a + (b - a) * rng.next_float(); };
  size_t accepted_exact = 0, missed = 0, rejected_far = 0, far_total = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    CwbvhNode n{};
    const float scale_exp = uni(-12.f, 6.f);
    for (int a = 0; a < 3; ++a) {
      n.p[a] = uni(-100.f, 100.f) * std::exp2(scale_exp + 6.f);
      n.e[a] = uint8_t(127 + int(std::floor(scale_exp)) + int(rng.next_u32() % 3));
    }
    for (uint32_t i = 0; i < kCwbvhWidth; ++i) {
      n.meta[i] = 1;
      uint8_t* qlo[3] = {n.q_lo_x, n.q_lo_y, n.q_lo_z};
      uint8_t* qhi[3] = {n.q_hi_x, n.q_hi_y, n.q_hi_z};
      for (int a = 0; a < 3; ++a) {
        const uint32_t x = rng.next_u32() % 256, y = rng.next_u32() % 256;
        qlo[a][i] = uint8_t(std::min(x, y));
        qhi[a][i] = uint8_t(std::max(x, y));
      }
    }
    const Vec3f s = cwbvh_scales(n);
    const double ext = 255.0 * std::exp2(double(scale_exp));
    Vec3f centre = n.p + Vec3f(float(ext / 2), float(ext / 2), float(ext / 2));
    const float dist = float(ext) * std::exp2(uni(-3.f, 12.f));  // origins inside the node to 4096 node sizes away
    Ray ray;
    ray.org = centre + normalize(Vec3f(uni(-1, 1), uni(-1, 1), uni(-1, 1))) * dist;
    ray.dir = normalize(centre + Vec3f(uni(-1, 1), uni(-1, 1), uni(-1, 1)) * float(ext) - ray.org);
    if (trial % 7 == 0) ray.dir.x *= 1e-6f;  // nearly axis-parallel rays
    ray.tmin = trial % 3 == 0 ? uni(0.f, dist) : 0.f;
    ray.tmax = trial % 5 == 0 ? uni(dist * 0.5f, dist * 2.f) : INFINITY;
    const BoxRay br(ray);
    CwbvhNodeRay nr;
    if (!nr.setup(n, s, br)) continue;
    for (uint32_t i = 0; i < kCwbvhWidth; ++i) {
      const uint8_t lo[3] = {n.q_lo_x[i], n.q_lo_y[i], n.q_lo_z[i]}, hi[3] = {n.q_hi_x[i], n.q_hi_y[i], n.q_hi_z[i]};
      double t0 = ray.tmin, t1 = ray.tmax;
      for (int a = 0; a < 3; ++a) {
        const double pl = double(n.p[a]) + lo[a] * double(s[a]), ph = double(n.p[a]) + hi[a] * double(s[a]);
        const double ta = (pl - ray.org[a]) / double(ray.dir[a]), tb = (ph - ray.org[a]) / double(ray.dir[a]);
        t0 = std::max(t0, std::min(ta, tb));
        t1 = std::min(t1, std::max(ta, tb));
      }
      const bool fast = nr.hit(i, ray.tmin, ray.tmax);
      if (t0 <= t1) {
        ++accepted_exact;
        if (!fast) ++missed;
      } else if (t0 > t1 + 1e-3 * (std::fabs(t1) + ext)) {
        ++far_total;
        if (!fast) ++rejected_far;
      }
    }
  }
  EXPECT_GT(accepted_exact, 10000u);
  EXPECT_EQ(missed, 0u) << "children the exact test accepts but the FMA form rejects";
  EXPECT_GT(far_total, 10000u);
  EXPECT_EQ(rejected_far, far_total) << "children clearly missed that the FMA form accepts";
}

// Nodes whose terms are not finite (zero direction components) fall back to the exact path.
TEST(Cwbvh, FmaFormDeclinesNonFiniteTerms) {
  CwbvhNode n{};
  n.e[0] = n.e[1] = n.e[2] = 127;
  Ray ray;
  ray.org = Vec3f(0.5f, 0.5f, -1.f);
  ray.dir = Vec3f(0.f, 0.f, 1.f);
  CwbvhNodeRay nr;
  EXPECT_FALSE(nr.setup(n, cwbvh_scales(n), BoxRay(ray)));
  ray.dir = Vec3f(0.1f, 0.2f, 1.f);
  EXPECT_TRUE(nr.setup(n, cwbvh_scales(n), BoxRay(ray)));
}
