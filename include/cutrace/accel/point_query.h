#pragma once
/// \file point_query.h
/// Closest point of a primitive set to a query point, over the binary BVH of bvh.h (host and
/// device): a depth-first walk, nearer child first, that prunes every node whose box is farther
/// than the best point found so far (the search radius shrinks as better points are found).
///
/// The point on a triangle is found as in Ericson, "Real-Time Collision Detection" (2005),
/// §5.1.5: the Voronoi regions of the vertices, then of the edges, are tested with the dot products
/// of the edge vectors, and a point in none of them projects onto the face (barycentrics from the
/// same products). Spheres: the centre's direction to the query, at the radius.

#include <cstdint>

#include "cutrace/accel/bvh.h"
#include "cutrace/geometry/primitive.h"

namespace cutrace {

/// The closest point of a primitive: where, which, and its barycentrics.
struct PointHit {
  Vec3f point;               ///< on the surface
  uint32_t prim = kInvalidId;  ///< primitive id, kInvalidId while none was found
  float u = 0.f, v = 0.f;    ///< triangle: weights of vertices 1 and 2; sphere: as a ray hit's u, v
  float dist2 = INFINITY;    ///< squared distance to the query point
};

/// Closest point of triangle (a, b, c) to p; (u, v) are the weights of b and c.
CT_HDI Vec3f closest_point_on_triangle(Vec3f p, Vec3f a, Vec3f b, Vec3f c, float* u, float* v) {
  const Vec3f ab = b - a, ac = c - a, ap = p - a;
  const float d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0.f && d2 <= 0.f) {  // vertex a
    *u = 0.f, *v = 0.f;
    return a;
  }
  const Vec3f bp = p - b;
  const float d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0.f && d4 <= d3) {  // vertex b
    *u = 1.f, *v = 0.f;
    return b;
  }
  const float vc = d1 * d4 - d3 * d2;
  if (vc <= 0.f && d1 >= 0.f && d3 <= 0.f) {  // edge ab
    const float w = d1 / (d1 - d3);
    *u = w, *v = 0.f;
    return a + ab * w;
  }
  const Vec3f cp = p - c;
  const float d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0.f && d5 <= d6) {  // vertex c
    *u = 0.f, *v = 1.f;
    return c;
  }
  const float vb = d5 * d2 - d1 * d6;
  if (vb <= 0.f && d2 >= 0.f && d6 <= 0.f) {  // edge ac
    const float w = d2 / (d2 - d6);
    *u = 0.f, *v = w;
    return a + ac * w;
  }
  const float va = d3 * d6 - d5 * d4;
  if (va <= 0.f && (d4 - d3) >= 0.f && (d5 - d6) >= 0.f) {  // edge bc
    const float w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    *u = 1.f - w, *v = w;
    return b + (c - b) * w;
  }
  const float denom = va + vb + vc;
  if (!(denom > 0.f)) {  // degenerate (zero-area) triangle not caught above: its vertex a
    *u = 0.f, *v = 0.f;
    return a;
  }
  const float vv = vb / denom, ww = vc / denom;  // inside the face
  *u = vv, *v = ww;
  return a + ab * vv + ac * ww;
}

/// Closest point of a primitive to p (a sphere's centre itself maps to its top, +y).
CT_HDI Vec3f closest_point_on_prim(const PackedPrim& pr, Vec3f p, float* u, float* v) {
  if (pr.kind == kPrimTriangle) return closest_point_on_triangle(p, pr.p0, pr.p1, pr.p2, u, v);
  const float r = pr.p1.x;
  const Vec3f d = p - pr.p0;
  const float len = length(d);
  const Vec3f n = len > 0.f ? d * (1.f / len) : Vec3f(0.f, 1.f, 0.f);
  *u = (atan2f(n.z, n.x) + 3.14159265358979f) * (0.5f / 3.14159265358979f);  // as intersect_sphere
  *v = acosf(fminf(fmaxf(n.y, -1.f), 1.f)) * (1.f / 3.14159265358979f);
  return pr.p0 + n * r;
}

/// Squared distance from p to box b (0 inside).
CT_HDI float box_dist2(const Aabb& b, Vec3f p) {
  const Vec3f d = vmax(vmax(b.lo - p, p - b.hi), Vec3f(0.f));
  return dot(d, d);
}

/// Keeps the nearer of `best` and primitive `pr`'s closest point (ties: the lower id).
CT_HDI void test_closest_point(const PackedPrim& pr, Vec3f p, PointHit& best) {
  float u, v;
  const Vec3f q = closest_point_on_prim(pr, p, &u, &v);
  const Vec3f d = q - p;
  const float d2 = dot(d, d);
  if (d2 < best.dist2 || (d2 == best.dist2 && pr.id < best.prim)) best = PointHit{q, pr.id, u, v, d2};
}

/// The closest point of the BVH's primitives to p (prims: the BVH's reordered primitive array).
/// `best` may come in with a radius (dist2) to search within; prim stays kInvalidId when nothing is
/// within it. A non-finite p finds nothing.
CT_HDI void bvh_closest_point(const BvhView& v, const PackedPrim* prims, Vec3f p, PointHit& best) {
  if (v.num_nodes == 0 || !is_finite(p)) return;
  struct Entry {
    uint32_t node;
    float d2;
  };
  Entry stack[kBvhMaxDepth];
  uint32_t sp = 0;
  uint32_t node = 0;
  float d2 = box_dist2(v.nodes[0].box(), p);
  for (;;) {
    if (d2 <= best.dist2) {
      const BvhNode n = v.nodes[node];
      if (n.is_leaf()) {
        for (uint32_t i = n.a; i < n.a + n.count(); ++i) test_closest_point(prims[i], p, best);
      } else {
        const uint32_t l = node + 1, r = n.a;
        const float dl = box_dist2(v.nodes[l].box(), p), dr = box_dist2(v.nodes[r].box(), p);
        const bool left_first = dl <= dr;
        stack[sp++] = Entry{left_first ? r : l, left_first ? dr : dl};
        node = left_first ? l : r;
        d2 = left_first ? dl : dr;
        continue;
      }
    }
    if (sp == 0) return;
    const Entry e = stack[--sp];
    node = e.node;
    d2 = e.d2;
  }
}

}  // namespace cutrace
