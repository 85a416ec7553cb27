#pragma once
/// \file scene.h
/// The host-side scene every loader fills and every backend reads: one triangle mesh (vertex and
/// index arrays, a material per triangle), analytic spheres, materials, camera and lights.
/// Primitive ids: triangles 0..T-1 in index order, then spheres T..T+S-1.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "cutrace/accel/instances.h"
#include "cutrace/core/aabb.h"
#include "cutrace/geometry/sphere.h"
#include "cutrace/scene/camera.h"
#include "cutrace/scene/material.h"
#include "cutrace/scene/texture.h"

namespace cutrace {

/// What a loader dropped or repaired, so `cutrace info` can report it.
struct LoadStats {
  uint64_t nonfinite_vertices = 0;    ///< vertices with NaN/Inf coordinates
  uint64_t dropped_triangles = 0;     ///< triangles dropped because they used such a vertex
  uint64_t degenerate_triangles = 0;  ///< zero-area triangles (kept; they never hit)
  uint64_t polygons_triangulated = 0; ///< faces with more than 3 vertices, fan-triangulated
};

/// Throws cutrace::Error when a scene of `vertices` vertices, `triangles` triangles and `spheres`
/// spheres cannot be indexed with 32 bits: vertex indices below 2^32 - 1, primitive ids (triangles
/// then spheres) below 2^32 - 1 (UINT32_MAX marks "none").
void check_scene_counts(uint64_t vertices, uint64_t triangles, uint64_t spheres);

/// The inverse of `t` (computed in double, rounded to float). Throws cutrace::Error naming `what`
/// when an entry of `t` is not finite or the transform is singular to working precision:
/// |det| ≤ 2^-40 · |c0|·|c1|·|c2| (c the linear part's columns; 1 for any rotation and scaling,
/// 0 when a column is a combination of the others), or the inverse overflows float.
Transform3x4 inverse_transform(const Transform3x4& t, const std::string& what);

/// The float entries of a row-major 3×4 matrix given as 12 doubles (an error naming `what` for
/// a non-finite or out-of-float-range entry, or a singular matrix: inverse_transform's test).
Transform3x4 make_transform(const double (&rows)[12], const std::string& what);

struct Scene {
  std::vector<Vec3f> positions;         ///< vertex positions
  std::vector<uint32_t> indices;        ///< 3 per triangle, into positions
  std::vector<uint32_t> tri_material;   ///< one per triangle, into materials
  /// Shading normals per triangle corner (3 per triangle, as the file gave them: OBJ `vn`), or
  /// empty. A zero vector means "none for this corner": shading then uses the geometric normal.
  std::vector<Vec3f> normals;
  /// Texture coordinates per triangle corner (3 per triangle: glTF TEXCOORD_0, OBJ `vt`), or empty.
  /// Convention of glTF: (0, 0) is the top-left corner of the image (OBJ's v is flipped on load).
  std::vector<Vec2f> uvs;
  /// Tangents per triangle corner (3 per triangle: glTF TANGENT, xyz and the bitangent's sign w),
  /// or empty. A zero vector means "none": normal mapping then derives the tangent of the
  /// triangle from its texture coordinates.
  std::vector<Vec4f> tangents;
  TextureStore textures;  ///< the images the materials' texture slots index
  std::vector<Sphere> spheres;
  std::vector<uint32_t> sphere_material;  ///< one per sphere, into materials
  std::vector<Material> materials;
  std::vector<std::string> material_names;  ///< parallel to materials
  std::optional<Camera> camera;         ///< from the scene file, if it had one
  std::vector<PointLight> lights;
  std::vector<SpotLight> spot_lights;   ///< read by the path tracer (Whitted ignores them)
  std::vector<DirectionalLight> directional_lights;  ///< read by the path tracer (Whitted ignores them)
  Vec3f ambient{0.03f, 0.03f, 0.03f};   ///< ambient radiance added to diffuse surfaces
  Vec3f background{0.f, 0.f, 0.f};      ///< radiance of rays that escape
  LoadStats stats;
  /// Two-level scenes (docs/instancing.md): meshes stored once (triangles only, with their own
  /// materials; their cameras, lights and own instances are not used) and placed by `instances`
  /// (mesh index, object-to-world transform, visibility mask; instance id = position). A Tracer
  /// over a scene with instances traces them over one bottom-level structure per mesh; this
  /// scene's own geometry, if any, is then one more instance (id instances.size(), identity
  /// transform, every mask bit). flattened() copies them into one mesh instead.
  std::vector<Scene> meshes;
  std::vector<Instance> instances;

  uint32_t num_triangles() const { return static_cast<uint32_t>(indices.size() / 3); }
  uint32_t num_spheres() const { return static_cast<uint32_t>(spheres.size()); }
  uint32_t num_primitives() const { return num_triangles() + num_spheres(); }
  /// Bounds of the own geometry and of every instance (its mesh's box corners, placed).
  Aabb bounds() const;
  /// Index of a material named `name`, appending `m` under that name if there is none.
  uint32_t add_material(const std::string& name, const Material& m);
  /// Appends another scene's geometry, materials and lights, and its meshes and instances (used by scene files).
  /// Throws Error (check_scene_counts) when the merged scene would not fit 32-bit indices.
  void append(const Scene& other);
  /// Bytes held by geometry and materials (for `cutrace info`).
  size_t memory_bytes() const;
  /// Triangles as stored for tracing: vertices gathered, ids set (PackedTriangle).
  std::vector<struct PackedTriangle> packed_triangles() const;
  /// Every primitive as traversal reads it, in id order: triangles, then spheres.
  std::vector<struct PackedPrim> packed_primitives() const;
  /// Whether the scene has instances (a two-level scene).
  bool has_instances() const { return !instances.empty(); }
  /// The instances copied into one mesh, in instance order (vertices, and corner normals, mapped
  /// by each transform in double), then this scene's own geometry: the flattened scene's triangle
  /// ids are instance-major (instance 0's triangles first), the reference instanced tracing is
  /// tested against. Throws Error (check_instances, check_scene_counts) when it does not fit.
  Scene flattened() const;
  /// Throws Error unless every instance names an existing mesh and has a finite, invertible
  /// transform, and every mesh holds triangles only.
  void check_instances() const;
};

/// A camera that frames the scene's bounds from the +z side (used when the scene has none).
Camera default_camera(const Scene& scene);
/// Intensity of lights placed for a scene that has none: (0.18 · bounds diagonal)², so a
/// surface about a fifth of the scene away from the light receives irradiance ≈ 1.
float default_light_intensity(const Scene& scene);
/// Point lights for scenes that define none: one at the centroid of each emissive material's
/// triangles (nudged inwards; not for materials with an emissive map), else one above the scene's
/// centre and one at the camera.
std::vector<PointLight> default_lights(const Scene& scene, const Camera& cam);

}  // namespace cutrace
