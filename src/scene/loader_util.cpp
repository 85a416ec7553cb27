// Helpers shared by the scene loaders.
#include "scene/loader_util.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "cutrace/core/error.h"

namespace cutrace::detail {

std::string lower_extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

std::string parent_folder(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  return parent.empty() ? std::string(".") : parent.string();
}

std::string resolve_path(const std::string& folder, const std::string& rel) {
  const std::filesystem::path p(rel);
  return p.is_absolute() ? rel : (std::filesystem::path(folder) / p).string();
}

bool is_inside_folder(const std::string& folder, const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec1, ec2;
  const fs::path root = fs::weakly_canonical(fs::absolute(folder), ec1);
  const fs::path real = fs::weakly_canonical(fs::absolute(path), ec2);
  if (ec1 || ec2) return false;
  const fs::path rel = real.lexically_relative(root);
  return !rel.empty() && *rel.begin() != "..";
}

bool LineCursor::next(std::string_view* line) {
  if (rest_.empty()) return false;
  const size_t nl = rest_.find('\n');
  std::string_view l = rest_.substr(0, nl);
  rest_ = nl == std::string_view::npos ? std::string_view() : rest_.substr(nl + 1);
  if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
  *line = l;
  ++line_;
  return true;
}

std::string_view trim(std::string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && is_blank(s[b])) ++b;
  while (e > b && is_blank(s[e - 1])) --e;
  return s.substr(b, e - b);
}

std::string_view strip_comment(std::string_view line) { return line.substr(0, line.find('#')); }

std::string_view next_token(std::string_view* s) {
  size_t b = 0;
  while (b < s->size() && is_blank((*s)[b])) ++b;
  size_t e = b;
  while (e < s->size() && !is_blank((*s)[e])) ++e;
  const std::string_view tok = s->substr(b, e - b);
  s->remove_prefix(e);
  return tok;
}

namespace {

/// from_chars over the whole token, allowing the leading '+' it rejects.
template <typename T>
bool parse_whole(std::string_view tok, T* out) {
  if (tok.size() > 1 && tok[0] == '+' && tok[1] != '-') tok.remove_prefix(1);
  if (tok.empty()) return false;
  const char* end = tok.data() + tok.size();
  const auto [ptr, ec] = std::from_chars(tok.data(), end, *out);
  return ec == std::errc() && ptr == end;
}

}  // namespace

bool parse_float(std::string_view tok, float* out) { return parse_whole(tok, out); }
bool parse_double(std::string_view tok, double* out) { return parse_whole(tok, out); }
bool parse_int(std::string_view tok, int64_t* out) { return parse_whole(tok, out); }

Affine Affine::translate(double tx, double ty, double tz) {
  Affine a;
  a.m[0][3] = tx;
  a.m[1][3] = ty;
  a.m[2][3] = tz;
  return a;
}

Affine Affine::rotate(double degrees, double ax, double ay, double az) {
  const double len = std::sqrt(ax * ax + ay * ay + az * az);
  const double half = 0.5 * degrees * 3.14159265358979323846 / 180.0;
  const double s = std::sin(half) / len;
  return quaternion(ax * s, ay * s, az * s, std::cos(half));
}

Affine Affine::quaternion(double x, double y, double z, double w) {
  Affine a;
  a.m[0][0] = 1 - 2 * (y * y + z * z);
  a.m[0][1] = 2 * (x * y - z * w);
  a.m[0][2] = 2 * (x * z + y * w);
  a.m[1][0] = 2 * (x * y + z * w);
  a.m[1][1] = 1 - 2 * (x * x + z * z);
  a.m[1][2] = 2 * (y * z - x * w);
  a.m[2][0] = 2 * (x * z - y * w);
  a.m[2][1] = 2 * (y * z + x * w);
  a.m[2][2] = 1 - 2 * (x * x + y * y);
  return a;
}

Affine Affine::scale(double sx, double sy, double sz) {
  Affine a;
  a.m[0][0] = sx;
  a.m[1][1] = sy;
  a.m[2][2] = sz;
  return a;
}

Affine Affine::operator*(const Affine& b) const {
  Affine r;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 4; ++j) {
      r.m[i][j] = m[i][0] * b.m[0][j] + m[i][1] * b.m[1][j] + m[i][2] * b.m[2][j] + (j == 3 ? m[i][3] : 0.0);
    }
  }
  return r;
}

