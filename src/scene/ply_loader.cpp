// PLY loader (ASCII, binary little- and big-endian). The header is parsed first and every declared
// count is checked against the bytes the file actually has before anything is allocated; the
// elements are then read in order by one loop templated on the encoding.
#include <algorithm>
#include <cstdio>
#include <cstring>

#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/scene/loaders.h"
#include "scene/loader_util.h"

namespace cutrace {
namespace {

enum class PlyType : uint8_t { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };
enum class PlyFormat : uint8_t { Ascii, BinaryLittleEndian, BinaryBigEndian };

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::Float32;  ///< the value type (of the items, for a list)
  bool is_list = false;
  PlyType count_type = PlyType::UInt8;  ///< lists only
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  uint64_t line = 0;  ///< header line that declared it
  std::vector<PlyProperty> props;
};

struct PlyHeader {
  PlyFormat format = PlyFormat::Ascii;
  std::vector<PlyElement> elements;
  size_t data_offset = 0;  ///< first byte after end_header's line
  uint64_t data_line = 0;  ///< line number of that byte (ASCII)
};

size_t type_size(PlyType t) {
  static constexpr size_t sizes[] = {1, 1, 2, 2, 4, 4, 4, 8};
  return sizes[static_cast<int>(t)];
}

/// A value as the file wrote it ("99", "-1", "2.5").
std::string format_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

bool parse_type(std::string_view name, PlyType* t) {
  static constexpr std::pair<std::string_view, PlyType> names[] = {
      {"char", PlyType::Int8},      {"int8", PlyType::Int8},       {"uchar", PlyType::UInt8},
      {"uint8", PlyType::UInt8},    {"short", PlyType::Int16},     {"int16", PlyType::Int16},
      {"ushort", PlyType::UInt16},  {"uint16", PlyType::UInt16},   {"int", PlyType::Int32},
      {"int32", PlyType::Int32},    {"uint", PlyType::UInt32},     {"uint32", PlyType::UInt32},
      {"float", PlyType::Float32},  {"float32", PlyType::Float32}, {"double", PlyType::Float64},
      {"float64", PlyType::Float64}};
  for (const auto& [n, type] : names) {
    if (n == name) {
      *t = type;
      return true;
    }
  }
  return false;
}

PlyHeader parse_header(const std::string& path, std::string_view text) {
  PlyHeader h;
  detail::LineCursor lines(text);
  std::string_view line;
  bool have_format = false;
  const auto fail = [&](const std::string& msg) { throw Error(path, lines.line_number(), msg); };
  if (!lines.next(&line) || detail::trim(line) != "ply") fail("not a PLY file (the first line must be 'ply')");
  while (lines.next(&line)) {
    std::string_view rest = line;
    const std::string_view key = detail::next_token(&rest);
    if (key == "end_header") {
      if (!have_format) fail("end_header before any format line");
      h.data_offset = static_cast<size_t>(line.data() - text.data()) + line.size();
      if (h.data_offset < text.size() && text[h.data_offset] == '\r') ++h.data_offset;
      if (h.data_offset < text.size()) ++h.data_offset;  // the '\n'
      h.data_line = lines.line_number() + 1;
      return h;
    }
    if (key == "format") {
      const std::string_view f = detail::next_token(&rest);
      if (f == "ascii")
        h.format = PlyFormat::Ascii;
      else if (f == "binary_little_endian")
        h.format = PlyFormat::BinaryLittleEndian;
      else if (f == "binary_big_endian")
        h.format = PlyFormat::BinaryBigEndian;
      else
        fail("unknown format '" + std::string(f) + "'");
      have_format = true;
    } else if (key == "element") {
      PlyElement e;
      e.name = std::string(detail::next_token(&rest));
      int64_t count = -1;
      if (e.name.empty() || !detail::parse_int(detail::next_token(&rest), &count) || count < 0 ||
          !detail::trim(rest).empty())
        fail("malformed element line (expected 'element <name> <count>')");
      e.count = static_cast<uint64_t>(count);
      e.line = lines.line_number();
      h.elements.push_back(std::move(e));
    } else if (key == "property") {
      if (h.elements.empty()) fail("property before any element");
      PlyProperty p;
      std::string_view type = detail::next_token(&rest);
      if (type == "list") {
        p.is_list = true;
        if (!parse_type(detail::next_token(&rest), &p.count_type) || p.count_type == PlyType::Float32 ||
            p.count_type == PlyType::Float64)
          fail("malformed list property (expected 'property list <integer type> <type> <name>')");
        type = detail::next_token(&rest);
      }
      if (!parse_type(type, &p.type)) fail("unknown property type '" + std::string(type) + "'");
      p.name = std::string(detail::next_token(&rest));
      if (p.name.empty() || !detail::trim(rest).empty()) fail("malformed property line");
      h.elements.back().props.push_back(std::move(p));
    } else if (key != "comment" && key != "obj_info" && !key.empty()) {
      fail("unknown header line '" + std::string(detail::trim(line)) + "'");
    }
  }
  fail("missing end_header");
  return h;
}

/// Rejects headers whose counts cannot fit in the data that follows, before anything is allocated:
/// binary entries need at least their fixed-size properties plus one count per list; ASCII entries
/// at least two characters ("0 ") per property, but for the last number of the file, which needs
/// no separator after it.
void check_counts(const std::string& path, const PlyHeader& h, uint64_t data_bytes) {
  long double before = 0;  // long double: counts up to 2^63 times sizes never overflow
  const long double available = static_cast<long double>(data_bytes) + (h.format == PlyFormat::Ascii ? 1 : 0);
  for (const PlyElement& e : h.elements) {
    uint64_t per_entry = 0;
    for (const PlyProperty& p : e.props) {
      per_entry += h.format == PlyFormat::Ascii ? 2 : type_size(p.is_list ? p.count_type : p.type);
    }
    const long double needed = static_cast<long double>(e.count) * per_entry;
    if (before + needed > available) {
      const std::string prior =
          before > 0 ? " after the " + format_number(static_cast<double>(before)) + " of the elements before it" : "";
      throw Error(path, e.line,
                  "element '" + e.name + "' declares " + std::to_string(e.count) + " entries needing at least " +
                      format_number(static_cast<double>(needed)) + " bytes" + prior + " but the file has " +
                      std::to_string(data_bytes) + " bytes after the header");
    }
    before += needed;
  }
}

/// Values of a binary body, in either byte order; positions are reported as byte offsets.
class BinaryReader {
 public:
  BinaryReader(std::string_view data, size_t offset, bool big_endian) : data_(data), pos_(offset), big_(big_endian) {}

