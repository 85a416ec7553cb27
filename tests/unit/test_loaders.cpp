// Scene loaders on small hand-made files (tests/data/loaders), on malformed inputs written to a
// temporary folder (every error names the file and, for line-based formats, the line) and on the
// team's shared scenes.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <string>

#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/scene/camera.h"
#include "cutrace/scene/loaders.h"
#include "test_util.h"

namespace cutrace {
namespace {

namespace fs = std::filesystem;

std::string data_path(const std::string& name) { return std::string(CUTRACE_TEST_DATA) + "/loaders/" + name; }

/// Runs `f`, expecting a cutrace::Error whose message contains each of `parts`.
void expect_error(const std::function<void()>& f, std::initializer_list<std::string> parts) {
  try {
    f();
    ADD_FAILURE() << "no error thrown";
  } catch (const Error& e) {
    const std::string msg = e.what();
    for (const std::string& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "'" << p << "' not in: " << msg;
  }
}

void expect_vec(Vec3f a, Vec3f b, float tol = 1e-5f) {
  EXPECT_NEAR(a.x, b.x, tol);
  EXPECT_NEAR(a.y, b.y, tol);
  EXPECT_NEAR(a.z, b.z, tol);
}

const Material& material_named(const Scene& s, const std::string& name) {
  for (size_t i = 0; i < s.material_names.size(); ++i)
    if (s.material_names[i] == name) return s.materials[i];
  throw Error("no material " + name);
}

/// A fresh temporary folder per test, removed afterwards; write() puts files in it.
class TempDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("cutrace_loaders_" + std::to_string(getpid()) + "_" + info->test_suite_name() + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string write(const std::string& name, const std::string& content) const {
    const fs::path p = dir_ / name;
    fs::create_directories(p.parent_path());
    std::ofstream(p, std::ios::binary) << content;
    return p.string();
  }

  fs::path dir_;
};

class ObjLoader : public TempDirTest {};
class PlyLoader : public TempDirTest {};
class GltfLoader : public TempDirTest {};
class JsonSceneLoader : public TempDirTest {};
class LoadSceneDispatch : public TempDirTest {};

// ---------------------------------------------------------------- OBJ

TEST_F(ObjLoader, HandMadeFileFacesMaterialsAndStats) {
  const Scene s = load_obj(data_path("quads.obj"));
  EXPECT_EQ(s.positions.size(), 7u);
  ASSERT_EQ(s.num_triangles(), 10u);
  ASSERT_EQ(s.tri_material.size(), 10u);
  EXPECT_EQ(s.stats.polygons_triangulated, 2u);  // the quad and the pentagon
  EXPECT_EQ(s.stats.degenerate_triangles, 1u);   // f 1 2 7 is collinear
  EXPECT_EQ(s.stats.nonfinite_vertices, 0u);
  // f 4 3 2 before any usemtl: the default material
  EXPECT_EQ(s.material_names[s.tri_material[0]], "default");
  EXPECT_EQ((std::vector<uint32_t>(s.indices.begin(), s.indices.begin() + 3)), (std::vector<uint32_t>{3, 2, 1}));
  // v/vt: f 1/1 3/2 4/3
  EXPECT_EQ((std::vector<uint32_t>(s.indices.begin() + 6, s.indices.begin() + 9)), (std::vector<uint32_t>{0, 2, 3}));
  // v//vn quad fan: (1 2 6) (1 6 5)
  EXPECT_EQ((std::vector<uint32_t>(s.indices.begin() + 9, s.indices.begin() + 15)),
            (std::vector<uint32_t>{0, 1, 5, 0, 5, 4}));
  EXPECT_EQ(s.material_names[s.tri_material[3]], "mirror");
  // negative indices -7 -6 -5 with 7 vertices
  EXPECT_EQ((std::vector<uint32_t>(s.indices.begin() + 15, s.indices.begin() + 18)), (std::vector<uint32_t>{0, 1, 2}));
  EXPECT_EQ(s.material_names[s.tri_material[5]], "glass");
  // an undefined usemtl name gets default values under its name
  EXPECT_EQ(s.material_names[s.tri_material[6]], "undefined_name");
  expect_vec(s.materials[s.tri_material[6]].diffuse, Material{}.diffuse);
}

TEST_F(ObjLoader, MtlIllumModelsMapOntoTheMaterial) {
  const Scene s = load_obj(data_path("quads.obj"));
  const Material& red = material_named(s, "red");
  expect_vec(red.diffuse, Vec3f(0.8f, 0.1f, 0.1f));
  expect_vec(red.specular, Vec3f(0.2f));
  EXPECT_FLOAT_EQ(red.shininess, 40.f);
  EXPECT_FALSE(red.is_mirror());
  EXPECT_FALSE(red.is_glass());
  const Material& mirror = material_named(s, "mirror");  // illum 3
  expect_vec(mirror.mirror, Vec3f(0.9f, 0.8f, 0.7f));
  EXPECT_EQ(mirror.fresnel_mirror, 0u);
  const Material& fresnel = material_named(s, "fresnel");  // illum 5
  expect_vec(fresnel.mirror, Vec3f(0.95f));
  EXPECT_EQ(fresnel.fresnel_mirror, 1u);
  const Material& glass = material_named(s, "glass");  // illum 7 with Tf
  expect_vec(glass.transmission, Vec3f(0.9f, 0.95f, 1.0f));
  EXPECT_FLOAT_EQ(glass.ior, 1.33f);
  EXPECT_FALSE(glass.is_mirror());
  const Material& white_glass = material_named(s, "glass_white");  // illum 4 without Tf
  expect_vec(white_glass.transmission, Vec3f(1.f));
  // "Tr 0 Tf 1 1 1 illum 2" (the conference room's materials) stays opaque
  const Material& opaque = material_named(s, "opaque_tf");
  EXPECT_FALSE(opaque.is_glass());
  EXPECT_FALSE(opaque.is_mirror());
  expect_vec(opaque.emission, Vec3f(2.f, 3.f, 4.f));
  expect_vec(opaque.diffuse, Vec3f(0.5f));
}

TEST_F(ObjLoader, CrlfAndNonFiniteVerticesAreDropped) {
  const std::string path = write("nan.obj",
                                 "v 0 0 0\r\nv 1 0 0\r\nv nan 1 0\r\nv 0 1 0\r\nv 1 inf 0\r\n"
                                 "f 1 2 4\r\nf 1 2 3\r\nf 2 3 5\r\nf 1 4 2 5\r\n");
  const Scene s = load_obj(path);
  EXPECT_EQ(s.stats.nonfinite_vertices, 2u);
  EXPECT_EQ(s.stats.dropped_triangles, 3u);  // f 1 2 3, f 2 3 5, and (1 2 5) of the quad
  ASSERT_EQ(s.num_triangles(), 2u);          // f 1 2 4 and (1 4 2) of the quad
  EXPECT_EQ(s.positions.size(), 3u);         // the non-finite vertices are removed
  for (const Vec3f& p : s.positions) EXPECT_TRUE(is_finite(p));
  EXPECT_EQ(s.indices, (std::vector<uint32_t>{0, 1, 2, 0, 2, 1}));
}

TEST_F(ObjLoader, ForwardReferencesResolveAtTheEnd) {
  const Scene s = load_obj(write("fwd.obj", "f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"));
  EXPECT_EQ(s.num_triangles(), 1u);
  expect_error([&] { load_obj(write("fwd_bad.obj", "v 0 0 0\nf 1 2 3\nf 1 2 9\nv 1 0 0\nv 0 1 0\n")); },
               {"fwd_bad.obj:3:", "vertex index 9 out of range", "3 vertices"});
}

TEST_F(ObjLoader, MalformedNumberNamesFileAndLine) {
  expect_error([] { load_obj(data_path("bad_number.obj")); }, {"bad_number.obj:3:", "malformed number 'x'"});
  expect_error([&] { load_obj(write("short.obj", "v 0 0\n")); }, {"short.obj:1:", "3 coordinates"});
}

TEST_F(ObjLoader, IndexErrorsNameFileAndLine) {
  const std::string verts = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
  expect_error([&] { load_obj(write("zero.obj", verts + "f 0 1 2\n")); }, {"zero.obj:4:", "index 0"});
  expect_error([&] { load_obj(write("pos.obj", verts + "\nf 1 2 4\n")); },
               {"pos.obj:5:", "vertex index 4 out of range"});
  expect_error([&] { load_obj(write("neg.obj", verts + "f -1 -2 -4\n")); },
               {"neg.obj:4:", "vertex index -4 out of range"});
  expect_error([&] { load_obj(write("two.obj", verts + "f 1 2\n")); }, {"two.obj:4:", "at least 3"});
  expect_error([&] { load_obj(write("ref.obj", verts + "f 1/x 2 3\n")); },
               {"ref.obj:4:", "malformed face vertex '1/x'"});
  expect_error([&] { load_obj(write("ref4.obj", verts + "f 1/1/1/1 2 3\n")); },
               {"ref4.obj:4:", "malformed face vertex"});
}

TEST_F(ObjLoader, IndexZeroAndFarNegativeIndicesAreRejected) {
  // attack shapes of the fuzzing issue: index 0, indices far below -count (down to INT64_MIN, whose
  // negation overflows), beyond 2^32 and beyond int64, for positions and normals
  const std::string verts = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\n";
  const auto obj = [&](const std::string& face) { return write("attack.obj", verts + face + "\n"); };
  expect_error([&] { load_obj(obj("f 1 2 0")); }, {"attack.obj:5:", "vertex index 0 (OBJ indices start at 1)"});
  expect_error([&] { load_obj(obj("f 1//0 2 3")); }, {"attack.obj:5:", "normal index 0"});
  expect_error([&] { load_obj(obj("f 1 2 -9223372036854775808")); },
               {"attack.obj:5:", "vertex index -9223372036854775808 out of range (only 3 vertices so far)"});
  expect_error([&] { load_obj(obj("f 1 2 -4294967296")); }, {"attack.obj:5:", "vertex index -4294967296 out of range"});
  expect_error([&] { load_obj(obj("f 1 2 -4294967299")); }, {"attack.obj:5:", "vertex index -4294967299 out of range"});
  expect_error([&] { load_obj(obj("f 1//-9223372036854775808 2 3")); },
               {"attack.obj:5:", "normal index -9223372036854775808 out of range (only 1 normals so far)"});
  expect_error([&] { load_obj(obj("f 1 2 4294967296")); }, {"attack.obj:5:", "vertex index 4294967296 out of range"});
  expect_error([&] { load_obj(obj("f 1 2 4294967295")); },
               {"attack.obj:5:", "vertex index 4294967295 out of range (the file has 3 vertices)"});
  expect_error([&] { load_obj(obj("f 1 2 99999999999999999999")); },
               {"attack.obj:5:", "malformed face vertex '99999999999999999999'"});
  expect_error([&] { load_obj(obj("f 1 2 -99999999999999999999")); }, {"attack.obj:5:", "malformed face vertex"});
}

TEST_F(ObjLoader, FromMemoryNamesTheGivenFileAndResolvesInTheGivenFolder) {
  write("lib/m.mtl", "newmtl red\nKd 1 0 0\n");
  const Scene s = load_obj_from_memory("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf 1 2 3\n", "mem.obj",
                                       (dir_ / "lib").string());
  ASSERT_EQ(s.num_triangles(), 1u);
  expect_vec(material_named(s, "red").diffuse, Vec3f(1.f, 0.f, 0.f));
  expect_error([] { load_obj_from_memory("v 0 0 0\nf 1 1 0\n", "mem.obj", "."); }, {"mem.obj:2:", "index 0"});
}

TEST_F(ObjLoader, VertexNormalsBecomeCornerNormals) {
  const std::string text =
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
      "vn 0 0 2\nvn 0 1 1\n"
      "f 1//1 2//2 3//1 4//2\n"  // a quad: two triangles, every corner with a normal
      "f 1 2 3\n";               // no normals: zero corners, the geometric normal is used
  const Scene s = load_obj(write("normals.obj", text));
  ASSERT_EQ(s.num_triangles(), 3u);
  ASSERT_EQ(s.normals.size(), 9u);
  expect_vec(s.normals[0], Vec3f(0.f, 0.f, 1.f), 1e-6f);  // normalised
  expect_vec(s.normals[1], Vec3f(0.f, std::sqrt(0.5f), std::sqrt(0.5f)), 1e-6f);
  expect_vec(s.normals[5], Vec3f(0.f, std::sqrt(0.5f), std::sqrt(0.5f)), 1e-6f);  // fan: 1, 3, 4
  for (int k = 6; k < 9; ++k) expect_vec(s.normals[k], Vec3f(0.f), 0.f);
  const Scene none = load_obj(data_path("quads.obj"));
  if (none.normals.empty()) SUCCEED();
  expect_error([&] { load_obj(write("bad_vn.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//2 3//1\n")); },
               {"bad_vn.obj:5:", "normal index 2 out of range"});
  expect_error([&] { load_obj(write("zero_vn.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//0 2//1 3//1\n")); },
               {"zero_vn.obj:5:", "normal index 0"});
  expect_error([&] { load_obj(write("short_vn.obj", "vn 0 1\n")); }, {"short_vn.obj:1:", "3 coordinates"});
}

TEST_F(ObjLoader, MissingOrMalformedMaterialLibrary) {
  expect_error([] { load_obj(data_path("missing_mtl.obj")); },
               {"missing_mtl.obj:1:", "mtllib", "cannot open file", "missing.mtl", "No such file"});
  write("bad.mtl", "# comment\nnewmtl a\nKd 1 x 1\n");
  expect_error([&] { load_obj(write("bad_mtl.obj", "mtllib bad.mtl\n")); }, {"bad.mtl:3:", "malformed colour in Kd"});
  write("bad_ns.mtl", "newmtl a\nNs forty\n");
  expect_error([&] { load_obj(write("bad_ns.obj", "mtllib bad_ns.mtl\n")); },
               {"bad_ns.mtl:2:", "malformed number in Ns"});
  write("orphan.mtl", "Kd 1 1 1\n");
  expect_error([&] { load_obj(write("orphan.obj", "mtllib orphan.mtl\n")); }, {"orphan.mtl:1:", "before any newmtl"});
}

// ---------------------------------------------------------------- PLY

/// Geometry of the three hand-made tetra_*.ply files: 5 vertices, a triangle, a quad, a triangle.
void expect_tetra(const Scene& s) {
  ASSERT_EQ(s.positions.size(), 5u);
  expect_vec(s.positions[1], Vec3f(1.f, 0.f, 0.f));
  expect_vec(s.positions[4], Vec3f(1.f, 1.f, 1.f));
  EXPECT_EQ(s.indices, (std::vector<uint32_t>{0, 1, 2, 0, 1, 4, 0, 4, 3, 0, 2, 3}));
  EXPECT_EQ(s.stats.polygons_triangulated, 1u);
  EXPECT_EQ(s.tri_material.size(), 4u);
  EXPECT_EQ(s.materials.size(), 1u);
}

TEST_F(PlyLoader, AsciiWithExtraPropertiesListsAndElements) { expect_tetra(load_ply(data_path("tetra_ascii.ply"))); }
TEST_F(PlyLoader, BinaryLittleEndianDoublesAndUshortCounts) { expect_tetra(load_ply(data_path("tetra_le.ply"))); }
TEST_F(PlyLoader, BinaryBigEndian) { expect_tetra(load_ply(data_path("tetra_be.ply"))); }

/// Little- or big-endian bytes of v.
template <typename T>
std::string bytes(T v, bool big = false) {
  std::string s(sizeof v, '\0');
  std::memcpy(s.data(), &v, sizeof v);
  if (big) std::reverse(s.begin(), s.end());
  return s;
}

const char* kHeader3 =
    "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n";

std::string three_vertices() {
  std::string b;
  for (float v : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) b += bytes(v);
  return b;
}

TEST_F(PlyLoader, CountsLargerThanTheFileAreRejectedBeforeAllocating) {
  expect_error([] { load_ply(data_path("huge_count.ply")); },
               {"huge_count.ply:3:", "element 'vertex' declares 1000000 entries needing at least 12000000 bytes",
                "file has 4 bytes"});
  const std::string faces =
      std::string(kHeader3) + "element face 4000000000\nproperty list uchar int vertex_indices\nend_header\n";
  expect_error([&] { load_ply(write("faces.ply", faces + three_vertices())); },
               {"faces.ply:7:", "element 'face' declares 4000000000 entries"});
  const std::string ascii =
      "ply\nformat ascii 1.0\nelement vertex 100\nproperty float x\nproperty float y\n"
      "property float z\nend_header\n0 0 0\n";
  expect_error([&] { load_ply(write("ascii.ply", ascii)); }, {"ascii.ply:3:", "declares 100 entries"});
}

TEST_F(PlyLoader, NegativeAndHugeListCounts) {
  const std::string h = std::string(kHeader3) + "element face 1\nproperty list char int vertex_indices\nend_header\n";
  expect_error([&] { load_ply(write("neg.ply", h + three_vertices() + bytes<int8_t>(-1) + std::string(12, '\0'))); },
               {"neg.ply", "face 0: negative list count -1"});
  const std::string hu = std::string(kHeader3) + "element face 1\nproperty list uint int vertex_indices\nend_header\n";
  expect_error(
      [&] {
        load_ply(write("huge.ply", hu + three_vertices() + bytes<uint32_t>(4000000000u) + std::string(12, '\0')));
      },
      {"huge.ply", "face 0: list count 4000000000 exceeds the remaining data"});
}

TEST_F(PlyLoader, AttackCountsAsciiAndBinary) {
  // counts beyond int64 and up to 2^63-1 in the header: rejected before anything is allocated
  expect_error([&] { load_ply(write("big.ply", "ply\nformat ascii 1.0\nelement vertex 99999999999999999999\nend_header\n")); },
               {"big.ply:3:", "malformed element line"});
  expect_error(
      [&] {
        load_ply(write("max.ply", std::string(kHeader3).replace(std::string(kHeader3).find("vertex 3"), 8,
                                                                "vertex 9223372036854775807") +
                                      "end_header\n" + three_vertices()));
      },
      {"max.ply:3:", "element 'vertex' declares 9223372036854775807 entries", "file has 36 bytes"});
  // ASCII lists: negative and huge counts
  const std::string h =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 1\nproperty list %s int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n";
  const auto ascii = [&](const char* count_type, const std::string& face) {
    std::string text = h;
    text.replace(text.find("%s"), 2, count_type);
    return write("list.ply", text + face + "\n");
  };
  expect_error([&] { load_ply(ascii("char", "-1 0 1 2")); }, {"list.ply:13:", "face 0: negative list count -1"});
  expect_error([&] { load_ply(ascii("int", "-2147483648 0 1 2")); }, {"list.ply:13:", "negative list count -2147483648"});
  expect_error([&] { load_ply(ascii("uchar", "-1 0 1 2")); }, {"list.ply:13:", "face 0: malformed integer '-1'"});
  expect_error([&] { load_ply(ascii("uint", "4294967295 0 1 2")); },
               {"list.ply:13:", "face 0: list count 4294967295 exceeds the remaining data"});
  expect_error([&] { load_ply(ascii("uint", "4294967296 0 1 2")); }, {"list.ply:13:", "malformed integer '4294967296'"});
  // binary: a negative int32 count, and a huge count in an element that is only skipped
  const std::string hi = std::string(kHeader3) + "element face 1\nproperty list int int vertex_indices\nend_header\n";
  expect_error([&] { load_ply(write("neg32.ply", hi + three_vertices() + bytes<int32_t>(INT32_MIN) + std::string(12, '\0'))); },
               {"neg32.ply", "face 0: negative list count -2147483648"});
  const std::string hx =
      std::string(kHeader3) + "element extra 1\nproperty list uint float values\nend_header\n";
  expect_error([&] { load_ply(write("skip.ply", hx + three_vertices() + bytes<uint32_t>(UINT32_MAX) + std::string(8, '\0'))); },
               {"skip.ply", "extra 0: list count 4294967295 exceeds the remaining data"});
}

TEST_F(PlyLoader, AsciiWithoutFinalNewline) {
  // the last number needs no separator: 5 bytes hold one vertex (the size check counts 2 per number)
  const Scene s = load_ply(write("nonl.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                                             "property float z\nend_header\n0 0 7"));
  ASSERT_EQ(s.positions.size(), 1u);
  expect_vec(s.positions[0], Vec3f(0.f, 0.f, 7.f));
}

TEST_F(PlyLoader, FromMemoryNamesTheGivenFile) {
  std::string text;
  {
    std::ifstream in(data_path("tetra_le.ply"), std::ios::binary);
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  expect_tetra(load_ply_from_memory(text, "mem.ply"));
  expect_error([] { load_ply_from_memory("ply\nformat ascii 1.0\nelement vertex 5\n", "mem.ply"); },
               {"mem.ply", "missing end_header"});
}

TEST_F(PlyLoader, IndexOutOfRangeNamesTheFace) {
  const std::string h = std::string(kHeader3) + "element face 2\nproperty list uchar int vertex_indices\nend_header\n";
  std::string body = three_vertices() + bytes<uint8_t>(3) + bytes(0) + bytes(1) + bytes(2);
  body += bytes<uint8_t>(3) + bytes(0) + bytes(7) + bytes(2);
  expect_error([&] { load_ply(write("range.ply", h + body)); },
               {"range.ply", "face 1: vertex index 7 out of range (the file has 3 vertices)"});
  const std::string ascii =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n";
  expect_error([&] { load_ply(write("range_ascii.ply", ascii)); }, {"range_ascii.ply:13:", "face 0: vertex index -1"});
}

TEST_F(PlyLoader, TruncatedAndMalformedBodies) {
  const std::string h = std::string(kHeader3) + "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  // passes the size check (13 bytes ≥ 12 + 1) but the list runs past the end
  expect_error([&] { load_ply(write("trunc.ply", h + three_vertices() + bytes<uint8_t>(3) + bytes(0))); },
               {"trunc.ply", "face 0: list count 3 exceeds the remaining data"});
  const std::string ascii =
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
      "property float z\nend_header\n0 0 0\n1 zero 0\n";
  expect_error([&] { load_ply(write("bad_ascii.ply", ascii)); },
               {"bad_ascii.ply:9:", "vertex 1: malformed number 'zero'"});
  const std::string two =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n2 0 1\n";
  expect_error([&] { load_ply(write("two.ply", two)); }, {"two.ply:13:", "face 0: face with 2 vertices"});
}

TEST_F(PlyLoader, HeaderErrorsNameTheLine) {
  expect_error([&] { load_ply(write("magic.ply", "plx\nformat ascii 1.0\nend_header\n")); },
               {"magic.ply:1:", "not a PLY file"});
  expect_error([&] { load_ply(write("fmt.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n")); },
               {"fmt.ply:2:", "unknown format"});
  expect_error(
      [&] {
        load_ply(write("type.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n"));
      },
      {"type.ply:4:", "unknown property type 'float128'"});
  expect_error([&] { load_ply(write("prop.ply", "ply\nformat ascii 1.0\nproperty float x\nend_header\n")); },
               {"prop.ply:3:", "property before any element"});
  expect_error([&] { load_ply(write("end.ply", "ply\nformat ascii 1.0\nelement vertex 0\n")); },
               {"end.ply", "missing end_header"});
  expect_error([&] { load_ply(write("count.ply", "ply\nformat ascii 1.0\nelement vertex -5\nend_header\n")); },
               {"count.ply:3:", "malformed element line"});
  expect_error([&] { load_ply(write("novert.ply", "ply\nformat ascii 1.0\nelement point 0\nend_header\n")); },
               {"novert.ply", "no 'vertex' element"});
  expect_error(
      [&] { load_ply(write("noxyz.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nend_header\n")); },
      {"noxyz.ply:3:", "x, y and z"});
}

TEST_F(PlyLoader, NonFiniteVerticesAreDropped) {
  const std::string h = std::string(kHeader3) + "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  std::string verts;
  for (float v : {0.f, 0.f, 0.f, NAN, 0.f, 0.f, 0.f, 1.f, 0.f}) verts += bytes(v);
  const Scene s = load_ply(write("nan.ply", h + verts + bytes<uint8_t>(3) + bytes(0) + bytes(1) + bytes(2)));
  EXPECT_EQ(s.stats.nonfinite_vertices, 1u);
  EXPECT_EQ(s.stats.dropped_triangles, 1u);
  EXPECT_EQ(s.num_triangles(), 0u);
}

// ---------------------------------------------------------------- glTF

/// The hand-made glTF (triangle.gltf, external.gltf): a quad scaled by 2 under a node translated
/// by (10, 0, 0), a triangle under a child matrix translating by (0, 5, 0), a line primitive.
void expect_gltf_scene(const Scene& s) {
  ASSERT_EQ(s.num_triangles(), 3u);  // the lines primitive and scene 1 are not loaded
  const Aabb b = s.bounds();
  expect_vec(b.lo, Vec3f(10.f, 0.f, 0.f));
  expect_vec(b.hi, Vec3f(12.f, 6.f, 1.f));
  expect_vec(s.positions[s.indices[2]], Vec3f(12.f, 2.f, 0.f));  // (1, 1, 0) scaled and moved
  const Material& red = s.materials[s.tri_material[0]];
  EXPECT_EQ(s.material_names[s.tri_material[0]], "red");
  expect_vec(red.diffuse, Vec3f(1.f, 0.f, 0.f));
  EXPECT_FALSE(red.is_mirror());
  const Material& chrome = s.materials[s.tri_material[2]];
  EXPECT_EQ(s.material_names[s.tri_material[2]], "chrome");
  expect_vec(chrome.mirror, Vec3f(0.9f));
  expect_vec(chrome.diffuse, Vec3f(0.f));
}

TEST_F(GltfLoader, DataUriBuffersNodeTransformsAndMaterials) {
  expect_gltf_scene(load_gltf(data_path("triangle.gltf")));
}
TEST_F(GltfLoader, ExternalBufferInsideTheSceneFolder) { expect_gltf_scene(load_gltf(data_path("external.gltf"))); }

TEST_F(GltfLoader, UrisOutsideTheSceneFolderAreRefused) {
  expect_error([] { load_gltf(data_path("sandbox/escape.gltf")); }, {"escape.gltf", "outside the scene folder"});
  // an absolute URI naming an existing file elsewhere is not read either
  const std::string outside = write("elsewhere/secret.bin", std::string(108, '\0'));
  std::string text;
  {
    std::ifstream in(data_path("external.gltf"));
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  text.replace(text.find("\"external.bin\""), std::strlen("\"external.bin\""), "\"" + outside + "\"");
  expect_error([&] { load_gltf(write("scene/absolute.gltf", text)); }, {"absolute.gltf", "glTF"});
}

/// A .glb with one triangle twice (ubyte and uint indices) under a node rotated 90° about z.
std::string make_glb() {
  std::string bin;
  for (float v : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) bin += bytes(v);  // 0..36
  bin += std::string{0, 1, 2, 0};                                                 // 36..40 (padded)
  bin += bytes<uint32_t>(2) + bytes<uint32_t>(1) + bytes<uint32_t>(0);            // 40..52
  std::string json = R"({"asset":{"version":"2.0"},"scenes":[{"nodes":[0]}],
    "nodes":[{"mesh":0,"rotation":[0,0,0.70710678,0.70710678]}],
    "meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1},{"attributes":{"POSITION":0},"indices":2}]}],
    "accessors":[{"bufferView":0,"componentType":5126,"type":"VEC3","count":3},
                 {"bufferView":1,"componentType":5121,"type":"SCALAR","count":3},
                 {"bufferView":2,"componentType":5125,"type":"SCALAR","count":3}],
    "bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":3},
                   {"buffer":0,"byteOffset":40,"byteLength":12}],
    "buffers":[{"byteLength":52}]})";
  while (json.size() % 4) json += ' ';
  const uint32_t total = static_cast<uint32_t>(12 + 8 + json.size() + 8 + bin.size());
  return "glTF" + bytes<uint32_t>(2) + bytes(total) + bytes(static_cast<uint32_t>(json.size())) + "JSON" + json +
         bytes(static_cast<uint32_t>(bin.size())) + std::string("BIN\0", 4) + bin;
}

/// The little-endian uint32 at byte `at` of `s`, and its replacement.
uint32_t get_u32_at(const std::string& s, size_t at) {
  uint32_t v;
  std::memcpy(&v, s.data() + at, 4);
  return v;
}
void set_u32_at(std::string* s, size_t at, uint32_t v) { std::memcpy(s->data() + at, &v, 4); }

/// external.gltf with its buffer URI replaced by `uri`.
std::string external_gltf_with_uri(const std::string& uri) {
  std::string text;
  std::ifstream in(data_path("external.gltf"));
  text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  text.replace(text.find("\"external.bin\""), std::strlen("\"external.bin\""), "\"" + uri + "\"");
  return text;
}

TEST_F(GltfLoader, AttackUrisReadNothingOutsideTheSceneFolder) {
  // a valid buffer beside the scene folder: every URI that reaches it must be refused
  std::string bin;
  {
    std::ifstream in(data_path("external.bin"), std::ios::binary);
    bin.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const std::string outside = write("secret.bin", bin);
  write("scene/inside.bin", bin);
  const std::string scene_dir = (dir_ / "scene").string();
  const auto load = [&](const std::string& uri) { return load_gltf(write("scene/attack.gltf", external_gltf_with_uri(uri))); };
  EXPECT_EQ(load("inside.bin").num_triangles(), 3u);  // the control: the same buffer inside loads
  expect_error([&] { load("../secret.bin"); }, {"attack.gltf", "glTF", "outside the scene folder"});
  expect_error([&] { load("sub/../../secret.bin"); }, {"attack.gltf", "glTF"});
  expect_error([&] { load("./../scene/../secret.bin"); }, {"attack.gltf", "glTF"});
  expect_error([&] { load(outside); }, {"attack.gltf", "glTF"});               // absolute path
  expect_error([&] { load("file://" + outside); }, {"attack.gltf", "glTF"});   // file:// absolute
  expect_error([&] { load("file:../secret.bin"); }, {"attack.gltf", "glTF"});
  fs::create_symlink(outside, dir_ / "scene" / "link.bin");                    // a link leading out
  expect_error([&] { load("link.bin"); }, {"attack.gltf", "glTF", "outside the scene folder"});
  // in memory, the folder given is the sandbox
  expect_error([&] { load_gltf_from_memory(external_gltf_with_uri("../secret.bin"), "mem.gltf", scene_dir); },
               {"mem.gltf", "outside the scene folder"});
  EXPECT_EQ(load_gltf_from_memory(external_gltf_with_uri("inside.bin"), "mem.gltf", scene_dir).num_triangles(), 3u);
}

TEST_F(GltfLoader, HugeCountsAndLengthsAreErrorsNotAllocations) {
  std::string text;
  {
    std::ifstream in(data_path("triangle.gltf"));
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  std::string count = text;
  count.replace(count.find("\"count\": 4"), std::strlen("\"count\": 4"), "\"count\": 4000000000");
  expect_error([&] { load_gltf(write("count.gltf", count)); }, {"count.gltf", "accessor 0", "reads past the end"});
  std::string stride = text;
  stride.replace(stride.find("\"byteLength\": 48"), std::strlen("\"byteLength\": 48"),
                 "\"byteLength\": 48, \"byteStride\": 252");
  expect_error([&] { load_gltf(write("stride.gltf", stride)); }, {"stride.gltf", "reads past the end"});
  const std::string glb = make_glb();
  std::string length = glb;  // the GLB header's total length beyond the data
  const uint32_t big = 0xFFFFFFF0u;
  std::memcpy(length.data() + 8, &big, 4);
  expect_error([&] { load_gltf(write("length.glb", length)); }, {"length.glb", "GLB"});
  std::string chunk = glb;  // the JSON chunk's length beyond the data
  std::memcpy(chunk.data() + 12, &big, 4);
  expect_error([&] { load_gltf(write("chunk.glb", chunk)); }, {"chunk.glb", "GLB"});
}

TEST_F(GltfLoader, BinaryGlbWithByteAndIntIndicesAndRotation) {
  const Scene s = load_gltf(write("tri.glb", make_glb()));
  ASSERT_EQ(s.num_triangles(), 2u);
  expect_vec(s.positions[s.indices[1]], Vec3f(0.f, 1.f, 0.f));   // (1, 0, 0) rotated 90° about z
  expect_vec(s.positions[s.indices[3]], Vec3f(-1.f, 0.f, 0.f));  // second primitive: 2 1 0
  EXPECT_EQ(s.material_names[s.tri_material[0]], "default");
}

TEST_F(GltfLoader, MalformedFilesAreErrors) {
  expect_error([&] { load_gltf(write("syntax.gltf", "{\"asset\": {\"version\": \"2.0\"},, }")); },
               {"syntax.gltf", "glTF"});
  std::string text;
  {
    std::ifstream in(data_path("triangle.gltf"));
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  // accessor 0 claims 5 positions: reads past its 48-byte bufferView
  std::string more = text;
  more.replace(more.find("\"count\": 4"), std::strlen("\"count\": 4"), "\"count\": 5");
  expect_error([&] { load_gltf(write("past.gltf", more)); }, {"past.gltf", "accessor 0", "reads past the end"});
  // the quad's indices accessor reads positions beyond the 4 it has: index check
  std::string idx = text;
  idx.replace(idx.find("\"POSITION\": 0"), std::strlen("\"POSITION\": 0"), "\"POSITION\": 2");
  expect_error([&] { load_gltf(write("index.gltf", idx)); },
               {"index.gltf", "mesh 0 primitive 0: index 3 out of range"});
}

// ---------------------------------------------------------------- JSON scenes

TEST_F(JsonSceneLoader, HandMadeSceneUsesEveryKey) {
  const Scene s = load_scene_json(data_path("scene.json"));
  ASSERT_TRUE(s.camera.has_value());
  expect_vec(s.camera->eye, Vec3f(0.f, 1.f, 5.f));
  EXPECT_FLOAT_EQ(s.camera->vfov_deg, 50.f);
  ASSERT_EQ(s.lights.size(), 2u);
  expect_vec(s.lights[0].intensity, Vec3f(10.f));
  expect_vec(s.lights[1].intensity, Vec3f(1.f, 0.5f, 0.25f));
  expect_vec(s.ambient, Vec3f(0.05f));
  expect_vec(s.background, Vec3f(0.1f, 0.2f, 0.3f));
  EXPECT_EQ(s.num_triangles(), 10u + 4u + 3u);
  ASSERT_EQ(s.num_spheres(), 2u);
  EXPECT_EQ(s.material_names[s.sphere_material[0]], "glassy");
  EXPECT_EQ(s.materials[s.sphere_material[0]].fresnel_mirror, 1u);
  EXPECT_EQ(s.material_names[s.sphere_material[1]], "default");
  // quads.obj: scaled by 2, turned 90° about z, moved by (1, 2, 3): (1, 0, 0) → (1, 4, 3)
  expect_vec(s.positions[1], Vec3f(1.f, 4.f, 3.f));
  // the JSON file's "red" replaces quads.mtl's
  expect_vec(material_named(s, "red").diffuse, Vec3f(1.f, 1.f, 0.f));
  EXPECT_EQ(s.material_names[s.tri_material[1]], "red");
  // tetra_ascii.ply: every triangle "blue", moved by +5 in x
  for (uint32_t t = 10; t < 14; ++t) EXPECT_EQ(s.material_names[s.tri_material[t]], "blue");
  expect_vec(s.positions[7 + 4], Vec3f(6.f, 1.f, 1.f));
  // triangle.gltf keeps its materials
  EXPECT_EQ(s.material_names[s.tri_material[16]], "chrome");
}

TEST_F(JsonSceneLoader, DemoPlusExtras) {
  const std::string path = write("demo.json", R"({"demo": true, "spheres": [{"center": [0, 0, 0], "radius": 0.1,
      "material": "mirror"}], "camera": {"eye": [0, 0, 9], "target": [0, 0, 0]}})");
  const Scene s = load_scene_json(path);
  const Scene demo = demo_scene();
  EXPECT_EQ(s.num_triangles(), demo.num_triangles());
  EXPECT_EQ(s.num_spheres(), demo.num_spheres() + 1);
  EXPECT_EQ(s.lights.size(), demo.lights.size());
  expect_vec(s.camera->eye, Vec3f(0.f, 0.f, 9.f));
  EXPECT_FLOAT_EQ(s.camera->vfov_deg, Camera{}.vfov_deg);
}

TEST_F(JsonSceneLoader, SyntaxErrorGivesLineAndColumn) {
  expect_error([] { load_scene_json(data_path("bad_syntax.json")); }, {"bad_syntax.json:3:18: JSON syntax error"});
}

TEST_F(JsonSceneLoader, UnknownKeysAndWrongTypesNameTheKeyPath) {
  const auto load = [&](const std::string& text) { load_scene_json(write("s.json", text)); };
  expect_error([&] { load(R"({"camera": {"eye": [0,0,1], "target": [0,0,0], "fov": 3}})"); },
               {"s.json: camera: unknown key 'fov'", "vfov"});
  expect_error([&] { load(R"({"sphere": []})"); }, {"(top level): unknown key 'sphere'"});
  expect_error([&] { load(R"({"materials": {"a": {"diffuse": "red"}}})"); },
               {"materials.a.diffuse: expected a number or an array of 3 numbers"});
  expect_error([&] { load(R"({"lights": [{"position": [0, 1]}]})"); },
               {"lights[0].position: expected an array of 3 numbers"});
  expect_error([&] { load(R"({"lights": [{"intensity": 1}]})"); }, {"lights[0]: needs 'position'"});
  expect_error([&] { load(R"({"spheres": [{"center": [0,0,0], "radius": -1}]})"); },
               {"spheres[0].radius: must be positive"});
  expect_error([&] { load(R"({"spheres": [{"center": [0,0,0], "radius": 1, "material": "nope"}]})"); },
               {"spheres[0].material: unknown material 'nope'"});
  expect_error([&] { load(R"({"meshes": {"path": "a.obj"}})"); }, {"meshes: expected an array"});
  expect_error([&] { load(R"({"demo": 1})"); }, {"demo: expected true or false"});
  expect_error([&] { load(R"({"materials": {"m": {"fresnel_mirror": 1}}})"); },
               {"materials.m.fresnel_mirror: expected true or false"});
  expect_error([&] { load(R"({"camera": {"eye": [0,0,1], "target": [0,0,0], "vfov": 190}})"); },
               {"camera.vfov: must be between"});
}

TEST_F(JsonSceneLoader, NumberBeyondDoubleIsAnErrorWithLineAndColumn) {
  // found by fuzzing: nlohmann's parser throws out_of_range, not parse_error, for 1e390
  expect_error([&] { load_scene_json(write("big.json", "{\"camera\": {\"eye\": [0, 0, 3],\n \"target\": [0, 0, 1e390]}}")); },
               {"big.json:2:19: JSON error: number overflow parsing '1e390'"});
  expect_error([&] { load_scene_json(write("big2.json", "{\"ambient\": -1e400}")); }, {"big2.json:", "number overflow"});
}

TEST_F(JsonSceneLoader, MeshesWithAndWithoutNormalsKeepCornerNormalsAligned) {
  // found by fuzzing: appending a mesh without normals after one with them misaligned the normals
  write("n.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n");
  write("p.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3 4\n");
  // n, p, n: triangles 0 and 3 have the normal (0, 0, 1) at every corner, the quad's two none
  const Scene a = load_scene_json(write("a.json", R"({"meshes": [{"path": "n.obj"}, {"path": "p.obj"}, {"path": "n.obj"}]})"));
  // p, n, p: only triangle 2 has normals
  const Scene b = load_scene_json(write("b.json", R"({"meshes": [{"path": "p.obj"}, {"path": "n.obj"}, {"path": "p.obj"}]})"));
  ASSERT_EQ(a.num_triangles(), 4u);
  ASSERT_EQ(b.num_triangles(), 5u);
  ASSERT_EQ(a.normals.size(), a.indices.size());
  ASSERT_EQ(b.normals.size(), b.indices.size());
  for (uint32_t t = 0; t < 4; ++t)
    for (int k = 0; k < 3; ++k) expect_vec(a.normals[3 * t + k], t == 0 || t == 3 ? Vec3f(0.f, 0.f, 1.f) : Vec3f(0.f), 0.f);
  for (uint32_t t = 0; t < 5; ++t)
    for (int k = 0; k < 3; ++k) expect_vec(b.normals[3 * t + k], t == 2 ? Vec3f(0.f, 0.f, 1.f) : Vec3f(0.f), 0.f);
}

TEST_F(JsonSceneLoader, TransformsBeyondFloatRangeDropVerticesLikeTheLoaders) {
  write("two.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n");
  // x scaled by 3e38 then moved by 3e38: the vertex at x = 1 becomes +inf; both triangles use it
  const Scene s = load_scene_json(write("inf.json", R"({"meshes": [{"path": "two.obj",
      "transform": {"translate": [3e38, 0, 0], "scale": [3e38, 1, 1]}}]})"));
  EXPECT_EQ(s.num_triangles(), 0u);
  EXPECT_EQ(s.stats.nonfinite_vertices, 1u);
  EXPECT_EQ(s.stats.dropped_triangles, 2u);
  for (const Vec3f& p : s.positions) EXPECT_TRUE(is_finite(p));
  // a zero scale flattens every triangle: counted once, after the transform
  const Scene flat = load_scene_json(write("flat.json", R"({"meshes": [{"path": "two.obj", "transform": {"scale": [1, 1, 0]}}]})"));
  EXPECT_EQ(flat.num_triangles(), 2u);
  EXPECT_EQ(flat.stats.degenerate_triangles, 1u);  // f 1 2 4: vertex 4 lands on vertex 1
}

TEST_F(JsonSceneLoader, FromMemoryResolvesMeshesInTheGivenFolder) {
  write("m/tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_EQ(load_scene_json_from_memory(R"({"meshes": [{"path": "tri.obj"}]})", "mem.json", (dir_ / "m").string())
                .num_triangles(),
            1u);
  expect_error([] { load_scene_json_from_memory("{\"demo\": 1}", "mem.json", "."); }, {"mem.json: demo: expected true or false"});
}

TEST_F(JsonSceneLoader, MeshErrors) {
  const std::string obj = data_path("quads.obj");
  const auto load = [&](const std::string& mesh) { load_scene_json(write("m.json", R"({"meshes": [)" + mesh + "]}")); };
  expect_error([&] { load(R"({"path": "missing.obj"})"); }, {"m.json: meshes[0]: cannot open file", "missing.obj"});
  expect_error([&] { load(R"({"path": "scene.txt"})"); }, {"meshes[0].path", "not a mesh file"});
  expect_error([&] { load(R"({"path": ")" + obj + R"(", "transform": {"rotate": [90, 0, 0, 0]}})"); },
               {"meshes[0].transform.rotate: the rotation axis is zero"});
  expect_error([&] { load(R"({"path": ")" + obj + R"(", "transform": {}, "matrix": []})"); }, {"not both"});
  expect_error([&] { load(R"({"path": ")" + obj + R"(", "matrix": [1,0,0,0, 0,1,0,0, 0,0,1,0, 1,0,0,1]})"); },
               {"meshes[0].matrix: the last row must be 0 0 0 1"});
  expect_error([&] { load(R"({"path": ")" + obj + R"(", "material": "nope"})"); },
               {"meshes[0].material: unknown material"});
  write("bad.obj", "v 0 0 0\nf 1 1 q\n");
  expect_error([&] { load(R"({"path": "bad.obj"})"); }, {"m.json: meshes[0]: ", "bad.obj:2: malformed face vertex"});
}

// ---------------------------------------------------------------- load_scene and the demo

TEST_F(LoadSceneDispatch, DispatchesOnLowerCaseExtension) {
  EXPECT_EQ(load_scene(data_path("quads.obj")).num_triangles(), 10u);
  EXPECT_EQ(load_scene(data_path("tetra_be.ply")).num_triangles(), 4u);
  EXPECT_EQ(load_scene(data_path("triangle.gltf")).num_triangles(), 3u);
  EXPECT_EQ(load_scene(write("x.GLB", make_glb())).num_triangles(), 2u);
  EXPECT_EQ(load_scene(data_path("scene.json")).num_spheres(), 2u);
  EXPECT_EQ(load_scene("demo").num_spheres(), 2u);
}

TEST_F(LoadSceneDispatch, ErrorsForUnknownExtensionMissingFileAndEmptyScene) {
  expect_error([] { load_scene("model.stl"); },
               {"model.stl", "unknown scene file extension '.stl'", ".obj", ".ply", ".gltf", ".glb", ".json"});
  const std::string missing = (dir_ / "nothing.obj").string();
  expect_error([&] { load_scene(missing); }, {"cannot open file: " + missing + ": No such file or directory"});
  expect_error([&] { load_scene(write("points.obj", "v 0 0 0\nv 1 1 1\n")); }, {"points.obj", "scene has no geometry"});
  expect_error([&] { load_scene(write("empty.json", "{}")); }, {"empty.json", "scene has no geometry"});
  fs::create_directories(dir_ / "folder.ply");
  expect_error([&] { load_scene((dir_ / "folder.ply").string()); }, {"cannot open file", "folder.ply"});
}

// ---------------------------------------------------------------- hostile input

class HostileInput : public TempDirTest {};

TEST_F(HostileInput, PathsThatAreNotRegularFilesAreRefusedAtOnce) {
  const std::string fifo = (dir_ / "pipe.obj").string();
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  // a FIFO without a writer would block open() and read() forever
  expect_error([&] { load_scene(fifo); }, {"cannot open file: " + fifo, "not a regular file (a FIFO)"});
  expect_error([&] { read_file_bytes(fifo); }, {fifo, "a FIFO"});
  fs::create_symlink("/dev/zero", dir_ / "zero.ply");  // a device: reads without end
  expect_error([&] { load_scene((dir_ / "zero.ply").string()); }, {"zero.ply", "not a regular file (a character device)"});
  expect_error([&] { read_file_string("/dev/zero"); }, {"/dev/zero", "a character device"});
  ASSERT_EQ(::mkfifo((dir_ / "pipe.mtl").c_str(), 0600), 0);
  expect_error([&] { load_obj(write("fifo_mtl.obj", "mtllib pipe.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")); },
               {"fifo_mtl.obj:1:", "mtllib", "pipe.mtl", "a FIFO"});
  const std::string json = write("s.json", R"({"meshes": [{"path": "pipe.obj"}]})");
  expect_error([&] { load_scene(json); }, {"s.json", "meshes[0]", "a FIFO"});
}

TEST_F(HostileInput, MaterialLibrariesOutsideTheSceneFolderAreRefused) {
  write("outside.mtl", "newmtl red\nKd 1 0 0\n");
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf 1 2 3\n";
  expect_error([&] { load_obj(write("scene/up.obj", "mtllib ../outside.mtl\n" + tri)); },
               {"up.obj:1:", "mtllib", "outside the scene folder"});
  expect_error([&] { load_obj(write("scene/abs.obj", "mtllib " + (dir_ / "outside.mtl").string() + "\n" + tri)); },
               {"abs.obj:1:", "outside the scene folder"});
  fs::create_symlink(dir_ / "outside.mtl", dir_ / "scene" / "link.mtl");
  expect_error([&] { load_obj(write("scene/link.obj", "mtllib link.mtl\n" + tri)); }, {"link.obj:1:", "outside the scene folder"});
  write("scene/sub/inside.mtl", "newmtl red\nKd 1 0 0\n");
  const Scene s = load_obj(write("scene/in.obj", "mtllib sub/inside.mtl\n" + tri));
  EXPECT_EQ(material_named(s, "red").diffuse.x, 1.f);
}

/// A glTF whose "extras" nest `depth` arrays.
std::string nested_gltf(size_t depth) {
  return R"({"asset":{"version":"2.0"},"extras":)" + std::string(depth, '[') + std::string(depth, ']') + "}";
}

TEST_F(HostileInput, DeeplyNestedGltfJsonIsAnErrorNotAStackOverflow) {
  EXPECT_EQ(load_gltf(write("ok.gltf", nested_gltf(100))).num_triangles(), 0u);
  expect_error([&] { load_gltf(write("deep.gltf", nested_gltf(200000))); }, {"deep.gltf", "nested deeper than 128"});
  expect_error([&] { load_gltf(write("objects.gltf", R"({"asset":{"version":"2.0"},"extras":)" +
                                                         [] { std::string s; for (int i = 0; i < 100000; ++i) s += "{\"a\":"; return s; }() +
                                                         "1" + std::string(100000, '}') + "}")); },
               {"objects.gltf", "nested deeper"});
  // brackets inside strings do not count
  EXPECT_EQ(load_gltf(write("str.gltf", R"({"asset":{"version":"2.0","generator":")" + std::string(1000, '[') +
                                            R"(\"["}})")).num_triangles(), 0u);
  // the JSON chunk of a .glb is checked as well
  std::string json = nested_gltf(5000);
  while (json.size() % 4) json += ' ';
  const std::string glb = "glTF" + bytes<uint32_t>(2) + bytes(static_cast<uint32_t>(20 + json.size())) +
                          bytes(static_cast<uint32_t>(json.size())) + "JSON" + json;
  expect_error([&] { load_gltf(write("deep.glb", glb)); }, {"deep.glb", "nested deeper than 128"});
}

