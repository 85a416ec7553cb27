// Wavefront OBJ + MTL loader: the whole file is read into memory and parsed line by line with
// std::from_chars; faces are fan-triangulated and materials mapped onto the Whitted material.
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
  MtlParser(std::string path, Scene* scene, std::unordered_map<std::string, uint32_t>* by_name)
      : path_(std::move(path)), scene_(scene), by_name_(by_name) {}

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
      }
      // other statements (Ka, Tr, map_*, bump, ...) carry nothing the Whitted material uses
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

  void finish() {
    if (!open_) return;
    if (by_name_->count(current_.name) == 0)
      (*by_name_)[current_.name] = scene_->add_material(current_.name, current_.to_material());
    open_ = false;
  }

  std::string path_;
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
      } else if (key == "f") {
        face(rest);
      } else if (key == "usemtl") {
        use_material(detail::trim(rest));
      } else if (key == "mtllib") {
        material_library(rest);
      }
      // vt (texture coordinates are not used), o, g, s and other statements ignored
    }
    check_forward(forward_vertex_, scene_.positions.size(), "vertex");
    check_forward(forward_normal_, normals_.size(), "normal");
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
  /// normal index (or UINT32_MAX) goes to *normal.
  uint32_t reference(std::string_view tok, uint32_t* normal) {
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
        if (part == 1 && !num.empty()) *normal = resolve(other, normals_.size(), "normal", &forward_normal_);
        tail = s == std::string_view::npos ? std::string_view() : tail.substr(s + 1);
      }
    }
    return resolve(v, scene_.positions.size(), "vertex", &forward_vertex_);
  }

  void face(std::string_view rest) {
    poly_.clear();
    poly_normals_.clear();
    for (std::string_view tok = detail::next_token(&rest); !tok.empty(); tok = detail::next_token(&rest)) {
      uint32_t n;
      poly_.push_back(reference(tok, &n));
      poly_normals_.push_back(n);
      any_normal_ |= n != UINT32_MAX;
    }
    if (poly_.size() < 3) fail("face with " + std::to_string(poly_.size()) + " vertices (needs at least 3)");
    if (poly_.size() > 3) ++scene_.stats.polygons_triangulated;
    if (material_ == UINT32_MAX) material_ = scene_.add_material("default", Material{});
    for (size_t k = 1; k + 1 < poly_.size(); ++k) {
      scene_.indices.insert(scene_.indices.end(), {poly_[0], poly_[k], poly_[k + 1]});
      corner_normal_.insert(corner_normal_.end(), {poly_normals_[0], poly_normals_[k], poly_normals_[k + 1]});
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
      MtlParser(mtl, &scene_, &materials_).parse(text);
    }
  }

  std::string path_, folder_;
  Scene scene_;
  std::unordered_map<std::string, uint32_t> materials_;  // name → index in scene_.materials
  uint32_t material_ = UINT32_MAX;                       // current material; none before first face
  std::vector<uint32_t> poly_;                           // the face being read
  uint64_t line_ = 0;
  Forward forward_vertex_, forward_normal_;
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
