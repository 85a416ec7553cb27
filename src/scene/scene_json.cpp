// cutrace's JSON scene description (docs/scene_format.md) and load_scene's dispatch on the file
// extension. Every key is checked: unknown keys and wrong types are errors naming the key path.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>

#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/scene/loaders.h"
#include "scene/loader_util.h"

namespace cutrace {
namespace {

using json = nlohmann::ordered_json;  // keeps the file's order of keys (materials, error order)

using FileLoader = Scene (*)(const std::string&);

/// The loader for a mesh file extension (lower case, with dot); null for any other.
FileLoader mesh_loader(const std::string& ext) {
  if (ext == ".obj") return &load_obj;
  if (ext == ".ply") return &load_ply;
  if (ext == ".gltf" || ext == ".glb") return &load_gltf;
  return nullptr;
}

/// "file:line:column: JSON syntax error: what" from nlohmann's byte offset (1-based, the byte
/// at which the parser stopped).
Error syntax_error(const std::string& path, std::string_view text, const json::parse_error& e) {
  const size_t offset = std::min<size_t>(e.byte > 0 ? e.byte - 1 : 0, text.size());
  const size_t line = 1 + static_cast<size_t>(std::count(text.begin(), text.begin() + long(offset), '\n'));
  const size_t newline = offset == 0 ? std::string::npos : text.rfind('\n', offset - 1);
  const size_t column = newline == std::string::npos ? offset + 1 : offset - newline;
  // nlohmann's text repeats the position: keep what follows "... column N: "
  std::string what = e.what();
  const size_t col = what.find("column ");
  const size_t colon = col == std::string::npos ? std::string::npos : what.find(": ", col);
  if (colon != std::string::npos) what = what.substr(colon + 2);
  return Error(path + ":" + std::to_string(line) + ":" + std::to_string(column) + ": JSON syntax error: " + what);
}

/// "file:line:column: JSON error: what" for the other errors nlohmann's parser throws (a number
/// too large for a double: "number overflow parsing '1e999'"), placed at the first occurrence of
/// the quoted token where the message has one.
Error number_error(const std::string& path, std::string_view text, const json::exception& e) {
  std::string what = e.what();
  const size_t bracket = what.find("] ");
  if (what.rfind("[json.exception.", 0) == 0 && bracket != std::string::npos) what = what.substr(bracket + 2);
  const size_t q1 = what.find('\''), q2 = q1 == std::string::npos ? q1 : what.find('\'', q1 + 1);
  const size_t at = q2 == std::string::npos || q2 == q1 + 1 ? std::string::npos : text.find(what.substr(q1 + 1, q2 - q1 - 1));
  if (at == std::string::npos) return Error(path, 0, "JSON error: " + what);
  const size_t line = 1 + static_cast<size_t>(std::count(text.begin(), text.begin() + long(at), '\n'));
  const size_t newline = at == 0 ? std::string::npos : text.rfind('\n', at - 1);
  const size_t column = newline == std::string::npos ? at + 1 : at - newline;
  return Error(path + ":" + std::to_string(line) + ":" + std::to_string(column) + ": JSON error: " + what);
}

class JsonSceneReader {
 public:
  JsonSceneReader(const std::string& name, const std::string& folder, const LoadOptions& opt)
      : path_(name), folder_(folder), keep_instances_(opt.keep_instances) {}

  Scene read(std::string_view text) {
    check_json_depth(text, path_, kMaxJsonDepth, /*comments=*/true);
    json root;
    try {
      root = json::parse(text, nullptr, true, /*ignore_comments=*/true);
    } catch (const json::parse_error& e) {
      throw syntax_error(path_, text, e);
    } catch (const json::exception& e) {  // a number beyond double's range (out_of_range 406)
      throw number_error(path_, text, e);
    }
    check_keys(root, "(top level)",
               {"camera", "lights", "ambient", "background", "materials", "meshes", "spheres", "demo"});
    const json* demo = member(root, "demo");
    if (demo && boolean(*demo, "demo")) scene_ = demo_scene();
    if (const json* j = member(root, "ambient")) scene_.ambient = color(*j, "ambient");
    if (const json* j = member(root, "background")) scene_.background = color(*j, "background");
    if (const json* j = member(root, "camera")) scene_.camera = camera(*j, "camera");
    if (const json* j = member(root, "materials")) materials(*j, "materials");
    if (const json* j = member(root, "lights")) {
      scene_.lights.clear();
      scene_.spot_lights.clear();
      for_each(*j, "lights", [this](const json& l, const std::string& p) { light(l, p); });
    }
    if (const json* j = member(root, "meshes"))
      for_each(*j, "meshes", [this](const json& m, const std::string& p) { mesh(m, p); });
    if (const json* j = member(root, "spheres"))
      for_each(*j, "spheres", [this](const json& s, const std::string& p) { sphere(s, p); });
    return std::move(scene_);
  }

