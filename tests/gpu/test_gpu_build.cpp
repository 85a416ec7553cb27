// GPU BVH builds (builders/cuda/gpu_bvh_builder.cu): the LBVH and PLOC trees built on the GPU are
// the host builds of the same algorithm byte for byte (nodes, primitive order, and the wide BVH
// collapsed from them); Tracers that build on the GPU return what brute force returns; the Dragon
// build time is printed (not asserted). Every test skips without a CUDA device.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "cutrace/accel/structures.h"
#include "cutrace/builders/builder.h"
#include "cutrace/core/error.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/trace/tracer.h"
#include "oracle_rays.h"
#include "test_util.h"

#if CUTRACE_HAS_CUDA
#include "builders/bvh_builder.h"
#include "builders/cuda/gpu_bvh_builder.h"
#endif

using namespace cutrace;

#if CUTRACE_HAS_CUDA

namespace {

bool gpu_usable() { return cuda_available(); }

const BvhBuilder kLinear[] = {BvhBuilder::Lbvh, BvhBuilder::Ploc};

Scene triangles_from_boxes(const std::vector<Aabb>& boxes) {
  Scene s;
  s.add_material("default", Material{});
  for (const Aabb& b : boxes) {
    const uint32_t v = uint32_t(s.positions.size());
    s.positions.insert(s.positions.end(), {b.lo, Vec3f(b.hi.x, b.lo.y, b.lo.z), b.hi});
    s.indices.insert(s.indices.end(), {v, v + 1, v + 2});
    s.tri_material.push_back(0);
  }
  return s;
}

Scene load_case(const std::string& name) {
  std::vector<Aabb> boxes;
  if (name == "coincident") boxes.assign(100000, Aabb{Vec3f(1.f), Vec3f(1.5f)});
  if (name == "doubling-chain")  // PLOC builds a caterpillar here: the LBVH fallback
    for (int k = -60; k < 60; ++k) boxes.push_back(Aabb{Vec3f(std::ldexp(1.f, k), 0.f, 0.f), Vec3f(std::ldexp(1.f, k + 1))});
  if (name == "with-nan") {
    for (int i = 0; i < 5000; ++i) boxes.push_back(Aabb{Vec3f(float(i % 71), float(i / 71), 0.f), Vec3f(float(i % 71) + 1.f, float(i / 71) + 1.f, 1.f)});
    Scene s = triangles_from_boxes(boxes);
    for (size_t v = 0; v < s.positions.size(); v += 97) s.positions[v].y = NAN;
    return s;
  }
  if (!boxes.empty()) return triangles_from_boxes(boxes);
  return load_scene(test::scene_path(name));
}

class GpuBuildScene : public ::testing::TestWithParam<std::string> {};

}  // namespace

TEST_P(GpuBuildScene, GpuTreeIsTheHostTreeByteForByte) {
  if (!gpu_usable()) GTEST_SKIP() << "no CUDA device";
  CUTRACE_REQUIRE_SCENE_IF_SHARED(GetParam());
  const Scene s = load_case(GetParam());
  const auto prims = s.packed_primitives();
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::Cwbvh})  // the node layouts the GPU builds (bvh-stackless = bvh's)
    for (BvhBuilder b : kLinear) {
      SCOPED_TRACE(std::string(to_string(kind)) + "/" + to_string(b) + " on " + GetParam());
      BuildOptions opt;
      opt.bvh_builder = b;
      const BuiltAccel host = build_accel(kind, prims, opt);
      const cuda::DeviceBuiltAccel gpu = cuda::build_accel_on_device(kind, prims, opt);
      ASSERT_EQ(gpu.host.blob.size_bytes(), host.blob.size_bytes());
      EXPECT_EQ(std::memcmp(gpu.host.blob.data(), host.blob.data(), host.blob.size_bytes()), 0) << "nodes differ";
      ASSERT_EQ(gpu.host.prims.size(), host.prims.size());
      size_t order_diff = 0;
      for (size_t i = 0; i < host.prims.size(); ++i) order_diff += gpu.host.prims[i].id != host.prims[i].id;
      EXPECT_EQ(order_diff, 0u) << "primitive order differs";
      std::vector<PackedPrim> device_prims(gpu.prims.size());
      gpu.prims.download(device_prims.data(), device_prims.size());
      cuda::check(cudaDeviceSynchronize(), "download");
      EXPECT_EQ(std::memcmp(device_prims.data(), host.prims.data(), host.prims.size() * sizeof(PackedPrim)), 0)
          << "primitives reordered on the GPU differ";
      EXPECT_EQ(gpu.host.stats.sah_cost, host.stats.sah_cost);
      EXPECT_EQ(gpu.host.stats.depth, host.stats.depth);
      EXPECT_LE(gpu.host.stats.depth, kBvhMaxDepth);
      std::printf("[ gpu build] %-16s %-5s/%-4s %8zu prims: %8.3f ms on the GPU (%s), SAH %.2f, depth %u\n", GetParam().c_str(),
                  to_string(kind), to_string(b), prims.size(), gpu.host.stats.build_ms, gpu.host.stats.details.c_str(),
                  gpu.host.stats.sah_cost, gpu.host.stats.depth);
    }
}

