// GPU oracle at full size: every structure on the GPU returns what brute force returns (on the
// GPU, itself checked against the CPU in test_gpu_brute_force.cpp), and the GPU traversal of a
// structure agrees with its CPU traversal. Renders with each structure match the brute-force render.
#include <gtest/gtest.h>

#include "cutrace/accel/structures.h"
#include "cutrace/core/error.h"
#include "cutrace/render/renderer.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"
#include "oracle_rays.h"
#include "test_util.h"

using namespace cutrace;

namespace {

bool gpu_usable() { return cuda_available(); }

Scene load_case(const std::string& name) {
  if (name == "sphere-far") return make_icosphere(Vec3f(148376.f, 1234.f, -223423.f), 1.f, 5);
  return load_scene(test::scene_path(name));
}

class GpuAccelOracle : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    if (!gpu_usable()) GTEST_SKIP() << "no CUDA device";
    CUTRACE_REQUIRE_SCENE_IF_SHARED(GetParam());
  }
};

TraceOptions cuda_options(AccelKind accel, TraceKernel kernel = TraceKernel::Megakernel) {
  TraceOptions opt;
  opt.device = DeviceKind::Cuda;
  opt.accel = accel;
  opt.kernel = kernel;
  return opt;
}

}  // namespace

TEST_P(GpuAccelOracle, MatchesBruteForce) {
  const Scene s = load_case(GetParam());
  const auto rays = test::oracle_rays(s, 100000, 0xBEEF);
  const test::Answers ref = test::brute_force_reference(s, rays, DeviceKind::Cuda);
  for (AccelKind kind : structure_kinds(/*with_brute=*/false)) {
    Tracer gpu(s, cuda_options(kind));
    const test::Answers got = test::answers(gpu, rays);
    TraceOptions cpu_opt = cuda_options(kind);
    cpu_opt.device = DeviceKind::Cpu;
    Tracer cpu(s, cpu_opt);
    EXPECT_TRUE(test::matches(got, ref, rays)) << to_string(kind) << " on " << GetParam();
    EXPECT_TRUE(test::matches(got.hits, test::closest(cpu, rays), rays)) << to_string(kind) << " GPU vs CPU on " << GetParam();
  }
}

TEST_P(GpuAccelOracle, KernelOrganisationsMatchBruteForce) {
  const Scene s = load_case(GetParam());
  const auto rays = test::oracle_rays(s, 100000, 0xFEED);
  const test::Answers ref = test::brute_force_reference(s, rays, DeviceKind::Cuda);
  for (const StructureInfo& row : kStructureTable)
    for (TraceKernel kernel : {TraceKernel::Persistent, TraceKernel::Wavefront}) {
      if (!(kernel == TraceKernel::Persistent ? row.persistent : row.wavefront)) continue;
      Tracer gpu(s, cuda_options(row.kind, kernel));
      for (int round = 0; round < 2; ++round)  // the second query reuses the backend's buffers
        EXPECT_TRUE(test::matches(test::answers(gpu, rays), ref, rays))
            << row.name << " " << to_string(kernel) << " on " << GetParam() << ", query " << round;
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
  CUTRACE_REQUIRE_SCENE("conference.ply");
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
  for (AccelKind kind : structure_kinds(/*with_brute=*/false)) {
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
  CUTRACE_REQUIRE_SCENE("teapot.ply");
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
