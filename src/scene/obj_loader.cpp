// Wavefront OBJ + MTL loader: the whole file is read into memory and parsed line by line with
// std::from_chars; faces are fan-triangulated and materials mapped onto the material model
// (texture maps decoded into the scene's TextureStore).
#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/scene/loaders.h"
#include "scene/loader_util.h"

namespace cutrace {
namespace {

/// One MTL material while it is being read; mapped onto Material when complete.
struct MtlEntry {
  std::string name;
  Material m;
  Vec3f tf{0.f, 0.f, 0.f};
  int illum = 2;

  /// illum 3: mirror = Ks; 5: mirror = Ks with Fresnel; 4, 6, 7: glass (Tf, or white when Tf is
  /// absent or black; ior = Ni); anything else opaque.
  Material to_material() const {
    Material out = m;
    if (illum == 3 || illum == 5) {
      out.mirror = m.specular;
      out.fresnel_mirror = illum == 5 ? 1u : 0u;
    } else if (illum == 4 || illum == 6 || illum == 7) {
      out.transmission = max_component(tf) > 0.f ? tf : Vec3f(1.f);
      out.mirror = Vec3f(0.f);
    }
    return out;
  }
};

/// Reads an MTL file, adding its materials to `scene` and `by_name` (the first definition of a
/// name wins).
class MtlParser {
 public:
  /// `sandbox`: the folder texture files must lie in (the OBJ file's).
  MtlParser(std::string path, std::string sandbox, Scene* scene, std::unordered_map<std::string, uint32_t>* by_name)
      : path_(std::move(path)), sandbox_(std::move(sandbox)), scene_(scene), by_name_(by_name) {}

  void parse(std::string_view text) {
    detail::LineCursor lines(text);
    std::string_view line;
    while (lines.next(&line)) {
      line_ = lines.line_number();
      std::string_view rest = detail::strip_comment(line);
      const std::string_view key = detail::next_token(&rest);
      if (key.empty()) continue;
      if (key == "newmtl") {
        finish();
        const std::string_view name = detail::trim(rest);
        if (name.empty()) fail("newmtl without a name");
        current_ = MtlEntry{std::string(name), Material{}, Vec3f(0.f), 2};
        open_ = true;
        continue;
      }
      if (key == "Kd") {
        entry(key)->diffuse = color(key, rest);
      } else if (key == "Ks") {
        entry(key)->specular = color(key, rest);
      } else if (key == "Ke") {
        entry(key)->emission = color(key, rest);
      } else if (key == "Tf") {
        current_.tf = color(key, rest);
      } else if (key == "Ns") {
        entry(key)->shininess = number(key, rest);
      } else if (key == "Ni") {
        entry(key)->ior = number(key, rest);
      } else if (key == "d") {
        number(key, rest);  // validated; the Whitted material has no partial opacity
      } else if (key == "illum") {
        entry(key);
        int64_t v = 0;
        const std::string_view tok = detail::next_token(&rest);
        if (!detail::parse_int(tok, &v) || !detail::trim(rest).empty()) fail("malformed illum value");
        current_.illum = static_cast<int>(v);
      } else if (key == "map_Kd") {
        entry(key)->base_color_map = texture_map(key, rest, false);
      } else if (key == "map_Ke") {
        entry(key)->emissive_map = texture_map(key, rest, false);
      } else if (key == "norm" || key == "map_norm") {
        entry(key)->normal_map = texture_map(key, rest, false);
      } else if (key == "map_bump" || key == "bump" || key == "map_Bump") {
        entry(key)->normal_map = texture_map(key, rest, true);
      }
      // other statements (Ka, Tr, map_Ks, map_d, ...) carry nothing the material model uses
    }
    finish();
  }

 private:
  [[noreturn]] void fail(const std::string& msg) const { throw Error(path_, line_, msg); }

