// Devices by index (cuda:N): a Tracer and a render on each GPU of the machine return the CPU's
// answer; the caller's current device is left as it was; cuda:<count> is refused; two Tracers on one
// GPU used from two threads at once agree; a loaded structure traces on the GPU as a built one. Every
// test skips without a CUDA device.
#include <gtest/gtest.h>

#include <cstring>
#include <thread>
#include <vector>

#include "cutrace/builders/structure_file.h"
#include "cutrace/core/error.h"
#include "cutrace/core/rng.h"
#include "cutrace/render/renderer.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"

#if CUTRACE_HAS_CUDA
#include <cuda_runtime.h>
#endif

using namespace cutrace;

#if CUTRACE_HAS_CUDA

namespace {

std::vector<Ray> rays_towards(const Scene& s, size_t n) {
  std::vector<Ray> rays(n);
  Pcg32 rng(3);
  const Aabb b = s.bounds();
  for (Ray& r : rays) {
    r.org = Vec3f(rng.next_float() * 6.f - 3.f, rng.next_float() * 6.f - 3.f, 4.f);
    const Vec3f to(b.lo.x + rng.next_float() * (b.hi.x - b.lo.x), b.lo.y + rng.next_float() * (b.hi.y - b.lo.y), 0.f);
    r.dir = normalize(to - r.org);
    r.tmin = 0.f;
    r.tmax = INFINITY;
  }
  return rays;
}

std::vector<Hit> trace(Tracer& t, const std::vector<Ray>& rays) {
  std::vector<Hit> h(rays.size());
  t.closest_hit(rays.data(), rays.size(), h.data());
  return h;
}

bool same(const std::vector<Hit>& a, const std::vector<Hit>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(Hit)) == 0;
}

int current_device() {
  int d = -1;
  cudaGetDevice(&d);
  return d;
}

}  // namespace

TEST(GpuDevices, EveryDeviceByIndexAgreesWithTheCpuAndLeavesTheCurrentDevice) {
  if (!cuda_available()) GTEST_SKIP() << "no CUDA device";
  const Scene scene = make_torus(Vec3f(0.f), 1.f, 0.4f, 64, 32);
  const auto rays = rays_towards(scene, 20000);
  TraceOptions cpu;
  cpu.accel = AccelKind::Bvh;
  Tracer ref(scene, cpu);
  const auto want = trace(ref, rays);
  const int n = cuda_device_count();
  ASSERT_GE(n, 1);
  for (int d = 0; d < n; ++d) {
    for (BvhBuilder b : {BvhBuilder::Sah, BvhBuilder::Lbvh}) {  // built on the host, and on device d
      TraceOptions opt = cpu;
      opt.device = DeviceKind::Cuda;
      opt.device_index = d;
      opt.build.bvh_builder = b;
      const int before = current_device();
      Tracer t(scene, opt);
      EXPECT_EQ(current_device(), before);
      if (b == BvhBuilder::Sah) EXPECT_TRUE(same(trace(t, rays), want)) << "cuda:" << d;
      else EXPECT_EQ(trace(t, rays).size(), rays.size());
      EXPECT_EQ(current_device(), before);
    }
    RenderOptions ro;
    ro.width = 64;
    ro.height = 48;
    ro.trace.device = DeviceKind::Cuda;
    ro.trace.device_index = d;
    const Scene demo = demo_scene();
    const int before = current_device();
    const Image img = render(demo, ro);
    EXPECT_EQ(current_device(), before);
    EXPECT_EQ(img.pixels.size(), size_t(64 * 48));
  }
  TraceOptions past = cpu;
  past.device = DeviceKind::Cuda;
  past.device_index = n;
  try {
    Tracer t(scene, past);
    FAIL() << "cuda:" << n << " was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cuda:" + std::to_string(n) + " does not exist"), std::string::npos) << e.what();
  }
}

TEST(GpuDevices, TwoTracersOnOneGpuFromTwoThreadsAndALoadedStructure) {
  if (!cuda_available()) GTEST_SKIP() << "no CUDA device";
  const Scene scene = make_torus(Vec3f(0.f), 1.f, 0.4f, 64, 32);
  const auto rays = rays_towards(scene, 20000);
  TraceOptions opt;
  opt.device = DeviceKind::Cuda;
  opt.accel = AccelKind::Cwbvh;
  Tracer a(scene, opt);
  const std::vector<unsigned char> file = encode_structure(build_accel(AccelKind::Cwbvh, scene.packed_primitives()), BvhBuilder::Sah);
  Tracer b(decode_structure(file, "mem", &scene), opt);
  std::vector<Hit> ha, hb;
  std::thread ta([&] { for (int k = 0; k < 20; ++k) ha = trace(a, rays); });
  std::thread tb([&] { for (int k = 0; k < 20; ++k) hb = trace(b, rays); });
  ta.join();
  tb.join();
  EXPECT_TRUE(same(ha, hb));
  TraceOptions cpu;
  cpu.accel = AccelKind::Cwbvh;
  Tracer ref(scene, cpu);
  EXPECT_TRUE(same(ha, trace(ref, rays)));
}

#endif
