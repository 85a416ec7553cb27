// cutrace::PointQueries: the point BVH built on the host, an engine per device; ray-parity
// occupancy over a Tracer.
#include "cutrace/trace/point_queries.h"

#include <cmath>
#include <string>
#include <vector>

#include "cutrace/core/error.h"
#include "cutrace/core/rng.h"
#include "trace/point_engine.h"

namespace cutrace {

PointQueries::PointQueries(const Scene& scene, const TraceOptions& opt) {
  if (scene.has_instances())
    throw Error("the point queries take flat scenes, not instances: pass Scene::flattened() (docs/instancing.md)");
  check_device(opt.device, opt.device_index);
  PointData data;
  BuildOptions build = opt.build;
  build.bvh_builder = BvhBuilder::Sah;
  data.bvh = build_accel(AccelKind::Bvh, scene.packed_primitives(), build);
  data.winding = build_winding_nodes(data.bvh.view_as<BvhView>(data.bvh.blob.data()), data.bvh.prims.data());
  engine_ = opt.device == DeviceKind::Cuda ? make_cuda_point_engine(std::move(data), opt.device_index)
                                           : make_cpu_point_engine(std::move(data), opt.threads);
}
PointQueries::~PointQueries() = default;

void PointQueries::closest_points(const Vec3f* p, size_t n, PointHit* out) {
  engine_->closest(p, n, out, false, nullptr, timing_);
}
void PointQueries::winding_numbers(const Vec3f* p, size_t n, float* out, float beta) {
  if (!(beta >= 1.f)) throw Error("the winding-number accuracy beta must be >= 1, got " + std::to_string(beta));
  engine_->winding(p, n, out, beta, false, nullptr, timing_);
}
void PointQueries::closest_points_device(const Vec3f* p, size_t n, PointHit* out, void* stream) {
  engine_->closest(p, n, out, true, stream, timing_);
}
void PointQueries::winding_numbers_device(const Vec3f* p, size_t n, float* out, float beta, void* stream) {
  if (!(beta >= 1.f)) throw Error("the winding-number accuracy beta must be >= 1, got " + std::to_string(beta));
  engine_->winding(p, n, out, beta, true, stream, timing_);
}
size_t PointQueries::bytes() const { return engine_->bytes(); }

void parity_occupancy(Tracer& tracer, const Vec3f* points, size_t n, uint32_t nsamples, uint8_t* out) {
  if (nsamples == 0 || nsamples % 2 == 0)
    throw Error("nsamples must be an odd number >= 1, got " + std::to_string(nsamples));
  if (n == 0) return;
  // the first direction is skew to the axes (axis-aligned meshes rarely put an edge on it); the
  // others are uniform on the sphere, from a fixed seed so that results repeat
  std::vector<Vec3f> dirs{normalize(Vec3f(0.5773f, 0.5779f, 0.5766f) + Vec3f(0.f, 0.0123f, 0.0457f))};
  Pcg32 rng(0x5eed);
  while (dirs.size() < nsamples) {
    const float z = 2.f * rng.next_float() - 1.f, phi = 6.2831853f * rng.next_float();
    const float s = std::sqrt(std::max(0.f, 1.f - z * z));
    dirs.push_back(Vec3f(s * std::cos(phi), s * std::sin(phi), z));
  }
  std::vector<Ray> rays(n * nsamples);
  for (size_t i = 0; i < n; ++i)
    for (uint32_t k = 0; k < nsamples; ++k) rays[i * nsamples + k] = Ray{points[i], 0.f, dirs[k], INFINITY};
  std::vector<uint32_t> counts(rays.size());
  tracer.count_hits(rays.data(), rays.size(), counts.data());
  for (size_t i = 0; i < n; ++i) {
    uint32_t odd = 0;
    for (uint32_t k = 0; k < nsamples; ++k) odd += counts[i * nsamples + k] & 1u;
    out[i] = odd * 2 > nsamples ? 1 : 0;
  }
}

const char* to_string(InsideTest t) { return t == InsideTest::Winding ? "winding" : "parity"; }
InsideTest parse_inside_test(const std::string& s) {
  if (s == "parity") return InsideTest::Parity;
  if (s == "winding") return InsideTest::Winding;
  throw Error("unknown inside test '" + s + "' (choose parity or winding)");
}

void distances(PointQueries& pq, const Vec3f* points, size_t n, float* out) {
  std::vector<PointHit> hits(n);
  pq.closest_points(points, n, hits.data());
  for (size_t i = 0; i < n; ++i) out[i] = std::sqrt(hits[i].dist2);
}

void inside(PointQueries& pq, Tracer& tracer, const Vec3f* points, size_t n, InsideTest test, uint32_t nsamples,
            uint8_t* out) {
  if (test == InsideTest::Parity) return parity_occupancy(tracer, points, n, nsamples, out);
  std::vector<float> w(n);
  pq.winding_numbers(points, n, w.data());
  for (size_t i = 0; i < n; ++i) out[i] = w[i] > 0.5f ? 1 : 0;
}

void signed_distances(PointQueries& pq, Tracer& tracer, const Vec3f* points, size_t n, InsideTest test,
                      uint32_t nsamples, float* out) {
  std::vector<uint8_t> in(n);
  inside(pq, tracer, points, n, test, nsamples, in.data());
  distances(pq, points, n, out);
  for (size_t i = 0; i < n; ++i)
    if (in[i]) out[i] = -out[i];
}

}  // namespace cutrace