 private:
  [[noreturn]] void fail(const std::string& key_path, const std::string& msg) const {
    throw Error(path_, 0, key_path + ": " + msg);
  }

  static const json* member(const json& obj, const char* key) {
    const auto it = obj.find(key);
    return it == obj.end() ? nullptr : &*it;
  }

  /// `j` must be an object whose keys are all in `allowed` (keys starting with '_' are comments).
  void check_keys(const json& j, const std::string& key_path, std::initializer_list<const char*> allowed) const {
    if (!j.is_object()) fail(key_path, "expected an object");
    for (const auto& item : j.items()) {
      const std::string& key = item.key();
      if (key.rfind('_', 0) == 0) continue;
      if (std::none_of(allowed.begin(), allowed.end(), [&key](const char* a) { return key == a; })) {
        std::string list;
        for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
        fail(key_path, "unknown key '" + key + "' (expected one of: " + list + ")");
      }
    }
  }

  template <typename F>
  void for_each(const json& j, const std::string& key_path, F&& f) {
    if (!j.is_array()) fail(key_path, "expected an array");
    for (size_t i = 0; i < j.size(); ++i) f(j[i], key_path + "[" + std::to_string(i) + "]");
  }

  float number(const json& j, const std::string& key_path) const {
    if (!j.is_number()) fail(key_path, "expected a number");
    const float v = j.get<float>();
    if (!std::isfinite(v)) fail(key_path, "expected a finite number");
    return v;
  }

  bool boolean(const json& j, const std::string& key_path) const {
    if (!j.is_boolean()) fail(key_path, "expected true or false");
    return j.get<bool>();
  }

  std::string string(const json& j, const std::string& key_path) const {
    if (!j.is_string()) fail(key_path, "expected a string");
    return j.get<std::string>();
  }

  /// An array of exactly n numbers.
  std::vector<float> numbers(const json& j, const std::string& key_path, size_t n) const {
    if (!j.is_array() || j.size() != n) fail(key_path, "expected an array of " + std::to_string(n) + " numbers");
    std::vector<float> v(n);
    for (size_t i = 0; i < n; ++i) v[i] = number(j[i], key_path + "[" + std::to_string(i) + "]");
    return v;
  }

  Vec3f vec3(const json& j, const std::string& key_path) const {
    const std::vector<float> v = numbers(j, key_path, 3);
    return Vec3f(v[0], v[1], v[2]);
  }

  /// [r, g, b], or one number for grey.
  Vec3f color(const json& j, const std::string& key_path) const {
    if (j.is_number()) return Vec3f(number(j, key_path));
    if (!j.is_array()) fail(key_path, "expected a number or an array of 3 numbers");
    return vec3(j, key_path);
  }

  Camera camera(const json& j, const std::string& p) const {
    check_keys(j, p, {"eye", "target", "up", "vfov"});
    Camera c;
    const json* eye = member(j, "eye");
    const json* target = member(j, "target");
    if (!eye || !target) fail(p, "needs 'eye' and 'target'");
    c.eye = vec3(*eye, p + ".eye");
    c.target = vec3(*target, p + ".target");
    if (const json* up = member(j, "up")) c.up = vec3(*up, p + ".up");
    if (const json* fov = member(j, "vfov")) c.vfov_deg = number(*fov, p + ".vfov");
    if (!(c.vfov_deg > 0.f && c.vfov_deg < 180.f)) fail(p + ".vfov", "must be between 0 and 180 degrees");
    return c;
  }

