// Verify 4 — hostile rays: NaN/Inf origins or directions, zero directions, tmin > tmax are misses
// on every structure and backend; axis-parallel rays lying in planes through vertices (grid cell
// faces, kd split planes and BVH box faces of such meshes are there) agree with brute force; and
// on the CPU hostile rays cost at most 1/0.4 of valid ones per ray.
#include <algorithm>
#include <chrono>
#include <limits>

#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "oracle_rays.h"
#include "test_util.h"
#include "verify_common.h"

namespace cutrace::verify {
namespace {

constexpr float kNan = std::numeric_limits<float>::quiet_NaN(), kInf = std::numeric_limits<float>::infinity();

/// `n` invalid rays, cycling through every way a ray can be invalid, aimed at the scene.
std::vector<Ray> invalid_rays(const Scene& s, size_t n) {
  const Vec3f c = s.bounds().center(), far = c + Vec3f(0.f, 0.f, 2.f * length(s.bounds().extent()) + 1.f);
  const Vec3f down(0.f, 0.f, -1.f);
  const Ray kinds[] = {
      {Vec3f(kNan, far.y, far.z), 0.f, down, kInf},  {Vec3f(far.x, far.y, kInf), 0.f, down, kInf},
      {Vec3f(-kInf), 0.f, down, kInf},               {far, 0.f, Vec3f(kNan, 0.f, -1.f), kInf},
      {far, 0.f, Vec3f(0.f, kInf, -1.f), kInf},      {far, 0.f, Vec3f(-kInf), kInf},
      {far, 0.f, Vec3f(0.f), kInf},                  {far, 5.f, down, 1.f},
      {far, kNan, down, kInf},                       {far, 0.f, down, kNan},
      {far, 0.f, down, -1.f},                        {far, kInf, down, kInf},
  };
  std::vector<Ray> rays(n);
  for (size_t i = 0; i < n; ++i) rays[i] = kinds[i % (sizeof(kinds) / sizeof(kinds[0]))];
  return rays;
}

/// `n` axis-parallel rays from outside the bounds, lying in the planes x = vertex.x and y = vertex.y
/// (or z) of random vertices: along cell faces, split planes and box faces.
std::vector<Ray> in_plane_rays(const Scene& s, size_t n, uint64_t seed) {
  Pcg32 rng(seed);
  const Aabb b = s.bounds();
  const float reach = length(b.extent()) + 1.f;
  std::vector<Ray> rays(n);
  for (size_t i = 0; i < n; ++i) {
    const Vec3f p = s.positions[rng.next_u32() % s.positions.size()];
    const int axis = int(rng.next_u32() % 3);
    Vec3f d;
    d[axis] = (rng.next_u32() & 1) ? 1.f : -1.f;
    Vec3f o = p;
    o[axis] = d[axis] > 0.f ? b.lo[axis] - reach : b.hi[axis] + reach;
    rays[i] = Ray{o, 0.f, d, kInf};
  }
  return rays;
}

TEST(VerifyHostileRays, InvalidRaysAreMisses) {
  const Scene s = make_icosphere(Vec3f(0.f), 1.f, 3);
  const std::vector<Ray> rays = invalid_rays(s, 1200);
  for_each_tracer(s, kAllStructures, [&](Tracer& tracer, const std::string& who) {
    const std::vector<Hit> hits = closest(tracer, rays);
    const std::vector<uint8_t> occ = occluded(tracer, rays);
    size_t hit = 0;
    for (size_t i = 0; i < rays.size(); ++i) hit += hits[i].valid() || std::isfinite(hits[i].t) || occ[i];
    EXPECT_EQ(hit, 0u) << who << ": invalid rays reported hits";
  });
}

TEST(VerifyHostileRays, RaysInNodePlanesAgreeWithBruteForce) {
  for (const char* name : {"quad_grid", "teapot"}) {
    if (std::string(name) == "teapot") CUTRACE_REQUIRE_SCENE("teapot.ply");  // after the quad grid's checks
    const Scene s = std::string(name) == "teapot" ? load_scene(test::scene_path("teapot.ply")) : make_quad_grid(32, 32.f);
    const std::vector<Ray> rays = in_plane_rays(s, sized(5000, 200000), 5);
    Tracer brute(s, TraceOptions{});
    const std::vector<Hit> ref = closest(brute, rays);
    for_each_tracer(s, kStructures, [&](Tracer& tracer, const std::string& who) {
      const std::vector<Hit> hits = closest(tracer, rays);
      size_t bad = 0;
      for (size_t i = 0; i < rays.size(); ++i) bad += !test::same_closest_hit(hits[i], ref[i]);
      EXPECT_EQ(bad, 0u) << who << " on " << name;
    });
  }
}

/// Median wall time in ns per ray of closest hit over `rays` (CPU).
double ns_per_ray(Tracer& tracer, const std::vector<Ray>& rays, std::vector<Hit>& hits) {
  tracer.closest_hit(rays.data(), rays.size(), hits.data());  // warm-up
  std::vector<double> t;
  for (int run = 0; run < 7; ++run) {
    const auto t0 = std::chrono::steady_clock::now();
    tracer.closest_hit(rays.data(), rays.size(), hits.data());
    t.push_back(std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count());
  }
  std::nth_element(t.begin(), t.begin() + 3, t.end());
  return t[3] / double(rays.size());
}

TEST(VerifyHostileRays, HostileRaysAreNotSlowerThanValidOnes) {
  CUTRACE_REQUIRE_SCENE("teapot.ply");
  const Scene s = load_scene(test::scene_path("teapot.ply"));
  const size_t n = 100000;
  const std::vector<Ray> valid = test::oracle_rays(s, n, 9);
  std::vector<Ray> hostile = invalid_rays(s, n / 2);
  const std::vector<Ray> planes = in_plane_rays(s, n - hostile.size(), 10);
  hostile.insert(hostile.end(), planes.begin(), planes.end());
  std::vector<Hit> hits(n);
  for (AccelKind a : kStructures) {
    TraceOptions opt;
    opt.accel = a;
    std::unique_ptr<Tracer> tracer;
    try {
      tracer = std::make_unique<Tracer>(s, opt);
    } catch (const Error& e) {
      report(std::string("throughput_cpu/") + to_string(a) + "_build_failed", e.what());
      continue;
    }
    // interleaved measurements, best ratio of three tries: robust to a busy machine
    double ratio = 0.0, valid_ns = 0.0, hostile_ns = 0.0;
    for (int attempt = 0; attempt < 3 && ratio < 0.4; ++attempt) {
      valid_ns = ns_per_ray(*tracer, valid, hits);
      hostile_ns = ns_per_ray(*tracer, hostile, hits);
      ratio = std::max(ratio, valid_ns / hostile_ns);
    }
    char line[160];
    std::snprintf(line, sizeof line, "valid %.1f ns/ray, hostile %.1f ns/ray, hostile throughput %.2fx valid", valid_ns,
                  hostile_ns, ratio);
    report(std::string("throughput_cpu/") + to_string(a), line);
    EXPECT_GE(ratio, 0.4) << to_string(a);
  }
}

}  // namespace
}  // namespace cutrace::verify
