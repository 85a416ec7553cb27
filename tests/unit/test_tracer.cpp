// Tracer API on the CPU: closest/any hit against a direct loop over the primitives, every
// triangle test, ties, invalid rays, and the error for a CUDA request without a device.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "cutrace/core/error.h"
#include "cutrace/core/rng.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/accel/dispatch.h"
#include "cutrace/trace/tracer.h"

using namespace cutrace;

namespace {

Scene random_soup(uint32_t ntri, uint32_t nsph, uint64_t seed) {
  Scene s;
  Pcg32 rng(seed);
  auto r = [&] { return rng.next_float() * 2.f - 1.f; };
  s.add_material("default", Material{});
  for (uint32_t t = 0; t < ntri; ++t) {
    const Vec3f c(r() * 4.f, r() * 4.f, r() * 4.f);
    for (int k = 0; k < 3; ++k) {
      s.positions.push_back(c + Vec3f(r(), r(), r()) * 0.6f);
      s.indices.push_back(uint32_t(s.positions.size() - 1));
    }
    s.tri_material.push_back(0);
  }
  for (uint32_t k = 0; k < nsph; ++k) {
    s.spheres.push_back({Vec3f(r() * 4.f, r() * 4.f, r() * 4.f), 0.2f + 0.3f * rng.next_float()});
    s.sphere_material.push_back(0);
  }
  return s;
}

std::vector<Ray> random_rays(size_t n, uint64_t seed) {
  std::vector<Ray> rays(n);
  Pcg32 rng(seed);
  auto r = [&] { return rng.next_float() * 2.f - 1.f; };
  for (auto& ray : rays) {
    ray.org = Vec3f(r() * 6.f, r() * 6.f, r() * 6.f);
    ray.dir = normalize(Vec3f(r(), r(), r()));
    ray.tmin = 0.f;
    ray.tmax = rng.next_float() < 0.2f ? 2.f : INFINITY;
  }
  return rays;
}

}  // namespace

TEST(Tracer, CpuClosestAndAnyHitMatchDirectLoop) {
  const Scene s = random_soup(500, 20, 7);
  const auto rays = random_rays(5000, 9);
  const auto tris = s.packed_triangles();
  for (TriangleAlgo algo : {TriangleAlgo::Lecture, TriangleAlgo::MollerTrumbore, TriangleAlgo::Watertight}) {
    TraceOptions opt;
    opt.triangle = algo;
    opt.refine_t = false;  // the traversal's own t, as the loop computes it (refinement: test_refine_t.cpp)
    Tracer tracer(s, opt);
    std::vector<Hit> hits(rays.size());
    std::vector<uint8_t> occ(rays.size());
    tracer.closest_hit(rays.data(), rays.size(), hits.data());
    tracer.any_hit(rays.data(), rays.size(), occ.data());
    size_t nhit = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      // direct loop, written independently of brute_force_trace
      float best = INFINITY;
      uint32_t best_id = kInvalidId;
      dispatch_triangle_algo(algo, [&](auto tag) {
        const TriangleIntersector<decltype(tag)::value> isect(rays[i]);
        for (uint32_t t = 0; t < tris.size(); ++t) {
          float th, u, v;
          if (isect.intersect(tris[t].v0, tris[t].v1, tris[t].v2, rays[i].tmin, rays[i].tmax, &th, &u, &v) && th < best) {
            best = th;
            best_id = t;
          }
        }
      });
      for (uint32_t k = 0; k < s.num_spheres(); ++k) {
        float th, u, v;
        if (intersect_sphere(s.spheres[k], rays[i], rays[i].tmin, rays[i].tmax, &th, &u, &v) && th < best) {
          best = th;
          best_id = s.num_triangles() + k;
        }
      }
      ASSERT_EQ(hits[i].prim, best_id) << "ray " << i << " algo " << to_string(algo);
      if (best_id != kInvalidId) {
        EXPECT_EQ(hits[i].t, best);
        ++nhit;
      } else {
        EXPECT_TRUE(std::isinf(hits[i].t));
      }
      EXPECT_EQ(occ[i], best_id != kInvalidId ? 1 : 0) << "ray " << i;
    }
    EXPECT_GT(nhit, rays.size() / 10);  // the test means something
    EXPECT_LT(nhit, rays.size());
  }
}

