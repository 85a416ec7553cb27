#pragma once
/// \file instanced_hits.h
/// What the trace layer does with the hits of a two-level scene (accel/instances.h) after
/// traversal: t refined through the instance transforms (trace/refine_t.h's guarantee for
/// instanced hits) and, for the multi-hit walks (src/trace/walk.h), the flattened scene's ids and
/// back faces. Host and device.

#include <cmath>
#include <cstdint>

#include "cutrace/accel/instances.h"
#include "cutrace/trace/refine_t.h"

namespace cutrace {

/// What refine_instanced_hit_t reads: the instance records (in top-level leaf order) and where each
/// id sits among them, and every mesh's records (RefineView, indexed by InstanceRecord::mesh).
struct InstancesRefineView {
  const InstanceRecord* records = nullptr;
  const uint32_t* record_of_id = nullptr;  ///< instance id → index into records
  const RefineView* meshes = nullptr;
  uint32_t num_instances = 0;
};


/// Triangle p of instance record r placed in the world: its vertices mapped by the object-to-world
/// transform in double (not rounded to float). Returns the largest placed coordinate's magnitude.
CT_HDI float placed_triangle(const InstanceRecord& r, const PackedPrim& p, double (&w)[3][3]) {
  const Vec3f corners[3] = {p.p0, p.p1, p.p2};
  float magnitude = 0.f;
  for (int k = 0; k < 3; ++k)
    for (int c = 0; c < 3; ++c) {
      const float(&m)[4] = r.object_to_world.m[c];
      w[k][c] = double(m[0]) * corners[k].x + double(m[1]) * corners[k].y + double(m[2]) * corners[k].z + double(m[3]);
      magnitude = refine_larger(magnitude, float(fabs(w[k][c])));
    }
  return magnitude;
}

/// The record of hit h's primitive (an id within instance `instance`'s mesh), or null when h is
/// not a hit of a known instance and primitive.
CT_HDI const PackedPrim* hit_record(const InstancesRefineView& v, uint32_t instance, const Hit& h, const InstanceRecord** rec) {
  if (!h.valid() || instance >= v.num_instances) return nullptr;
  const InstanceRecord& r = v.records[v.record_of_id[instance]];
  const RefineView& mesh = v.meshes[r.mesh];
  if (h.prim >= mesh.num_prims) return nullptr;
  *rec = &r;
  return &mesh.prims[mesh.slot_of_id ? mesh.slot_of_id[h.prim] : h.prim];
}

/// refine_hit_t through an instance: the t of hit h (a triangle of instance `instance`'s mesh) of
/// the world-space `ray`, solved again in double against the triangle placed in the world — its
/// vertices mapped by the instance's object-to-world transform in double, not rounded to float —
/// so an instanced t carries the error of t as a flat scene's does (trace/refine_t.h), and within
/// that the exact t of the placed triangle. Only t changes; misses and spheres stay.
CT_HDI void refine_instanced_hit_t(const InstancesRefineView& v, const Ray& ray, uint32_t instance, Hit& h) {
  const InstanceRecord* r = nullptr;
  const PackedPrim* p = hit_record(v, instance, h, &r);
  if (!p || p->kind != kPrimTriangle) return;
  double w[3][3];
  const float magnitude = refine_larger(placed_triangle(*r, *p, w), max_abs_component(ray.org));
  const double o[3] = {ray.org.x, ray.org.y, ray.org.z}, d[3] = {ray.dir.x, ray.dir.y, ray.dir.z};
  take_refined_t(exact_hit_t(w[0], w[1], w[2], o, d), magnitude, ray, h);
}

/// What the multi-hit walks (src/trace/walk.h) read of a two-level scene. Their hits carry the
/// flattened scene's primitive ids (Scene::flattened: instance-major, so instance i's primitive k
/// is first_prim[i] + k, the scene's own geometry last, its spheres after its triangles).
struct InstancedSurfaces {
  InstancesRefineView instances;
  const uint32_t* first_prim = nullptr;  ///< num_instances + 1 entries: where each instance's ids start
  uint32_t num_prims = 0;                ///< first_prim[num_instances]: the flattened scene's primitives
};

/// Instance i and the id within its mesh of flattened primitive id `prim` (binary search of
/// first_prim); false for an id past the last.
CT_HDI bool split_flat_id(const InstancedSurfaces& s, uint32_t prim, uint32_t* instance, uint32_t* local) {
  if (prim >= s.num_prims) return false;
  uint32_t lo = 0, hi = s.instances.num_instances;  // first_prim[lo] <= prim < first_prim[hi]
  while (hi - lo > 1) {
    const uint32_t mid = lo + (hi - lo) / 2;
    if (s.first_prim[mid] <= prim) lo = mid;
    else hi = mid;
  }
  *instance = lo;
  *local = prim - s.first_prim[lo];
  return true;
}

/// accel/faces.h's back-face test for a hit with a flattened id: the placed triangle's
/// (v1 − v0) × (v2 − v0) (in double, as the flattened scene's normal is made) or a sphere's
/// outward normal points along the ray.
CT_HDI bool is_back_face(const InstancedSurfaces& s, const Ray& ray, const Hit& h) {
  uint32_t instance, local;
  if (!split_flat_id(s, h.prim, &instance, &local)) return false;
  Hit in = h;
  in.prim = local;
  const InstanceRecord* r = nullptr;
  const PackedPrim* p = hit_record(s.instances, instance, in, &r);
  if (!p) return false;
  if (p->kind != kPrimTriangle) {
    const Vec3f c = r->object_to_world.point(p->p0);
    return dot(ray_at(ray, h.t) - c, ray.dir) > 0.f;
  }
  double w[3][3];
  placed_triangle(*r, *p, w);
  const double e1[3] = {w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]};
  const double e2[3] = {w[2][0] - w[0][0], w[2][1] - w[0][1], w[2][2] - w[0][2]};
  const double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
  return n[0] * ray.dir.x + n[1] * ray.dir.y + n[2] * ray.dir.z > 0.0;
}

/// trace/refine_t.h's refinement for a hit with a flattened id (refine_instanced_hit_t).
CT_HDI void refine_hit_t(const InstancedSurfaces& s, const Ray& ray, Hit& h) {
  uint32_t instance, local;
  if (!h.valid() || !split_flat_id(s, h.prim, &instance, &local)) return;
  Hit in = h;
  in.prim = local;
  refine_instanced_hit_t(s.instances, ray, instance, in);
  h.t = in.t;
}

}  // namespace cutrace