  /// A point light, or with "type": "spot" a spot light (direction, inner and outer half angles).
  void light(const json& j, const std::string& p) {
    check_keys(j, p, {"type", "position", "intensity", "direction", "inner", "outer"});
    const json* pos = member(j, "position");
    if (!pos) fail(p, "needs 'position'");
    const std::string type = member(j, "type") ? string(*member(j, "type"), p + ".type") : "point";
    if (type != "point" && type != "spot") fail(p + ".type", "must be \"point\" or \"spot\"");
    const Vec3f position = vec3(*pos, p + ".position");
    const Vec3f intensity = member(j, "intensity") ? color(*member(j, "intensity"), p + ".intensity") : Vec3f(1.f);
    if (type == "point") {
      for (const char* k : {"direction", "inner", "outer"})
        if (member(j, k)) fail(p + "." + k, "only spot lights have it");
      scene_.lights.push_back({position, intensity});
      return;
    }
    SpotLight l;
    l.position = position;
    l.intensity = intensity;
    if (const json* d = member(j, "direction")) l.direction = vec3(*d, p + ".direction");
    if (!(length(l.direction) > 0.f)) fail(p + ".direction", "must not be zero");
    if (const json* v = member(j, "inner")) l.inner_deg = number(*v, p + ".inner");
    if (const json* v = member(j, "outer")) l.outer_deg = number(*v, p + ".outer");
    if (!(l.outer_deg > 0.f && l.outer_deg <= 180.f)) fail(p + ".outer", "must be in (0, 180] degrees");
    if (!(l.inner_deg >= 0.f && l.inner_deg <= l.outer_deg)) fail(p + ".inner", "must be in [0, outer] degrees");
    scene_.spot_lights.push_back(l);
  }

  /// Materials defined here replace those of the same name (from the demo, or from mesh files
  /// loaded later).
  void materials(const json& j, const std::string& p) {
    if (!j.is_object()) fail(p, "expected an object of named materials");
    for (const auto& item : j.items()) {
      if (item.key().rfind('_', 0) == 0) continue;
      const Material m = material(item.value(), p + "." + item.key());
      scene_.materials[scene_.add_material(item.key(), m)] = m;
    }
  }

  Material material(const json& j, const std::string& p) const {
    check_keys(j, p,
               {"diffuse", "specular", "shininess", "emission", "mirror", "transmission", "ior", "fresnel_mirror", "roughness"});
    Material m;
    if (const json* v = member(j, "diffuse")) m.diffuse = color(*v, p + ".diffuse");
    if (const json* v = member(j, "specular")) m.specular = color(*v, p + ".specular");
    if (const json* v = member(j, "shininess")) m.shininess = number(*v, p + ".shininess");
    if (const json* v = member(j, "emission")) m.emission = color(*v, p + ".emission");
    if (const json* v = member(j, "mirror")) m.mirror = color(*v, p + ".mirror");
    if (const json* v = member(j, "transmission")) m.transmission = color(*v, p + ".transmission");
    if (const json* v = member(j, "ior")) m.ior = number(*v, p + ".ior");
    if (const json* v = member(j, "fresnel_mirror")) m.fresnel_mirror = boolean(*v, p + ".fresnel_mirror") ? 1u : 0u;
    if (const json* v = member(j, "roughness")) {
      m.roughness = number(*v, p + ".roughness");
      if (!(m.roughness >= 0.f && m.roughness <= 1.f)) fail(p + ".roughness", "must be in [0, 1]");
    }
    return m;
  }

  /// Index of the material named by the string `j`, which must be defined already.
  uint32_t material_ref(const json& j, const std::string& p) const {
    const std::string name = string(j, p);
    const auto& names = scene_.material_names;
    const auto it = std::find(names.begin(), names.end(), name);
    if (it == names.end()) fail(p, "unknown material '" + name + "'");
    return static_cast<uint32_t>(it - names.begin());
  }

  /// "transform": {"translate", "rotate": [deg, ax, ay, az], "scale"} applied as T·R·S.
  detail::Affine transform(const json& j, const std::string& p) const {
    check_keys(j, p, {"translate", "rotate", "scale"});
    detail::Affine xf;
    if (const json* t = member(j, "translate")) {
      const Vec3f v = vec3(*t, p + ".translate");
      xf = detail::Affine::translate(v.x, v.y, v.z);
    }
    if (const json* r = member(j, "rotate")) {
      const std::vector<float> v = numbers(*r, p + ".rotate", 4);
      if (v[1] == 0.f && v[2] == 0.f && v[3] == 0.f) fail(p + ".rotate", "the rotation axis is zero");
      xf = xf * detail::Affine::rotate(v[0], v[1], v[2], v[3]);
    }
    if (const json* s = member(j, "scale")) {
      const Vec3f v = color(*s, p + ".scale");
      xf = xf * detail::Affine::scale(v.x, v.y, v.z);
    }
    return xf;
  }

