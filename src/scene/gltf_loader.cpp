// glTF 2.0 loader (.gltf and .glb) on top of tinygltf: tinygltf parses the file and its buffers;
// this file walks the node tree, applies the node transforms and gathers triangle primitives.
// External files are read only from inside the folder of the glTF file. tinygltf is not trusted
// with hostile bytes: the GLB layout and the JSON nesting depth are checked here before it sees them.
#include <tiny_gltf.h>  // configured and implemented in src/third_party/implementations.cpp

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/scene/loaders.h"
#include "scene/loader_util.h"

namespace cutrace {
namespace {

namespace fs = std::filesystem;

/// tinygltf file-system callbacks that read only files inside `root` (the glTF file's folder):
/// references that resolve elsewhere ("..", symbolic links) are refused (detail::is_inside_folder).
struct SandboxedFiles {
  std::string root;

  static bool exists(const std::string& path, void*) {
    std::error_code ec;
    return fs::is_regular_file(path, ec);
  }
  static std::string expand(const std::string& path, void*) { return path; }  // no ~ or $VAR expansion
  static bool read(std::vector<unsigned char>* out, std::string* err, const std::string& path, void* self) {
    if (!detail::is_inside_folder(static_cast<SandboxedFiles*>(self)->root, path)) {
      *err = "refusing to read a file outside the scene folder";
      return false;
    }
    try {
      const std::string data = read_file_string(path);
      out->assign(data.begin(), data.end());
      return true;
    } catch (const Error& e) {
      *err = e.what();
      return false;
    }
  }
  static bool write(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
    *err = "writing is not allowed";
    return false;
  }
};

/// Images are never decoded (the Whitted material has no textures).
bool skip_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) {
  return true;
}

/// Little-endian uint32 at `p`.
uint32_t get_u32(const char* p) {
  const auto* b = reinterpret_cast<const unsigned char*>(p);
  return uint32_t(b[0]) | uint32_t(b[1]) << 8 | uint32_t(b[2]) << 16 | uint32_t(b[3]) << 24;
}

/// Checks a .glb against the layout of the glTF 2.0 spec (section "GLB File Format Specification")
/// and returns its JSON chunk: a 12-byte header (magic, version 2, total length equal to the
/// data's size), then chunks (length, type, data of `length` bytes, a multiple of 4) that tile the
/// rest exactly, the first of type JSON, a second (when present) of type BIN. tinygltf accepts a
/// BIN chunk that runs 8 bytes past the end of the data.
std::string_view glb_json_chunk(std::string_view data, const std::string& path) {
  const auto fail = [&path](const std::string& msg) { throw Error(path, 0, "GLB: " + msg); };
  if (data.size() < 20) fail("shorter than its 12-byte header and one chunk header");
  if (get_u32(data.data() + 4) != 2) fail("version " + std::to_string(get_u32(data.data() + 4)) + " (expected 2)");
  const uint32_t total = get_u32(data.data() + 8);
  if (total != data.size())
    fail("header says " + std::to_string(total) + " bytes, the file has " + std::to_string(data.size()));
  std::string_view json;
  size_t offset = 12, index = 0;
  for (; offset < data.size(); ++index) {
    const std::string chunk = "chunk " + std::to_string(index);
    if (data.size() - offset < 8) fail(chunk + ": its 8-byte header runs past the end of the file");
    const uint32_t length = get_u32(data.data() + offset), type = get_u32(data.data() + offset + 4);
    if (length > data.size() - offset - 8)
      fail(chunk + ": length " + std::to_string(length) + " runs past the end of the file");
    if (length % 4 != 0) fail(chunk + ": length " + std::to_string(length) + " is not a multiple of 4");
    if (index == 0 && type != 0x4E4F534Au) fail("the first chunk is not of type JSON");
    if (index == 1 && type != 0x004E4942u) fail("the second chunk is not of type BIN");
    if (index == 0) json = data.substr(offset + 8, length);
    offset += 8 + size_t(length);
  }
  return json;
}

/// The elements of an accessor: `count` of them, `stride` bytes apart, from `data`.
struct AccessorData {
  const unsigned char* data;
  size_t stride;
  size_t count;
};

class GltfReader {
 public:
  GltfReader(const std::string& path, const tinygltf::Model& model, const LoadOptions& opt)
      : path_(path), model_(model), keep_instances_(opt.keep_instances) {}