  /// The material being defined; `key` before any newmtl is an error.
  Material* entry(std::string_view key) {
    if (!open_) fail(std::string(key) + " before any newmtl");
    return &current_.m;
  }

  float number(std::string_view key, std::string_view rest) {
    entry(key);
    float v = 0.f;
    const std::string_view tok = detail::next_token(&rest);
    if (!detail::parse_float(tok, &v) || !detail::trim(rest).empty())
      fail("malformed number in " + std::string(key) + ": '" + std::string(detail::trim(tok)) + "'");
    return v;
  }

  /// "r g b", or a single value for grey.
  Vec3f color(std::string_view key, std::string_view rest) {
    entry(key);
    float c[3];
    int n = 0;
    for (std::string_view tok = detail::next_token(&rest); !tok.empty(); tok = detail::next_token(&rest)) {
      if (n == 3 || !detail::parse_float(tok, &c[n]))
        fail("malformed colour in " + std::string(key) + ": '" + std::string(tok) + "'");
      ++n;
    }
    if (n == 1) return Vec3f(c[0]);
    if (n != 3) fail(std::string(key) + " needs 1 or 3 numbers");
    return Vec3f(c[0], c[1], c[2]);
  }

  /// A texture statement: options -o, -s (offset and scale of u and v), -clamp on|off and, for bump
  /// maps, -bm (the bump multiplier), then the file name (relative to the MTL file; spaces
  /// allowed). Bump maps become normal maps (TextureStore::add_bump_image). OBJ's v points up the
  /// image; the slot's transform works on the flipped coordinates the scene stores.
  TextureSlot texture_map(std::string_view key, std::string_view rest, bool bump) {
    const std::string k(key);
    float offset[2] = {0.f, 0.f}, scale[2] = {1.f, 1.f}, bm = 1.f;
    bool clamp = false;
    rest = detail::trim(rest);
    while (!rest.empty() && rest.front() == '-') {
      std::string_view probe = rest;
      const std::string_view opt = detail::next_token(&probe);
      rest = probe;
      if (opt == "-o" || opt == "-s") {
        float* out = opt == "-o" ? offset : scale;
        for (int n = 0; n < 3; ++n) {  // u [v [w]]: w is ignored
          std::string_view look = rest;
          float x;
          if (!detail::parse_float(detail::next_token(&look), &x)) {
            if (n == 0) fail(k + ": " + std::string(opt) + " needs a number");
            break;
          }
          if (n < 2) out[n] = x;
          rest = look;
        }
      } else if (opt == "-clamp") {
        const std::string_view v = detail::next_token(&rest);
        if (v != "on" && v != "off") fail(k + ": -clamp must be on or off");
        clamp = v == "on";
      } else if (opt == "-bm" && bump) {
        if (!detail::parse_float(detail::next_token(&rest), &bm) || !std::isfinite(bm)) fail(k + ": -bm needs a number");
      } else {
        fail(k + ": option " + std::string(opt) + " is not supported (only -o, -s, -clamp" + (bump ? ", -bm" : "") + ")");
      }
      rest = detail::trim(rest);
    }
    const std::string file_name(detail::trim(rest));
    if (file_name.empty()) fail(k + " without a file name");
    const std::string file = detail::resolve_path(detail::parent_folder(path_), file_name);
    if (!detail::is_inside_folder(sandbox_, file))
      fail(k + ": refusing to read '" + file_name + "': outside the scene folder " + sandbox_);
    for (float x : {offset[0], offset[1], scale[0], scale[1]})
      if (!std::isfinite(x)) fail(k + ": -o and -s must be finite");
    uint32_t w = 0, h = 0;
    uint64_t texel_offset = 0;
    try {
      const std::string bytes = read_file_string(file);
      texel_offset = bump ? scene_->textures.add_bump_image(bytes, file, bm, &w, &h)
                          : scene_->textures.add_image(bytes, file, &w, &h);
    } catch (const Error& e) {
      fail(k + ": " + e.what());
    }
    const TextureWrap wrap = clamp ? TextureWrap::ClampToEdge : TextureWrap::Repeat;
    TextureSlot slot;
    // colour maps (map_Kd, map_Ke) are sRGB: their mip levels are averaged in linear values
    const bool srgb = key == "map_Kd" || key == "map_Ke";
    slot.texture = scene_->textures.add_texture(texel_offset, w, h, wrap, wrap, false, file, srgb);
    // u' = s u + o; in the flipped v_f = 1 − v: v_f' = s v_f + (1 − s − o)
    const float xf[6] = {scale[0], 0.f, offset[0], 0.f, scale[1], 1.f - scale[1] - offset[1]};
    std::copy(xf, xf + 6, slot.xf);
    return slot;
  }

