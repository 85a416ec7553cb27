#pragma once
/// \file rebase.h
/// Far ray origins moved next to the scene before traversal (host and device).
///
/// A float triangle test works relative to the ray origin: the watertight test's v − org, and the
/// entry point org + dir·t of a grid walk, are rounded to about ε·D, D the distance from the
/// origin (ε = 2^-24). For a ray from much farther away than the scene is large — a 10^-8-sized
/// object seen from 10^-3 — that rounding exceeds the scene's own detail: the triangle test then
/// answers for a triangle shifted by ~ε·D, and structures that decide cells on the exact ray line
/// (the grids) disagree with brute force, which tests that shifted triangle.
///
/// So every query starts the same way (trace_ray in leaf.h, the brute-force mappings and the
/// wavefront stages): a ray whose entry into the scene box lies more than one box diagonal from
/// its origin is re-based — its origin moved along the ray to half a diagonal before the entry
/// (computed in double, rounded once) and its [tmin, tmax] shifted by that parameter s — traced,
/// and the hit distance shifted back (t = s + t'). The moved origin is as near the scene as the
/// origins the builders pad their cells for (src/builders/grid_builder.h), so every test is as
/// accurate as for a ray starting at the scene; the line itself moves by at most half an ulp of
/// the new origin's coordinates. All structures and backends re-base alike (one box, the
/// primitives' own, for all of them), so they keep answering the same for the same ray. Rays from
/// within a diagonal of the box, which includes every secondary ray spawned from a hit, are traced
/// as given.

#include <cmath>

#include "cutrace/core/bits.h"
#include "cutrace/geometry/box.h"

namespace cutrace {

/// The box rays are re-based against: the bounds of the scene's finite primitives.
struct RebaseFrame {
  Aabb box;            ///< empty (the default): nothing is re-based
  float reach = 0.f;   ///< the box diagonal

  /// The frame of box `b` (an empty box re-bases nothing).
  CT_HDI static RebaseFrame around(const Aabb& b) { return RebaseFrame{b, b.empty() ? 0.f : length(b.extent())}; }
};

/// The rare part of rebase_ray, out of line: on the GPU its double arithmetic would otherwise
/// raise the register count of every trace kernel for rays that almost never need it.
CT_HD CT_NOINLINE inline float rebase_far_ray(const RebaseFrame& f, Ray& ray, float len) {
  // The entry again, in double: the float one is off by ~ε × the distance, which for a ray 10^7
  // box sizes away is more than the box. Axes the ray does not move along passed the float test.
  double entry = 0.0;
  for (int a = 0; a < 3; ++a) {
    const double d = double(ray.dir[a]);
    if (d != 0.0) entry = fmax(entry, (double(d > 0.0 ? f.box.lo[a] : f.box.hi[a]) - double(ray.org[a])) / d);
  }
  // a float, so that t = t' + shift maps distances exactly (below); rounded down, so the new
  // origin stays before the box even where a float step of the shift exceeds the box (rays 10^7
  // box sizes away and more: their origin then lands up to ε × the distance before the box)
  const float shift = float_at_or_below(entry - 0.5 * double(f.reach) / double(len));
  if (!(shift > 0.f)) return 0.f;
  const double s = double(shift);
  ray.org = Vec3f(float(double(ray.org.x) + double(ray.dir.x) * s), float(double(ray.org.y) + double(ray.dir.y) * s),
                  float(double(ray.org.z) + double(ray.dir.z) * s));
  // nothing lies between the old origin and the new one: a tmin before the new origin becomes 0
  ray.tmin = fmaxf(float_at_or_above(double(ray.tmin) - s), 0.f);
  ray.tmax = float_at_or_below(double(ray.tmax) - s);
  return shift;
}

/// Re-bases `ray` (valid) when the entry of its line into f.box is more than one box diagonal
/// ahead of its origin: the origin moves to half a diagonal before the entry (in front of every box
/// the traversal tests, so box distances stay positive, as the conservative slab test needs). A
/// ray whose tmax ends before that point is moved too; its interval is then empty: a miss.
/// Returns the shift s to add to its hit distances (0 when the ray is left as given).
///
/// The shift depends on the origin and direction only, not on [tmin, tmax], so queries that walk
/// along a ray by raising tmin (counting, all hits) see the same re-based ray every time; and the
/// interval maps to the smallest float ≥ tmin − s and the largest ≤ tmax − s, so a re-based
/// distance t' is inside it exactly when t' + s is inside [tmin, tmax]: a hit at t is never found
/// again by a query whose tmin is the next float after t, and none in the interval is lost.
CT_HDI float rebase_ray(const RebaseFrame& f, Ray& ray) {
  const BoxRay br(ray);
  float t0, t1;
  if (!intersect_box(f.box, br, 0.f, INFINITY, &t0, &t1)) return 0.f;
  const float len = sqrtf(dot(ray.dir, ray.dir));
  if (!(t0 * len > f.reach)) return 0.f;
  return rebase_far_ray(f, ray, len);
}

/// `given` re-based as by rebase_ray when it is valid (as given otherwise), its shift in `*shift`:
/// for queries that read a ray more than once (the wavefront stages), each time alike.
CT_HDI Ray rebased(const RebaseFrame& f, const Ray& given, float* shift) {
  Ray r = given;
  *shift = ray_is_valid(r) ? rebase_ray(f, r) : 0.f;
  return r;
}

/// The re-based hit distance t' back on the ray as given (misses, t = inf, stay misses).
CT_HDI float unrebase_t(float t, float shift) { return shift == 0.f ? t : t + shift; }

}  // namespace cutrace