  Scene read() {
    add_materials();
    const int scene = model_.defaultScene >= 0 ? model_.defaultScene : (model_.scenes.empty() ? -1 : 0);
    if (scene >= static_cast<int>(model_.scenes.size()))
      fail("default scene " + std::to_string(scene) + " does not exist");
    check_instancing(scene);
    place_lights_ = true;  // the one walk that builds the scene also places its KHR_lights_punctual lights
    for_each_mesh_use(scene, [this](int mesh, const detail::Affine& xf) {
      if (keep_instances_ && shared_[static_cast<size_t>(mesh)]) add_instance(mesh, xf);
      else add_mesh(mesh, xf);
    });
    place_lights_ = false;
    detail::finalize_mesh(&scene_);
    return std::move(scene_);
  }

 private:
  [[noreturn]] void fail(const std::string& msg) const { throw Error(path_, 0, msg); }

  template <typename T>
  const T& at(const std::vector<T>& v, int i, const char* what) const {
    if (i < 0 || static_cast<size_t>(i) >= v.size())
      fail(std::string(what) + " " + std::to_string(i) + " does not exist");
    return v[static_cast<size_t>(i)];
  }

  /// Number `key` of extension `ext` of `g`, or `fallback` when either is absent.
  template <class Owner>
  static double extension_number(const Owner& g, const char* ext, const char* key, double fallback) {
    const auto it = g.extensions.find(ext);
    if (it == g.extensions.end() || !it->second.IsObject() || !it->second.Has(key)) return fallback;
    const tinygltf::Value& v = it->second.Get(key);
    return v.IsNumber() ? v.GetNumberAsDouble() : fallback;
  }

  /// glTF metallic-roughness onto Material: diffuse = base colour × (1 − metallic); a metal
  /// (metallic > 0.5) reflects its base colour with Schlick's Fresnel — a mirror when smooth
  /// (roughness < 0.5, as Whitted can show it), else the specular lobe —, a dielectric reflects
  /// F0 = 0.04; roughness = roughnessFactor (the path tracer's GGX α = r²; the Phong exponent
  /// follows for Whitted); KHR_materials_transmission makes it glass tinted by the base colour,
  /// with KHR_materials_ior's index (default 1.5); emissiveFactor × KHR_materials_emissive_strength
  /// → emission.
  void add_materials() {
    for (size_t i = 0; i < model_.materials.size(); ++i) {
      const tinygltf::Material& g = model_.materials[i];
      const tinygltf::PbrMetallicRoughness& pbr = g.pbrMetallicRoughness;
      Material m;
      Vec3f base(1.f);
      if (pbr.baseColorFactor.size() >= 3)
        base = Vec3f(float(pbr.baseColorFactor[0]), float(pbr.baseColorFactor[1]), float(pbr.baseColorFactor[2]));
      const float metallic = std::fmin(1.f, std::fmax(0.f, float(pbr.metallicFactor)));
      const float rough = std::fmin(1.f, std::fmax(0.f, float(pbr.roughnessFactor)));
      m.diffuse = base * (1.f - metallic);
      m.roughness = rough;
      const float alpha = std::fmax(rough * rough, 1e-3f);
      m.shininess = std::fmin(1e4f, 2.f / (alpha * alpha) - 2.f);
      if (metallic > 0.5f && rough < 0.5f) {
        m.mirror = base;
        m.fresnel_mirror = 1;
      } else {
        m.specular = metallic > 0.5f ? base : Vec3f(0.04f);
      }
      const float transmission = float(extension_number(g, "KHR_materials_transmission", "transmissionFactor", 0.0));
      if (transmission > 0.f) {
        m.transmission = base * std::fmin(1.f, transmission);
        m.ior = float(extension_number(g, "KHR_materials_ior", "ior", 1.5));
        if (!(m.ior >= 1.f && m.ior < 10.f)) fail("material " + std::to_string(i) + ": KHR_materials_ior ior must be in [1, 10)");
        m.mirror = Vec3f(0.f);
        m.diffuse = Vec3f(0.f);
      }
      if (g.emissiveFactor.size() == 3)
        m.emission = Vec3f(float(g.emissiveFactor[0]), float(g.emissiveFactor[1]), float(g.emissiveFactor[2])) *
                     float(extension_number(g, "KHR_materials_emissive_strength", "emissiveStrength", 1.0));
      // names must be unique: an unnamed or repeated one gets its index
      std::string name = g.name.empty() ? "material" + std::to_string(i) : g.name;
      if (std::find(scene_.material_names.begin(), scene_.material_names.end(), name) != scene_.material_names.end())
        name += "#" + std::to_string(i);
      material_index_.push_back(scene_.add_material(name, m));
    }
  }