INSTANTIATE_TEST_SUITE_P(Scenes, GpuBuildScene,
                         ::testing::Values("teapot.ply", "bunny.ply", "conference.ply", "sponza.ply", "dragon.ply",
                                           "cornell_box/CornellBox-Sphere.obj", "coincident", "doubling-chain", "with-nan"),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           std::string n = info.param;
                           for (char& ch : n)
                             if (!isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return n;
                         });

TEST(GpuBuild, TracersBuiltOnTheGpuMatchBruteForce) {
  if (!gpu_usable()) GTEST_SKIP() << "no CUDA device";
  for (const char* name : {"conference.ply", "dragon.ply", "sponza.ply"}) {
    CUTRACE_REQUIRE_SCENE(name);
    const Scene s = load_scene(test::scene_path(name));
    const auto rays = test::oracle_rays(s, 100000, 0xB1D);
    const test::Answers ref = test::brute_force_reference(s, rays, DeviceKind::Cuda);
    for (const StructureInfo& row : kStructureTable) {
      if (!row.binary_bvh) continue;
      for (BvhBuilder b : kLinear) {
        TraceOptions opt;
        opt.device = DeviceKind::Cuda;
        opt.accel = row.kind;
        opt.build.bvh_builder = b;
        Tracer gpu(s, opt);
        EXPECT_NE(gpu.build_stats().details.find("GPU"), std::string::npos) << gpu.build_stats().details;
        EXPECT_TRUE(test::matches(test::answers(gpu, rays), ref, rays)) << row.name << "/" << to_string(b) << " on " << name;
      }
    }
  }
}

// The target: the Dragon (871,414 triangles) built on the GPU in ≤ 5 ms. Printed, not
// asserted (timings depend on the card and its clocks).
TEST(GpuBuild, DragonBuildTime) {
  if (!gpu_usable()) GTEST_SKIP() << "no CUDA device";
  CUTRACE_REQUIRE_SCENE("dragon.ply");
  const Scene s = load_scene(test::scene_path("dragon.ply"));
  const auto prims = s.packed_primitives();
  const auto t0 = std::chrono::steady_clock::now();
  const BuiltAccel sah = build_accel(AccelKind::Bvh, prims);
  const double sah_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::printf("[ dragon   ] %zu triangles; host SAH build %.1f ms, SAH cost %.2f\n", prims.size(), sah_ms, sah.stats.sah_cost);
  cuda::DeviceBuffer<PackedPrim> d_prims = cuda::to_device(prims, "dragon");
  cuda::DeviceBuffer<PackedPrim> reordered(prims.size(), "dragon");
  for (BvhBuilder b : kLinear) {
    BuildOptions opt;
    opt.bvh_builder = b;
    std::vector<double> ms;
    cuda::DeviceBvh last;
    for (int run = 0; run < 11; ++run) {
      last = cuda::build_bvh_on_device(d_prims.get(), uint32_t(prims.size()), opt, reordered.get());
      ms.push_back(last.kernel_ms);
    }
    const double first = ms[0];
    ms.erase(ms.begin());
    std::sort(ms.begin(), ms.end());
    std::printf("[ dragon   ] %-4s GPU build: median %.3f ms, min %.3f, max %.3f over %zu builds (first %.3f ms); SAH cost %.2f, "
                "depth %u, %zu nodes%s (target: 5 ms on an H100) on %s\n",
                to_string(b), ms[ms.size() / 2], ms.front(), ms.back(), ms.size(), first, last.host.sah_cost, last.host.depth,
                last.host.nodes.size(), last.host.iterations ? (", " + std::to_string(last.host.iterations) + " PLOC iterations").c_str() : "",
                cuda_device_description().c_str());
  }
}

TEST(GpuBuild, SahIsAHostBuild) {
  if (!gpu_usable()) GTEST_SKIP() << "no CUDA device";
  CUTRACE_REQUIRE_SCENE("teapot.ply");
  const Scene s = load_scene(test::scene_path("teapot.ply"));
  BuildOptions opt;
  EXPECT_THROW(cuda::build_accel_on_device(AccelKind::Bvh, s.packed_primitives(), opt), Error);
  opt.bvh_builder = BvhBuilder::Ploc;
  EXPECT_THROW(cuda::build_accel_on_device(AccelKind::KdTree, s.packed_primitives(), opt), Error);
  const cuda::DeviceBuiltAccel empty = cuda::build_accel_on_device(AccelKind::Bvh, {}, opt);
  EXPECT_EQ(empty.host.stats.nodes, 0u);
}

#else

TEST(GpuBuild, NeedsTheCudaBackend) { GTEST_SKIP() << "built without CUDA"; }

#endif
