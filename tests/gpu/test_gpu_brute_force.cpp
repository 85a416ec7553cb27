// GPU tests: every thread mapping and triangle test returns what the CPU backend returns on the
// same rays; the GPU render matches the CPU render; out-of-memory is reported with numbers.
// Each test skips when no CUDA device is usable (CI has none); run them on a GPU machine.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "cutrace/accel/structures.h"
#include "cutrace/core/error.h"
#include "cutrace/core/rng.h"
#include "cutrace/render/renderer.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"
#include "test_util.h"

#if CUTRACE_HAS_CUDA
#include "cutrace/core/cuda/cuda_util.h"
#endif

using namespace cutrace;

namespace {

#define REQUIRE_GPU()                                             \
  do {                                                            \
    std::string why;                                              \
    if (!cuda_available(&why)) GTEST_SKIP() << "no CUDA device: " << why; \
  } while (0)

/// Rays from random points on a sphere around the scene towards random points inside it.
std::vector<Ray> rays_into(const Scene& s, size_t n, uint64_t seed) {
  const Aabb b = s.bounds();
  const Vec3f c = b.center();
  const float rad = 0.75f * length(b.extent());
  Pcg32 rng(seed);
  auto r = [&] { return rng.next_float() * 2.f - 1.f; };
  std::vector<Ray> rays(n);
  for (auto& ray : rays) {
    const Vec3f o = c + normalize(Vec3f(r(), r(), r())) * rad;
    const Vec3f t = c + Vec3f(r(), r(), r()) * (0.5f * length(b.extent()) * 0.5f);
    ray = Ray{o, 0.f, normalize(t - o), rng.next_float() < 0.25f ? 0.6f * rad : INFINITY};
  }
  return rays;
}

Scene mixed_scene() {
  Scene s = make_icosphere(Vec3f(0.f, 0.f, 0.f), 1.f, 4);
  s.append(make_torus(Vec3f(0.5f, 0.2f, 0.f), 1.2f, 0.3f, 48, 24));
  s.spheres.push_back({Vec3f(0.f, 1.5f, 0.f), 0.4f});
  s.sphere_material.push_back(0);
  s.spheres.push_back({Vec3f(-1.f, -1.f, 1.f), 0.5f});
  s.sphere_material.push_back(0);
  return s;
}

void compare_backends(const Scene& s, const std::vector<Ray>& rays, TriangleAlgo algo) {
  TraceOptions cpu_opt;
  cpu_opt.triangle = algo;
  Tracer cpu(s, cpu_opt);
  std::vector<Hit> ref(rays.size());
  std::vector<uint8_t> ref_occ(rays.size());
  cpu.closest_hit(rays.data(), rays.size(), ref.data());
  cpu.any_hit(rays.data(), rays.size(), ref_occ.data());
  for (BruteMapping m : {BruteMapping::RayPerThread, BruteMapping::SharedTriangles, BruteMapping::RayPerBlock}) {
    TraceOptions opt = cpu_opt;
    opt.device = DeviceKind::Cuda;
    opt.mapping = m;
    Tracer gpu(s, opt);
    std::vector<Hit> hits(rays.size(), Hit{-1.f, 12345u, -1.f, -1.f});  // poisoned
    std::vector<uint8_t> occ(rays.size(), 7);
    gpu.closest_hit(rays.data(), rays.size(), hits.data());
    gpu.any_hit(rays.data(), rays.size(), occ.data());
    size_t nhit = 0, mismatches = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      // same primitive and t, unless two hits lie within 1e-6 relative of each other (the GPU
      // contracts a*b+c into fma, so near-ties may resolve differently)
      const Hit& g = hits[i];
      const Hit& c = ref[i];
      bool ok;
      if (!c.valid() || !g.valid()) ok = g.prim == c.prim && std::isinf(g.t);
      else if (g.prim == c.prim) ok = std::fabs(g.t - c.t) <= 1e-5f * c.t;
      else ok = std::fabs(g.t - c.t) <= 1e-6f * c.t;
      if (!ok) ++mismatches;
      nhit += ref[i].valid();
      ASSERT_EQ(occ[i], ref_occ[i]) << "ray " << i << " mapping " << to_string(m);
    }
    EXPECT_EQ(mismatches, 0u) << "mapping " << to_string(m) << " algo " << to_string(algo);
    EXPECT_GT(nhit, rays.size() / 10);
  }
}

}  // namespace

