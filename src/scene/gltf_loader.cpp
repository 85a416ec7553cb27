// glTF 2.0 loader (.gltf and .glb) on top of tinygltf: tinygltf parses the file and its buffers;
// this file walks the node tree, applies the node transforms and gathers triangle primitives.
// External files are read only from inside the folder of the glTF file. tinygltf is not trusted
// with hostile bytes: the GLB layout and the JSON nesting depth are checked here before it sees them.
#include <tiny_gltf.h>  // configured and implemented in src/third_party/implementations.cpp

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <optional>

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

/// tinygltf's image callback: keeps the encoded bytes of embedded images (data URIs, GLB buffer
/// views) undecoded; GltfReader decodes the images materials use (TextureStore::add_image).
/// External images keep their URI (TINYGLTF_NO_EXTERNAL_IMAGE) and are read by GltfReader.
bool keep_image_bytes(tinygltf::Image* image, const int, std::string*, std::string*, int, int, const unsigned char* bytes,
                      int size, void*) {
  if (bytes && size > 0) image->image.assign(bytes, bytes + size);
  return true;
}

/// A URI's %XX escapes decoded (glTF URIs are URI-encoded: "my%20texture.png").
std::string uri_decode(const std::string& uri) {
  std::string out;
  for (size_t i = 0; i < uri.size(); ++i) {
    const auto hex = [](char c) { return c >= '0' && c <= '9' ? c - '0' : (c >= 'a' && c <= 'f' ? c - 'a' + 10 : (c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1)); };
    if (uri[i] == '%' && i + 2 < uri.size() && hex(uri[i + 1]) >= 0 && hex(uri[i + 2]) >= 0) {
      out.push_back(char(hex(uri[i + 1]) * 16 + hex(uri[i + 2])));
      i += 2;
    } else {
      out.push_back(uri[i]);
    }
  }
  return out;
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
  GltfReader(const std::string& path, const std::string& folder, const tinygltf::Model& model, const LoadOptions& opt)
      : path_(path), folder_(folder), model_(model), keep_instances_(opt.keep_instances) {}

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
    // per-corner arrays cover every triangle: zeros ("none") after the last primitive that had them
    if (!scene_.uvs.empty()) scene_.uvs.resize(scene_.indices.size());
    if (!scene_.normals.empty()) scene_.normals.resize(scene_.indices.size());
    if (!scene_.tangents.empty()) scene_.tangents.resize(scene_.indices.size());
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

  /// glTF metallic-roughness onto Material (apply_metal_rough in scene/material.h: diffuse, a
  /// metal's mirror or specular lobe, F0 = 0.04, roughness, KHR_materials_transmission's glass
  /// with KHR_materials_ior's index, default 1.5); emissiveFactor × KHR_materials_emissive_strength
  /// → emission; alphaMode and alphaCutoff; the texture maps (read_texture_slot).
  void add_materials() {
    for (size_t i = 0; i < model_.materials.size(); ++i) {
      const tinygltf::Material& g = model_.materials[i];
      const tinygltf::PbrMetallicRoughness& pbr = g.pbrMetallicRoughness;
      const std::string where = "material " + std::to_string(i);
      Material m;
      Vec3f base(1.f);
      if (pbr.baseColorFactor.size() >= 3)
        base = Vec3f(float(pbr.baseColorFactor[0]), float(pbr.baseColorFactor[1]), float(pbr.baseColorFactor[2]));
      if (pbr.baseColorFactor.size() == 4) m.alpha = float(pbr.baseColorFactor[3]);
      m.metal_rough = 1;
      m.base_color = base;
      m.metallic = std::fmin(1.f, std::fmax(0.f, float(pbr.metallicFactor)));
      const float transmission = float(extension_number(g, "KHR_materials_transmission", "transmissionFactor", 0.0));
      if (transmission > 0.f) {
        m.transmission_factor = std::fmin(1.f, transmission);
        m.ior = float(extension_number(g, "KHR_materials_ior", "ior", 1.5));
        if (!(m.ior >= 1.f && m.ior < 10.f)) fail(where + ": KHR_materials_ior ior must be in [1, 10)");
      }
      apply_metal_rough(m, base, m.metallic, float(pbr.roughnessFactor));
      if (g.emissiveFactor.size() == 3)
        m.emission = Vec3f(float(g.emissiveFactor[0]), float(g.emissiveFactor[1]), float(g.emissiveFactor[2])) *
                     float(extension_number(g, "KHR_materials_emissive_strength", "emissiveStrength", 1.0));
      if (g.alphaMode == "MASK") m.alpha_mode = AlphaMode::Mask;
      else if (g.alphaMode == "BLEND") m.alpha_mode = AlphaMode::Blend;
      else if (g.alphaMode != "OPAQUE") fail(where + ": alphaMode '" + g.alphaMode + "' (expected OPAQUE, MASK or BLEND)");
      m.alpha_cutoff = float(g.alphaCutoff);
      if (!std::isfinite(m.alpha) || !std::isfinite(m.alpha_cutoff) || !(m.alpha_cutoff >= 0.f))
        fail(where + ": baseColorFactor alpha and alphaCutoff must be finite, the cutoff >= 0");
      m.base_color_map = read_texture_slot(pbr.baseColorTexture.index, pbr.baseColorTexture.texCoord,
                                           pbr.baseColorTexture.extensions, where + " baseColorTexture", true);
      m.metal_rough_map = read_texture_slot(pbr.metallicRoughnessTexture.index, pbr.metallicRoughnessTexture.texCoord,
                                            pbr.metallicRoughnessTexture.extensions, where + " metallicRoughnessTexture", false);
      m.normal_map = read_texture_slot(g.normalTexture.index, g.normalTexture.texCoord, g.normalTexture.extensions,
                                       where + " normalTexture", false);
      m.normal_scale = float(g.normalTexture.scale);
      m.emissive_map = read_texture_slot(g.emissiveTexture.index, g.emissiveTexture.texCoord, g.emissiveTexture.extensions,
                                         where + " emissiveTexture", true);
      m.occlusion_map = read_texture_slot(g.occlusionTexture.index, g.occlusionTexture.texCoord,
                                          g.occlusionTexture.extensions, where + " occlusionTexture", false);
      m.occlusion_strength = float(g.occlusionTexture.strength);
      if (!std::isfinite(m.normal_scale) || !std::isfinite(m.occlusion_strength))
        fail(where + ": normalTexture scale and occlusionTexture strength must be finite");
      // names must be unique: an unnamed or repeated one gets its index
      std::string name = g.name.empty() ? "material" + std::to_string(i) : g.name;
      if (std::find(scene_.material_names.begin(), scene_.material_names.end(), name) != scene_.material_names.end())
        name += "#" + std::to_string(i);
      material_index_.push_back(scene_.add_material(name, m));
    }
  }

  /// A material's texture reference (`index` −1: none): the texture, decoded on first use, and
  /// its KHR_texture_transform (offset, rotation, scale) as the slot's coordinate map. Only
  /// TEXCOORD_0 is read; a reference to another set is refused. `srgb`: read as colour (its mip
  /// levels are averaged in linear values).
  TextureSlot read_texture_slot(int index, int tex_coord, const tinygltf::ExtensionMap& ext, const std::string& where,
                                bool srgb) {
    TextureSlot slot;
    if (index < 0) return slot;
    const auto xf = ext.find("KHR_texture_transform");
    if (xf != ext.end() && xf->second.IsObject()) {
      const tinygltf::Value& v = xf->second;
      const auto pair = [&](const char* key, double fallback, double out[2]) {
        out[0] = out[1] = fallback;
        if (!v.Has(key)) return;
        const tinygltf::Value& a = v.Get(key);
        if (!a.IsArray() || a.ArrayLen() != 2 || !a.Get(0).IsNumber() || !a.Get(1).IsNumber())
          fail(where + ": KHR_texture_transform " + key + " must be two numbers");
        out[0] = a.Get(0).GetNumberAsDouble();
        out[1] = a.Get(1).GetNumberAsDouble();
      };
      double offset[2], scale[2];
      pair("offset", 0.0, offset);
      pair("scale", 1.0, scale);
      const double r = v.Has("rotation") && v.Get("rotation").IsNumber() ? v.Get("rotation").GetNumberAsDouble() : 0.0;
      if (v.Has("texCoord") && v.Get("texCoord").IsNumber()) tex_coord = int(v.Get("texCoord").GetNumberAsDouble());
      // uv' = T · R · S · uv (the extension's matrix order)
      const double c = std::cos(r), s = std::sin(r);
      const double m[6] = {c * scale[0], s * scale[1], offset[0], -s * scale[0], c * scale[1], offset[1]};
      for (int k = 0; k < 6; ++k) {
        if (!std::isfinite(m[k])) fail(where + ": KHR_texture_transform must be finite");
        slot.xf[k] = float(m[k]);
      }
    }
    if (tex_coord != 0) fail(where + ": texCoord " + std::to_string(tex_coord) + " (only TEXCOORD_0 is supported)");
    slot.texture = texture(index, where, srgb);
    return slot;
  }

  /// The store's texture for glTF texture `index` (its image decoded once, its sampler's wrap
  /// modes and magnification filter), one per colour space it is read in (its mip levels differ).
  uint32_t texture(int index, const std::string& where, bool srgb) {
    if (index < 0 || size_t(index) >= model_.textures.size())
      fail(where + ": texture " + std::to_string(index) + " does not exist (the file has " +
           std::to_string(model_.textures.size()) + ")");
    texture_index_.resize(2 * model_.textures.size(), kNoTexture);
    uint32_t& cached = texture_index_[2 * size_t(index) + (srgb ? 1 : 0)];
    if (cached != kNoTexture) return cached;
    const tinygltf::Texture& t = model_.textures[size_t(index)];
    const std::string what = where + ": texture " + std::to_string(index);
    if (t.source < 0 || size_t(t.source) >= model_.images.size())
      fail(what + ": image " + std::to_string(t.source) + " does not exist (the file has " +
           std::to_string(model_.images.size()) + ")");
    const auto wrap = [&](int mode) {
      if (mode == TINYGLTF_TEXTURE_WRAP_REPEAT) return TextureWrap::Repeat;
      if (mode == TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE) return TextureWrap::ClampToEdge;
      if (mode == TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT) return TextureWrap::MirroredRepeat;
      fail(what + ": sampler wrap mode " + std::to_string(mode) + " (expected 10497, 33071 or 33648)");
    };
    TextureWrap ws = TextureWrap::Repeat, wt = TextureWrap::Repeat;
    bool nearest = false;
    if (t.sampler >= 0) {
      const tinygltf::Sampler& smp = at(model_.samplers, t.sampler, "sampler");
      ws = wrap(smp.wrapS);
      wt = wrap(smp.wrapT);
      nearest = smp.magFilter == TINYGLTF_TEXTURE_FILTER_NEAREST;
    }
    const Image img = image(t.source, what);
    cached = scene_.textures.add_texture(img.offset, img.width, img.height, ws, wt, nearest, img.name, srgb);
    return cached;
  }

  struct Image {
    uint64_t offset;
    uint32_t width, height;
    std::string name;
  };

  /// glTF image `index`, decoded into the store on first use: embedded bytes (data URI, buffer
  /// view) or the file its URI names inside the glTF file's folder.
  Image image(int index, const std::string& what) {
    images_.resize(model_.images.size());
    std::optional<Image>& cached = images_[size_t(index)];
    if (cached) return *cached;
    const tinygltf::Image& im = model_.images[size_t(index)];
    Image out;
    std::string bytes;
    if (!im.image.empty()) {
      out.name = path_ + " image " + std::to_string(index);
      bytes.assign(im.image.begin(), im.image.end());
    } else if (!im.uri.empty()) {
      const std::string file = detail::resolve_path(folder_, uri_decode(im.uri));
      out.name = file;
      if (!detail::is_inside_folder(folder_, file))
        fail(what + ": refusing to read image '" + im.uri + "': outside the scene folder");
      try {
        bytes = read_file_string(file);
      } catch (const Error& e) {
        fail(what + ": " + e.what());
      }
    } else {
      fail(what + ": image " + std::to_string(index) + " has neither data nor a URI");
    }
    try {
      out.offset = scene_.textures.add_image(bytes, out.name, &out.width, &out.height);
    } catch (const Error& e) {
      fail(what + ": " + e.what());
    }
    cached = out;
    return out;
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
      add_corner_attributes(prim, idx, pos.count, xf, mat, where);
      for (uint32_t i : idx) scene_.indices.push_back(base + i);
      scene_.tri_material.insert(scene_.tri_material.end(), idx.size() / 3, mat);
    }
  }

  /// The per-corner attributes of a primitive's triangles `idx` (before they are appended):
  /// TEXCOORD_0 (float, or normalized unsigned byte / short), NORMAL and TANGENT, transformed like
  /// the positions. A textured material on a primitive without TEXCOORD_0 is refused.
  void add_corner_attributes(const tinygltf::Primitive& prim, const std::vector<uint32_t>& idx, size_t num_vertices,
                             const detail::Affine& xf, uint32_t mat, const std::string& where) {
    const size_t corners = scene_.indices.size();
    const auto find = [&](const char* name) {
      const auto it = prim.attributes.find(name);
      return it == prim.attributes.end() ? -1 : it->second;
    };
    const auto check_count = [&](const AccessorData& a, const char* name) {
      if (a.count != num_vertices)
        fail(where + ": " + name + " has " + std::to_string(a.count) + " elements for " + std::to_string(num_vertices) + " vertices");
    };
    const int uv = find("TEXCOORD_0");
    if (uv >= 0) {
      const tinygltf::Accessor& acc = at(model_.accessors, uv, "accessor");
      const int ct = acc.componentType;
      if (ct != TINYGLTF_COMPONENT_TYPE_FLOAT && !(acc.normalized && (ct == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE ||
                                                                     ct == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT)))
        fail(where + ": TEXCOORD_0 must be float or normalized unsigned byte / short");
      const AccessorData a = accessor(uv, ct, TINYGLTF_TYPE_VEC2, where + " TEXCOORD_0");
      check_count(a, "TEXCOORD_0");
      scene_.uvs.resize(corners);
      for (uint32_t i : idx) {
        const unsigned char* p = a.data + size_t(i) * a.stride;
        float c[2];
        for (int k = 0; k < 2; ++k) {
          if (ct == TINYGLTF_COMPONENT_TYPE_FLOAT) {
            std::memcpy(&c[k], p + 4 * k, 4);
          } else if (ct == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE) {
            c[k] = p[k] / 255.f;
          } else {
            uint16_t u16;
            std::memcpy(&u16, p + 2 * k, 2);
            c[k] = u16 / 65535.f;
          }
        }
        scene_.uvs.push_back(Vec2f{c[0], c[1]});
      }
    } else if (scene_.materials[mat].has_textures()) {
      fail(where + ": its material " + scene_.material_names[mat] + " has textures but the primitive has no TEXCOORD_0");
    }
    const int nrm = find("NORMAL");
    if (nrm >= 0) {
      const AccessorData a = accessor(nrm, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, where + " NORMAL");
      check_count(a, "NORMAL");
      scene_.normals.resize(corners);
      for (uint32_t i : idx) {
        float c[3];
        std::memcpy(c, a.data + size_t(i) * a.stride, sizeof c);
        const Vec3f n = xf.apply_normal(Vec3f(c[0], c[1], c[2]));
        scene_.normals.push_back(is_finite(n) ? n : Vec3f(0.f));
      }
    }
    const int tan = find("TANGENT");
    if (tan >= 0) {
      const AccessorData a = accessor(tan, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4, where + " TANGENT");
      check_count(a, "TANGENT");
      // a mirroring transform flips the bitangent's side relative to normal × tangent
      const double det = xf.m[0][0] * (xf.m[1][1] * xf.m[2][2] - xf.m[1][2] * xf.m[2][1]) -
                         xf.m[0][1] * (xf.m[1][0] * xf.m[2][2] - xf.m[1][2] * xf.m[2][0]) +
                         xf.m[0][2] * (xf.m[1][0] * xf.m[2][1] - xf.m[1][1] * xf.m[2][0]);
      scene_.tangents.resize(corners);
      for (uint32_t i : idx) {
        float c[4];
        std::memcpy(c, a.data + size_t(i) * a.stride, sizeof c);
        const Vec3f t = xf.apply_vector(Vec3f(c[0], c[1], c[2]));
        const float w = (c[3] < 0.f) != (det < 0.0) ? -1.f : 1.f;
        scene_.tangents.push_back(is_finite(t) ? Vec4f{t.x, t.y, t.z, w} : Vec4f{});
      }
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
  const std::string& folder_;  // external images are read from here only
  const tinygltf::Model& model_;
  Scene scene_;
  std::vector<uint32_t> material_index_;  // glTF material → index in scene_.materials
  std::vector<uint32_t> texture_index_;   // 2 × glTF texture + sRGB → index in scene_.textures (kNoTexture: not yet)
  std::vector<std::optional<Image>> images_;  // glTF image → where its texels are (once decoded)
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
  gltf.SetImageLoader(&keep_image_bytes, nullptr);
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
  return GltfReader(path, folder, model, opt).read();
}

}  // namespace cutrace
