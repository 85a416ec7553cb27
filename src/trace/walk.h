#pragma once
// The multi-hit ray queries (closest or any hit with back-face culling, count, list), written once
// over an executor and compiled for both backends (CT_HD per-ray steps, no CUDA header).
//
// An executor provides
//   Ray* rays(n); Hit* hits(n); Hit* best(n); uint32_t* counts(n)   scratch in its memory space
//   void closest(const Ray*, n, Hit*)       the backend's closest-hit query
//   void for_each(n, f)                     f(i) for every i in [0, n) (f is a CT_HD lambda)
//   bool any_of(n, f)                       f(i) for every i; true when some f(i) returned true
//   uint64_t exclusive_scan(in, m, out)     out[j] = in[0] + … + in[j-1] for j < m; returns the sum
//   Faces faces()                           which way each primitive faces: FaceView (accel/faces.h),
//                                           or InstancedSurfaces (accel/instances.h) for a two-level
//                                           scene, whose hits carry the flattened scene's ids
//   const Refine* refine()                  what to refine t from (trace/refine_t.h: RefineView, or
//                                           InstancedSurfaces), or null when the Tracer does not refine
// (is_back_face and refine_hit_t are overloaded for both kinds.)
//
// The walks step along the traversal's own t (closest() does not refine it: stepping past a
// refined t could find the same hit again); the hits they return are refined at the end.
// Each query walks along every ray: after a closest-hit query the ray's tmin moves to the next
// float past the hit and the ray is queried again, until it misses. This is right for every
// structure and device (a structure whose leaves share primitives cannot report one twice), at
// one query per hit. Hits at exactly the same t (a ray through an edge shared by two triangles)
// are one hit: the lower primitive id, as hit_is_closer orders them.
#include <cmath>
#include <functional>
#include <string>

#include "cutrace/accel/faces.h"
#include "cutrace/trace/instanced_hits.h"
#include "cutrace/core/error.h"
#include "cutrace/trace/refine_t.h"
#include "cutrace/trace/tracer.h"

