#pragma once
/// \file winding_number.h
/// Generalized winding number of a triangle soup at a point (host and device): the signed solid
/// angle the triangles subtend, over 4π (Jacobson, Kavan & Sorkine-Hornung, "Robust Inside-Outside
/// Segmentation using Generalized Winding Numbers", SIGGRAPH 2013). It is 1 inside and 0 outside a
/// closed, outward-oriented mesh and degrades gracefully where the mesh has holes or overlaps,
/// so w > 1/2 is an inside test that needs no watertightness (ray parity does).
///
/// Hierarchical evaluation after Barill, Dickson, Schmidt, Levin & Jacobson, "Fast Winding
/// Numbers for Soups and Clouds" (SIGGRAPH 2018), first order: every BVH node keeps the
/// area-weighted normal sum of its triangles, their area-weighted centroid and a radius around it
/// that holds the node's primitives; a node whose centroid is farther than β radii from the point
/// counts as one dipole, n_sum·(c − p) / (4π |c − p|³); nearer nodes are opened, and the
/// triangles of the leaves reached are summed exactly (solid angle of a triangle: Van Oosterom &
/// Strackee, "The Solid Angle of a Plane Triangle", IEEE TBME 1983). β = ∞ is the exact sum.
/// Spheres are closed: they add exactly 1 inside and 0 outside (a far node's sphere adds 0).

#include <cmath>
#include <cstdint>
#include <vector>

#include "cutrace/accel/bvh.h"
#include "cutrace/geometry/primitive.h"

namespace cutrace {

/// A BVH node's far-field data (index = node index).
struct alignas(16) WindingNode {
  Vec3f center;       ///< area-weighted centroid of its triangles (box centre when it has none)
  float radius;       ///< every primitive of the node lies within this distance of center
  Vec3f area_normal;  ///< Σ over its triangles of ½ (v1 − v0) × (v2 − v0)
  float pad;
};
static_assert(sizeof(WindingNode) == 32, "two 16-byte words");

/// Signed solid angle of triangle (a, b, c) seen from p, over 4π (positive from behind an
/// outward, counter-clockwise face).
CT_HDI float triangle_winding(Vec3f p, Vec3f a, Vec3f b, Vec3f c) {
  const Vec3f x = a - p, y = b - p, z = c - p;
  const float lx = length(x), ly = length(y), lz = length(z);
  const float det = dot(x, cross(y, z));
  const float den = lx * ly * lz + dot(x, y) * lz + dot(y, z) * lx + dot(z, x) * ly;
  return atan2f(det, den) * (1.f / (2.f * 3.14159265358979f));
}

CT_HDI float prim_winding(const PackedPrim& pr, Vec3f p) {
  if (pr.kind == kPrimTriangle) return triangle_winding(p, pr.p0, pr.p1, pr.p2);
  const Vec3f d = p - pr.p0;
  return dot(d, d) < pr.p1.x * pr.p1.x ? 1.f : 0.f;
}

/// Winding number at p of the BVH's primitives with far-field nodes `wn` and accuracy β.
CT_HDI float bvh_winding_number(const BvhView& v, const WindingNode* wn, const PackedPrim* prims, Vec3f p, float beta) {
  if (v.num_nodes == 0 || !is_finite(p)) return 0.f;
  uint32_t stack[kBvhMaxDepth];
  uint32_t sp = 0, node = 0;
  float w = 0.f;
  for (;;) {
    const WindingNode f = wn[node];
    const Vec3f d = f.center - p;
    const float dist = length(d);
    const BvhNode n = v.nodes[node];
    if (dist > beta * f.radius) {
      w += dot(f.area_normal, d) / (4.f * 3.14159265358979f * dist * dist * dist);
    } else if (n.is_leaf()) {
      for (uint32_t i = n.a; i < n.a + n.count(); ++i) w += prim_winding(prims[i], p);
    } else {
      stack[sp++] = n.a;
      node = node + 1;
      continue;
    }
    if (sp == 0) return w;
    node = stack[--sp];
  }
}

/// The far-field data of every node of a depth-first BVH (children follow their parent, so one
/// pass from the last node to the first sees children before parents). Host.
inline std::vector<WindingNode> build_winding_nodes(const BvhView& v, const PackedPrim* prims) {
  std::vector<WindingNode> out(v.num_nodes);
  std::vector<double> area(v.num_nodes);
  for (uint32_t k = v.num_nodes; k-- > 0;) {
    const BvhNode& n = v.nodes[k];
    WindingNode& o = out[k];
    double an[3] = {0, 0, 0}, c[3] = {0, 0, 0}, a = 0.0;
    auto add = [&](Vec3f normal_sum, Vec3f centroid, double weight) {
      an[0] += normal_sum.x, an[1] += normal_sum.y, an[2] += normal_sum.z;
      c[0] += centroid.x * weight, c[1] += centroid.y * weight, c[2] += centroid.z * weight;
      a += weight;
    };
    if (n.is_leaf()) {
      for (uint32_t i = n.a; i < n.a + n.count(); ++i) {
        const PackedPrim& pr = prims[i];
        if (pr.kind != kPrimTriangle) continue;
        const Vec3f half = cross(pr.p1 - pr.p0, pr.p2 - pr.p0) * 0.5f;
        add(half, (pr.p0 + pr.p1 + pr.p2) * (1.f / 3.f), length(half));
      }
    } else {
      for (uint32_t ch : {k + 1, n.a}) add(out[ch].area_normal, out[ch].center, area[ch]);
    }
    area[k] = a;
    o.area_normal = Vec3f(float(an[0]), float(an[1]), float(an[2]));
    o.center = a > 0.0 ? Vec3f(float(c[0] / a), float(c[1] / a), float(c[2] / a)) : n.box().center();
    // radius: the farthest corner of the node's box (holds every primitive, spheres included)
    float r = 0.f;
    for (int corner = 0; corner < 8; ++corner) {
      const Vec3f q((corner & 1) ? n.hi.x : n.lo.x, (corner & 2) ? n.hi.y : n.lo.y, (corner & 4) ? n.hi.z : n.lo.z);
      r = fmaxf(r, length(q - o.center));
    }
    o.radius = r * (1.f + 1e-6f);
    o.pad = 0.f;
  }
  return out;
}

}  // namespace cutrace
