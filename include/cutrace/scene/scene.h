#pragma once
/// \file scene.h
/// The host-side scene every loader fills and every backend reads: one triangle mesh (vertex and
/// index arrays, a material per triangle), analytic spheres, materials, camera and lights.
/// Primitive ids: triangles 0..T-1 in index order, then spheres T..T+S-1.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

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

  uint32_t num_triangles() const { return static_cast<uint32_t>(indices.size() / 3); }
  uint32_t num_spheres() const { return static_cast<uint32_t>(spheres.size()); }
  uint32_t num_primitives() const { return num_triangles() + num_spheres(); }
  Aabb bounds() const;
  /// Index of a material named `name`, appending `m` under that name if there is none.
  uint32_t add_material(const std::string& name, const Material& m);
  /// Appends another scene's geometry, materials and lights (used by scene files).
  /// Throws Error (check_scene_counts) when the merged scene would not fit 32-bit indices.
  void append(const Scene& other);
  /// Bytes held by geometry and materials (for `cutrace info`).
  size_t memory_bytes() const;
  /// Triangles as stored for tracing: vertices gathered, ids set (PackedTriangle).
  std::vector<struct PackedTriangle> packed_triangles() const;
  /// Every primitive as traversal reads it, in id order: triangles, then spheres.
  std::vector<struct PackedPrim> packed_primitives() const;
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