  /// Bytes left; a list of n items must have at least n * item_bytes(t) of them.
  uint64_t remaining() const { return data_.size() - pos_; }
  static uint64_t item_bytes(PlyType t) { return type_size(t); }
  /// Where the reader stands, for error messages.
  std::string where() const { return " (at byte " + std::to_string(pos_) + ")"; }
  uint64_t line() const { return 0; }
  /// Why the last read() failed.
  std::string error() const { return "unexpected end of data"; }

  /// The next value of type t; false at the end of the data.
  bool read(PlyType t, double* out) {
    const size_t n = type_size(t);
    if (n > remaining()) return false;
    uint64_t bits = 0;
    for (size_t k = 0; k < n; ++k) {
      const uint64_t byte = static_cast<unsigned char>(data_[pos_ + k]);
      bits |= byte << (8 * (big_ ? n - 1 - k : k));
    }
    pos_ += n;
    *out = decode(t, bits);
    return true;
  }

 private:
  static double decode(PlyType t, uint64_t bits) {
    switch (t) {
      case PlyType::Int8:
        return static_cast<int8_t>(bits);
      case PlyType::UInt8:
        return static_cast<uint8_t>(bits);
      case PlyType::Int16:
        return static_cast<int16_t>(bits);
      case PlyType::UInt16:
        return static_cast<uint16_t>(bits);
      case PlyType::Int32:
        return static_cast<int32_t>(bits);
      case PlyType::UInt32:
        return static_cast<uint32_t>(bits);
      case PlyType::Float32: {
        const uint32_t b32 = static_cast<uint32_t>(bits);
        float f;
        std::memcpy(&f, &b32, sizeof f);
        return f;
      }
      case PlyType::Float64: {
        double d;
        std::memcpy(&d, &bits, sizeof d);
        return d;
      }
    }
    return 0.0;
  }

  std::string_view data_;
  size_t pos_;
  bool big_;
};

/// Values of an ASCII body: blank- or newline-separated numbers; positions are reported as lines.
class AsciiReader {
 public:
  AsciiReader(std::string_view data, size_t offset, uint64_t first_line)
      : data_(data), pos_(offset), line_(first_line) {}

