// GPU oracle at full size: every structure on the GPU returns what brute force returns (on the
// GPU, itself checked against the CPU in test_gpu_brute_force.cpp), and the GPU traversal of a
// structure agrees with its CPU traversal. Renders with each structure match the brute-force render.
#include <gtest/gtest.h>

#include "cutrace/core/error.h"
#include "cutrace/render/renderer.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"
#include "oracle_rays.h"
#include "test_util.h"

using namespace cutrace;

namespace {

const AccelKind kStructures[] = {AccelKind::Grid, AccelKind::HGrid, AccelKind::Bvh, AccelKind::BvhStackless, AccelKind::KdTree,
                                 AccelKind::Cwbvh};

bool gpu_usable() { return cuda_available(); }

Scene load_case(const std::string& name) {
  if (name == "sphere-far") return make_icosphere(Vec3f(148376.f, 1234.f, -223423.f), 1.f, 5);
  return load_scene(test::scene_path(name));
}

class GpuAccelOracle : public ::testing::TestWithParam<std::string> {};

}  // namespace

TEST_P(GpuAccelOracle, MatchesBruteForce) {
  if (!gpu_usable()) GTEST_SKIP() << "no CUDA device";
  const Scene s = load_case(GetParam());
  const auto rays = test::oracle_rays(s, 100000, 0xBEEF);
  TraceOptions bopt;
  bopt.device = DeviceKind::Cuda;
  Tracer brute(s, bopt);
  std::vector<Hit> ref(rays.size());
  std::vector<uint8_t> ref_occ(rays.size());
  brute.closest_hit(rays.data(), rays.size(), ref.data());
  brute.any_hit(rays.data(), rays.size(), ref_occ.data());
  for (AccelKind kind : kStructures) {
    TraceOptions opt;
    opt.accel = kind;
    opt.device = DeviceKind::Cuda;
    Tracer gpu(s, opt);
    std::vector<Hit> hits(rays.size(), Hit{-1.f, 123u, 0.f, 0.f});
    std::vector<uint8_t> occ(rays.size(), 9);
    gpu.closest_hit(rays.data(), rays.size(), hits.data());
    gpu.any_hit(rays.data(), rays.size(), occ.data());
    opt.device = DeviceKind::Cpu;
    Tracer cpu(s, opt);
    std::vector<Hit> cpu_hits(rays.size());
    cpu.closest_hit(rays.data(), rays.size(), cpu_hits.data());
    size_t bad = 0, bad_occ = 0, bad_cpu = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      bad += !test::same_closest_hit(hits[i], ref[i]);
      bad_occ += occ[i] != ref_occ[i];
      bad_cpu += !test::same_closest_hit(hits[i], cpu_hits[i]);
    }
    EXPECT_EQ(bad, 0u) << to_string(kind) << " on " << GetParam();
    EXPECT_EQ(bad_occ, 0u) << to_string(kind) << " any-hit on " << GetParam();
    EXPECT_EQ(bad_cpu, 0u) << to_string(kind) << " GPU vs CPU on " << GetParam();
  }
}

