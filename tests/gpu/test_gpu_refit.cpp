// Moving geometry and the refinement of t on the GPU: update_vertices on a CUDA Tracer (the refit
// kernels of bvh and bvh-stackless, the host requantization of cwbvh, rebuilds of the others)
// equals brute force on the moved mesh, refit trees equal the CPU's, and the refined t of the GPU
// equals the CPU's bit for bit (the same double-precision function, no contraction). Every test
// skips without a CUDA device.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "cutrace/core/rng.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"
#include "oracle_rays.h"
#include "reference.h"
#include "test_util.h"

using namespace cutrace;

namespace {

/// A smooth wobble of `amp` (fraction of the scene's diagonal), phase `phase`.
std::vector<Vec3f> wobbled(const Scene& s, float amp, float phase) {
  const float diag = length(s.bounds().extent()), k = 6.2831853f * 3.f / diag;
  std::vector<Vec3f> p = s.positions;
  for (Vec3f& v : p) v = v + Vec3f(std::sin(k * v.y + phase), std::sin(k * v.z + phase), std::sin(k * v.x + phase)) * (amp * diag);
  return p;
}

TraceOptions gpu_options(AccelKind kind, BvhBuilder builder) {
  TraceOptions o;
  o.device = DeviceKind::Cuda;
  o.accel = kind;
  o.build.bvh_builder = builder;
  o.rebuild_ratio = std::numeric_limits<double>::infinity();
  return o;
}

}  // namespace

TEST(GpuRefit, EveryStructureEqualsBruteForceAfterUpdates) {
  if (!cuda_available()) GTEST_SKIP() << "no CUDA device";
  const Scene s = make_torus(Vec3f(0.f), 2.f, 0.6f, 256, 128);
  struct Case {
    AccelKind kind;
    BvhBuilder builder;
  };
  for (const Case c : {Case{AccelKind::Bvh, BvhBuilder::Sah}, Case{AccelKind::Bvh, BvhBuilder::Lbvh},
                       Case{AccelKind::BvhStackless, BvhBuilder::Ploc}, Case{AccelKind::Cwbvh, BvhBuilder::Sah},
                       Case{AccelKind::Cwbvh, BvhBuilder::Lbvh}, Case{AccelKind::Grid, BvhBuilder::Sah},
                       Case{AccelKind::KdTree, BvhBuilder::Sah}}) {
    SCOPED_TRACE(std::string(to_string(c.kind)) + "/" + to_string(c.builder));
    Tracer gpu(s, gpu_options(c.kind, c.builder));
    TraceOptions copt = gpu_options(c.kind, c.builder);
    copt.device = DeviceKind::Cpu;
    Tracer cpu(s, copt);
    for (int step = 1; step <= 2; ++step) {
      const std::vector<Vec3f> p = wobbled(s, 0.01f * float(step), float(step));
      const UpdateStats u = gpu.update_vertices(p.data(), p.size());
      cpu.update_vertices(p.data(), p.size());
      const bool refits = c.kind == AccelKind::Bvh || c.kind == AccelKind::BvhStackless || c.kind == AccelKind::Cwbvh;
      EXPECT_EQ(u.refit, refits);
      EXPECT_EQ(u.rebuilt, !refits);
      Scene m = s;
      m.positions = p;
      const std::vector<Ray> rays = test::oracle_rays(m, 20000, 40 + step);
      const test::Answers got = test::answers(gpu, rays);
      EXPECT_TRUE(test::matches(got, test::brute_force_reference(m, rays), rays)) << "step " << step;
      EXPECT_TRUE(test::matches(got, test::answers(cpu, rays), rays)) << "step " << step;
    }
  }
}

TEST(GpuRefit, DragonRefitTime) {
  if (!cuda_available()) GTEST_SKIP() << "no CUDA device";
  CUTRACE_REQUIRE_SCENE("dragon.ply");
  const Scene s = load_scene(test::scene_path("dragon.ply"));
  const std::vector<Vec3f> poses[2] = {wobbled(s, 0.005f, 0.f), wobbled(s, 0.005f, 1.f)};
  for (BvhBuilder b : {BvhBuilder::Sah, BvhBuilder::Lbvh}) {
    Tracer gpu(s, gpu_options(AccelKind::Bvh, b));
    std::vector<double> ms;
    for (int r = 0; r < 11; ++r) {
      const UpdateStats& u = gpu.update_vertices(poses[r & 1].data(), poses[r & 1].size());
      ASSERT_TRUE(u.refit);
      if (r > 0) ms.push_back(u.refit_ms);  // the first one also uploads the topology
    }
    std::sort(ms.begin(), ms.end());
    std::printf("refit of the Dragon (%u triangles, bvh/%s) on the GPU: median %.3f ms, min %.3f ms\n", s.num_triangles(),
                to_string(b), ms[ms.size() / 2], ms.front());
    RecordProperty(std::string("refit_ms_median_") + to_string(b), std::to_string(ms[ms.size() / 2]));
  }
}

TEST(GpuRefineT, RefinedTEqualsTheCpuBitForBit) {
  if (!cuda_available()) GTEST_SKIP() << "no CUDA device";
  Scene s;  // 3000 triangles in an 80-unit box
  Pcg32 rng(41);
  auto u = [&] { return rng.next_float(); };
  for (uint32_t t = 0; t < 3000; ++t) {
    const Vec3f c = Vec3f(u(), u(), u()) * 80.f - Vec3f(40.f);
    for (int k = 0; k < 3; ++k) s.positions.push_back(c + (Vec3f(u(), u(), u()) - Vec3f(0.5f)) * 2.f);
    for (uint32_t k = 0; k < 3; ++k) s.indices.push_back(3 * t + k);
  }
  s.tri_material.assign(s.num_triangles(), 0);
  const std::vector<Ray> rays = test::oracle_rays(s, 50000, 5);
  for (AccelKind kind : {AccelKind::Brute, AccelKind::Bvh, AccelKind::Cwbvh, AccelKind::KdTree}) {
    SCOPED_TRACE(to_string(kind));
    TraceOptions o;
    o.accel = kind;
    Tracer cpu(s, o);
    o.device = DeviceKind::Cuda;
    Tracer gpu(s, o);
    const std::vector<Hit> a = test::closest(cpu, rays), b = test::closest(gpu, rays);
    size_t hits = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      if (a[i].prim != b[i].prim) continue;  // a tie the two traversals broke differently
      hits += a[i].valid();
      EXPECT_EQ(a[i].t, b[i].t) << "ray " << i;
    }
    EXPECT_GT(hits, rays.size() / 10);
  }
}