TEST_F(HostileInput, DeeplyNestedJsonScenesAreAnError) {
  const std::string deep = std::string(100000, '[') + std::string(100000, ']');
  expect_error([&] { load_scene_json(write("deep.json", R"({"camera": )" + deep + "}")); }, {"deep.json:1:", "nested deeper"});
  // brackets in strings and comments do not count; lines are counted through both
  const std::string quiet = "{\n// " + std::string(300, '[') + "\n/* \" " + std::string(300, '{') + " */\n\"_" +
                            std::string(300, '[') + "\": 1, \"demo\": true}";
  EXPECT_EQ(load_scene_json(write("quiet.json", quiet)).num_spheres(), 2u);
  expect_error([&] { check_json_depth("{\n/* x */\n\"a\": [[[\n]]]}", "lines.json", 3, true); }, {"lines.json:3:", "deeper than 3"});
}

TEST_F(HostileInput, GlbChunksMustTileTheFileExactly) {
  const std::string glb = make_glb();
  const size_t json_len = get_u32_at(glb, 12), bin_at = 20 + json_len;
  std::string bin_past = glb;  // BIN chunk 8 bytes longer than the data: tinygltf alone reads past the end
  set_u32_at(&bin_past, bin_at, get_u32_at(glb, bin_at) + 8);
  expect_error([&] { load_gltf(write("past.glb", bin_past)); }, {"past.glb", "GLB", "chunk 1", "past the end"});
  std::string total = glb;  // header length beyond the file
  set_u32_at(&total, 8, static_cast<uint32_t>(glb.size() + 4));
  expect_error([&] { load_gltf(write("total.glb", total)); }, {"total.glb", "GLB", "header says"});
  std::string trailing = glb + std::string(4, '\0');  // 4 bytes after the last chunk: not a chunk
  set_u32_at(&trailing, 8, static_cast<uint32_t>(trailing.size()));
  expect_error([&] { load_gltf(write("trailing.glb", trailing)); }, {"trailing.glb", "chunk 2"});
  std::string odd = glb;  // a JSON length that is not a multiple of 4
  set_u32_at(&odd, 12, static_cast<uint32_t>(json_len - 1));
  expect_error([&] { load_gltf(write("odd.glb", odd)); }, {"odd.glb", "GLB"});
  expect_error([&] { load_gltf(write("short.glb", glb.substr(0, 16))); }, {"short.glb", "GLB"});
  std::string v1 = glb;
  set_u32_at(&v1, 4, 1);
  expect_error([&] { load_gltf(write("v1.glb", v1)); }, {"v1.glb", "version 1"});
}