  static detail::Affine local_transform(const tinygltf::Node& n) {
    detail::Affine a;
    if (n.matrix.size() == 16) {
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 4; ++c) a.m[r][c] = n.matrix[4 * c + r];  // glTF matrices are column-major
      return a;
    }
    if (n.translation.size() == 3) a = detail::Affine::translate(n.translation[0], n.translation[1], n.translation[2]);
    if (n.rotation.size() == 4)
      a = a * detail::Affine::quaternion(n.rotation[0], n.rotation[1], n.rotation[2], n.rotation[3]);
    if (n.scale.size() == 3) a = a * detail::Affine::scale(n.scale[0], n.scale[1], n.scale[2]);
    return a;
  }

  /// Calls f(mesh, world transform) for every use of a mesh by the nodes of scene `scene` (every
  /// mesh once when there is no scene), in file order.
  template <class F>
  void for_each_mesh_use(int scene, F&& f) {
    visited_.assign(model_.nodes.size(), false);
    if (scene < 0) {
      for (size_t m = 0; m < model_.meshes.size(); ++m) f(static_cast<int>(m), detail::Affine());
    } else {
      for (int n : model_.scenes[static_cast<size_t>(scene)].nodes) for_each_node_mesh(n, f);
    }
  }

  /// Triangles of mesh `index` (its triangle primitives' index or vertex counts / 3), unchecked.
  uint64_t mesh_triangles(int index) const {
    uint64_t n = 0;
    for (const tinygltf::Primitive& prim : at(model_.meshes, index, "mesh").primitives) {
      if (prim.mode != TINYGLTF_MODE_TRIANGLES && prim.mode != -1) continue;
      const auto pos = prim.attributes.find("POSITION");
      const int a = prim.indices >= 0 ? prim.indices : (pos == prim.attributes.end() ? -1 : pos->second);
      if (a >= 0) n += at(model_.accessors, a, "accessor").count / 3;
    }
    return n;
  }

  /// Finds the meshes used by several nodes (shared_). Unless instances are kept, they are copied
  /// into the one mesh cutrace traces (instances are flattened): before anything is copied, the
  /// triangles this makes are limited to detail::kMaxFlattenedTriangles (docs/scene_format.md), so
  /// that a small file cannot ask for unbounded memory. A file whose meshes are each used once, or
  /// whose instances are kept (each mesh then stored once), has no limit of its own.
  void check_instancing(int scene) {
    std::vector<bool> used(model_.meshes.size(), false);
    shared_.assign(model_.meshes.size(), false);
    uint64_t expanded = 0;
    int shared = -1;  // a mesh used more than once
    for_each_mesh_use(scene, [&](int mesh, const detail::Affine&) {
      expanded += mesh_triangles(mesh);
      if (used[static_cast<size_t>(mesh)]) {
        shared = mesh;
        shared_[static_cast<size_t>(mesh)] = true;
      }
      used[static_cast<size_t>(mesh)] = true;
    });
    if (!keep_instances_ && shared >= 0 && expanded > detail::kMaxFlattenedTriangles)
      fail("instancing: nodes share meshes (mesh " + std::to_string(shared) + " among them) and expand to " +
           std::to_string(expanded) + " triangles, more than the " + std::to_string(detail::kMaxFlattenedTriangles) +
           " allowed for flattened instances");
  }

