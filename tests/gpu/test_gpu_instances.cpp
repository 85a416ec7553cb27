// Two-level scenes on the GPU (accel/instances.h, src/trace/cuda/cuda_instances.cu): the CUDA
// kernel = the CPU backend's scalar instanced traversal (the same header code) for every structure
// the GPU takes, with per-ray masks and instance ids; update_instances = a fresh GPU Tracer and
// the CPU; the multi-hit walks (count, list, culling) = the CPU's; 1000 instances of a mesh fit in
// the memory of about one. Every test skips without a CUDA device.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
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

/// Closest hits with instance ids and any hits, per-ray masks.
struct Answers {
  std::vector<Hit> hits;
  std::vector<uint32_t> ids;
  std::vector<uint8_t> occ;
};
Answers answers(Tracer& t, const std::vector<Ray>& rays, const std::vector<uint32_t>& masks) {
  Answers a{std::vector<Hit>(rays.size()), std::vector<uint32_t>(rays.size()), std::vector<uint8_t>(rays.size())};
  t.closest_hit_instances(rays.data(), rays.size(), a.hits.data(), InstanceArrays{masks.data(), a.ids.data()});
  t.any_hit_instances(rays.data(), rays.size(), a.occ.data(), InstanceArrays{masks.data(), nullptr});
  return a;
}

TEST(GpuInstances, UpdateInstancesEqualsAFreshTracer) {
  CUTRACE_REQUIRE_GPU();
  const Scene s = knot_grid();
  Scene moved = s;
  std::vector<Transform3x4> transforms;
  std::vector<uint32_t> new_masks;
  for (size_t i = 0; i < s.instances.size(); ++i) {
    Transform3x4 t = s.instances[(i + 7) % s.instances.size()].transform;  // another instance's place
    transforms.push_back(t);
    new_masks.push_back(1u << ((i + 1) % 3));
    moved.instances[i].transform = t;
    moved.instances[i].mask = new_masks[i];
  }
  const std::vector<Ray> rays = test::oracle_rays(s.flattened(), 20000, 9);
  std::vector<uint32_t> masks(rays.size());
  for (size_t i = 0; i < rays.size(); ++i) masks[i] = uint32_t(i % 8);
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::BvhStackless, AccelKind::Cwbvh}) {
    TraceOptions gpu;
    gpu.accel = kind;
    gpu.device = DeviceKind::Cuda;
    Tracer t(s, gpu);
    const Answers before = answers(t, rays, masks);
    const UpdateStats& u = t.update_instances(transforms.data(), new_masks.data(), transforms.size());
    EXPECT_TRUE(u.rebuilt);
    Tracer fresh(moved, gpu);
    TraceOptions cpu = gpu;
    cpu.device = DeviceKind::Cpu;
    if (kind == AccelKind::Bvh) cpu.cpu_traversal = CpuTraversal::Scalar;
    Tracer host(moved, cpu);
    const Answers got = answers(t, rays, masks), want = answers(fresh, rays, masks), ref = answers(host, rays, masks);
    size_t differ = 0, changed = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      EXPECT_EQ(std::memcmp(&got.hits[i], &want.hits[i], sizeof(Hit)), 0) << to_string(kind) << " ray " << i;
      EXPECT_EQ(got.ids[i], want.ids[i]) << to_string(kind) << " ray " << i;
      EXPECT_EQ(got.occ[i], want.occ[i]) << to_string(kind) << " ray " << i;
      differ += !test::same_closest_hit(got.hits[i], ref.hits[i]) || got.occ[i] != ref.occ[i];
      changed += got.ids[i] != before.ids[i];
    }
    EXPECT_LE(differ, rays.size() / 2000) << to_string(kind);
    EXPECT_GT(changed, rays.size() / 10) << to_string(kind);
  }
}

TEST(GpuInstances, MultiHitQueriesEqualTheCpu) {
  CUTRACE_REQUIRE_GPU();
  const Scene s = knot_grid();
  const std::vector<Ray> rays = test::oracle_rays(s.flattened(), 20000, 4);
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::BvhStackless, AccelKind::Cwbvh}) {
    TraceOptions cpu;
    cpu.accel = kind;
    if (kind == AccelKind::Bvh) cpu.cpu_traversal = CpuTraversal::Scalar;
    TraceOptions gpu = cpu;
    gpu.device = DeviceKind::Cuda;
    gpu.cpu_traversal = CpuTraversal::Auto;
    Tracer a(s, cpu), b(s, gpu);
    for (bool cull : {false, true}) {
      std::vector<uint32_t> ca(rays.size()), cb(rays.size());
      a.count_hits(rays.data(), rays.size(), ca.data(), HitFilter{cull});
      b.count_hits(rays.data(), rays.size(), cb.data(), HitFilter{cull});
      std::vector<Hit> ha(rays.size()), hb(rays.size());
      a.closest_hit(rays.data(), rays.size(), ha.data(), HitFilter{cull});
      b.closest_hit(rays.data(), rays.size(), hb.data(), HitFilter{cull});
      std::vector<uint32_t> sa(rays.size() + 1), sb(rays.size() + 1);
      std::vector<ListedHit> la, lb;
      a.list_hits(rays.data(), rays.size(), sa.data(), [&](size_t m) { la.resize(m); return la.data(); }, HitFilter{cull});
      b.list_hits(rays.data(), rays.size(), sb.data(), [&](size_t m) { lb.resize(m); return lb.data(); }, HitFilter{cull});
      size_t differ = 0;
      for (size_t i = 0; i < rays.size(); ++i) differ += ca[i] != cb[i] || !test::same_closest_hit(ha[i], hb[i]);
      EXPECT_LE(differ, rays.size() / 1000) << to_string(kind) << (cull ? " culled" : "");
      size_t listed_wrong = 0;  // each ray's list holds its count of hits, in t order, the first its closest
      for (size_t i = 0; i < rays.size(); ++i) {
        listed_wrong += sb[i + 1] - sb[i] != cb[i];
        for (uint32_t k = sb[i]; k < sb[i + 1]; ++k) listed_wrong += lb[k].ray != i || (k > sb[i] && lb[k - 1].hit.t > lb[k].hit.t);
        if (sb[i + 1] > sb[i]) listed_wrong += lb[sb[i]].hit.prim != hb[i].prim;
      }
      EXPECT_EQ(listed_wrong, 0u) << to_string(kind) << (cull ? " culled" : "");
      uint64_t total = 0;
      for (uint32_t c : ca) total += c;
      EXPECT_GT(total, rays.size() / 2) << to_string(kind);
    }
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
