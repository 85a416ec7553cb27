#pragma once
/// \file instances.h
/// Two-level scenes (instancing), host and device: meshes stored once, each with its own
/// bottom-level structure, placed in the world by instances — a 3×4 affine transform, a visibility
/// mask and an id — over which a top-level binary BVH (bvh.h, built over the instances' world boxes)
/// is traversed. As in Embree's and OptiX's instancing (Wald et al., "Embree: A Kernel Framework
/// for Efficient CPU Ray Tracing", SIGGRAPH 2014, §4; the OptiX instance acceleration structures):
///
/// - the top-level traversal is Bvh::traverse with InstanceLeaf as its leaf functor; a leaf holds
///   instances, and for each one whose mask shares a bit with the ray's mask the leaf moves the ray
///   into the instance's object space (origin and direction by the inverse transform; the direction
///   is not normalised, so the ray parameter t is the same in both spaces and hits need no
///   conversion) and runs the mesh's own traversal (MeshLevel: trace_ray of any structure, or the
///   CPU's wide BVH) with the running hit distance as its tmax;
/// - a hit carries the instance id and the primitive id within the mesh (InstanceHit); ties (equal
///   t) go to the lower instance id, then to the lower primitive id, which is the order of the
///   flattened scene's primitive ids when instances are flattened in id order (Scene::flattened);
/// - far ray origins are re-based once in world space against the instances' box (rebase.h), and
///   again by the mesh's trace_ray against the mesh's own box in object space.
///
/// Results equal the flattened scene's up to rounding: there the world-space triangles (vertices
/// transformed, rounded to float) are intersected with the world-space ray, here the mesh's own
/// triangles with the transformed ray (rounded to float). Within one instance, the watertight
/// test's guarantee holds as for the mesh itself.

#include <cmath>
#include <cstdint>

#include "cutrace/accel/bvh.h"
#include "cutrace/accel/leaf.h"

namespace cutrace {

/// An affine map p ↦ M·(p, 1), M row-major 3×4 (rows: x', y', z'; columns 0..2 the linear part,
/// column 3 the translation).
struct Transform3x4 {
  float m[3][4] = {{1.f, 0.f, 0.f, 0.f}, {0.f, 1.f, 0.f, 0.f}, {0.f, 0.f, 1.f, 0.f}};

  /// The image of point p (translation applied).
  CT_HDI Vec3f point(const Vec3f& p) const {
    return Vec3f(m[0][0] * p.x + m[0][1] * p.y + m[0][2] * p.z + m[0][3], m[1][0] * p.x + m[1][1] * p.y + m[1][2] * p.z + m[1][3],
                 m[2][0] * p.x + m[2][1] * p.y + m[2][2] * p.z + m[2][3]);
  }
  /// The image of direction d (linear part only).
  CT_HDI Vec3f vector(const Vec3f& d) const {
    return Vec3f(m[0][0] * d.x + m[0][1] * d.y + m[0][2] * d.z, m[1][0] * d.x + m[1][1] * d.y + m[1][2] * d.z,
                 m[2][0] * d.x + m[2][1] * d.y + m[2][2] * d.z);
  }
};

/// One placement of a mesh (host description; Scene::instances, build_instances).
struct Instance {
  uint32_t mesh = 0;            ///< which mesh (Scene::meshes, or the meshes given to build_instances)
  Transform3x4 transform;       ///< object → world
  uint32_t mask = 0xFFFFFFFFu;  ///< visibility: a ray sees the instance when ray mask & mask ≠ 0
};

/// An instance as traversal reads it (in top-level leaf order).
struct alignas(16) InstanceRecord {
  Transform3x4 world_to_object;  ///< the inverse transform: what traversal applies to rays
  Transform3x4 object_to_world;  ///< the instance's transform (normals, points back in the world)
  uint32_t mesh;                 ///< index of the mesh's bottom level
  uint32_t mask;                 ///< visibility mask
  uint32_t id;                   ///< the instance id hits report
  uint32_t pad;
};
static_assert(sizeof(InstanceRecord) == 112, "seven 16-byte words");

/// The result of a query on a two-level scene: the hit (hit.prim is the primitive id within the
/// mesh) and the instance hit (kInvalidId on a miss).
struct InstanceHit {
  Hit hit;
  uint32_t instance;
};

/// A mesh's bottom level as the instance leaf runs it: any structure's View over the mesh's
/// primitives, traced by trace_ray (watertight test) with the mesh's own re-basing box.
template <class Accel>
struct MeshLevel {
  struct View {
    typename Accel::View accel;
    const PackedPrim* prims;
    RebaseFrame rebase;
  };
  template <bool AnyHit, bool Stats>
  CT_HDI static Hit trace(const View& v, const Ray& ray, TraversalStats* stats) {
    return trace_ray<Accel, TriangleAlgo::Watertight, AnyHit, Stats>(v.accel, v.prims, v.rebase, ray, stats);
  }
};

/// What a two-level query reads: the top-level BVH over the instances, the instance records in its
/// leaf order, the meshes' bottom levels (`Mesh::View`, indexed by InstanceRecord::mesh) and the
/// world-space re-basing box (the union of the instances' world boxes).
template <class Mesh>
struct InstancesView {
  BvhView top;
  const InstanceRecord* instances = nullptr;
  const typename Mesh::View* meshes = nullptr;
  RebaseFrame rebase;
};

/// `ray` moved into an instance's object space (same t parameter).
CT_HDI Ray object_ray(const InstanceRecord& r, const Ray& ray) {
  Ray o = ray;
  o.org = r.world_to_object.point(ray.org);
  o.dir = r.world_to_object.vector(ray.dir);
  return o;
}

/// The top-level leaf functor: a leaf's instances, each through its mesh's traversal (leaf.h's
/// interface: range and count_node; the top-level Bvh calls nothing else).
template <class Mesh, bool AnyHit, bool Stats>
struct InstanceLeaf {
  const InstancesView<Mesh>& v;
  Ray ray;
  uint32_t mask;
  uint32_t instance = kInvalidId;  ///< the instance of the running hit
  TraversalStats stats;