TEST_F(HostileInput, GltfInstancingIsLimited) {
  constexpr uint32_t kTris = 8192;  // one mesh of kTris triangles, used by kTris + 1 nodes: 2^26 + kTris triangles
  std::string bin;
  for (uint32_t t = 0; t < kTris; ++t)
    for (float v : {float(t), 0.f, 0.f, float(t) + 1.f, 0.f, 0.f, float(t), 1.f, 0.f}) bin += bytes(v);
  write("mesh.bin", bin);
  const auto gltf = [&](uint32_t nodes) {
    std::string list, defs;
    for (uint32_t n = 0; n < nodes; ++n) {
      list += (n ? "," : "") + std::to_string(n);
      defs += std::string(n ? "," : "") + R"({"mesh":0})";
    }
    return R"({"asset":{"version":"2.0"},"scenes":[{"nodes":[)" + list + R"(]}],"nodes":[)" + defs +
           R"(],"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],"accessors":[{"bufferView":0,"componentType":5126,"type":"VEC3","count":)" +
           std::to_string(3 * kTris) + R"(}],"bufferViews":[{"buffer":0,"byteLength":)" + std::to_string(bin.size()) +
           R"(}],"buffers":[{"uri":"mesh.bin","byteLength":)" + std::to_string(bin.size()) + "}]}";
  };
  EXPECT_EQ(load_gltf(write("two.gltf", gltf(2))).num_triangles(), 2 * kTris);
  expect_error([&] { load_gltf(write("many.gltf", gltf(kTris + 1))); },
               {"many.gltf", "instancing", "mesh 0", "67108864"});
}

