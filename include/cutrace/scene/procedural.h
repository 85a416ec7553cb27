#pragma once
/// \file procedural.h
/// Procedural triangle meshes (host only): closed meshes for watertightness tests, the demo
/// scene's mesh, and grids for edge/vertex tests. Each returns a Scene with one material
/// ("default") unless stated; triangles are wound counter-clockwise seen from outside.

#include <cstdint>

#include "cutrace/scene/scene.h"

namespace cutrace {

/// Closed UV sphere: `rings` ≥ 2 latitude bands, `segments` ≥ 3 longitudes, poles shared.
/// When `jitter` > 0 every vertex is moved radially by up to jitter·radius (seeded), keeping it closed.
Scene make_uv_sphere(Vec3f center, float radius, uint32_t rings, uint32_t segments, float jitter = 0.f,
                     uint64_t seed = 1);
/// Closed icosphere: the icosahedron subdivided `levels` times, vertices projected to the sphere,
/// shared vertices merged (so the mesh is closed and manifold).
Scene make_icosphere(Vec3f center, float radius, uint32_t levels);
/// Closed torus about the y axis: major radius R, minor radius r.
Scene make_torus(Vec3f center, float major_radius, float minor_radius, uint32_t major_segments,
                 uint32_t minor_segments);
/// n×n grid of quads (2 triangles each) in the z = 0 plane spanning [0, size]², vertices shared.
Scene make_quad_grid(uint32_t n, float size);
/// A two-level scene of `count` instances of `mesh`'s triangles (its own materials kept): a square
/// grid in the x–y plane, ⌈√count⌉ cells a side, 0.6 × the mesh's box diagonal apart (neighbours may overlap), each
/// instance turned about a random axis, scaled by 0.8 .. 1.2 and moved by up to ±0.25 diagonal in
/// z (seeded; `cutrace bench --instances`). Throws Error for a mesh without triangles or spheres.
Scene make_instance_grid(const Scene& mesh, uint32_t count, uint64_t seed = 1);

}  // namespace cutrace