  CT_HDI InstanceLeaf(const InstancesView<Mesh>& view, const Ray& r, uint32_t ray_mask) : v(view), ray(r), mask(ray_mask) {}

  CT_HDI bool range(uint32_t begin, uint32_t end, Hit& hit) {
    bool found = false;
    for (uint32_t i = begin; i < end; ++i) {
      const InstanceRecord& r = v.instances[i];
      if ((r.mask & mask) == 0u) continue;
      Ray o = object_ray(r, ray);
      o.tmax = hit.t;
      TraversalStats s;
      const Hit h = Mesh::template trace<AnyHit, Stats>(v.meshes[r.mesh], o, Stats ? &s : nullptr);
      if (Stats) {
        stats.nodes += s.nodes;
        stats.prims += s.prims;
        stats.leaf_cycles += s.leaf_cycles;
      }
      // the mesh's best hit in [tmin, hit.t]; an equal t goes to the lower instance id
      if (h.valid() && (h.t < hit.t || (h.t == hit.t && r.id < instance))) {
        hit = h;
        instance = r.id;
        found = true;
        if (AnyHit) break;
      }
    }
    return found;
  }
  CT_HDI void count_node() {
    if (Stats) ++stats.nodes;
  }
};

/// One ray through a two-level scene (as trace_ray for one structure): validity, world-space
/// re-basing, the top-level BVH with InstanceLeaf, the miss convention. `ray_mask` selects the
/// instances the ray sees. `stats` (may be null) receives the counters of both levels.
template <class Mesh, bool AnyHit, bool Stats>
CT_HDI InstanceHit trace_instanced_ray(const InstancesView<Mesh>& v, const Ray& given, uint32_t ray_mask,
                                       TraversalStats* stats) {
  InstanceHit out{miss_hit(), kInvalidId};
  if (!ray_is_valid(given) || ray_mask == 0u) {
    if (Stats && stats) *stats = TraversalStats{};
    return out;
  }
  const uint64_t c0 = Stats ? device_clock() : 0;
  Ray ray = given;
  const float shift = rebase_ray(v.rebase, ray);
  Hit hit = miss_hit();
  hit.t = ray.tmax;
  InstanceLeaf<Mesh, AnyHit, Stats> leaf(v, ray, ray_mask);
  Bvh::traverse<AnyHit>(v.top, ray, leaf, hit);
  if (hit.valid()) {
    out.hit = hit;
    out.hit.t = unrebase_t(hit.t, shift);
    out.instance = leaf.instance;
  }
  if (Stats) leaf.stats.total_cycles = uint32_t(device_clock() - c0);
  if (Stats && stats) *stats = leaf.stats;
  return out;
}

}  // namespace cutrace