  uint64_t remaining() const { return data_.size() - pos_; }
  static uint64_t item_bytes(PlyType) { return 2; }
  /// Errors name the line already.
  std::string where() const { return std::string(); }
  uint64_t line() const { return line_; }
  /// Why the last read() failed.
  std::string error() const { return error_; }

  /// The next number (any type; integer types must hold integers in range); false at the end or
  /// on a malformed token, which error() then describes.
  bool read(PlyType t, double* out) {
    while (pos_ < data_.size() && (detail::is_blank(data_[pos_]) || data_[pos_] == '\n')) {
      if (data_[pos_] == '\n') ++line_;
      ++pos_;
    }
    size_t end = pos_;
    while (end < data_.size() && !detail::is_blank(data_[end]) && data_[end] != '\n') ++end;
    const std::string_view tok = data_.substr(pos_, end - pos_);
    if (tok.empty()) {
      error_ = "unexpected end of data";
      return false;
    }
    if (!detail::parse_double(tok, out) || !fits(t, *out)) {
      error_ = "malformed " + std::string(t == PlyType::Float32 || t == PlyType::Float64 ? "number" : "integer") +
               " '" + std::string(tok) + "'";
      return false;
    }
    pos_ = end;
    return true;
  }

 private:
  static bool fits(PlyType t, double v) {
    switch (t) {
      case PlyType::Int8:
        return is_int(v, -128.0, 127.0);
      case PlyType::UInt8:
        return is_int(v, 0.0, 255.0);
      case PlyType::Int16:
        return is_int(v, -32768.0, 32767.0);
      case PlyType::UInt16:
        return is_int(v, 0.0, 65535.0);
      case PlyType::Int32:
        return is_int(v, -2147483648.0, 2147483647.0);
      case PlyType::UInt32:
        return is_int(v, 0.0, 4294967295.0);
      case PlyType::Float32:
      case PlyType::Float64:
        return true;
    }
    return false;
  }
  static bool is_int(double v, double lo, double hi) { return v >= lo && v <= hi && v == static_cast<int64_t>(v); }

  std::string_view data_;
  size_t pos_;
  uint64_t line_;
  std::string error_;
};

/// Reads the body element by element into a Scene.
template <typename Reader>
class PlyBody {
 public:
  PlyBody(const std::string& path, const PlyHeader& h, Reader reader) : path_(path), h_(h), in_(std::move(reader)) {}

  Scene read() {
    const PlyElement* vertex = find("vertex");
    if (!vertex) throw Error(path_, 0, "no 'vertex' element");
    num_vertices_ = vertex->count;
    if (num_vertices_ > UINT32_MAX) throw Error(path_, vertex->line, "more than 2^32-1 vertices");
    const uint32_t mat = scene_.add_material("default", Material{});
    for (const PlyElement& e : h_.elements) {
      if (&e == vertex) {
        read_vertices(e);
      } else if (e.name == "face") {
        read_faces(e, mat);
      } else if (!e.props.empty()) {
        for (uint64_t i = 0; i < e.count; ++i) skip_entry(e, i);
      }
    }
    detail::finalize_mesh(&scene_);
    return std::move(scene_);
  }

 private:
  const PlyElement* find(const std::string& name) const {
    for (const PlyElement& e : h_.elements)
      if (e.name == name) return &e;
    return nullptr;
  }

  [[noreturn]] void fail(const PlyElement& e, uint64_t i, const std::string& msg) const {
    throw Error(path_, in_.line(), e.name + " " + std::to_string(i) + ": " + msg + in_.where());
  }

  double value(const PlyElement& e, uint64_t i, PlyType t) {
    double v = 0.0;
    if (!in_.read(t, &v)) fail(e, i, in_.error());
    return v;
  }

  /// The item count of a list property; rejects counts the remaining data cannot hold.
  uint64_t list_count(const PlyElement& e, uint64_t i, const PlyProperty& p) {
    const double c = value(e, i, p.count_type);
    if (c < 0) fail(e, i, "negative list count " + format_number(c));
    const uint64_t n = static_cast<uint64_t>(c);
    if (static_cast<long double>(n) * Reader::item_bytes(p.type) > in_.remaining())
      fail(e, i, "list count " + std::to_string(n) + " exceeds the remaining data");
    return n;
  }

  void skip_property(const PlyElement& e, uint64_t i, const PlyProperty& p) {
    const uint64_t n = p.is_list ? list_count(e, i, p) : 1;
    for (uint64_t k = 0; k < n; ++k) value(e, i, p.type);
  }

