// The multi-hit walks and the point queries on the GPU equal their CPU answers (host and device
// arrays). Every test skips without a CUDA device.
#include <gtest/gtest.h>

#include <cuda_runtime.h>

#include <vector>

#include "cutrace/core/rng.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/point_queries.h"
#include "cutrace/trace/tracer.h"
#include "oracle_rays.h"

using namespace cutrace;

namespace {

Scene nested() {
  Scene s = make_icosphere(Vec3f(0.f), 2.f, 4);
  const Scene inner = make_icosphere(Vec3f(0.3f, 0.f, 0.f), 0.8f, 3);
  const uint32_t base = uint32_t(s.positions.size());
  s.positions.insert(s.positions.end(), inner.positions.begin(), inner.positions.end());
  for (uint32_t i : inner.indices) s.indices.push_back(base + i);
  s.tri_material.resize(s.num_triangles(), 0);
  s.spheres = {{Vec3f(3.f, 0.5f, 0.f), 0.5f}};
  s.sphere_material = {0};
  return s;
}

template <class T>
T* to_device(const std::vector<T>& v) {
  T* d = nullptr;
  EXPECT_EQ(cudaMalloc(&d, std::max<size_t>(1, v.size()) * sizeof(T)), cudaSuccess);
  cudaMemcpy(d, v.data(), v.size() * sizeof(T), cudaMemcpyHostToDevice);
  return d;
}
template <class T>
std::vector<T> to_host(const T* d, size_t n) {
  std::vector<T> v(n);
  cudaMemcpy(v.data(), d, n * sizeof(T), cudaMemcpyDeviceToHost);
  return v;
}

}  // namespace

TEST(GpuQueries, WalksEqualTheCpu) {
  if (!cuda_available()) GTEST_SKIP() << "no CUDA device";
  const Scene s = nested();
  const std::vector<Ray> rays = test::oracle_rays(s, 50000, 77);
  const size_t n = rays.size();
  TraceOptions copt;
  copt.accel = AccelKind::Bvh;
  Tracer cpu(s, copt);
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::Grid, AccelKind::KdTree, AccelKind::Cwbvh}) {
    TraceOptions gopt;
    gopt.device = DeviceKind::Cuda;
    gopt.accel = kind;
    Tracer gpu(s, gopt);
    for (bool cull : {false, true}) {
      SCOPED_TRACE(std::string(to_string(kind)) + (cull ? " culled" : ""));
      const HitFilter f{cull};
      std::vector<uint32_t> cc(n), gc(n), cs(n + 1), gs(n + 1);
      std::vector<ListedHit> cl, gl;
      std::vector<Hit> ch(n), gh(n);
      cpu.count_hits(rays.data(), n, cc.data(), f);
      gpu.count_hits(rays.data(), n, gc.data(), f);
      EXPECT_EQ(cc, gc);
      cpu.closest_hit(rays.data(), n, ch.data(), f);
      gpu.closest_hit(rays.data(), n, gh.data(), f);
      for (size_t i = 0; i < n; ++i) ASSERT_EQ(ch[i].prim, gh[i].prim) << i;
      cpu.list_hits(rays.data(), n, cs.data(), [&](size_t t) { cl.resize(t); return cl.data(); }, f);
      gpu.list_hits(rays.data(), n, gs.data(), [&](size_t t) { gl.resize(t); return gl.data(); }, f);
      ASSERT_EQ(cs, gs);
      ASSERT_EQ(cl.size(), gl.size());
      for (size_t k = 0; k < cl.size(); ++k) {
        ASSERT_EQ(cl[k].ray, gl[k].ray) << k;
        ASSERT_EQ(cl[k].hit.prim, gl[k].hit.prim) << k;
        ASSERT_EQ(cl[k].hit.t, gl[k].hit.t) << k;
      }
      // device arrays
      Ray* d_rays = to_device(rays);
      uint32_t* d_counts = nullptr;
      cudaMalloc(&d_counts, n * sizeof(uint32_t));
      gpu.count_hits_device(d_rays, n, d_counts, f);
      cudaDeviceSynchronize();
      EXPECT_EQ(to_host(d_counts, n), cc);
      uint32_t* d_splits = nullptr;
      cudaMalloc(&d_splits, (n + 1) * sizeof(uint32_t));
      ListedHit* d_list = nullptr;
      gpu.list_hits_device(d_rays, n, d_splits, [&](size_t t) {
        cudaMalloc(&d_list, std::max<size_t>(t, 1) * sizeof(ListedHit));
        return d_list;
      }, f);
      cudaDeviceSynchronize();
      EXPECT_EQ(to_host(d_splits, n + 1), cs);
      const std::vector<ListedHit> dl = to_host(d_list, cl.size());
      for (size_t k = 0; k < cl.size(); ++k) ASSERT_EQ(dl[k].hit.prim, cl[k].hit.prim) << k;
      cudaFree(d_rays);
      cudaFree(d_counts);
      cudaFree(d_splits);
      cudaFree(d_list);
    }
  }
}

TEST(GpuQueries, PointQueriesEqualTheCpu) {
  if (!cuda_available()) GTEST_SKIP() << "no CUDA device";
  const Scene s = nested();
  std::vector<Vec3f> pts(100000);
  Pcg32 rng(5);
  for (auto& p : pts) p = Vec3f(rng.next_float() * 8.f - 4.f, rng.next_float() * 8.f - 4.f, rng.next_float() * 8.f - 4.f);
  const size_t n = pts.size();
  PointQueries cpu(s);
  TraceOptions gopt;
  gopt.device = DeviceKind::Cuda;
  PointQueries gpu(s, gopt);
  std::vector<PointHit> ch(n), gh(n);
  cpu.closest_points(pts.data(), n, ch.data());
  gpu.closest_points(pts.data(), n, gh.data());
  for (size_t i = 0; i < n; ++i) {
    ASSERT_EQ(ch[i].prim, gh[i].prim) << i;
    ASSERT_EQ(ch[i].dist2, gh[i].dist2) << i;
  }
  std::vector<float> cw(n), gw(n);
  cpu.winding_numbers(pts.data(), n, cw.data());
  gpu.winding_numbers(pts.data(), n, gw.data());
  for (size_t i = 0; i < n; ++i) ASSERT_NEAR(cw[i], gw[i], 1e-5f) << i;  // atan2f may differ in the last ulps
  Vec3f* d_pts = to_device(pts);
  PointHit* d_hits = nullptr;
  cudaMalloc(&d_hits, n * sizeof(PointHit));
  gpu.closest_points_device(d_pts, n, d_hits);
  cudaDeviceSynchronize();
  const std::vector<PointHit> dh = to_host(d_hits, n);
  for (size_t i = 0; i < n; ++i) ASSERT_EQ(dh[i].prim, ch[i].prim) << i;
  cudaFree(d_pts);
  cudaFree(d_hits);
  // ray parity on the GPU tracer = on the CPU tracer
  Tracer ct(s), gt(s, gopt);
  std::vector<uint8_t> co(n), go(n);
  parity_occupancy(ct, pts.data(), n, 3, co.data());
  parity_occupancy(gt, pts.data(), n, 3, go.data());
  EXPECT_EQ(co, go);
}