TEST(Gpu, BruteForceMatchesCpuOnRandomRays) {
  REQUIRE_GPU();
  const Scene s = mixed_scene();
  const auto rays = rays_into(s, 20000, 3);
  for (TriangleAlgo a : {TriangleAlgo::Lecture, TriangleAlgo::MollerTrumbore, TriangleAlgo::Watertight}) compare_backends(s, rays, a);
}

TEST(Gpu, BruteForceMatchesCpuOnTeapot) {
  REQUIRE_GPU();
  CUTRACE_REQUIRE_SCENE("teapot.ply");
  const Scene s = load_scene(test::scene_path("teapot.ply"));
  compare_backends(s, rays_into(s, 20000, 5), TriangleAlgo::Watertight);
}

TEST(Gpu, RenderMatchesCpu) {
  REQUIRE_GPU();
  const Scene s = demo_scene();
  RenderOptions opt;
  opt.width = 96;
  opt.height = 72;
  const Image cpu = render(s, opt);
  opt.trace.device = DeviceKind::Cuda;
  RenderStats st;
  const Image gpu = render(s, opt, &st);
  EXPECT_GT(st.rays, 96u * 72u);
  double sum = 0.0;
  size_t bad = 0;
  for (size_t i = 0; i < cpu.pixels.size(); ++i) {
    const Vec3f d = vabs(cpu.pixels[i] - gpu.pixels[i]);
    sum += d.x + d.y + d.z;
    if (max_component(d) > 0.02f) ++bad;
  }
  EXPECT_LT(sum / (3.0 * cpu.pixels.size()), 1e-3);
  EXPECT_LE(bad, cpu.pixels.size() / 200);  // fma contraction may flip a few edge pixels
}

TEST(Gpu, DevicePointerQueries) {
  REQUIRE_GPU();
#if CUTRACE_HAS_CUDA
  const Scene s = mixed_scene();
  const auto rays = rays_into(s, 4096, 11);
  TraceOptions opt;
  opt.device = DeviceKind::Cuda;
  Tracer gpu(s, opt);
  std::vector<Hit> host_hits(rays.size());
  gpu.closest_hit(rays.data(), rays.size(), host_hits.data());
  auto d_rays = cuda::to_device(rays, "test rays");
  cuda::DeviceBuffer<Hit> d_hits(rays.size(), "test hits");
  gpu.closest_hit_device(d_rays.get(), rays.size(), d_hits.get());
  std::vector<Hit> hits(rays.size());
  d_hits.download(hits.data(), hits.size());
  cuda::check(cudaDeviceSynchronize(), "sync");
  for (size_t i = 0; i < rays.size(); ++i) ASSERT_EQ(hits[i].prim, host_hits[i].prim) << i;
#endif
}

TEST(Gpu, OutOfMemoryNamesNeededAndFreeBytes) {
  REQUIRE_GPU();
#if CUTRACE_HAS_CUDA
  try {
    cuda::DeviceBuffer<char> huge(size_t(1) << 50, "an impossible buffer");
    FAIL() << "expected OutOfMemoryError";
  } catch (const OutOfMemoryError& e) {
    EXPECT_EQ(e.needed_bytes, size_t(1) << 50);
    EXPECT_GT(e.free_bytes, 0u);
    EXPECT_NE(std::string(e.what()).find("bytes free"), std::string::npos);
  }
  // the device still works afterwards
  const Scene s = mixed_scene();
  TraceOptions opt;
  opt.device = DeviceKind::Cuda;
  Tracer gpu(s, opt);
  const auto rays = rays_into(s, 128, 1);
  std::vector<Hit> hits(rays.size());
  gpu.closest_hit(rays.data(), rays.size(), hits.data());
#endif
}

#if CUTRACE_HAS_CUDA
namespace {
size_t device_free_bytes() {
  size_t free_b = 0, total_b = 0;
  cuda::check(cudaMemGetInfo(&free_b, &total_b), "cudaMemGetInfo");
  return free_b;
}
}  // namespace
#endif