  /// "matrix": 16 numbers, row-major; the last row must be 0 0 0 1.
  detail::Affine matrix(const json& j, const std::string& p) const {
    const std::vector<float> v = numbers(j, p, 16);
    if (v[12] != 0.f || v[13] != 0.f || v[14] != 0.f || v[15] != 1.f)
      fail(p, "the last row must be 0 0 0 1 (affine transforms only)");
    detail::Affine xf;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) xf.m[r][c] = v[size_t(4 * r + c)];
    return xf;
  }

  /// "transform" or "matrix" of `j` (neither: none).
  std::optional<detail::Affine> placement(const json& j, const std::string& p) const {
    const json* tj = member(j, "transform");
    const json* mj = member(j, "matrix");
    if (tj && mj) fail(p, "give either 'transform' or 'matrix', not both");
    if (tj) return transform(*tj, p + ".transform");
    if (mj) return matrix(*mj, p + ".matrix");
    return std::nullopt;
  }

  /// "instances": [{"transform" | "matrix", "mask"}, …] of a mesh entry: the mesh placed once per
  /// entry — as Scene::instances over one copy of it when instances are kept, else copied (up
  /// to detail::kMaxFlattenedTriangles in all, as glTF instancing).
  void instances(const json& j, const std::string& p, Scene m) {
    if (!j.is_array() || j.empty()) fail(p, "expected a non-empty array");
    const uint32_t slot = static_cast<uint32_t>(scene_.meshes.size());
    if (!keep_instances_ && uint64_t(m.num_triangles()) * j.size() > detail::kMaxFlattenedTriangles)
      fail(p, std::to_string(j.size()) + " instances of " + std::to_string(m.num_triangles()) +
                  " triangles expand to more than the " + std::to_string(detail::kMaxFlattenedTriangles) +
                  " triangles allowed for flattened instances (load with instances kept)");
    for (size_t i = 0; i < j.size(); ++i) {
      const std::string q = p + "[" + std::to_string(i) + "]";
      check_keys(j[i], q, {"transform", "matrix", "mask"});
      const detail::Affine xf = placement(j[i], q).value_or(detail::Affine());
      uint32_t mask = 0xFFFFFFFFu;
      if (const json* mj = member(j[i], "mask")) {
        if (!mj->is_number_unsigned() || mj->get<uint64_t>() > 0xFFFFFFFFull) fail(q + ".mask", "expected an integer 0 .. 2^32-1");
        mask = mj->get<uint32_t>();
      }
      Instance in;
      in.mesh = slot;
      in.mask = mask;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 4; ++c) in.transform.m[r][c] = float(xf.m[r][c]);
      try {
        inverse_transform(in.transform, "transform");
      } catch (const Error& e) {
        fail(q, e.what());
      }
      if (keep_instances_) {
        scene_.instances.push_back(in);
      } else {
        if (mask != 0xFFFFFFFFu) fail(q + ".mask", "masks need the instances kept (a flattened copy has no mask)");
        Scene copy = m;
        detail::transform_scene(&copy, xf);
        copy.stats.degenerate_triangles = 0;
        detail::finalize_mesh(&copy);
        append_mesh(copy, p);
      }
    }
    if (keep_instances_) scene_.meshes.push_back(std::move(m));
  }

  void append_mesh(const Scene& m, const std::string& p) {
    try {
      scene_.append(m);
    } catch (const Error& e) {
      fail(p, e.what());
    }
  }

  void mesh(const json& j, const std::string& p) {
    check_keys(j, p, {"path", "material", "transform", "matrix", "instances"});
    const json* path = member(j, "path");
    if (!path) fail(p, "needs 'path'");
    const std::string file = detail::resolve_path(folder_, string(*path, p + ".path"));
    const FileLoader loader = mesh_loader(detail::lower_extension(file));
    if (!loader) fail(p + ".path", "'" + file + "' is not a mesh file (.obj, .ply, .gltf or .glb)");
    const std::optional<detail::Affine> xf = placement(j, p);
    const json* inst = member(j, "instances");
    if (inst && xf) fail(p, "give the transforms per instance ('instances'), not for the mesh as well");
    const json* override_j = member(j, "material");
    const uint32_t override_mat = override_j ? material_ref(*override_j, p + ".material") : 0;
    Scene m;
    try {
      m = loader(file);
    } catch (const Error& e) {
      fail(p, e.what());
    }
    if (override_j) {
      m.materials = {scene_.materials[override_mat]};
      m.material_names = {scene_.material_names[override_mat]};
      std::fill(m.tri_material.begin(), m.tri_material.end(), 0u);
    }
    if (inst) {
      if (!m.spheres.empty()) fail(p + ".instances", "an instanced mesh holds triangles only");
      m.lights.clear();
      m.spot_lights.clear();
      m.directional_lights.clear();
      return instances(*inst, p + ".instances", std::move(m));
    }
    if (xf) {
      // a transform can take vertices beyond float's range (dropped, as loaders drop NaN/Inf) and
      // flatten triangles (recounted)
      detail::transform_scene(&m, *xf);
      m.stats.degenerate_triangles = 0;
      detail::finalize_mesh(&m);
    }
    append_mesh(m, p);
  }