TEST(Tracer, InvalidRaysMiss) {
  const Scene s = make_icosphere(Vec3f(), 1.f, 2);
  std::vector<Ray> rays = {
      {Vec3f(0.f, 0.f, 5.f), 0.f, Vec3f(0.f, 0.f, 0.f), INFINITY},          // zero direction
      {Vec3f(NAN, 0.f, 5.f), 0.f, Vec3f(0.f, 0.f, -1.f), INFINITY},         // NaN origin
      {Vec3f(0.f, 0.f, 5.f), 0.f, Vec3f(0.f, INFINITY, -1.f), INFINITY},    // Inf direction
      {Vec3f(0.f, 0.f, 5.f), 3.f, Vec3f(0.f, 0.f, -1.f), 2.f},              // tmin > tmax
      {Vec3f(0.f, 0.f, 5.f), NAN, Vec3f(0.f, 0.f, -1.f), INFINITY},         // NaN tmin
      {Vec3f(0.f, 0.f, 5.f), 0.f, Vec3f(0.f, 0.f, -1.f), INFINITY},         // valid: hits
  };
  Tracer tracer(s);
  std::vector<Hit> hits(rays.size());
  tracer.closest_hit(rays.data(), rays.size(), hits.data());
  for (size_t i = 0; i + 1 < rays.size(); ++i) {
    EXPECT_EQ(hits[i].prim, kInvalidId) << i;
    EXPECT_TRUE(std::isinf(hits[i].t)) << i;
  }
  EXPECT_NE(hits.back().prim, kInvalidId);
  EXPECT_NEAR(hits.back().t, 4.f, 0.05f);
}

TEST(Tracer, TiesGoToTheLowerPrimitiveId) {
  // two coincident triangles: the same t, the lower id must win on every backend
  Scene s;
  s.add_material("default", Material{});
  s.positions = {Vec3f(-1, -1, 0), Vec3f(1, -1, 0), Vec3f(0, 1, 0)};
  s.indices = {0, 1, 2, 0, 1, 2};
  s.tri_material = {0, 0};
  Tracer tracer(s);
  const Ray r{Vec3f(0.1f, 0.f, 1.f), 0.f, Vec3f(0, 0, -1), INFINITY};
  Hit h;
  tracer.closest_hit(&r, 1, &h);
  EXPECT_EQ(h.prim, 0u);
  EXPECT_FLOAT_EQ(h.t, 1.f);
}

TEST(Tracer, CudaRequestWithoutDeviceIsAnError) {
  std::string reason;
  if (cuda_available(&reason)) GTEST_SKIP() << "a CUDA device is present; this test covers machines without one";
  const Scene s = make_icosphere(Vec3f(), 1.f, 1);
  TraceOptions opt;
  opt.device = DeviceKind::Cuda;
  try {
    Tracer tracer(s, opt);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("CUDA device requested but none is usable"), std::string::npos) << e.what();
  }
}

TEST(Tracer, ParsesNames) {
  EXPECT_EQ(parse_device("cpu"), DeviceKind::Cpu);
  EXPECT_EQ(parse_device("cuda"), DeviceKind::Cuda);
  EXPECT_EQ(parse_triangle_algo("moller-trumbore"), TriangleAlgo::MollerTrumbore);
  EXPECT_EQ(parse_mapping("ray-per-block"), BruteMapping::RayPerBlock);
  EXPECT_THROW(parse_device("tpu"), Error);
  EXPECT_THROW(parse_mapping("x"), Error);
  for (auto m : {BruteMapping::RayPerThread, BruteMapping::SharedTriangles, BruteMapping::RayPerBlock})
    EXPECT_EQ(parse_mapping(to_string(m)), m);
}
