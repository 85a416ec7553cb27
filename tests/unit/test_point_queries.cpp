// Point queries on the CPU: closest points (BVH = every primitive tested, the triangle routine =
// a dense search over the triangle), winding numbers (hierarchical ≈ exact = analytic inside
// test), ray-parity occupancy.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "cutrace/accel/winding_number.h"
#include "cutrace/core/error.h"
#include "cutrace/core/rng.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/point_queries.h"

using namespace cutrace;

namespace {

Scene soup_with_spheres(uint32_t ntri, uint64_t seed) {
  Scene s;
  Pcg32 rng(seed);
  auto r = [&] { return rng.next_float() * 2.f - 1.f; };
  s.add_material("default", Material{});
  for (uint32_t t = 0; t < ntri; ++t) {
    const Vec3f c(r() * 3.f, r() * 3.f, r() * 3.f);
    for (int k = 0; k < 3; ++k) {
      s.positions.push_back(c + Vec3f(r(), r(), r()) * 0.5f);
      s.indices.push_back(uint32_t(s.positions.size() - 1));
    }
    s.tri_material.push_back(0);
  }
  // a degenerate triangle (three equal vertices) and a sliver
  for (Vec3f v : {Vec3f(4.f, 0.f, 0.f), Vec3f(4.f, 0.f, 0.f), Vec3f(4.f, 0.f, 0.f), Vec3f(-4.f, 0.f, 0.f),
                  Vec3f(-3.f, 0.f, 0.f), Vec3f(-2.f, 0.f, 0.f)}) {
    s.positions.push_back(v);
    s.indices.push_back(uint32_t(s.positions.size() - 1));
  }
  s.tri_material.resize(s.num_triangles(), 0);
  s.spheres = {{Vec3f(0.f, 4.f, 0.f), 0.7f}, {Vec3f(1.f, -4.f, 1.f), 0.3f}};
  s.sphere_material.resize(2, 0);
  return s;
}

std::vector<Vec3f> random_points(size_t n, float extent, uint64_t seed) {
  std::vector<Vec3f> p(n);
  Pcg32 rng(seed);
  for (auto& q : p) q = Vec3f(rng.next_float() * 2.f - 1.f, rng.next_float() * 2.f - 1.f, rng.next_float() * 2.f - 1.f) * extent;
  return p;
}

}  // namespace

TEST(ClosestPoint, TriangleRoutineIsTheNearestPointOfTheTriangle) {
  Pcg32 rng(3);
  auto r = [&] { return rng.next_float() * 2.f - 1.f; };
  for (int trial = 0; trial < 300; ++trial) {
    const Vec3f a(r(), r(), r()), b(r(), r(), r()), c(r(), r(), r()), p = Vec3f(r(), r(), r()) * 2.f;
    float u, v;
    const Vec3f q = closest_point_on_triangle(p, a, b, c, &u, &v);
    ASSERT_GE(u, 0.f);
    ASSERT_GE(v, 0.f);
    ASSERT_LE(u + v, 1.f + 1e-6f);
    const Vec3f from_uv = a + (b - a) * u + (c - a) * v;
    EXPECT_LT(length(from_uv - q), 1e-5f);
    // no point of a dense barycentric grid is nearer
    float best = INFINITY;
    const int k = 200;
    for (int i = 0; i <= k; ++i)
      for (int j = 0; i + j <= k; ++j) best = std::fmin(best, length(a + (b - a) * (float(i) / k) + (c - a) * (float(j) / k) - p));
    EXPECT_LE(length(q - p), best + 1e-5f) << "trial " << trial;
    EXPECT_GE(length(q - p), best - 2.f * length(b - a) / k - 2.f * length(c - a) / k);
  }
}

TEST(ClosestPoint, BvhEqualsEveryPrimitiveTested) {
  const Scene s = soup_with_spheres(400, 5);
  PointQueries pq(s);
  const std::vector<PackedPrim> prims = s.packed_primitives();
  std::vector<Vec3f> pts = random_points(2000, 6.f, 8);
  pts.push_back(Vec3f(NAN, 0.f, 0.f));
  pts.push_back(Vec3f(0.f, 4.f, 0.f));  // a sphere's centre
  std::vector<PointHit> got(pts.size());
  pq.closest_points(pts.data(), pts.size(), got.data());
  for (size_t i = 0; i + 2 < pts.size(); ++i) {
    PointHit want;
    for (const PackedPrim& p : prims) test_closest_point(p, pts[i], want);
    ASSERT_EQ(got[i].prim, want.prim) << "point " << i;
    ASSERT_EQ(got[i].dist2, want.dist2) << "point " << i;
    EXPECT_EQ(got[i].u, want.u);
    EXPECT_EQ(got[i].v, want.v);
  }
  EXPECT_EQ(got[pts.size() - 2].prim, kInvalidId);
  EXPECT_EQ(got[pts.size() - 1].prim, s.num_triangles());
  EXPECT_NEAR(got[pts.size() - 1].dist2, 0.49f, 1e-6f);
}