TEST_F(HostileInput, BoundsBeyondFloatAreASceneErrorNamingTheFile) {
  for (const char* far : {"3e38", "2e19"}) {
    const std::string obj = write("far.obj", "v -" + std::string(far) + " 0 0\nv " + far + " 0 0\nv 0 1 0\nf 1 2 3\n");
    expect_error([&] { load_scene(obj); }, {"far.obj", "coordinates too far apart", "bounds"});
  }
  EXPECT_EQ(load_scene(write("near.obj", "v -1e18 0 0\nv 1e18 0 0\nv 0 1 0\nf 1 2 3\n")).num_triangles(), 1u);
}

TEST(SceneCounts, MoreThan32BitIndicesAreAnError) {
  EXPECT_NO_THROW(check_scene_counts(UINT32_MAX - 1ull, UINT32_MAX - 2ull, 1));
  expect_error([] { check_scene_counts(uint64_t(1) << 32, 1, 0); }, {"4294967296 vertices", "32-bit"});
  expect_error([] { check_scene_counts(3, UINT32_MAX, 0); }, {"triangles", "32-bit"});
  expect_error([] { check_scene_counts(3, UINT32_MAX - 2ull, 2); }, {"spheres", "32-bit"});
}

TEST(CameraProblem, NamesWhatIsDegenerate) {
  Camera ok;
  EXPECT_EQ(camera_problem(ok), "");
  Camera c = ok;
  c.target = c.eye;
  EXPECT_EQ(camera_problem(c), "eye equals target");
  c = ok;
  c.up = Vec3f(0.f, 0.f, -3.f);  // along the view direction (0, 0, -1)
  EXPECT_EQ(camera_problem(c), "up is parallel to the view direction");
  c = ok;
  c.vfov_deg = NAN;
  EXPECT_NE(camera_problem(c).find("outside (0, 180)"), std::string::npos);
  c = ok;
  c.eye.x = INFINITY;
  EXPECT_EQ(camera_problem(c), "eye is not finite");
}