Vec3f Affine::apply(Vec3f p) const {
  double out[3];
  for (int i = 0; i < 3; ++i) out[i] = m[i][0] * p.x + m[i][1] * p.y + m[i][2] * p.z + m[i][3];
  return Vec3f(float(out[0]), float(out[1]), float(out[2]));
}

Vec3f Affine::apply_vector(Vec3f d) const {
  double out[3];
  for (int i = 0; i < 3; ++i) out[i] = m[i][0] * d.x + m[i][1] * d.y + m[i][2] * d.z;
  return Vec3f(float(out[0]), float(out[1]), float(out[2]));
}

Vec3f Affine::apply_normal(Vec3f n) const {
  if (n.x == 0.f && n.y == 0.f && n.z == 0.f) return n;
  // normals transform by the inverse transpose of the linear part: its cofactor matrix
  double r[3];
  for (int i = 0; i < 3; ++i) {
    const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
    double acc = 0.0;
    for (int j = 0; j < 3; ++j) {
      const int j1 = (j + 1) % 3, j2 = (j + 2) % 3;
      acc += (m[i1][j1] * m[i2][j2] - m[i1][j2] * m[i2][j1]) * n[j];
    }
    r[i] = acc;
  }
  const double l = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  return l > 0.0 ? Vec3f(float(r[0] / l), float(r[1] / l), float(r[2] / l)) : Vec3f(0.f);
}

void transform_scene(Scene* scene, const Affine& xf) {
  for (Vec3f& p : scene->positions) p = xf.apply(p);
  for (Sphere& s : scene->spheres) s.center = xf.apply(s.center);
  for (Vec3f& n : scene->normals) n = xf.apply_normal(n);
  for (Vec4f& t : scene->tangents) {  // directions in the surface: the linear part
    const Vec3f d = xf.apply_vector(Vec3f(t.x, t.y, t.z));
    t = Vec4f{d.x, d.y, d.z, t.w};
  }
}

void finalize_mesh(Scene* scene) {
  std::vector<Vec3f>& pos = scene->positions;
  // new index of every vertex; UINT32_MAX marks a non-finite one
  std::vector<uint32_t> remap;
  uint64_t nonfinite = 0;
  for (const Vec3f& p : pos) nonfinite += is_finite(p) ? 0 : 1;
  if (nonfinite > 0) {
    remap.resize(pos.size());
    uint32_t kept = 0;
    for (size_t v = 0; v < pos.size(); ++v) {
      remap[v] = is_finite(pos[v]) ? kept : UINT32_MAX;
      if (is_finite(pos[v])) pos[kept++] = pos[v];
    }
    pos.resize(kept);
  }
  std::vector<uint32_t>& idx = scene->indices;
  size_t out = 0;
  for (size_t t = 0; t < scene->tri_material.size(); ++t) {
    uint32_t v[3] = {idx[3 * t], idx[3 * t + 1], idx[3 * t + 2]};
    if (nonfinite > 0) {
      for (uint32_t& i : v) i = remap[i];
      if (v[0] == UINT32_MAX || v[1] == UINT32_MAX || v[2] == UINT32_MAX) {
        ++scene->stats.dropped_triangles;
        continue;
      }
    }
    const Vec3f n = cross(pos[v[1]] - pos[v[0]], pos[v[2]] - pos[v[0]]);
    if (n.x == 0.f && n.y == 0.f && n.z == 0.f) ++scene->stats.degenerate_triangles;
    for (int k = 0; k < 3; ++k) {
      idx[3 * out + k] = v[k];
      if (!scene->normals.empty()) scene->normals[3 * out + k] = scene->normals[3 * t + k];
      if (!scene->uvs.empty()) scene->uvs[3 * out + k] = scene->uvs[3 * t + k];
      if (!scene->tangents.empty()) scene->tangents[3 * out + k] = scene->tangents[3 * t + k];
    }
    scene->tri_material[out++] = scene->tri_material[t];
  }
  idx.resize(3 * out);
  if (!scene->normals.empty()) scene->normals.resize(3 * out);
  if (!scene->uvs.empty()) scene->uvs.resize(3 * out);
  if (!scene->tangents.empty()) scene->tangents.resize(3 * out);
  scene->tri_material.resize(out);
  scene->stats.nonfinite_vertices += nonfinite;
}

}  // namespace cutrace::detail
