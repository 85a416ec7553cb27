// kd-tree (kdtree.h, kdtree_builder.cpp): node encoding, and closest / any hit against brute
// force on soups, a far-off closed icosphere, coplanar sheets, degenerate inputs, the teapot, and
// adversarial rays (axis-parallel, through vertices and edge midpoints, grazing, from inside, zero
// direction components, inside split planes read back from the tree); the lecture's early
// termination; the depth limit.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "builders/kdtree_builder.h"
#include "cutrace/accel/kdtree.h"
#include "cutrace/core/error.h"
#include "cutrace/core/rng.h"
#include "cutrace/render/whitted.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"
#include "reference.h"
#include "test_util.h"

using namespace cutrace;

namespace {

Scene triangle_scene(const std::vector<Vec3f>& verts) {
  Scene s;
  s.add_material("default", Material{});
  for (const Vec3f& v : verts) {
    s.positions.push_back(v);
    s.indices.push_back(uint32_t(s.positions.size() - 1));
  }
  s.tri_material.assign(s.num_triangles(), 0);
  return s;
}

Scene random_soup(uint32_t ntri, uint32_t nsph, uint64_t seed) {
  Pcg32 rng(seed);
  auto r = [&] { return rng.next_float() * 2.f - 1.f; };
  std::vector<Vec3f> verts;
  for (uint32_t t = 0; t < ntri; ++t) {
    const Vec3f c(r() * 4.f, r() * 4.f, r() * 4.f);
    for (int k = 0; k < 3; ++k) verts.push_back(c + Vec3f(r(), r(), r()) * 0.6f);
  }
  Scene s = triangle_scene(verts);
  for (uint32_t k = 0; k < nsph; ++k) {
    s.spheres.push_back({Vec3f(r() * 4.f, r() * 4.f, r() * 4.f), 0.2f + 0.3f * rng.next_float()});
    s.sphere_material.push_back(0);
  }
  return s;
}

Scene translated(Scene s, Vec3f by) {
  for (Vec3f& p : s.positions) p += by;
  for (Sphere& sp : s.spheres) sp.center += by;
  return s;
}

BuiltAccel build_kd(const Scene& s, const BuildOptions& opt = {}) {
  return build_accel(AccelKind::KdTree, s.packed_primitives(), opt);
}

/// Split planes (axis, position) of the first `max` inner nodes.
std::vector<std::pair<int, float>> split_planes(const Scene& s, size_t max) {
  const BuiltAccel b = build_kd(s);
  const KdTreeView v = b.view_as<KdTreeView>(b.blob.data());
  std::vector<std::pair<int, float>> planes;
  for (uint32_t i = 0; i < v.num_nodes && planes.size() < max; ++i)
    if (!v.nodes[i].is_leaf()) planes.push_back({v.nodes[i].axis(), v.nodes[i].split});
  return planes;
}

/// Random, axis-parallel, vertex, edge-midpoint, grazing, zero-component and in-split-plane rays
/// around `s`; `inside` adds rays from that point.
std::vector<Ray> adversarial_rays(const Scene& s, size_t n_random, uint64_t seed, const Vec3f* inside = nullptr) {
  Pcg32 rng(seed);
  auto u = [&] { return rng.next_float(); };
  const Aabb b = s.bounds();
  const Vec3f lo = b.empty() ? Vec3f(-1.f) : b.lo, hi = b.empty() ? Vec3f(1.f) : b.hi;
  const Vec3f ext = vmax(hi - lo, Vec3f(1e-3f));
  const Vec3f big_lo = lo - ext * 0.5f, big_ext = ext * 2.f;
  auto point = [&] { return big_lo + big_ext * Vec3f(u(), u(), u()); };
  auto ray = [](Vec3f o, Vec3f d, float tmax = INFINITY) { return Ray{o, 0.f, d, tmax}; };
  std::vector<Ray> rays;
  for (size_t i = 0; i < n_random; ++i) {
    const Vec3f o = point();
    rays.push_back(ray(o, point() - o, u() < 0.2f ? 0.5f : INFINITY));
  }
  for (size_t i = 0; i < n_random / 4; ++i) {  // axis-parallel, either sign, ±0 in the other components
    Vec3f d(u() < 0.5f ? -0.f : 0.f, u() < 0.5f ? -0.f : 0.f, u() < 0.5f ? -0.f : 0.f);
    d[int(i % 3)] = u() < 0.5f ? -1.f : 1.f;
    rays.push_back(ray(point(), d));
  }
  for (size_t i = 0; i < n_random / 4; ++i) {  // one zero component
    const Vec3f o = point();
    Vec3f d = point() - o;
    d[int(i % 3)] = (i & 4) ? -0.f : 0.f;
    rays.push_back(ray(o, d));
  }
  const uint32_t nt = s.num_triangles();
  for (uint32_t k = 0; nt && k < std::min<uint32_t>(nt, 1000); ++k) {
    const uint32_t t = (k * 2654435761u) % nt;
    const Vec3f v0 = s.positions[s.indices[3 * t]], v1 = s.positions[s.indices[3 * t + 1]],
                v2 = s.positions[s.indices[3 * t + 2]];
    const Vec3f o = point();
    rays.push_back(ray(o, v0 - o));                       // through a vertex
    rays.push_back(ray(o, (v0 + v1) * 0.5f - o));         // through an edge midpoint
    rays.push_back(ray(v0, v1 - v0));                     // grazing: along an edge from its vertex
    rays.push_back(ray(v0 - (v2 - v0), v2 - v0));         // along an edge's line, from outside
    rays.push_back(ray((v0 + v1 + v2) * (1.f / 3.f) - (v1 - v0) * 2.f, v1 - v0));  // in the face's plane
    if (inside) rays.push_back(ray(*inside, (v0 + v1 + v2) * (1.f / 3.f) - *inside));
  }
  for (const auto& [axis, split] : split_planes(s, 64)) {  // inside split planes
    for (int j = 0; j < 24; ++j) {
      Vec3f o = point(), d = point() - o;
      o[axis] = split;
      d[axis] = (j % 3 == 0) ? -0.f : 0.f;
      if (j % 4 == 1) d[(axis + 1) % 3] = 0.f;  // axis-parallel inside the plane
      rays.push_back(ray(o, d));
      Vec3f o2 = point();  // and crossing the plane at a point of it
      o2[axis] = split;
      const Vec3f d2 = point() - o2;
      rays.push_back(ray(o2 - d2, d2));
    }
  }
  if (inside)
    for (size_t i = 0; i < n_random / 4; ++i) rays.push_back(ray(*inside, point() - *inside));
  return rays;
}

/// Closest and any hit of the kd-tree against brute force, both through the CPU Tracer.
void expect_matches_brute(const Scene& s, const std::vector<Ray>& rays, const std::string& what,
                          const BuildOptions& build = {}) {
  TraceOptions ko;
  ko.accel = AccelKind::KdTree;
  ko.build = build;
  Tracer kd(s, ko);
  EXPECT_TRUE(test::matches(test::answers(kd, rays), test::brute_force_reference(s, rays), rays)) << what;
}

/// Leaf functor that never hits and counts the leaves a traversal reaches: all the leaves a ray crosses.
struct LeafCounter {
  uint32_t leaves = 0;
  bool list(const uint32_t*, uint32_t, Hit&) {
    ++leaves;
    return false;
  }
  void count_node() {}
};

}  // namespace

