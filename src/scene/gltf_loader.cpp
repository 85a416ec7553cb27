// glTF 2.0 loader (.gltf and .glb) on top of tinygltf: tinygltf parses the file and its buffers;
// this file walks the node tree, applies the node transforms and gathers triangle primitives.
// External files are read only from inside the folder of the glTF file.
#include <tiny_gltf.h>  // configured and implemented in src/third_party/implementations.cpp

#include <algorithm>
#include <filesystem>

#include "cutrace/core/error.h"
#include "cutrace/scene/loaders.h"
#include "scene/loader_util.h"

namespace cutrace {
namespace {

namespace fs = std::filesystem;

/// tinygltf file-system callbacks that read only files inside `root` (the glTF file's folder,
/// canonical): references that resolve elsewhere ("..", symbolic links) are refused.
struct SandboxedFiles {
  fs::path root;

  static bool exists(const std::string& path, void*) {
    std::error_code ec;
    return fs::is_regular_file(path, ec);
  }
  static std::string expand(const std::string& path, void*) { return path; }  // no ~ or $VAR expansion
  static bool read(std::vector<unsigned char>* out, std::string* err, const std::string& path, void* self) {
    std::error_code ec;
    const fs::path real = fs::weakly_canonical(path, ec);
    const fs::path rel = real.lexically_relative(static_cast<SandboxedFiles*>(self)->root);
    if (ec || rel.empty() || *rel.begin() == "..") {
      *err = "refusing to read a file outside the scene folder";
      return false;
    }
    try {
      const std::string data = detail::read_file(path);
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

/// The elements of an accessor: `count` of them, `stride` bytes apart, from `data`.
struct AccessorData {
  const unsigned char* data;
  size_t stride;
  size_t count;
};

class GltfReader {
 public:
  GltfReader(const std::string& path, const tinygltf::Model& model) : path_(path), model_(model) {}

  Scene read() {
    add_materials();
    visited_.assign(model_.nodes.size(), false);
    const int scene = model_.defaultScene >= 0 ? model_.defaultScene : (model_.scenes.empty() ? -1 : 0);
    if (scene >= static_cast<int>(model_.scenes.size()))
      fail("default scene " + std::to_string(scene) + " does not exist");
    if (scene < 0) {
      for (size_t m = 0; m < model_.meshes.size(); ++m) add_mesh(static_cast<int>(m), detail::Affine());
    } else {
      for (int n : model_.scenes[scene].nodes) add_node(n);
    }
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

  /// baseColorFactor → diffuse, emissiveFactor → emission; a smooth metal (metallic > 0.5,
  /// roughness < 0.5) becomes a mirror of its base colour with diffuse scaled by 1 − metallic.
  void add_materials() {
    for (size_t i = 0; i < model_.materials.size(); ++i) {
      const tinygltf::Material& g = model_.materials[i];
      const tinygltf::PbrMetallicRoughness& pbr = g.pbrMetallicRoughness;
      Material m;
      if (pbr.baseColorFactor.size() >= 3)
        m.diffuse = Vec3f(float(pbr.baseColorFactor[0]), float(pbr.baseColorFactor[1]), float(pbr.baseColorFactor[2]));
      if (g.emissiveFactor.size() == 3)
        m.emission = Vec3f(float(g.emissiveFactor[0]), float(g.emissiveFactor[1]), float(g.emissiveFactor[2]));
      if (pbr.metallicFactor > 0.5 && pbr.roughnessFactor < 0.5) {
        m.mirror = m.diffuse;
        m.diffuse = m.diffuse * float(1.0 - pbr.metallicFactor);
      }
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

  /// The meshes under root node `root`, with the node transforms composed down the tree
  /// (iteratively: a file's tree may be deep).
  void add_node(int root) {
    std::vector<std::pair<int, detail::Affine>> stack{{root, detail::Affine()}};
    while (!stack.empty()) {
      const auto [index, above] = stack.back();
      stack.pop_back();
      const tinygltf::Node& n = at(model_.nodes, index, "node");
      if (visited_[static_cast<size_t>(index)])
        fail("node " + std::to_string(index) + " is reached twice (the node graph must be a tree)");
      visited_[static_cast<size_t>(index)] = true;
      const detail::Affine world = above * local_transform(n);
      if (n.mesh >= 0) add_mesh(n.mesh, world);
      for (auto c = n.children.rbegin(); c != n.children.rend(); ++c) stack.emplace_back(*c, world);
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
};

}  // namespace

Scene load_gltf(const std::string& path) {
  return load_gltf_from_memory(detail::read_file(path), path, detail::parent_folder(path));
}

Scene load_gltf_from_memory(std::string_view data, const std::string& path, const std::string& folder) {
  if (data.size() > UINT32_MAX) throw Error(path, 0, "file larger than 4 GiB");
  SandboxedFiles files{fs::weakly_canonical(fs::absolute(folder))};
  tinygltf::TinyGLTF gltf;
  gltf.SetFsCallbacks(
      {&SandboxedFiles::exists, &SandboxedFiles::expand, &SandboxedFiles::read, &SandboxedFiles::write, &files});
  gltf.SetImageLoader(&skip_image, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  const auto* bytes = reinterpret_cast<const unsigned char*>(data.data());
  const auto size = static_cast<unsigned int>(data.size());
  const bool binary = data.compare(0, 4, "glTF") == 0;
  const bool ok = binary ? gltf.LoadBinaryFromMemory(&model, &err, &warn, bytes, size, folder)
                         : gltf.LoadASCIIFromString(&model, &err, &warn, data.data(), size, folder);
  if (!ok || !warn.empty()) {
    std::string msg = err + (err.empty() || warn.empty() ? "" : "; ") + warn;
    while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
    throw Error(path, 0, "glTF: " + (msg.empty() ? std::string("cannot be parsed") : msg));
  }
  return GltfReader(path, model).read();
}

}  // namespace cutrace