  void sphere(const json& j, const std::string& p) {
    check_keys(j, p, {"center", "radius", "material"});
    const json* c = member(j, "center");
    const json* r = member(j, "radius");
    if (!c || !r) fail(p, "needs 'center' and 'radius'");
    Sphere s;
    s.center = vec3(*c, p + ".center");
    s.radius = number(*r, p + ".radius");
    if (!(s.radius > 0.f)) fail(p + ".radius", "must be positive");
    const json* mat = member(j, "material");
    scene_.spheres.push_back(s);
    scene_.sphere_material.push_back(mat ? material_ref(*mat, p + ".material")
                                         : scene_.add_material("default", Material{}));
  }

  std::string path_, folder_;
  bool keep_instances_ = false;  ///< LoadOptions::keep_instances
  Scene scene_;
};

}  // namespace

void check_json_depth(std::string_view text, const std::string& name, size_t max_depth, bool comments) {
  size_t depth = 0;
  uint64_t line = 1;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '\n') {
      ++line;
    } else if (c == '"') {  // a string: to its closing quote, escapes skipped
      for (++i; i < text.size() && text[i] != '"'; ++i) {
        if (text[i] == '\\') ++i;
        else if (text[i] == '\n') ++line;
      }
    } else if (comments && c == '/' && i + 1 < text.size() && text[i + 1] == '/') {
      const size_t nl = text.find('\n', i);
      i = nl == std::string_view::npos ? text.size() : nl - 1;  // the newline itself is counted above
    } else if (comments && c == '/' && i + 1 < text.size() && text[i + 1] == '*') {
      const size_t end = std::min(text.find("*/", i + 2), text.size());
      line += uint64_t(std::count(text.begin() + long(i), text.begin() + long(end), '\n'));
      i = end + 1;
    } else if (c == '[' || c == '{') {
      if (++depth > max_depth)
        throw Error(name, line, "JSON nested deeper than " + std::to_string(max_depth) + " levels");
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
}

Scene load_scene_json_from_memory(std::string_view data, const std::string& name, const std::string& folder,
                                  const LoadOptions& opt) {
  return JsonSceneReader(name, folder, opt).read(data);
}

Scene load_scene_json(const std::string& path) { return load_scene_json(path, LoadOptions{}); }

Scene load_scene_json(const std::string& path, const LoadOptions& opt) {
  return load_scene_json_from_memory(read_file_string(path), path, detail::parent_folder(path), opt);
}

Scene load_scene(const std::string& path) { return load_scene(path, LoadOptions{}); }

Scene load_scene(const std::string& path, const LoadOptions& opt) {
  if (path == "demo") return demo_scene();
  const std::string ext = detail::lower_extension(path);
  if (ext != ".json" && !mesh_loader(ext)) {
    throw Error(path, 0,
                "unknown scene file extension '" + ext + "' (supported: .obj, .ply, .gltf, .glb, .json, or 'demo')");
  }
  Scene scene = ext == ".json" ? load_scene_json(path, opt)
                : (ext == ".gltf" || ext == ".glb") ? load_gltf(path, opt)
                                                    : mesh_loader(ext)(path);
  if (scene.num_primitives() == 0 && !scene.has_instances()) throw Error(path, 0, "scene has no geometry");
  // every loader keeps finite coordinates only, but their span can still overflow float: the
  // bounds' diagonal sets the ray offsets and the default camera
  const Aabb b = scene.bounds();
  if (!std::isfinite(length(b.extent()))) {
    char span[160];
    std::snprintf(span, sizeof span, "[%g %g %g] .. [%g %g %g]", b.lo.x, b.lo.y, b.lo.z, b.hi.x, b.hi.y, b.hi.z);
    throw Error(path, 0, std::string("coordinates too far apart: the bounds ") + span +
                             " have a diagonal beyond float's range (keep the scene's extent below about 1e19)");
  }
  return scene;
}

}  // namespace cutrace