// ---------------------------------------------------------------- file_io: temporary files

class FileIo : public TempDirTest {};

TEST_F(FileIo, TemporaryNamesAlwaysFitAndLongLegalNamesCanBeWritten) {
  const std::string longest(255 - 4, 'n');  // NAME_MAX with ".png"
  const std::string tmp = temp_file_name(longest + ".png", 255);
  EXPECT_LE(tmp.size(), 255u);
  EXPECT_EQ(tmp.rfind(".cutrace-", 0), 0u) << tmp;
  EXPECT_EQ(temp_file_name("a.png", 255).rfind(".a.png.tmp.", 0), 0u);
  EXPECT_NE(temp_file_name("a.png", 255), temp_file_name("a.png", 255)) << "a counter makes each name unique";
  const std::string target = (dir_ / (longest + ".png")).string();
  write_file_atomic(target, "data", 4);
  EXPECT_EQ(read_file_string(target), "data");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 1) << "no temporary file left";
}

TEST_F(FileIo, OutputPathsAreCheckedBeforeTheWork) {
  expect_error([&] { check_output_path((dir_ / "missing" / "x.png").string()); }, {"x.png", "cannot write", "missing"});
  write("file", "");
  expect_error([&] { check_output_path((dir_ / "file" / "x.png").string()); }, {"not a folder"});
  expect_error([&] { check_output_path(dir_.string()); }, {"is a folder"});
  EXPECT_NO_THROW(check_output_path((dir_ / "x.png").string()));
}

