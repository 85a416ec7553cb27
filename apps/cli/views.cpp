// Reading views.json: every key checked for its JSON type and range, errors naming the file, the
// view and the key.
#include "views.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"

namespace cutrace {
namespace {

using json = nlohmann::json;

class ViewReader {
 public:
  ViewReader(const std::string& file, const std::string& name, const json& v) : file_(file), name_(name), v_(v) {}

  View read() const {
    if (!v_.is_object()) fail("expected an object with mesh, eye, target, up, vfov, light, ao_radius");
    View view;
    view.name = name_;
    const json& mesh = at("mesh");
    if (!mesh.is_string()) fail_key("mesh", "expected a string");
    view.mesh = mesh.get<std::string>();
    view.cam.eye = vec3("eye");
    view.cam.target = vec3("target");
    view.cam.up = vec3("up");
    view.cam.vfov_deg = number("vfov");
    view.light = vec3("light");
    view.ao_radius = number("ao_radius");
    if (!(view.ao_radius > 0.f)) fail_key("ao_radius", "must be positive");
    const std::string problem = camera_problem(view.cam);
    if (!problem.empty()) fail("camera (eye, target, up, vfov): " + problem);
    return view;
  }

 private:
  [[noreturn]] void fail(const std::string& msg) const { throw Error(file_, 0, "view '" + name_ + "': " + msg); }
  [[noreturn]] void fail_key(const char* key, const std::string& msg) const { fail("key '" + std::string(key) + "': " + msg); }

  const json& at(const char* key) const {
    const auto it = v_.find(key);
    if (it == v_.end()) fail_key(key, "missing");
    return *it;
  }
  /// A finite number (float range).
  static bool to_float(const json& j, float* out) {
    if (!j.is_number()) return false;
    *out = j.get<float>();
    return std::isfinite(*out);
  }
  float number(const char* key) const {
    float f = 0.f;
    if (!to_float(at(key), &f)) fail_key(key, "expected a finite number");
    return f;
  }
  Vec3f vec3(const char* key) const {
    const json& a = at(key);
    float c[3];
    if (!a.is_array() || a.size() != 3 || !to_float(a[0], &c[0]) || !to_float(a[1], &c[1]) || !to_float(a[2], &c[2]))
      fail_key(key, "expected an array of 3 finite numbers");
    return Vec3f(c[0], c[1], c[2]);
  }

  const std::string& file_;
  const std::string& name_;
  const json& v_;
};

}  // namespace

std::vector<View> read_views(const std::string& file) {
  const std::string text = read_file_string(file);
  json j;
  try {
    j = json::parse(text);
  } catch (const std::exception& e) {
    throw Error(file, 0, std::string("malformed JSON: ") + e.what());
  }
  if (!j.is_object()) throw Error(file, 0, "expected an object of views by name");
  std::vector<View> views;
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key().rfind('_', 0) == 0) continue;  // "_doc"
    views.push_back(ViewReader(file, it.key(), it.value()).read());
  }
  return views;
}

View find_view(const std::string& file, const std::string& name) {
  for (const View& v : read_views(file))
    if (v.name == name) return v;
  throw Error(file, 0, "no view named '" + name + "'");
}

}  // namespace cutrace