TEST_P(GpuAccelOracle, KernelOrganisationsMatchBruteForce) {
  if (!gpu_usable()) GTEST_SKIP() << "no CUDA device";
  const Scene s = load_case(GetParam());
  const auto rays = test::oracle_rays(s, 100000, 0xFEED);
  TraceOptions bopt;
  bopt.device = DeviceKind::Cuda;
  Tracer brute(s, bopt);
  std::vector<Hit> ref(rays.size());
  std::vector<uint8_t> ref_occ(rays.size());
  brute.closest_hit(rays.data(), rays.size(), ref.data());
  brute.any_hit(rays.data(), rays.size(), ref_occ.data());
  struct Config {
    AccelKind accel;
    TraceKernel kernel;
  };
  const Config configs[] = {{AccelKind::Bvh, TraceKernel::Persistent}, {AccelKind::Cwbvh, TraceKernel::Persistent},
                            {AccelKind::KdTree, TraceKernel::Persistent}, {AccelKind::Bvh, TraceKernel::Wavefront}};
  for (const Config& c : configs) {
    TraceOptions opt;
    opt.accel = c.accel;
    opt.kernel = c.kernel;
    opt.device = DeviceKind::Cuda;
    Tracer gpu(s, opt);
    for (int round = 0; round < 2; ++round) {  // the second query reuses the backend's buffers
      std::vector<Hit> hits(rays.size(), Hit{-1.f, 123u, 0.f, 0.f});
      std::vector<uint8_t> occ(rays.size(), 9);
      gpu.closest_hit(rays.data(), rays.size(), hits.data());
      gpu.any_hit(rays.data(), rays.size(), occ.data());
      size_t bad = 0, bad_occ = 0;
      for (size_t i = 0; i < rays.size(); ++i) {
        bad += !test::same_closest_hit(hits[i], ref[i]);
        bad_occ += occ[i] != ref_occ[i];
      }
      EXPECT_EQ(bad, 0u) << to_string(c.accel) << " " << to_string(c.kernel) << " on " << GetParam();
      EXPECT_EQ(bad_occ, 0u) << to_string(c.accel) << " " << to_string(c.kernel) << " any-hit on " << GetParam();
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Scenes, GpuAccelOracle,
                         ::testing::Values("teapot.ply", "bunny.ply", "conference.ply", "sponza.ply", "dragon.ply", "sphere-far"),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           std::string n = info.param;
                           for (char& ch : n)
                             if (!isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return n;
                         });

TEST(GpuAccel, ConferenceRenderIsTheSameWithEveryStructure) {
  if (!gpu_usable()) GTEST_SKIP() << "no CUDA device";
  const Scene s = load_scene(test::scene_path("conference.ply"));
  RenderOptions opt;
  opt.width = 320;
  opt.height = 180;
  opt.trace.device = DeviceKind::Cuda;
  Camera cam;
  cam.eye = Vec3f(1500, 500, 500);
  cam.target = Vec3f(300, 100, -300);
  cam.vfov_deg = 60.f;
  opt.camera = cam;
  opt.lights = {{Vec3f(300, 600, -200), Vec3f(2e5f)}};
  opt.trace.accel = AccelKind::Brute;
  const Image ref = render(s, opt);
  for (AccelKind kind : kStructures) {
    opt.trace.accel = kind;
    const Image img = render(s, opt);
    size_t diff = 0;
    for (size_t i = 0; i < img.pixels.size(); ++i) diff += !(img.pixels[i].x == ref.pixels[i].x && img.pixels[i].y == ref.pixels[i].y &&
                                                             img.pixels[i].z == ref.pixels[i].z);
    EXPECT_LE(diff, img.pixels.size() / 2000) << to_string(kind);  // ties between coplanar triangles aside
  }
}

TEST(GpuAccel, TraversalStatisticsCountCycles) {
  if (!gpu_usable()) GTEST_SKIP() << "no CUDA device";
  const Scene s = load_scene(test::scene_path("teapot.ply"));
  const auto rays = test::oracle_rays(s, 20000, 3);
  TraceOptions opt;
  opt.device = DeviceKind::Cuda;
  opt.accel = AccelKind::Bvh;
  Tracer gpu(s, opt);
  std::vector<Hit> hits(rays.size());
  std::vector<TraversalStats> st(rays.size());
  gpu.closest_hit(rays.data(), rays.size(), hits.data(), st.data());
  double leaf = 0, total = 0;
  for (const auto& x : st) {
    EXPECT_LE(x.leaf_cycles, x.total_cycles);
    leaf += x.leaf_cycles;
    total += x.total_cycles;
  }
  EXPECT_GT(total, 0.0);
  EXPECT_GT(leaf, 0.0);
  EXPECT_LT(leaf, total);
}