TEST_F(FileIo, SignalsWhileWritingRemoveTheTemporaryFile) {
  for (int sig : {SIGINT, SIGTERM}) {
    EXPECT_EXIT(
        {
          install_temp_file_cleanup();
          TempFile tmp((dir_ / "image.png").string());
          tmp.write("partial", 7);
          std::raise(sig);
          std::_Exit(0);  // not reached: the signal's default action ends the process
        },
        ::testing::KilledBySignal(sig), "");
    EXPECT_TRUE(fs::is_empty(dir_)) << "signal " << sig << " left " << fs::directory_iterator(dir_)->path();
  }
}

TEST(DemoScene, RoomSpheresTorusCameraAndLight) {
  const Scene s = demo_scene();
  ASSERT_TRUE(s.camera.has_value());
  expect_vec(s.camera->eye, Vec3f(0.f, 0.f, 3.4f));
  ASSERT_EQ(s.lights.size(), 1u);
  ASSERT_EQ(s.num_spheres(), 2u);
  EXPECT_TRUE(s.materials[s.sphere_material[0]].is_mirror());
  EXPECT_TRUE(s.materials[s.sphere_material[1]].is_glass());
  EXPECT_FLOAT_EQ(s.materials[s.sphere_material[1]].ior, 1.5f);
  EXPECT_GT(s.num_triangles(), 12u + 100u);  // 6 quads + the torus
  const Aabb b = s.bounds();
  expect_vec(b.lo, Vec3f(-1.f));
  expect_vec(b.hi, Vec3f(1.f));
  // the room's quads (the first 12 triangles) face the inside of the box
  for (uint32_t t = 0; t < 12; ++t) {
    const Vec3f v0 = s.positions[s.indices[3 * t]], v1 = s.positions[s.indices[3 * t + 1]],
                v2 = s.positions[s.indices[3 * t + 2]];
    EXPECT_GT(dot(cross(v1 - v0, v2 - v0), -(v0 + v1 + v2)), 0.f) << "triangle " << t;
  }
  EXPECT_EQ(s.material_names[s.tri_material[6]], "red");    // left wall
  EXPECT_EQ(s.material_names[s.tri_material[8]], "green");  // right wall
  // everything but the room lies strictly inside it and the light is inside too
  for (uint32_t t = 12; t < s.num_triangles(); ++t)
    for (int k = 0; k < 3; ++k) EXPECT_LT(max_component(vabs(s.positions[s.indices[3 * t + k]])), 1.f);
  EXPECT_LT(max_component(vabs(s.lights[0].position)), 1.f);
  EXPECT_EQ(s.stats.degenerate_triangles, 0u);
}