TEST(KdNode, EightBytesAndFieldsRoundTrip) {
  static_assert(sizeof(KdNode) == 8, "the lecture's node");
  for (int axis = 0; axis < 3; ++axis)
    for (uint32_t off : {0u, 1u, 12345u, kKdOffsetMask})
      for (float split : {0.f, -0.f, 1.5f, -3.25e30f, 1e-40f}) {
        const KdNode n = KdNode::inner(axis, split, off);
        EXPECT_FALSE(n.is_leaf());
        EXPECT_EQ(n.axis(), axis);
        EXPECT_EQ(n.offset(), off);
        EXPECT_EQ(std::signbit(n.split), std::signbit(split));
        EXPECT_EQ(n.split, split);
      }
  for (uint32_t first : {0u, 7u, kKdOffsetMask})
    for (uint32_t count : {0u, 1u, 1000u, 0xFFFFFFFFu}) {
      const KdNode n = KdNode::leaf(first, count);
      EXPECT_TRUE(n.is_leaf());
      EXPECT_EQ(n.offset(), first);
      EXPECT_EQ(n.count(), count);
    }
  // the bit positions of the lecture's bit fields: offset 0..28, axis 29..30, leaf 31
  EXPECT_EQ(KdNode::inner(2, 0.f, 5).bits, (2u << 29) | 5u);
  EXPECT_EQ(KdNode::leaf(9, 3).bits, (1u << 31) | 9u);
}