TEST(Gpu, ThousandBuildDestroyCyclesLeaveDeviceMemoryWhereItStarted) {
  REQUIRE_GPU();
#if CUTRACE_HAS_CUDA
  const Scene s = mixed_scene();
  const auto rays = rays_into(s, 2048, 21);
  std::vector<Hit> hits(rays.size());
  std::vector<uint8_t> occ(rays.size());
  const std::vector<AccelKind> kinds = structure_kinds();
  auto cycle = [&](int i) {
    TraceOptions opt;
    opt.device = DeviceKind::Cuda;
    opt.accel = kinds[i % kinds.size()];
    if (opt.accel == AccelKind::Bvh) opt.kernel = TraceKernel(i % 3);  // megakernel, persistent, wavefront
    Tracer gpu(s, opt);
    gpu.closest_hit(rays.data(), rays.size(), hits.data());
    gpu.any_hit(rays.data(), rays.size(), occ.data());
  };
  for (int i = 0; i < 21; ++i) cycle(i);  // first use of every kernel (module loading) before the baseline
  cuda::check(cudaDeviceSynchronize(), "sync");
  const size_t before = device_free_bytes();
  for (int i = 0; i < 1000; ++i) cycle(i);
  cuda::check(cudaDeviceSynchronize(), "sync");
  const size_t after = device_free_bytes();
  EXPECT_EQ(after, before) << "device memory free before " << before << " after 1000 cycles " << after;
#endif
}

TEST(Gpu, SceneLargerThanFreeMemoryFailsCleanlyAndASmallerOneWorks) {
  REQUIRE_GPU();
#if CUTRACE_HAS_CUDA
  // take all but 256 MiB of the device, then ask for a scene whose primitives alone need 288 MB
  const size_t keep = size_t(256) << 20;
  const size_t free0 = device_free_bytes();
  ASSERT_GT(free0, keep + (size_t(64) << 20));
  cuda::DeviceBuffer<char> hog(free0 - keep, "test: occupying the device");
  const Scene big = make_quad_grid(1733, 100.f);  // 6.0M triangles
  ASSERT_GT(big.num_triangles() * sizeof(PackedPrim), keep);
  const size_t free1 = device_free_bytes();
  for (AccelKind kind : {AccelKind::Brute, AccelKind::Bvh}) {
    TraceOptions opt;
    opt.device = DeviceKind::Cuda;
    opt.accel = kind;
    try {
      Tracer gpu(big, opt);
      FAIL() << "expected OutOfMemoryError for " << to_string(kind);
    } catch (const OutOfMemoryError& e) {
      EXPECT_GT(e.needed_bytes, 0u);
      EXPECT_GT(e.free_bytes, 0u);
      EXPECT_LT(e.free_bytes, keep + (size_t(16) << 20));
      EXPECT_NE(std::string(e.what()).find("bytes free"), std::string::npos) << e.what();
    }
    EXPECT_EQ(device_free_bytes(), free1) << "a failed build kept device memory (" << to_string(kind) << ")";
  }
  // a smaller scene works in the same process, with the same memory pressure
  const Scene s = mixed_scene();
  TraceOptions opt;
  opt.device = DeviceKind::Cuda;
  opt.accel = AccelKind::Bvh;
  {
    Tracer gpu(s, opt);
    const auto rays = rays_into(s, 1000, 5);
    std::vector<Hit> hits(rays.size());
    gpu.closest_hit(rays.data(), rays.size(), hits.data());
    size_t nhit = 0;
    for (const Hit& h : hits) nhit += h.valid();
    EXPECT_GT(nhit, 0u);
    // a query larger than free memory fails the same way, and the tracer still works afterwards
    const std::vector<Ray> many(size_t(12) << 20, rays[0]);  // 384 MB of rays
    std::vector<Hit> many_hits(many.size());
    EXPECT_THROW(gpu.closest_hit(many.data(), many.size(), many_hits.data()), OutOfMemoryError);
    gpu.closest_hit(rays.data(), rays.size(), hits.data());
    size_t nhit2 = 0;
    for (const Hit& h : hits) nhit2 += h.valid();
    EXPECT_EQ(nhit2, nhit);
  }
  EXPECT_EQ(device_free_bytes(), free1) << "the small scene's tracer did not free everything";
#endif
}
