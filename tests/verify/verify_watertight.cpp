// Verify 1 — watertightness on every structure and backend (Woop, Benthin & Wald, JCGT 2013):
// rays from inside closed meshes never miss, near the origin and far from it, and rays aimed
// exactly at every vertex and edge midpoint of a quad grid never miss.
#include <cmath>

#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "inside_rays.h"
#include "test_util.h"
#include "verify_common.h"

namespace cutrace::verify {
namespace {

TEST(VerifySettings, RequestedDevicesAreUsable) {
  const char* scale = std::getenv("CUTRACE_VERIFY_SCALE");
  ASSERT_TRUE(!scale || std::string(scale) == "ci" || std::string(scale) == "full")
      << "CUTRACE_VERIFY_SCALE must be ci or full, not " << scale;
  std::vector<DeviceKind> req;
  ASSERT_NO_THROW(req = requested_devices());
  for (DeviceKind d : req) {
    std::string why;
    if (d == DeviceKind::Cuda) {
      EXPECT_TRUE(cuda_available(&why)) << "CUDA requested but not usable: " << why;
    }
  }
  report("scale", full_scale() ? "full" : "ci");
}

/// Shared scenes used only when closed (checked, and reported, by SharedMeshesClosedness).
const char* const kSharedMeshes[] = {"teapot.ply", "bunny.ply"};

TEST(VerifyWatertightMeshes, SharedMeshesClosedness) {
  for (const char* name : kSharedMeshes) {
    CUTRACE_REQUIRE_SCENE(name);
    const Scene s = load_scene(test::scene_path(name));
    report(std::string("closed_") + name, is_closed_manifold(s) ? "yes" : "no");
  }
  EXPECT_TRUE(is_closed_manifold(make_icosphere(Vec3f(0.f), 1.f, 3)));
  EXPECT_TRUE(is_closed_manifold(make_uv_sphere(Vec3f(0.f), 1.f, 32, 64, 0.05f)));
  EXPECT_FALSE(is_closed_manifold(make_quad_grid(4, 1.f)));
}

class VerifyWatertight : public ::testing::TestWithParam<test::Centre> {};

/// Closed test meshes about `center`, radius about 1 (so test::inside_ray starts inside them).
std::vector<std::pair<std::string, Scene>> closed_meshes(Vec3f center) {
  return {{"uv_sphere_jittered", make_uv_sphere(center, 1.f, 48, 96, 0.05f, 3)},
          {"icosphere", make_icosphere(center, 1.f, 5)}};
}

TEST_P(VerifyWatertight, RaysFromInsideNeverMiss) {
  const test::Centre& c = GetParam();
  const size_t n = sized(20000, 10000000);
  std::vector<Ray> rays(n);
  for (size_t i = 0; i < n; ++i) rays[i] = test::inside_ray(c.center, uint32_t(i));
  for (const auto& [name, mesh] : closed_meshes(c.center)) {
    ASSERT_TRUE(is_closed_manifold(mesh)) << name;
    for_each_tracer(mesh, kAllStructures, [&](Tracer& tracer, const std::string& who) {
      // brute force tests every triangle: a sample at full scale on the CPU
      const bool slow = tracer.options().accel == AccelKind::Brute && tracer.options().device == DeviceKind::Cpu;
      const std::vector<Ray> sample(rays.begin(), rays.begin() + std::min(n, slow ? size_t(20000) : n));
      const std::vector<Hit> hits = closest(tracer, sample);
      const std::vector<uint8_t> occ = occluded(tracer, sample);
      size_t misses = 0, any_misses = 0;
      for (size_t i = 0; i < sample.size(); ++i) {
        misses += !hits[i].valid();
        any_misses += !occ[i];
      }
      report("inside_" + name + "_" + c.name + "_" + who, std::to_string(misses) + " closest / " +
                                                             std::to_string(any_misses) + " any misses of " +
                                                             std::to_string(sample.size()));
      EXPECT_EQ(misses, 0u) << who << " " << name;
      EXPECT_EQ(any_misses, 0u) << who << " " << name;
    });
  }
}

INSTANTIATE_TEST_SUITE_P(Centres, VerifyWatertight, ::testing::ValuesIn(test::kCentres),
                         [](const ::testing::TestParamInfo<test::Centre>& p) { return std::string(p.param.name); });

/// make_quad_grid(256, 256): vertices and edge midpoints are the points (i/2, j/2) (every cell's
/// diagonal runs the same way); rays with dyadic directions from exact origins pass exactly
/// through them, so each must hit, at exactly the expected t.
TEST(VerifyWatertightMeshes, RaysAtEveryVertexAndEdgeMidpointOfAQuadGrid) {
  const uint32_t n = 256;
  const Scene grid = make_quad_grid(n, float(n));
  std::vector<Vec3f> dirs = {Vec3f(0.f, 0.f, -1.f), Vec3f(0.25f, -0.5f, -1.f), Vec3f(-0.125f, 0.75f, 1.f),
                             Vec3f(1.f, 0.5f, -0.25f)};
  if (full_scale())
    for (Vec3f d : std::vector<Vec3f>(dirs)) dirs.push_back(Vec3f(-d.x, d.y, -d.z));
  std::vector<Ray> rays;
  for (uint32_t j = 0; j <= 2 * n; ++j)
    for (uint32_t i = 0; i <= 2 * n; ++i)
      for (Vec3f d : dirs) {
        const Vec3f p(0.5f * float(i), 0.5f * float(j), 0.f);
        rays.push_back(Ray{p - d * 8.f, 0.f, d, INFINITY});
      }
  for_each_tracer(grid, kStructures, [&](Tracer& tracer, const std::string& who) {
    const std::vector<Hit> hits = closest(tracer, rays);
    const std::vector<uint8_t> occ = occluded(tracer, rays);
    size_t misses = 0, any_misses = 0, wrong_t = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      misses += !hits[i].valid();
      any_misses += !occ[i];
      wrong_t += hits[i].valid() && std::fabs(hits[i].t - 8.f) > 1e-5f;
    }
    report("quad_grid_targets_" + who, std::to_string(misses) + " closest / " + std::to_string(any_misses) +
                                           " any misses of " + std::to_string(rays.size()));
    EXPECT_EQ(misses, 0u) << who;
    EXPECT_EQ(any_misses, 0u) << who;
    EXPECT_EQ(wrong_t, 0u) << who;
  });
}

}  // namespace
}  // namespace cutrace::verify