  /// A use of a shared mesh kept as an instance: the mesh is read once into Scene::meshes (in its
  /// own coordinates, with this file's materials) and placed by the node's world transform. A use
  /// whose transform is singular (a zero scale: nothing a ray can hit is lost) is copied as usual.
  void add_instance(int mesh, const detail::Affine& xf) {
    Transform3x4 t;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) t.m[r][c] = float(xf.m[r][c]);
    try {
      inverse_transform(t, "node transform");
    } catch (const Error&) {
      return add_mesh(mesh, xf);
    }
    if (mesh_slot_.empty()) mesh_slot_.assign(model_.meshes.size(), UINT32_MAX);
    uint32_t& slot = mesh_slot_[static_cast<size_t>(mesh)];
    if (slot == UINT32_MAX) {
      Scene placed = std::move(scene_);  // add_mesh fills scene_: read the mesh alone
      scene_ = Scene{};
      scene_.materials = placed.materials;
      scene_.material_names = placed.material_names;
      add_mesh(mesh, detail::Affine());
      detail::finalize_mesh(&scene_);
      Scene alone = std::move(scene_);
      scene_ = std::move(placed);
      slot = static_cast<uint32_t>(scene_.meshes.size());
      scene_.meshes.push_back(std::move(alone));
    }
    Instance in;
    in.mesh = slot;
    in.transform = t;
    scene_.instances.push_back(in);
  }

  /// The meshes under root node `root`, with the node transforms composed down the tree
  /// (iteratively: a file's tree may be deep).
  template <class F>
  void for_each_node_mesh(int root, F& f) {
    std::vector<std::pair<int, detail::Affine>> stack{{root, detail::Affine()}};
    while (!stack.empty()) {
      const auto [index, above] = stack.back();
      stack.pop_back();
      const tinygltf::Node& n = at(model_.nodes, index, "node");
      if (visited_[static_cast<size_t>(index)])
        fail("node " + std::to_string(index) + " is reached twice (the node graph must be a tree)");
      visited_[static_cast<size_t>(index)] = true;
      const detail::Affine world = above * local_transform(n);
      if (n.mesh >= 0) f(n.mesh, world);
      if (place_lights_) {
        const double light = extension_number(n, "KHR_lights_punctual", "light", -1.0);
        if (light >= 0.0) add_light(static_cast<int>(light), world);
      }
      for (auto c = n.children.rbegin(); c != n.children.rend(); ++c) stack.emplace_back(*c, world);
    }
  }

  /// A KHR_lights_punctual light placed by its node: point and spot lights (intensity in candela
  /// taken as radiant intensity, times the colour), directional lights (lux as irradiance). The
  /// light looks down the node's −z axis.
  void add_light(int index, const detail::Affine& xf) {
    const tinygltf::Light& l = at(model_.lights, index, "KHR_lights_punctual light");
    Vec3f colour(1.f);
    if (l.color.size() == 3) colour = Vec3f(float(l.color[0]), float(l.color[1]), float(l.color[2]));
    const Vec3f intensity = colour * float(l.intensity);
    if (!is_finite(intensity) || min_component(intensity) < 0.f)
      fail("KHR_lights_punctual light " + std::to_string(index) + ": colour and intensity must be finite and >= 0");
    const Vec3f pos = xf.apply(Vec3f(0.f));
    const Vec3f dir = xf.apply(Vec3f(0.f, 0.f, -1.f)) - pos;
    if (l.type == "point") {
      scene_.lights.push_back({pos, intensity});
    } else if (l.type == "spot") {
      SpotLight s;
      s.position = pos;
      s.direction = dir;
      s.intensity = intensity;
      s.inner_deg = float(l.spot.innerConeAngle * 180.0 / 3.14159265358979323846);
      s.outer_deg = float(l.spot.outerConeAngle * 180.0 / 3.14159265358979323846);
      if (!(length(dir) > 0.f) || !(s.outer_deg > 0.f && s.outer_deg <= 90.f) || !(s.inner_deg >= 0.f && s.inner_deg <= s.outer_deg))
        fail("KHR_lights_punctual light " + std::to_string(index) + ": spot cone angles must satisfy 0 <= inner <= outer <= pi/2");
      scene_.spot_lights.push_back(s);
    } else if (l.type == "directional") {
      if (!(length(dir) > 0.f)) fail("KHR_lights_punctual light " + std::to_string(index) + ": degenerate node transform");
      scene_.directional_lights.push_back({normalize(dir), intensity});
    } else {
      fail("KHR_lights_punctual light " + std::to_string(index) + ": unknown type '" + l.type + "'");
    }
  }

  AccessorData accessor(int index, int component_type, int type, const std::string& where) const {
    const tinygltf::Accessor& a = at(model_.accessors, index, "accessor");
    const std::string what = where + " accessor " + std::to_string(index);
    if (a.sparse.isSparse) fail(what + ": sparse accessors are not supported");
    if (a.componentType != component_type || a.type != type) fail(what + ": unsupported component type or type");
    const tinygltf::BufferView& bv = at(model_.bufferViews, a.bufferView, "bufferView");
    const tinygltf::Buffer& buf = at(model_.buffers, bv.buffer, "buffer");
    const size_t item = static_cast<size_t>(tinygltf::GetComponentSizeInBytes(static_cast<uint32_t>(component_type)) *
                                            tinygltf::GetNumComponentsInType(static_cast<uint32_t>(type)));
    const size_t stride = bv.byteStride ? bv.byteStride : item;
    if (stride < item) fail(what + ": byteStride " + std::to_string(stride) + " is smaller than an element");
    // long double: offsets and counts from the file never overflow it
    const long double end = static_cast<long double>(a.byteOffset) +
                            (a.count ? static_cast<long double>(stride) * (a.count - 1) + item : 0.0L);
    if (end > bv.byteLength || static_cast<long double>(bv.byteOffset) + bv.byteLength > buf.data.size())
      fail(what + ": reads past the end of its bufferView or buffer");
    return {buf.data.data() + bv.byteOffset + a.byteOffset, stride, a.count};
  }

  void add_mesh(int index, const detail::Affine& xf) {
    const tinygltf::Mesh& mesh = at(model_.meshes, index, "mesh");
    for (size_t p = 0; p < mesh.primitives.size(); ++p) {
      const tinygltf::Primitive& prim = mesh.primitives[p];
      if (prim.mode != TINYGLTF_MODE_TRIANGLES && prim.mode != -1) continue;  // points, lines, strips, fans
      const std::string where = "mesh " + std::to_string(index) + " primitive " + std::to_string(p);
      const auto pos_it = prim.attributes.find("POSITION");
      if (pos_it == prim.attributes.end()) fail(where + ": no POSITION attribute");
      const AccessorData pos = accessor(pos_it->second, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, where);
      if (pos.count > UINT32_MAX - scene_.positions.size()) fail(where + ": too many vertices");
      const uint32_t base = static_cast<uint32_t>(scene_.positions.size());
      for (size_t v = 0; v < pos.count; ++v) {
        float c[3];
        std::memcpy(c, pos.data + v * pos.stride, sizeof c);
        scene_.positions.push_back(xf.apply(Vec3f(c[0], c[1], c[2])));
      }
      const std::vector<uint32_t> idx =
          prim.indices >= 0 ? indices(prim.indices, pos.count, where) : sequence(pos.count, where);
      const uint32_t mat = prim.material >= 0 ? at(material_index_, prim.material, "material")
                                              : scene_.add_material("default", Material{});
      for (uint32_t i : idx) scene_.indices.push_back(base + i);
      scene_.tri_material.insert(scene_.tri_material.end(), idx.size() / 3, mat);
    }
  }

  std::vector<uint32_t> sequence(size_t count, const std::string& where) const {
    if (count % 3 != 0) fail(where + ": " + std::to_string(count) + " vertices is not a multiple of 3");
    std::vector<uint32_t> idx(count);
    for (size_t i = 0; i < count; ++i) idx[i] = static_cast<uint32_t>(i);
    return idx;
  }

  std::vector<uint32_t> indices(int accessor_index, size_t num_vertices, const std::string& where) const {
    const int ct = at(model_.accessors, accessor_index, "accessor").componentType;
    if (ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
      fail(where + ": indices must be unsigned byte, short or int");
    const AccessorData a = accessor(accessor_index, ct, TINYGLTF_TYPE_SCALAR, where);
    if (a.count % 3 != 0) fail(where + ": " + std::to_string(a.count) + " indices is not a multiple of 3");
    std::vector<uint32_t> idx(a.count);
    for (size_t i = 0; i < a.count; ++i) {
      const unsigned char* p = a.data + i * a.stride;
      uint32_t v = 0;
      if (ct == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE) {
        v = *p;
      } else if (ct == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT) {
        uint16_t s;
        std::memcpy(&s, p, sizeof s);
        v = s;
      } else {
        std::memcpy(&v, p, sizeof v);
      }
      if (v >= num_vertices)
        fail(where + ": index " + std::to_string(v) + " out of range (" + std::to_string(num_vertices) + " vertices)");
      idx[i] = v;
    }
    return idx;
  }

  const std::string& path_;
  const tinygltf::Model& model_;
  Scene scene_;
  std::vector<uint32_t> material_index_;  // glTF material → index in scene_.materials
  std::vector<bool> visited_;
  bool keep_instances_ = false;  ///< LoadOptions::keep_instances
  std::vector<bool> shared_;     ///< meshes used by several nodes
  std::vector<uint32_t> mesh_slot_;  ///< glTF mesh → index in scene_.meshes (UINT32_MAX: not yet read)
  bool place_lights_ = false;  ///< for_each_node_mesh also adds the nodes' lights (the scene-building walk only)
};

}  // namespace