  void finish() {
    if (!open_) return;
    if (by_name_->count(current_.name) == 0)
      (*by_name_)[current_.name] = scene_->add_material(current_.name, current_.to_material());
    open_ = false;
  }

  std::string path_, sandbox_;
  Scene* scene_;
  std::unordered_map<std::string, uint32_t>* by_name_;
  MtlEntry current_;
  bool open_ = false;
  uint64_t line_ = 0;
};

class ObjParser {
 public:
  ObjParser(const std::string& name, const std::string& folder) : path_(name), folder_(folder) {}

  Scene parse(std::string_view text) {
    detail::LineCursor lines(text);
    std::string_view line;
    while (lines.next(&line)) {
      line_ = lines.line_number();
      std::string_view rest = detail::strip_comment(line);
      const std::string_view key = detail::next_token(&rest);
      if (key == "v") {
        vertex(rest);
      } else if (key == "vn") {
        normal(rest);
      } else if (key == "vt") {
        tex_coord(rest);
      } else if (key == "f") {
        face(rest);
      } else if (key == "usemtl") {
        use_material(detail::trim(rest));
      } else if (key == "mtllib") {
        material_library(rest);
      }
      // o, g, s and other statements ignored
    }
    check_forward(forward_vertex_, scene_.positions.size(), "vertex");
    check_forward(forward_normal_, normals_.size(), "normal");
    check_forward(forward_uv_, uvs_.size(), "texture coordinate");
    if (any_uv_) {  // corner texture coordinates, flipped to the image's top-left origin
      scene_.uvs.resize(corner_uv_.size());
      for (size_t k = 0; k < corner_uv_.size(); ++k)
        scene_.uvs[k] = corner_uv_[k] == UINT32_MAX ? Vec2f{} : Vec2f{uvs_[corner_uv_[k]].x, 1.f - uvs_[corner_uv_[k]].y};
    }
    if (any_normal_) {  // corner normals, now that every vn is known
      scene_.normals.resize(corner_normal_.size());
      for (size_t k = 0; k < corner_normal_.size(); ++k) {
        const Vec3f n = corner_normal_[k] == UINT32_MAX ? Vec3f(0.f) : normals_[corner_normal_[k]];
        scene_.normals[k] = is_finite(n) && length(n) > 0.f ? normalize(n) : Vec3f(0.f);
      }
    }
    detail::finalize_mesh(&scene_);
    return std::move(scene_);
  }

 private:
  [[noreturn]] void fail(const std::string& msg) const { throw Error(path_, line_, msg); }