TEST(KdTree, RandomSoupMatchesBrute) {
  const Scene s = random_soup(2000, 30, 11);
  expect_matches_brute(s, adversarial_rays(s, 12000, 3), "soup");
}

TEST(KdTree, FarOffIcosphereFromOutsideAndInside) {
  const Vec3f c(148376.f, 1234.f, -223423.f);
  const Scene s = make_icosphere(c, 3.f, 3);
  expect_matches_brute(s, adversarial_rays(s, 8000, 5, &c), "icosphere");
  // closed mesh: every ray from the centre hits
  TraceOptions ko;
  ko.accel = AccelKind::KdTree;
  Tracer kd(s, ko);
  Pcg32 rng(2);
  std::vector<Ray> rays(4000);
  for (Ray& r : rays) {
    const Vec3f d(rng.next_float() - 0.5f, rng.next_float() - 0.5f, rng.next_float() - 0.5f);
    r = Ray{c, 0.f, d, INFINITY};
  }
  std::vector<uint8_t> occ(rays.size());
  kd.any_hit(rays.data(), rays.size(), occ.data());
  EXPECT_EQ(std::count(occ.begin(), occ.end(), 1), long(rays.size()));
}

TEST(KdTree, CoplanarSheetAndRaysInItsPlane) {
  const Scene s = make_quad_grid(40, 10.f);  // all triangles in z = 0
  std::vector<Ray> rays = adversarial_rays(s, 8000, 7);
  Pcg32 rng(4);
  for (int i = 0; i < 2000; ++i) {  // in the plane, and skimming it
    const Vec3f o(rng.next_float() * 12.f - 1.f, rng.next_float() * 12.f - 1.f, i % 2 ? 0.f : -0.f);
    const Vec3f d(rng.next_float() - 0.5f, rng.next_float() - 0.5f, i % 3 == 0 ? 1e-7f : 0.f);
    rays.push_back(Ray{o, 0.f, d, INFINITY});
  }
  for (int i = 0; i < 2000; ++i) {  // straight down onto vertices and edges of the grid
    const float x = 0.25f * float(i % 41), y = 0.25f * float((i / 41) % 41);
    rays.push_back(Ray{Vec3f(x, y, 1.f), 0.f, Vec3f(0.f, 0.f, -1.f), INFINITY});
  }
  expect_matches_brute(s, rays, "sheet");
}