Scene load_gltf(const std::string& path) { return load_gltf(path, LoadOptions{}); }

Scene load_gltf(const std::string& path, const LoadOptions& opt) {
  return load_gltf_from_memory(read_file_string(path), path, detail::parent_folder(path), opt);
}

Scene load_gltf_from_memory(std::string_view data, const std::string& path, const std::string& folder,
                            const LoadOptions& opt) {
  if (data.size() > UINT32_MAX) throw Error(path, 0, "file larger than 4 GiB");
  const bool binary = data.compare(0, 4, "glTF") == 0;
  // tinygltf converts JSON values recursively: a deep nesting would overflow the stack
  check_json_depth(binary ? glb_json_chunk(data, path) : data, path);
  SandboxedFiles files{folder};
  tinygltf::TinyGLTF gltf;
  gltf.SetFsCallbacks(
      {&SandboxedFiles::exists, &SandboxedFiles::expand, &SandboxedFiles::read, &SandboxedFiles::write, &files});
  gltf.SetImageLoader(&skip_image, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  const auto* bytes = reinterpret_cast<const unsigned char*>(data.data());
  const auto size = static_cast<unsigned int>(data.size());
  const bool ok = binary ? gltf.LoadBinaryFromMemory(&model, &err, &warn, bytes, size, folder)
                         : gltf.LoadASCIIFromString(&model, &err, &warn, data.data(), size, folder);
  if (!ok || !warn.empty()) {
    std::string msg = err + (err.empty() || warn.empty() ? "" : "; ") + warn;
    while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
    throw Error(path, 0, "glTF: " + (msg.empty() ? std::string("cannot be parsed") : msg));
  }
  return GltfReader(path, model, opt).read();
}

}  // namespace cutrace