  /// Three numbers of a `v` or `vn` statement (anything after them is ignored: w, colours).
  Vec3f three_numbers(std::string_view rest, const char* what) {
    float c[3];
    for (float& x : c) {
      const std::string_view tok = detail::next_token(&rest);
      if (!detail::parse_float(tok, &x))
        fail(tok.empty() ? std::string(what) + " needs 3 coordinates" : "malformed number '" + std::string(tok) + "'");
    }
    return Vec3f(c[0], c[1], c[2]);
  }
  void vertex(std::string_view rest) { scene_.positions.push_back(three_numbers(rest, "vertex")); }
  /// `vt u [v [w]]` (v defaults to 0; w is ignored).
  void tex_coord(std::string_view rest) {
    Vec2f t;
    const std::string_view u = detail::next_token(&rest), v = detail::next_token(&rest);
    if (!detail::parse_float(u, &t.x)) fail(u.empty() ? "texture coordinate needs a number" : "malformed number '" + std::string(u) + "'");
    if (!v.empty() && !detail::parse_float(v, &t.y)) fail("malformed number '" + std::string(v) + "'");
    uvs_.push_back(t);
  }
  void normal(std::string_view rest) { normals_.push_back(three_numbers(rest, "normal")); }

  static std::string plural(const char* what) { return std::string(what) == "vertex" ? "vertices" : std::string(what) + "s"; }

  /// A forward reference, checked against the final count when the file is read.
  struct Forward {
    uint32_t max = 0;   // largest index beyond the elements read so far ...
    uint64_t line = 0;  // ... and its line (0: none)
  };

  /// 0-based index of an OBJ reference `v` (1-based, or negative = relative to the `count`
  /// elements read so far) to a `what` ("vertex" or "normal").
  uint32_t resolve(int64_t v, uint64_t count, const char* what, Forward* fwd) {
    if (v == 0) fail(std::string(what) + " index 0 (OBJ indices start at 1)");
    if (v < 0) {
      if (uint64_t(-(v + 1)) >= count)
        fail(std::string(what) + " index " + std::to_string(v) + " out of range (only " + std::to_string(count) + " " +
             plural(what) + " so far)");
      return static_cast<uint32_t>(int64_t(count) + v);
    }
    if (uint64_t(v) > UINT32_MAX) fail(std::string(what) + " index " + std::to_string(v) + " out of range");
    const uint32_t i = static_cast<uint32_t>(v - 1);
    if (i >= count && (fwd->line == 0 || i > fwd->max)) *fwd = Forward{i, line_};
    return i;
  }

  /// Fails if a forward reference went beyond the `count` elements the file has.
  void check_forward(const Forward& fwd, uint64_t count, const char* what) {
    if (fwd.line == 0 || fwd.max < count) return;
    line_ = fwd.line;
    fail(std::string(what) + " index " + std::to_string(fwd.max + 1) + " out of range (the file has " +
         std::to_string(count) + " " + plural(what) + ")");
  }

  /// Index of the position that face reference `tok` (v, v/vt, v//vn or v/vt/vn) names; the
  /// texture coordinate and normal indices (or UINT32_MAX) go to *uv and *normal.
  uint32_t reference(std::string_view tok, uint32_t* uv, uint32_t* normal) {
    *uv = UINT32_MAX;
    *normal = UINT32_MAX;
    const size_t slash = tok.find('/');
    int64_t v = 0, other = 0;
    if (!detail::parse_int(tok.substr(0, slash), &v)) fail("malformed face vertex '" + std::string(tok) + "'");
    if (slash != std::string_view::npos) {
      // vt and vn parts: each may be empty ("v//vn"), at most two of them
      std::string_view tail = tok.substr(slash + 1);
      for (int part = 0; part < 2 && !tail.empty(); ++part) {
        const size_t s = tail.find('/');
        const std::string_view num = tail.substr(0, s);
        if ((!num.empty() && !detail::parse_int(num, &other)) || (s != std::string_view::npos && part == 1))
          fail("malformed face vertex '" + std::string(tok) + "'");
        if (part == 0 && !num.empty()) *uv = resolve(other, uvs_.size(), "texture coordinate", &forward_uv_);
        if (part == 1 && !num.empty()) *normal = resolve(other, normals_.size(), "normal", &forward_normal_);
        tail = s == std::string_view::npos ? std::string_view() : tail.substr(s + 1);
      }
    }
    return resolve(v, scene_.positions.size(), "vertex", &forward_vertex_);
  }