TEST(KdTree, SecondaryRaysLeavingASurfaceInASplitPlane) {
  // a large floor in z = 0 with clutter above and below: z = 0 becomes a split plane, and rays
  // that leave the floor (origin offset by a few ulps, Wächter & Binder) must see what brute
  // force sees, rounding-level self-hits included
  Scene s = translated(make_quad_grid(2, 1000.f), Vec3f(-500.f, -500.f, 0.f));
  s.append(translated(random_soup(400, 0, 31), Vec3f(0.f, 0.f, 6.f)));
  s.append(translated(random_soup(400, 0, 32), Vec3f(0.f, 0.f, -6.f)));
  bool z0_split = false;
  for (const auto& [axis, split] : split_planes(s, 1u << 20)) z0_split |= axis == 2 && split == 0.f;
  EXPECT_TRUE(z0_split);
  Pcg32 rng(33);
  auto u = [&] { return rng.next_float() * 2.f - 1.f; };
  std::vector<Ray> rays;
  for (int i = 0; i < 20000; ++i) {
    const Vec3f p(u() * 400.f, u() * 400.f, 0.f), n(0.f, 0.f, i % 2 ? 1.f : -1.f);
    Vec3f d(u(), u(), std::fabs(u()) * n.z);
    if (i % 7 == 0) d.z *= 1e-4f;  // grazing
    rays.push_back(Ray{offset_ray_origin(p, n), 0.f, d, i % 3 ? INFINITY : 50.f});
  }
  expect_matches_brute(s, rays, "leaving the floor");
}

TEST(KdTree, DegenerateInputs) {
  // all triangles at one point (zero-area triangles at one vertex)
  const Scene point = triangle_scene(std::vector<Vec3f>(300, Vec3f(1.f, 2.f, 3.f)));
  expect_matches_brute(point, adversarial_rays(point, 2000, 9), "point");
  // one triangle
  const Scene one = triangle_scene({Vec3f(0.f, 0.f, 0.f), Vec3f(1.f, 0.f, 0.f), Vec3f(0.f, 1.f, 0.f)});
  expect_matches_brute(one, adversarial_rays(one, 4000, 10), "one triangle");
  // nothing at all
  const Scene empty;
  const BuiltAccel b = build_kd(empty);
  EXPECT_EQ(b.stats.nodes, 0u);
  expect_matches_brute(empty, adversarial_rays(empty, 1000, 12), "empty");
  // a huge coordinate range: tiny triangles next to ones at ±1e30
  std::vector<Vec3f> v = {Vec3f(-1e30f, -1e30f, 0.f), Vec3f(1e30f, -1e30f, 0.f), Vec3f(0.f, 1e30f, 1e30f)};
  const Scene soup = random_soup(300, 0, 13);
  for (uint32_t i = 0; i < soup.indices.size(); ++i) v.push_back(soup.positions[soup.indices[i]]);
  const Scene huge = triangle_scene(v);
  expect_matches_brute(huge, adversarial_rays(soup, 4000, 14), "huge range");
}

TEST(KdTree, IdenticalTrianglesStayWithinTheDepthLimit) {
  std::vector<Vec3f> v;
  for (int i = 0; i < 1000; ++i) v.insert(v.end(), {Vec3f(0.f, 0.f, 0.f), Vec3f(1.f, 0.f, 0.f), Vec3f(0.f, 1.f, 1.f)});
  const Scene s = triangle_scene(v);
  const BuiltAccel b = build_kd(s);
  EXPECT_GE(b.stats.depth, 1u);
  EXPECT_LE(b.stats.depth, uint32_t(8 + 1.3 * std::log2(1000.0)));
  EXPECT_EQ(b.stats.prim_refs, 1000u);
  expect_matches_brute(s, adversarial_rays(s, 2000, 15), "identical");
  // an explicit depth limit holds on any input
  BuildOptions opt;
  opt.max_depth = 4;
  const Scene soup = random_soup(1000, 0, 16);
  EXPECT_LE(build_kd(soup, opt).stats.depth, 4u);
  expect_matches_brute(soup, adversarial_rays(soup, 2000, 17), "depth 4", opt);
  opt.max_depth = kKdMaxDepth + 1;
  EXPECT_THROW(build_kd(soup, opt), Error);
}