namespace cutrace::walk {

/// A ray whose walk has ended is marked with a NaN tmin: invalid, so later queries skip it at once.
CT_HDI bool ended(const Ray& ray) { return isnan(ray.tmin); }
CT_HDI void end(Ray& ray) { ray.tmin = NAN; }

/// Moves tmin to the next float past hit distance t; false (and the walk ended) when nothing is left.
CT_HDI bool advance_past(Ray& ray, float t) {
  const float next = nextafterf(fmaxf(t, ray.tmin), INFINITY);
  if (!(next <= ray.tmax) || isinf(next)) {
    end(ray);
    return false;
  }
  ray.tmin = next;
  return true;
}

/// Closest hit that is not a culled back face: culled hits move the ray on, anything else (a hit
/// or a miss) is the answer. True while the ray needs another query.
template <class Faces>
CT_HDI bool step_closest(const Faces& f, Ray& ray, const Hit& h, Hit& best) {
  if (ended(ray)) return false;
  if (h.valid() && is_back_face(f, ray, h)) return advance_past(ray, h.t);
  best = h;
  end(ray);
  return false;
}

/// Every hit along the ray: `counted` says whether this query's hit is one to report.
template <class Faces>
CT_HDI bool step_all(const Faces& f, Ray& ray, const Hit& h, bool cull, bool& counted) {
  counted = false;
  if (ended(ray)) return false;
  if (!h.valid()) {
    end(ray);
    return false;
  }
  counted = !(cull && is_back_face(f, ray, h));
  return advance_past(ray, h.t);
}

/// Insertion sort of one ray's listed hits by (t, id) (hit_is_closer); they come nearly sorted.
CT_HDI void sort_by_t(ListedHit* h, uint32_t m) {
  for (uint32_t i = 1; i < m; ++i) {
    const ListedHit x = h[i];
    uint32_t j = i;
    for (; j > 0 && hit_is_closer(x.hit.t, x.hit.prim, h[j - 1].hit); --j) h[j] = h[j - 1];
    h[j] = x;
  }
}

/// A working copy of the rays (the walk moves their tmin); invalid rays start ended.
template <class Exec>
Ray* copy_rays(Exec& ex, const Ray* given, size_t n) {
  Ray* rays = ex.rays(n);
  ex.for_each(n, [=] CT_HD(size_t i) {
    Ray r = given[i];
    if (!ray_is_valid(r)) end(r);
    rays[i] = r;
  });
  return rays;
}

/// Closest-hit queries until `step(i)` (run for every ray after each query) is false for all.
template <class Exec, class Step>
void run(Exec& ex, Ray* rays, Hit* hits, size_t n, Step step) {
  // each primitive can be hit at most twice along a ray (a sphere's two roots), and t grows
  const uint64_t limit = 2ull * ex.faces().num_prims + 2;
  for (uint64_t it = 0;; ++it) {
    ex.closest(rays, n, hits);
    if (!ex.any_of(n, step)) return;
    if (it >= limit) throw Error("internal error: the intersection walk did not end after " + std::to_string(it) + " queries");
  }
}

/// Nearest front-facing hit of each ray into out[i] (misses: miss_hit()).
template <class Exec>
void closest_culled(Exec& ex, const Ray* given, size_t n, Hit* out) {
  if (n == 0) return;
  Ray* rays = copy_rays(ex, given, n);
  Hit* hits = ex.hits(n);
  const auto f = ex.faces();
  ex.for_each(n, [=] CT_HD(size_t i) { out[i] = miss_hit(); });
  run(ex, rays, hits, n, [=] CT_HD(size_t i) -> bool { return step_closest(f, rays[i], hits[i], out[i]); });
  if (const auto* v = ex.refine()) {
    const auto view = *v;
    ex.for_each(n, [=] CT_HD(size_t i) { refine_hit_t(view, given[i], out[i]); });
  }
}

/// occluded[i] = 1 when ray i hits a front face.
template <class Exec>
void any_culled(Exec& ex, const Ray* given, size_t n, uint8_t* occluded) {
  if (n == 0) return;
  Hit* best = ex.best(n);
  closest_culled(ex, given, n, best);
  ex.for_each(n, [=] CT_HD(size_t i) { occluded[i] = best[i].valid() ? 1 : 0; });
}

/// counts[i] = hits of ray i (back faces left out with `cull`).
template <class Exec>
void count(Exec& ex, const Ray* given, size_t n, bool cull, uint32_t* counts) {
  if (n == 0) return;
  Ray* rays = copy_rays(ex, given, n);
  Hit* hits = ex.hits(n);
  const auto f = ex.faces();
  ex.for_each(n, [=] CT_HD(size_t i) { counts[i] = 0; });
  run(ex, rays, hits, n, [=] CT_HD(size_t i) -> bool {
    bool counted;
    const bool more = step_all(f, rays[i], hits[i], cull, counted);
    if (counted) ++counts[i];
    return more;
  });
}

/// Two walks: the first counts (→ splits, the CSR offsets, n + 1 entries), then allocate(total)
/// gives the array of the hits, and the second walk writes each hit at its ray's next slot, so
/// every ray's hits come in t order.
template <class Exec>
void list(Exec& ex, const Ray* given, size_t n, bool cull, uint32_t* splits,
          const std::function<ListedHit*(size_t)>& allocate) {
  uint32_t* counts = ex.counts(n + 1);
  ex.for_each(n + 1, [=] CT_HD(size_t i) { counts[i] = 0; });
  count(ex, given, n, cull, counts);
  const uint64_t total = ex.exclusive_scan(counts, n + 1, splits);
  if (total > 0xFFFFFFFFull) throw Error("list_hits: " + std::to_string(total) + " hits do not fit uint32 offsets");
  ListedHit* out = allocate(size_t(total));
  if (total == 0) return;
  Ray* rays = copy_rays(ex, given, n);
  Hit* hits = ex.hits(n);
  const auto f = ex.faces();
  uint32_t* cursor = counts;
  ex.for_each(n, [=] CT_HD(size_t i) { cursor[i] = splits[i]; });
  run(ex, rays, hits, n, [=] CT_HD(size_t i) -> bool {
    bool counted;
    const Hit h = hits[i];
    const bool more = step_all(f, rays[i], h, cull, counted);
    if (counted && cursor[i] < splits[i + 1]) out[cursor[i]++] = ListedHit{h, uint32_t(i)};
    return more;
  });
  if (const auto* v = ex.refine()) {
    const auto view = *v;
    ex.for_each(size_t(total), [=] CT_HD(size_t k) { refine_hit_t(view, given[out[k].ray], out[k].hit); });
    // hits closer together than the traversal's error may have swapped: each ray's back in t order
    ex.for_each(n, [=] CT_HD(size_t i) { sort_by_t(out + splits[i], splits[i + 1] - splits[i]); });
  }
}

}  // namespace cutrace::walk