  void face(std::string_view rest) {
    poly_.clear();
    poly_normals_.clear();
    poly_uvs_.clear();
    bool all_uv = true;
    for (std::string_view tok = detail::next_token(&rest); !tok.empty(); tok = detail::next_token(&rest)) {
      uint32_t n, t;
      poly_.push_back(reference(tok, &t, &n));
      poly_normals_.push_back(n);
      poly_uvs_.push_back(t);
      any_normal_ |= n != UINT32_MAX;
      any_uv_ |= t != UINT32_MAX;
      all_uv &= t != UINT32_MAX;
    }
    if (poly_.size() < 3) fail("face with " + std::to_string(poly_.size()) + " vertices (needs at least 3)");
    if (poly_.size() > 3) ++scene_.stats.polygons_triangulated;
    if (material_ == UINT32_MAX) material_ = scene_.add_material("default", Material{});
    if (!all_uv && scene_.materials[material_].has_textures())
      fail("face without texture coordinates (vt) uses the textured material '" + scene_.material_names[material_] + "'");
    for (size_t k = 1; k + 1 < poly_.size(); ++k) {
      scene_.indices.insert(scene_.indices.end(), {poly_[0], poly_[k], poly_[k + 1]});
      corner_normal_.insert(corner_normal_.end(), {poly_normals_[0], poly_normals_[k], poly_normals_[k + 1]});
      corner_uv_.insert(corner_uv_.end(), {poly_uvs_[0], poly_uvs_[k], poly_uvs_[k + 1]});
      scene_.tri_material.push_back(material_);
    }
  }

  /// A name no library defined gets the default material under that name.
  void use_material(std::string_view name) {
    if (name.empty()) fail("usemtl without a name");
    const std::string key(name);
    const auto it = materials_.find(key);
    material_ = it != materials_.end() ? it->second : (materials_[key] = scene_.add_material(key, Material{}));
  }

  void material_library(std::string_view rest) {
    for (std::string_view tok = detail::next_token(&rest); !tok.empty(); tok = detail::next_token(&rest)) {
      const std::string mtl = detail::resolve_path(folder_, std::string(tok));
      if (!detail::is_inside_folder(folder_, mtl))
        fail("mtllib: refusing to read '" + std::string(tok) + "': outside the scene folder " + folder_ +
             " (material libraries are read from the OBJ file's folder only)");
      std::string text;
      try {
        text = read_file_string(mtl);
      } catch (const Error& e) {
        fail(std::string("mtllib: ") + e.what());
      }
      MtlParser(mtl, folder_, &scene_, &materials_).parse(text);
    }
  }

  std::string path_, folder_;
  Scene scene_;
  std::unordered_map<std::string, uint32_t> materials_;  // name → index in scene_.materials
  uint32_t material_ = UINT32_MAX;                       // current material; none before first face
  std::vector<uint32_t> poly_;                           // the face being read
  uint64_t line_ = 0;
  Forward forward_vertex_, forward_normal_, forward_uv_;
  std::vector<Vec2f> uvs_;                 // vt statements, as written
  std::vector<uint32_t> poly_uvs_;         // texture coordinate index of each corner of the face being read
  std::vector<uint32_t> corner_uv_;        // texture coordinate index of each triangle corner (UINT32_MAX: none)
  bool any_uv_ = false;
  std::vector<Vec3f> normals_;             // vn statements
  std::vector<uint32_t> poly_normals_;     // normal index of each corner of the face being read
  std::vector<uint32_t> corner_normal_;    // normal index of each triangle corner (UINT32_MAX: none)
  bool any_normal_ = false;
};

}  // namespace

Scene load_obj_from_memory(std::string_view data, const std::string& name, const std::string& folder) {
  return ObjParser(name, folder).parse(data);
}

Scene load_obj(const std::string& path) {
  return load_obj_from_memory(read_file_string(path), path, detail::parent_folder(path));
}

}  // namespace cutrace
