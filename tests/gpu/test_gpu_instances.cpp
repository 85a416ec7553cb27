// Two-level scenes on the GPU (accel/instances.h, src/trace/cuda/cuda_instances.cu): the CUDA
// kernel = the CPU backend's scalar instanced traversal (the same header code) for every structure
// the GPU takes, with per-ray masks and instance ids; 1000 instances of a mesh fit in the memory of
// about one. Every test skips without a CUDA device.
#include <gtest/gtest.h>

#include <cmath>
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

#define CUTRACE_REQUIRE_GPU()                                           \
  do {                                                                  \
    std::string why;                                                    \
    if (!cuda_available(&why)) GTEST_SKIP() << "no CUDA device: " << why; \
  } while (0)

/// 200 instances of the knot of tests/data with masks 1, 2, 4 in turn.
Scene knot_grid() {
  Scene s = make_instance_grid(load_scene(test::data_path("meshes/knot.ply")), 200, 5);
  for (size_t i = 0; i < s.instances.size(); ++i) s.instances[i].mask = 1u << (i % 3);
  return s;
}

TEST(GpuInstances, KernelEqualsTheCpuTraversal) {
  CUTRACE_REQUIRE_GPU();
  const Scene s = knot_grid();
  const std::vector<Ray> rays = test::oracle_rays(s.flattened(), 20000, 3);
  std::vector<uint32_t> masks(rays.size());
  for (size_t i = 0; i < rays.size(); ++i) masks[i] = uint32_t(i % 8);
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::BvhStackless, AccelKind::Cwbvh}) {
    TraceOptions cpu;
    cpu.accel = kind;
    if (kind == AccelKind::Bvh) cpu.cpu_traversal = CpuTraversal::Scalar;
    TraceOptions gpu = cpu;
    gpu.device = DeviceKind::Cuda;
    gpu.cpu_traversal = CpuTraversal::Auto;
    Tracer a(s, cpu), b(s, gpu);
    std::vector<Hit> ha(rays.size()), hb(rays.size());
    std::vector<uint32_t> ia(rays.size()), ib(rays.size(), 77u);
    std::vector<uint8_t> oa(rays.size()), ob(rays.size(), 9);
    a.closest_hit_instances(rays.data(), rays.size(), ha.data(), InstanceArrays{masks.data(), ia.data()});
    b.closest_hit_instances(rays.data(), rays.size(), hb.data(), InstanceArrays{masks.data(), ib.data()});
    a.any_hit_instances(rays.data(), rays.size(), oa.data(), InstanceArrays{masks.data(), nullptr});
    b.any_hit_instances(rays.data(), rays.size(), ob.data(), InstanceArrays{masks.data(), nullptr});
    size_t differ = 0, ids = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      differ += !test::same_closest_hit(ha[i], hb[i]) || oa[i] != ob[i];
      ids += ha[i].prim == hb[i].prim && ia[i] != ib[i];
    }
    // the same code without fma contraction: the same floats but for near-ties
    EXPECT_LE(differ, rays.size() / 2000) << to_string(kind);
    EXPECT_EQ(ids, 0u) << to_string(kind);
  }
}

TEST(GpuInstances, ThousandDragonsFitInTheMemoryOfOne) {
  CUTRACE_REQUIRE_GPU();
  CUTRACE_REQUIRE_SCENE("dragon.ply");
  const Scene dragon = load_scene(test::scene_path("dragon.ply"));
  TraceOptions gpu;
  gpu.device = DeviceKind::Cuda;
  gpu.accel = AccelKind::Bvh;
  Tracer one(dragon, gpu), many(make_instance_grid(dragon, 1000), gpu);
  EXPECT_LE(double(many.accel_bytes()), 1.1 * double(one.accel_bytes()));
}

}  // namespace