// ---------------------------------------------------------------- the shared scenes
// Every original of ../shared/scenes loads with the expected triangle count; the OBJ originals and
// the binary PLYs made from them agree vertex for vertex.

struct SharedFile {
  const char* path;  ///< relative to the shared scenes folder
  uint32_t triangles;
  uint64_t degenerate;  ///< exactly zero-area triangles
};

void PrintTo(const SharedFile& f, std::ostream* os) { *os << f.path; }

class SharedScenesLoad : public ::testing::TestWithParam<SharedFile> {};

TEST_P(SharedScenesLoad, TriangleCountAndStats) {
  const std::string path = test::scene_path(GetParam().path);
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "shared scene not found: " << path;
  const Scene s = load_scene(path);
  EXPECT_EQ(s.num_triangles(), GetParam().triangles);
  EXPECT_EQ(s.tri_material.size(), s.num_triangles());
  EXPECT_EQ(s.stats.nonfinite_vertices, 0u);
  EXPECT_EQ(s.stats.dropped_triangles, 0u);
  EXPECT_EQ(s.stats.degenerate_triangles, GetParam().degenerate);
  EXPECT_FALSE(s.bounds().empty());
  for (uint32_t m : s.tri_material) ASSERT_LT(m, s.materials.size());
}

INSTANTIATE_TEST_SUITE_P(Originals, SharedScenesLoad,
                         ::testing::Values(SharedFile{"conference/conference.obj", 331179, 0},
                                           SharedFile{"sponza/sponza.obj", 262205, 1},
                                           SharedFile{"teapot/teapot.obj", 15704, 0},
                                           SharedFile{"bunny/bun_zipper.ply", 69451, 0},
                                           SharedFile{"dragon/dragon_res4_ascii.ply", 11102, 0},
                                           SharedFile{"cornell_box/CornellBox-Empty-CO.obj", 12, 0},
                                           SharedFile{"cornell_box/CornellBox-Empty-RG.obj", 12, 0},
                                           SharedFile{"cornell_box/CornellBox-Empty-Squashed.obj", 12, 0},
                                           SharedFile{"cornell_box/CornellBox-Empty-White.obj", 12, 0},
                                           SharedFile{"cornell_box/CornellBox-Glossy-Floor.obj", 1112, 0},
                                           SharedFile{"cornell_box/CornellBox-Glossy.obj", 1112, 0},
                                           SharedFile{"cornell_box/CornellBox-Mirror.obj", 36, 0},
                                           SharedFile{"cornell_box/CornellBox-Original.obj", 36, 0},
                                           SharedFile{"cornell_box/CornellBox-Sphere.obj", 2188, 0},
                                           SharedFile{"cornell_box/CornellBox-Water.obj", 7088, 0},
                                           SharedFile{"cornell_box/water.obj", 4900, 0}));