  void skip_entry(const PlyElement& e, uint64_t i) {
    for (const PlyProperty& p : e.props) skip_property(e, i, p);
  }

  void read_vertices(const PlyElement& e) {
    int slot[3] = {-1, -1, -1};
    for (size_t k = 0; k < e.props.size(); ++k) {
      const std::string& n = e.props[k].name;
      const int axis = n == "x" ? 0 : n == "y" ? 1 : n == "z" ? 2 : -1;
      if (axis >= 0 && !e.props[k].is_list) slot[axis] = static_cast<int>(k);
    }
    if (slot[0] < 0 || slot[1] < 0 || slot[2] < 0)
      throw Error(path_, e.line, "element vertex needs scalar properties x, y and z");
    scene_.positions.resize(e.count);
    for (uint64_t i = 0; i < e.count; ++i) {
      Vec3f& p = scene_.positions[i];
      for (size_t k = 0; k < e.props.size(); ++k) {
        const PlyProperty& prop = e.props[k];
        if (prop.is_list) {
          skip_property(e, i, prop);
          continue;
        }
        const float v = static_cast<float>(value(e, i, prop.type));
        for (int axis = 0; axis < 3; ++axis)
          if (slot[axis] == static_cast<int>(k)) p[axis] = v;
      }
    }
  }

  void read_faces(const PlyElement& e, uint32_t mat) {
    int slot = -1;
    for (size_t k = 0; k < e.props.size(); ++k) {
      const PlyProperty& p = e.props[k];
      if (p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index")) slot = static_cast<int>(k);
    }
    if (slot < 0) throw Error(path_, e.line, "element face needs a list property vertex_indices or vertex_index");
    // room for the faces the remaining data can hold (a count and 3 indices each), whatever the
    // header declares: what grows beyond is paid for by the bytes actually read
    const PlyProperty& list = e.props[static_cast<size_t>(slot)];
    const uint64_t min_face = Reader::item_bytes(list.count_type) + 3 * Reader::item_bytes(list.type);
    const uint64_t faces = std::min<uint64_t>(e.count, in_.remaining() / min_face);
    scene_.indices.reserve(3 * faces);
    scene_.tri_material.reserve(faces);
    std::vector<uint32_t> poly;
    for (uint64_t i = 0; i < e.count; ++i) {
      for (size_t k = 0; k < e.props.size(); ++k) {
        const PlyProperty& prop = e.props[k];
        if (static_cast<int>(k) != slot) {
          skip_property(e, i, prop);
          continue;
        }
        const uint64_t n = list_count(e, i, prop);
        if (n < 3) fail(e, i, "face with " + std::to_string(n) + " vertices (needs at least 3)");
        poly.resize(n);
        for (uint32_t& v : poly) v = vertex_index(e, i, prop.type);
        if (n > 3) ++scene_.stats.polygons_triangulated;
        for (size_t t = 1; t + 1 < n; ++t) {
          scene_.indices.insert(scene_.indices.end(), {poly[0], poly[t], poly[t + 1]});
          scene_.tri_material.push_back(mat);
        }
      }
    }
  }

  uint32_t vertex_index(const PlyElement& e, uint64_t i, PlyType t) {
    const double v = value(e, i, t);
    if (!(v >= 0 && v < static_cast<double>(num_vertices_)) || v != static_cast<double>(static_cast<uint64_t>(v))) {
      fail(e, i,
           "vertex index " + format_number(v) + " out of range (the file has " + std::to_string(num_vertices_) +
               " vertices)");
    }
    return static_cast<uint32_t>(v);
  }

  const std::string& path_;
  const PlyHeader& h_;
  Reader in_;
  Scene scene_;
  uint64_t num_vertices_ = 0;
};

}  // namespace

Scene load_ply(const std::string& path) { return load_ply_from_memory(read_file_string(path), path); }

Scene load_ply_from_memory(std::string_view data, const std::string& path) {
  const PlyHeader h = parse_header(path, data);
  check_counts(path, h, data.size() - h.data_offset);
  if (h.format == PlyFormat::Ascii) {
    return PlyBody<AsciiReader>(path, h, AsciiReader(data, h.data_offset, h.data_line)).read();
  }
  const bool big = h.format == PlyFormat::BinaryBigEndian;
  return PlyBody<BinaryReader>(path, h, BinaryReader(data, h.data_offset, big)).read();
}

}  // namespace cutrace
