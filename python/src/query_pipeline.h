#pragma once
// The Python queries, written once over an executor and compiled for both backends (CT_HD code,
// no CUDA header): the caller's rays are read into cutrace's rays, the Tracer answers (its
// multi-hit queries — culling, count, list — are the engine's, src/trace/walk.h), and the hits
// are written in Open3D's layout. An executor provides
//   Ray* rays(n); Hit* hits(n); ListedHit* listed(n)   scratch in its memory space
//   void for_each(n, f)            f(i) for every i in [0, n)   (f is a CT_HD lambda)
//   Tracer& tracer(); void* stream(); bool on_device()
//   PrimTables tables()
#include <cmath>
#include <functional>
#include <string>

#include "cutrace/accel/faces.h"
#include "cutrace/core/error.h"
#include "queries.h"

namespace cutrace::py {

CT_HDI Ray make_ray(const RaysView& r, size_t i, float tmin, float tmax) {
  const float* p = r.data + int64_t(i) * r.ray_stride;
  const int64_t c = r.comp_stride;
  Ray ray;
  ray.org = Vec3f(p[0], p[c], p[2 * c]);
  ray.tmin = tmin;
  ray.dir = Vec3f(p[3 * c], p[4 * c], p[5 * c]);
  ray.tmax = tmax;
  return ray;
}

CT_HDI void write_closest(const PrimTables& tb, const Ray& ray, const Hit& h, const ClosestOut& o, size_t i) {
  const bool hit = h.valid();
  const Vec3f n = hit ? geometric_normal(tb.faces, h.prim, ray_at(ray, h.t)) : Vec3f();
  o.t[i] = hit ? h.t : INFINITY;
  o.geometry[i] = hit ? tb.geometry_id[h.prim] : kInvalidId;
  o.primitive[i] = hit ? tb.local_id[h.prim] : kInvalidId;
  o.uv[2 * i] = hit ? h.u : 0.f;
  o.uv[2 * i + 1] = hit ? h.v : 0.f;
  o.normal[3 * i] = n.x;
  o.normal[3 * i + 1] = n.y;
  o.normal[3 * i + 2] = n.z;
}

CT_HDI void write_list_entry(const PrimTables& tb, const Hit& h, const ListOut& o, size_t k, uint32_t ray_id) {
  o.ray[k] = ray_id;
  o.geometry[k] = tb.geometry_id[h.prim];
  o.primitive[k] = tb.local_id[h.prim];
  o.t[k] = h.t;
  o.uv[2 * k] = h.u;
  o.uv[2 * k + 1] = h.v;
}

// ---- the queries over an executor (host code that launches the per-ray steps above)

template <class Exec>
Ray* load_rays(Exec& ex, const RaysView& r, const QueryOptions& o) {
  Ray* rays = ex.rays(r.n);
  const float tmin = o.tnear, tmax = o.tfar;
  ex.for_each(r.n, [=] CT_HD(size_t i) { rays[i] = make_ray(r, i, tmin, tmax); });
  return rays;
}

template <class Exec>
void cast_rays(Exec& ex, const RaysView& r, const QueryOptions& o, const ClosestOut& out) {
  const size_t n = r.n;
  if (n == 0) return;
  Ray* rays = load_rays(ex, r, o);
  Hit* hits = ex.hits(n);
  const HitFilter f{o.cull_back_faces};
  if (ex.on_device()) ex.tracer().closest_hit_device(rays, n, hits, f, ex.stream());
  else ex.tracer().closest_hit(rays, n, hits, f);
  const PrimTables tb = ex.tables();
  ex.for_each(n, [=] CT_HD(size_t i) { write_closest(tb, rays[i], hits[i], out, i); });
}

template <class Exec>
void test_occlusions(Exec& ex, const RaysView& r, const QueryOptions& o, uint8_t* occluded) {
  const size_t n = r.n;
  if (n == 0) return;
  Ray* rays = load_rays(ex, r, o);
  const HitFilter f{o.cull_back_faces};
  if (ex.on_device()) ex.tracer().any_hit_device(rays, n, occluded, f, ex.stream());
  else ex.tracer().any_hit(rays, n, occluded, f);
}

/// counts: n int32 (the engine's uint32 counts, which stay far below 2^31: one per hit).
template <class Exec>
void count_intersections(Exec& ex, const RaysView& r, const QueryOptions& o, int32_t* counts) {
  const size_t n = r.n;
  if (n == 0) return;
  Ray* rays = load_rays(ex, r, o);
  uint32_t* c = reinterpret_cast<uint32_t*>(counts);
  const HitFilter f{o.cull_back_faces};
  if (ex.on_device()) ex.tracer().count_hits_device(rays, n, c, f, ex.stream());
  else ex.tracer().count_hits(rays, n, c, f);
}

/// The engine's list (splits, n + 1 offsets, are its CSR offsets as they are), then allocate(total)
/// for the block of the hits in Open3D's layout.
template <class Exec>
void list_intersections(Exec& ex, const RaysView& r, const QueryOptions& o, uint32_t* splits,
                        const std::function<uint8_t*(size_t)>& allocate) {
  const size_t n = r.n;
  Ray* rays = load_rays(ex, r, o);
  ListedHit* listed = nullptr;
  size_t total = 0;
  const auto scratch = [&](size_t m) {
    total = m;
    listed = ex.listed(m);
    return listed;
  };
  const HitFilter f{o.cull_back_faces};
  if (ex.on_device()) ex.tracer().list_hits_device(rays, n, splits, scratch, f, ex.stream());
  else ex.tracer().list_hits(rays, n, splits, scratch, f);
  const ListOut out = ListOut::at(allocate(total), total);
  const PrimTables tb = ex.tables();
  const ListedHit* l = listed;
  ex.for_each(total, [=] CT_HD(size_t k) { write_list_entry(tb, l[k].hit, out, k, l[k].ray); });
}

}  // namespace cutrace::py