// the README's 1,116 dragon triangles are those with area < 1e-12; 108 have exactly zero area
INSTANTIATE_TEST_SUITE_P(BinaryPly, SharedScenesLoad,
                         ::testing::Values(SharedFile{"conference.ply", 331179, 0}, SharedFile{"sponza.ply", 262205, 1},
                                           SharedFile{"dragon.ply", 871414, 108}, SharedFile{"bunny.ply", 69451, 0},
                                           SharedFile{"teapot.ply", 15704, 0}));

/// The binary PLYs keep the originals' vertex order and positions: same arrays, same bounds.
class SharedScenesLoadPair : public ::testing::TestWithParam<std::pair<const char*, const char*>> {};

TEST_P(SharedScenesLoadPair, OriginalAndBinaryPlyAgree) {
  const std::string a = test::scene_path(GetParam().first), b = test::scene_path(GetParam().second);
  if (!std::filesystem::exists(a) || !std::filesystem::exists(b)) GTEST_SKIP() << "shared scenes not found";
  const Scene sa = load_scene(a), sb = load_scene(b);
  ASSERT_EQ(sa.num_triangles(), sb.num_triangles());
  const Aabb ba = sa.bounds(), bb = sb.bounds();
  for (int k = 0; k < 3; ++k) {
    EXPECT_FLOAT_EQ(ba.lo[k], bb.lo[k]);
    EXPECT_FLOAT_EQ(ba.hi[k], bb.hi[k]);
  }
  EXPECT_TRUE(sa.indices == sb.indices);
  ASSERT_EQ(sa.positions.size(), sb.positions.size());
  size_t differing = 0;
  for (size_t v = 0; v < sa.positions.size(); ++v)
    differing += length(sa.positions[v] - sb.positions[v]) > 1e-6f * (1.f + length(sa.positions[v])) ? 1 : 0;
  EXPECT_EQ(differing, 0u);
}

INSTANTIATE_TEST_SUITE_P(Scenes, SharedScenesLoadPair,
                         ::testing::Values(std::make_pair("conference/conference.obj", "conference.ply"),
                                           std::make_pair("sponza/sponza.obj", "sponza.ply"),
                                           std::make_pair("teapot/teapot.obj", "teapot.ply"),
                                           std::make_pair("bunny/bun_zipper.ply", "bunny.ply")));

TEST(SharedScenesLoadMaterials, MtlFilesMapAsExpected) {
  const std::string conf = test::scene_path("conference/conference.obj");
  if (!std::filesystem::exists(conf)) GTEST_SKIP() << "shared scenes not found";
  // "Tr 0 Tf 1 1 1 illum 2" everywhere: all opaque
  const Scene c = load_obj(conf);
  EXPECT_GT(c.materials.size(), 10u);
  for (const Material& m : c.materials) {
    EXPECT_FALSE(m.is_glass());
    EXPECT_FALSE(m.is_mirror());
  }
  const Scene mirror = load_obj(test::scene_path("cornell_box/CornellBox-Mirror.obj"));
  EXPECT_TRUE(material_named(mirror, "tallBox").is_mirror());  // illum 5
  EXPECT_EQ(material_named(mirror, "tallBox").fresnel_mirror, 1u);
  EXPECT_GT(max_component(material_named(mirror, "light").emission), 1.f);
  const Scene water = load_obj(test::scene_path("cornell_box/CornellBox-Water.obj"));
  EXPECT_TRUE(material_named(water, "water").is_glass());  // illum 7
  EXPECT_FLOAT_EQ(material_named(water, "water").ior, 1.33f);
}

}  // namespace
}  // namespace cutrace