TEST(ClosestPoint, EmptyScene) {
  PointQueries pq(Scene{});
  const Vec3f p(1.f, 2.f, 3.f);
  PointHit h;
  float w = -1.f;
  pq.closest_points(&p, 1, &h);
  pq.winding_numbers(&p, 1, &w);
  EXPECT_EQ(h.prim, kInvalidId);
  EXPECT_TRUE(std::isinf(h.dist2));
  EXPECT_EQ(w, 0.f);
}

TEST(WindingNumber, HierarchicalNearExactAndInsideMeansInside) {
  Scene s = make_icosphere(Vec3f(0.f), 1.f, 4);
  const Scene inner = make_icosphere(Vec3f(2.5f, 0.f, 0.f), 0.5f, 3);
  const uint32_t base = uint32_t(s.positions.size());
  s.positions.insert(s.positions.end(), inner.positions.begin(), inner.positions.end());
  for (uint32_t i : inner.indices) s.indices.push_back(base + i);
  s.tri_material.resize(s.num_triangles(), 0);
  s.spheres = {{Vec3f(0.f, 2.5f, 0.f), 0.5f}};
  s.sphere_material = {0};
  PointQueries pq(s);
  Tracer tracer(s);
  const std::vector<Vec3f> pts = random_points(3000, 3.f, 21);
  std::vector<float> fast(pts.size()), exact(pts.size());
  std::vector<uint8_t> parity(pts.size()), parity5(pts.size());
  pq.winding_numbers(pts.data(), pts.size(), fast.data());
  pq.winding_numbers(pts.data(), pts.size(), exact.data(), INFINITY);
  parity_occupancy(tracer, pts.data(), pts.size(), 1, parity.data());
  parity_occupancy(tracer, pts.data(), pts.size(), 5, parity5.data());
  const std::vector<PackedPrim> prims = s.packed_primitives();
  size_t inside = 0, compared = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    double sum = 0.0;
    for (const PackedPrim& p : prims) sum += prim_winding(p, pts[i]);
    EXPECT_NEAR(exact[i], sum, 1e-3) << "point " << i;
    EXPECT_NEAR(fast[i], exact[i], 5e-2) << "point " << i;
    // the analytic answer, away from the surfaces (the icospheres are inscribed polyhedra)
    const float d0 = length(pts[i]), d1 = length(pts[i] - Vec3f(2.5f, 0.f, 0.f)), d2 = length(pts[i] - Vec3f(0.f, 2.5f, 0.f));
    const bool in = d0 < 0.98f || d1 < 0.48f || d2 < 0.5f;
    const bool out = d0 > 1.01f && d1 > 0.51f && d2 > 0.5f;
    if (!in && !out) continue;
    ++compared;
    inside += in;
    EXPECT_EQ(fast[i] > 0.5f, in) << "point " << i;
    EXPECT_EQ(parity[i] == 1, in) << "point " << i;
    EXPECT_EQ(parity5[i] == 1, in) << "point " << i;
  }
  EXPECT_GT(inside, 50u);
  EXPECT_GT(compared, 2500u);
}

TEST(WindingNumber, OpenMeshIsAboutHalfAtTheHole) {
  // a hemisphere-like open cap: parity is unreliable, the winding number degrades smoothly
  Scene s = make_icosphere(Vec3f(0.f), 1.f, 3);
  std::vector<uint32_t> kept;
  for (uint32_t t = 0; t < s.num_triangles(); ++t) {
    const Vec3f c = (s.positions[s.indices[3 * t]] + s.positions[s.indices[3 * t + 1]] + s.positions[s.indices[3 * t + 2]]) * (1.f / 3.f);
    if (c.y < 0.8f)
      for (int k = 0; k < 3; ++k) kept.push_back(s.indices[3 * t + k]);
  }
  s.indices = kept;
  s.tri_material.assign(s.num_triangles(), 0);
  PointQueries pq(s);
  const Vec3f centre(0.f), far_point(0.f, 5.f, 0.f);
  float w[2];
  const Vec3f pts[2] = {centre, far_point};
  pq.winding_numbers(pts, 2, w, INFINITY);
  EXPECT_GT(w[0], 0.8f);  // the hole is small: still mostly inside
  EXPECT_LT(w[0], 1.f);
  EXPECT_NEAR(w[1], 0.f, 0.05f);
}

TEST(WindingNumber, BadArgumentsAreErrors) {
  const Scene s = make_icosphere(Vec3f(0.f), 1.f, 1);
  PointQueries pq(s);
  Tracer tracer(s);
  const Vec3f p(0.f);
  float w;
  uint8_t o;
  EXPECT_THROW(pq.winding_numbers(&p, 1, &w, 0.5f), Error);
  EXPECT_THROW(pq.winding_numbers(&p, 1, &w, NAN), Error);
  EXPECT_THROW(parity_occupancy(tracer, &p, 1, 2, &o), Error);
  EXPECT_THROW(parity_occupancy(tracer, &p, 1, 0, &o), Error);
  EXPECT_THROW(pq.closest_points_device(&p, 1, nullptr), Error);
}