TEST(KdTree, ThreadedBuildEqualsSerialBuild) {
  const Scene s = random_soup(30000, 0, 18);
  TraceOptions one, many;
  one.accel = many.accel = AccelKind::KdTree;
  one.build.threads = 1;
  many.build.threads = 4;
  Tracer a(s, one), b(s, many);
  EXPECT_EQ(a.build_stats().nodes, b.build_stats().nodes);
  EXPECT_EQ(a.build_stats().leaves, b.build_stats().leaves);
  EXPECT_EQ(a.build_stats().prim_refs, b.build_stats().prim_refs);
  EXPECT_EQ(a.build_stats().depth, b.build_stats().depth);
  EXPECT_NEAR(a.build_stats().sah_cost, b.build_stats().sah_cost, 1e-9 * a.build_stats().sah_cost);
  // the same tree in another node order: the same hits
  const std::vector<Ray> rays = adversarial_rays(s, 20000, 19);
  std::vector<Hit> ha(rays.size()), hb(rays.size());
  a.closest_hit(rays.data(), rays.size(), ha.data());
  b.closest_hit(rays.data(), rays.size(), hb.data());
  size_t bad = 0;
  for (size_t i = 0; i < rays.size(); ++i) bad += ha[i].prim != hb[i].prim || !(ha[i].t == hb[i].t || !ha[i].valid());
  EXPECT_EQ(bad, 0u);
}

TEST(KdTree, TeapotMatchesBrute) {
  CUTRACE_REQUIRE_SCENE("teapot.ply");
  const Scene s = load_scene(test::scene_path("teapot.ply"));
  ASSERT_GT(s.num_triangles(), 0u);
  const BuiltAccel b = build_kd(s);
  EXPECT_GT(b.stats.leaves, 1u);
  EXPECT_LE(b.stats.depth, kKdMaxDepth);
  EXPECT_GT(b.stats.sah_cost, 0.0);
  expect_matches_brute(s, adversarial_rays(s, 3000, 21), "teapot");
}

TEST(KdTree, EarlyTerminationSkipsTheLeavesBehindTheHit) {
  // 64 walls one behind the other; the rays hit the first one
  Scene s;
  for (int w = 0; w < 64; ++w) s.append(translated(make_quad_grid(3, 10.f), Vec3f(0.f, 0.f, 1.f + 0.5f * w)));
  const BuiltAccel b = build_kd(s);
  const KdTreeView v = b.view_as<KdTreeView>(b.blob.data());
  Pcg32 rng(23);
  std::vector<Ray> rays(500);
  for (Ray& r : rays)
    r = Ray{Vec3f(1.f + 8.f * rng.next_float(), 1.f + 8.f * rng.next_float(), -1.f), 0.f,
            Vec3f(0.3f * (rng.next_float() - 0.5f), 0.3f * (rng.next_float() - 0.5f), 1.f), INFINITY};
  TraceOptions ko;
  ko.accel = AccelKind::KdTree;
  Tracer kd(s, ko);
  std::vector<Hit> hits(rays.size());
  std::vector<TraversalStats> stats(rays.size());
  kd.closest_hit(rays.data(), rays.size(), hits.data(), stats.data());
  uint64_t visited = 0, crossed = 0;
  size_t fewer = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    ASSERT_TRUE(hits[i].valid());
    EXPECT_LT(hits[i].t, 2.1f);  // the first wall
    LeafCounter counter;
    Hit h = miss_hit();
    h.t = rays[i].tmax;
    KdTree::traverse<false>(v, rays[i], counter, h);
    visited += stats[i].nodes;
    crossed += counter.leaves;
    fewer += stats[i].nodes < counter.leaves;
  }
  EXPECT_LT(visited * 2, crossed);
  std::printf("early exit: %.1f nodes visited per ray, %.1f leaves crossed per ray\n", double(visited) / rays.size(),
              double(crossed) / rays.size());
  EXPECT_GT(fewer, rays.size() * 9 / 10) << "nodes visited " << visited << ", leaves crossed " << crossed;
}
