#pragma once
/// \file loader_util.h
/// Helpers shared by the scene loaders (host only, internal to src/scene; files are read through
/// core/file_io.h): a line cursor for text formats, number parsing with std::from_chars, affine
/// transforms, and the common clean-up every loader applies to the mesh it produced.

#include <cstdint>
#include <string>
#include <string_view>

#include "cutrace/scene/scene.h"

namespace cutrace::detail {

/// The triangles a scene file may expand to when it places a mesh several times and the copies
/// are flattened into one mesh (glTF nodes sharing a mesh, JSON mesh instances), so that a small
/// file cannot ask for unbounded memory (docs/scene_format.md).
constexpr uint64_t kMaxFlattenedTriangles = uint64_t(1) << 26;

/// The extension of `path` in lower case, with its dot (".obj"); empty when there is none.
std::string lower_extension(const std::string& path);

/// The folder holding `path` ("." when `path` names no folder), for resolving relative references.
std::string parent_folder(const std::string& path);

/// `rel` resolved against `folder` unless it is absolute.
std::string resolve_path(const std::string& folder, const std::string& rel);

/// Whether `path` lies inside `folder` once both are made canonical (".." and symbolic links
/// resolved, as far as they exist): the sandbox rule for files a scene file names itself (glTF
/// buffer URIs, OBJ material libraries, texture files). Files the user names — the scene path,
/// the meshes of a JSON scene — are not confined.
bool is_inside_folder(const std::string& folder, const std::string& path);

/// Iterates over the lines of a text buffer; handles "\n" and "\r\n" endings and counts lines
/// from 1.
class LineCursor {
 public:
  explicit LineCursor(std::string_view text) : rest_(text) {}
  /// Stores the next line (without its ending) in `line`; false when the text is exhausted.
  bool next(std::string_view* line);
  /// 1-based number of the line last returned by next().
  uint64_t line_number() const { return line_; }

 private:
  std::string_view rest_;
  uint64_t line_ = 0;
};

/// True for the blanks that separate tokens inside a line (space, tab, \r, \v, \f).
inline bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

/// `s` without leading and trailing blanks.
std::string_view trim(std::string_view s);

/// `line` up to its first '#' (the comment marker of OBJ and MTL).
std::string_view strip_comment(std::string_view line);

/// Removes and returns the first blank-delimited token of `*s` (empty when none is left).
std::string_view next_token(std::string_view* s);

/// Parses `tok` as a whole float (a leading '+' is allowed; "nan" and "inf" are accepted so that
/// loaders can count non-finite vertices). False when `tok` is not exactly one number.
bool parse_float(std::string_view tok, float* out);
/// As parse_float, in double precision.
bool parse_double(std::string_view tok, double* out);
/// Parses `tok` as a whole signed integer; false when malformed or out of the int64 range.
bool parse_int(std::string_view tok, int64_t* out);

/// An affine transform p ↦ A·p + t in double precision, stored row-major as a 3×4 matrix.
struct Affine {
  double m[3][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}};

  /// Translation by `t`.
  static Affine translate(double tx, double ty, double tz);
  /// Rotation by `degrees` (right-handed) about the axis (ax, ay, az), which must not be zero.
  static Affine rotate(double degrees, double ax, double ay, double az);
  /// Rotation by the unit quaternion (x, y, z, w).
  static Affine quaternion(double x, double y, double z, double w);
  /// Scaling by (sx, sy, sz).
  static Affine scale(double sx, double sy, double sz);
  /// The transform that applies `b` first, then `*this`.
  Affine operator*(const Affine& b) const;
  /// The transformed point.
  Vec3f apply(Vec3f p) const;
  /// The transformed direction (the linear part only).
  Vec3f apply_vector(Vec3f d) const;
  /// The transformed unit normal (inverse transpose of the linear part, renormalised); zero stays zero.
  Vec3f apply_normal(Vec3f n) const;
};

/// Applies `xf` to every vertex of `scene`, its corner normals and tangents, and to the centres of
/// its spheres (radii unchanged).
void transform_scene(Scene* scene, const Affine& xf);

/// Finishes the mesh a loader produced: drops the triangles that use a vertex with NaN/Inf
/// coordinates (removing those vertices and re-indexing), counts them and the zero-area triangles
/// (which stay) in scene->stats.
void finalize_mesh(Scene* scene);

}  // namespace cutrace::detail
