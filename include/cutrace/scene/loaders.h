#pragma once
/// \file loaders.h
/// Scene loaders (host only). Each throws cutrace::Error naming the file, the line (where the
/// format has lines) and what was wrong; none returns a partly-filled scene.
/// Non-finite vertices are dropped with the triangles that use them and counted in Scene::stats.

#include <string>
#include <string_view>

#include "cutrace/scene/scene.h"

namespace cutrace {

/// How a scene file is read.
struct LoadOptions {
  /// Keep instancing (docs/instancing.md): glTF meshes used by several nodes, and JSON meshes
  /// with "instances", become Scene::meshes placed by Scene::instances instead of being copied
  /// into the one mesh (the default, the reference; also what the renderer traces).
  bool keep_instances = false;
};

/// Wavefront OBJ (+ MTL): v, vt, vn, f (polygons fan-triangulated; v, v/vt, v//vn, v/vt/vn;
/// negative indices relative), usemtl, mtllib. MTL: Kd, Ks, Ns, Ke, Ni, Tf, d, illum (3, 5: mirror;
/// 4, 6, 7: glass), map_Kd, map_Ke, norm, bump / map_bump (decoded into Scene::textures).
Scene load_obj(const std::string& path);
/// PLY, ASCII or binary (little/big endian): element vertex (x, y, z), element face
/// (vertex_indices / vertex_index list). Every declared count is checked against the file size
/// before anything is allocated.
Scene load_ply(const std::string& path);
/// glTF 2.0 (.gltf with external or data-URI buffers, .glb): triangle primitives of the default
/// scene's node tree with node transforms applied; metallic-roughness materials with their texture
/// maps, alpha modes, TEXCOORD_0, NORMAL and TANGENT (docs/scene_format.md).
Scene load_gltf(const std::string& path);
Scene load_gltf(const std::string& path, const LoadOptions& opt);
/// cutrace's JSON scene description (docs/scene_format.md): camera, lights, materials, meshes by
/// path (relative to the JSON file) with transforms, spheres.
Scene load_scene_json(const std::string& path);
Scene load_scene_json(const std::string& path, const LoadOptions& opt);
/// \name Loading from memory
/// The same loaders over a file's bytes already in memory (what the path versions do after reading
/// the file). `name` stands for the file in error messages ("scene.obj:12: ..."); `folder` is where
/// relative references resolve: OBJ `mtllib`, glTF buffer URIs (which must stay inside it) and the
/// JSON scene's mesh paths. The path versions pass the file's own folder.
/// @{
Scene load_obj_from_memory(std::string_view data, const std::string& name, const std::string& folder);
Scene load_ply_from_memory(std::string_view data, const std::string& name);
/// `data` is a .glb when it starts with the magic "glTF", else glTF JSON.
Scene load_gltf_from_memory(std::string_view data, const std::string& name, const std::string& folder,
                            const LoadOptions& opt = {});
Scene load_scene_json_from_memory(std::string_view data, const std::string& name, const std::string& folder,
                                  const LoadOptions& opt = {});
/// @}

/// Nesting of arrays and objects the JSON files cutrace reads may have (glTF, JSON scenes, views
/// files); real files stay below 20.
constexpr size_t kMaxJsonDepth = 128;

/// Throws Error("name:line: JSON nested deeper than N levels") when the JSON `text` nests arrays
/// and objects deeper than `max_depth`: a scan of the bytes (strings, their escapes and, with
/// `comments`, // and /* */ comments skipped) that neither recurses nor parses, for checking text
/// before code that recurses over JSON values (tinygltf's conversion, nlohmann's copies) sees it.
void check_json_depth(std::string_view text, const std::string& name, size_t max_depth = kMaxJsonDepth,
                      bool comments = false);

/// Dispatch on the extension: .obj .ply .gltf .glb .json; `demo` (no file) is the built-in scene.
Scene load_scene(const std::string& path);
/// The same with options (LoadOptions::keep_instances applies to .gltf, .glb and .json).
Scene load_scene(const std::string& path, const LoadOptions& opt);
/// The built-in demo: a Cornell-box-like room, a mirror sphere, a glass sphere and a triangle mesh
/// (a torus), with camera and light.
Scene demo_scene();

}  // namespace cutrace
