// Verify 3 — degenerate and hostile geometry: zero-area and sliver triangles, NaN/Inf/denormal
// vertices (through the loaders and directly in a Scene), out-of-range indices, 100k coincident
// triangles, coordinates from 1e-8 to 1e8. No crash, no hang, degenerates never hit, and every
// structure agrees with brute force.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "oracle_rays.h"
#include "verify_common.h"

namespace cutrace::verify {
namespace {

/// Appends triangle (a, b, c) to `s` with its own three vertices; returns its id.
uint32_t add_triangle(Scene& s, Vec3f a, Vec3f b, Vec3f c) {
  if (s.materials.empty()) s.add_material("default", Material{});
  const uint32_t base = uint32_t(s.positions.size());
  s.positions.insert(s.positions.end(), {a, b, c});
  s.indices.insert(s.indices.end(), {base, base + 1, base + 2});
  s.tri_material.push_back(0);
  return s.num_triangles() - 1;
}

/// Closest hits of every structure and backend against brute force on the CPU, for `rays`;
/// also that no prim of `never` is ever hit (closest hit), and that any hit agrees.
void expect_agrees_with_brute(const Scene& scene, const std::vector<Ray>& rays, const std::vector<uint32_t>& never,
                              const std::string& what) {
  Tracer brute(scene, TraceOptions{});
  const std::vector<Hit> ref = closest(brute, rays);
  for_each_tracer(scene, kAllStructures, [&](Tracer& tracer, const std::string& who) {
    const std::vector<Hit> hits = closest(tracer, rays);
    const std::vector<uint8_t> occ = occluded(tracer, rays);
    size_t bad = 0, bad_occ = 0, degenerate_hits = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      bad += !test::same_closest_hit(hits[i], ref[i]);
      bad_occ += occ[i] != uint8_t(ref[i].valid());
      degenerate_hits += std::find(never.begin(), never.end(), hits[i].prim) != never.end();
    }
    EXPECT_EQ(bad, 0u) << who << " on " << what;
    EXPECT_EQ(bad_occ, 0u) << who << " any hit on " << what;
    EXPECT_EQ(degenerate_hits, 0u) << who << " hit a degenerate triangle of " << what;
  });
}

TEST(VerifyDegenerate, ZeroAreaTrianglesNeverHitAndSliversMatchBruteForce) {
  Scene s = make_icosphere(Vec3f(0.f), 1.f, 2);
  std::vector<uint32_t> zero;
  const Vec3f a(-1.5f, 0.f, 0.f), b(1.5f, 0.f, 0.f);
  zero.push_back(add_triangle(s, a, b, (a + b) * 0.5f));  // collinear, through the sphere
  zero.push_back(add_triangle(s, a, a, b));               // repeated vertex
  zero.push_back(add_triangle(s, Vec3f(0.2f), Vec3f(0.2f), Vec3f(0.2f)));  // a point
  zero.push_back(add_triangle(s, Vec3f(0.f, -2.f, 0.f), Vec3f(0.f, 2.f, 0.f), Vec3f(0.f, 0.f, 0.f)));  // on an axis
  add_triangle(s, Vec3f(-2.f, 0.1f, 0.f), Vec3f(2.f, 0.1f, 0.f), Vec3f(0.f, 0.1f, 1e-6f));   // slivers
  add_triangle(s, Vec3f(0.f, -2.f, 0.3f), Vec3f(0.f, 2.f, 0.3f), Vec3f(1e-7f, 0.f, 0.3f));
  std::vector<Ray> rays = test::oracle_rays(s, sized(5000, 200000), 11);
  for (uint32_t t : zero)  // aimed at the degenerate triangles' vertices and midpoints
    for (int k = 0; k < 3; ++k) {
      const Vec3f p = s.positions[s.indices[3 * t + k]];
      for (Vec3f d : {Vec3f(0.f, 0.f, 1.f), Vec3f(0.f, 1.f, 0.f), Vec3f(1.f, 0.f, 0.f), Vec3f(0.3f, -0.2f, 0.9f)})
        rays.push_back(Ray{p - d * 3.f, 0.f, d, INFINITY});
    }
  expect_agrees_with_brute(s, rays, zero, "zero-area and sliver triangles");
}

TEST(VerifyDegenerate, NonFiniteAndDenormalVerticesInASceneNeverHit) {
  const Scene clean = make_icosphere(Vec3f(0.f), 1.f, 2);
  Scene s = clean;
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  std::vector<uint32_t> never;
  never.push_back(add_triangle(s, Vec3f(nan, 0.f, 0.f), Vec3f(1.f, 0.f, 0.f), Vec3f(0.f, 1.f, 0.f)));
  never.push_back(add_triangle(s, Vec3f(0.f, 0.f, 0.f), Vec3f(inf, 0.f, 0.f), Vec3f(0.f, 1.f, 0.f)));
  never.push_back(add_triangle(s, Vec3f(-inf, -inf, -inf), Vec3f(inf, inf, inf), Vec3f(0.f, nan, 0.f)));
  never.push_back(add_triangle(s, Vec3f(nan), Vec3f(nan), Vec3f(nan)));
  const float den = 1e-40f;  // denormal: a real, tiny triangle at the origin
  add_triangle(s, Vec3f(-den, -den, 0.f), Vec3f(den, -den, 0.f), Vec3f(0.f, den, 0.f));
  std::vector<Ray> rays = test::oracle_rays(clean, sized(5000, 200000), 12);
  rays.push_back(Ray{Vec3f(0.f, 0.f, -0.5f), 0.f, Vec3f(0.f, 0.f, 1.f), INFINITY});  // through the denormal one
  expect_agrees_with_brute(s, rays, never, "non-finite vertices");
}

/// A file under a fresh temporary folder.
std::string temp_file(const std::string& name, const std::string& text) {
  const auto dir = std::filesystem::temp_directory_path() / "cutrace_verify";
  std::filesystem::create_directories(dir);
  const std::string path = (dir / name).string();
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

TEST(VerifyDegenerate, LoadersDropAndCountNonFiniteVertices) {
  const std::string verts = "0 0 0\n1 0 0\n0 1 0\nnan 0 0\n0 inf 0\n1e-42 0 1\n";
  std::string obj;
  for (size_t p = 0, q; (q = verts.find('\n', p)) != std::string::npos; p = q + 1) obj += "v " + verts.substr(p, q - p) + "\n";
  obj += "f 1 2 3\nf 1 2 4\nf 4 5 6\nf 1 3 6\n";
  const std::string ply = "ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\nproperty float z\n"
                          "element face 4\nproperty list uchar int vertex_indices\nend_header\n" +
                          verts + "3 0 1 2\n3 0 1 3\n3 3 4 5\n3 0 2 5\n";
  for (const Scene& s : {load_obj(temp_file("nan.obj", obj)), load_ply(temp_file("nan.ply", ply))}) {
    EXPECT_EQ(s.stats.nonfinite_vertices, 2u);
    EXPECT_EQ(s.stats.dropped_triangles, 2u);
    EXPECT_EQ(s.num_triangles(), 2u);
    for (const Vec3f& p : s.positions) EXPECT_TRUE(is_finite(p));
  }
}

TEST(VerifyDegenerate, LoadersRejectOutOfRangeIndices) {
  const std::string obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n";
  const std::string ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                          "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n";
  EXPECT_THROW(load_obj(temp_file("range.obj", obj)), Error);
  EXPECT_THROW(load_ply(temp_file("range.ply", ply)), Error);
}

/// 100k copies of one triangle, built by the structure of the parameter.
class VerifyCoincident : public ::testing::TestWithParam<AccelKind> {};

TEST_P(VerifyCoincident, TrianglesBuildQuicklyWithBoundedDepth) {
  Scene s;
  const size_t n = sized(100000, 1000000);
  for (size_t i = 0; i < n; ++i) add_triangle(s, Vec3f(0.f, 0.f, 0.f), Vec3f(1.f, 0.f, 0.f), Vec3f(0.f, 1.f, 0.f));
  std::vector<Ray> rays;
  Pcg32 rng(3);
  for (int i = 0; i < 1000; ++i) {
    const float u = 0.9f * rng.next_float(), v = (0.9f - u) * rng.next_float();
    rays.push_back(Ray{Vec3f(u, v, 1.f), 0.f, Vec3f(0.f, 0.f, -1.f), INFINITY});
  }
  const AccelKind kinds[] = {GetParam()};
  for_each_tracer(s, kinds, [&](Tracer& tracer, const std::string& who) {
    const AccelBuildStats& st = tracer.build_stats();
    report("coincident_" + std::to_string(n) + "_" + who, std::to_string(st.build_ms) + " ms build, depth " +
                                                             std::to_string(st.depth) + ", " + std::to_string(st.prim_refs) +
                                                             " refs");
    EXPECT_LT(st.build_ms, 30000.0) << who;
    if (GetParam() == AccelKind::Grid || GetParam() == AccelKind::HGrid) {  // the reference budget holds
      EXPECT_LE(st.prim_refs, std::max<uint64_t>(64 * uint64_t(n), uint64_t(1) << 20)) << who;
      EXPECT_NE(st.details.find("reduced"), std::string::npos) << who << ": " << st.details;
    }
    EXPECT_LE(st.depth, 64u) << who;
    const std::vector<Hit> hits = closest(tracer, rays);
    size_t wrong = 0;
    for (const Hit& h : hits) wrong += !h.valid() || std::fabs(h.t - 1.f) > 1e-6f || h.prim != 0;  // ties: lowest id
    EXPECT_EQ(wrong, 0u) << who;
  });
}

std::string accel_name(const ::testing::TestParamInfo<AccelKind>& p) {
  std::string n = to_string(p.param);
  for (char& c : n)
    if (c == '-') c = '_';
  return n;
}
INSTANTIATE_TEST_SUITE_P(Trees, VerifyCoincident,
                         ::testing::Values(AccelKind::Bvh, AccelKind::BvhStackless, AccelKind::KdTree),
                         accel_name);
// The grids size themselves by density × primitives, and every copy covers every cell of the
// triangle: without the reference budget (src/builders/grid_builder.h) 100k coincident triangles
// needed ~10^10 references (minutes, then out of memory); now the resolution is lowered to fit.
INSTANTIATE_TEST_SUITE_P(Grids, VerifyCoincident, ::testing::Values(AccelKind::Grid, AccelKind::HGrid),
                         accel_name);

TEST(VerifyDegenerate, ScaledCopiesFrom1eMinus8To1e8AgreeWithBruteForce) {
  for (float scale : {1e-8f, 1e-4f, 1.f, 1e4f, 1e8f}) {
    Scene s = make_torus(Vec3f(0.f), 1.f, 0.3f, 24, 12);
    for (Vec3f& p : s.positions) p = p * scale;
    const std::vector<Ray> rays = test::oracle_rays(s, sized(3000, 100000), 21);
    expect_agrees_with_brute(s, rays, {}, "torus scaled by " + std::to_string(scale));
  }
}

// Rays from 10 to 10^7 scene sizes away (re-based next to the scene, accel/rebase.h), at a torus
// of size 1 and one of size 1e-6 moved to (3, -2, 1): every structure as brute force. They are
// aimed at random points of the torus' box; far away the rounded origin and direction pass beside
// it for many, which must be misses for every structure alike.
TEST(VerifyDegenerate, RaysFromFarAwayAgreeWithBruteForce) {
  for (float scale : {1.f, 1e-6f}) {
    Scene s = make_torus(Vec3f(0.f), 1.f, 0.3f, 24, 12);
    for (Vec3f& p : s.positions) p = p * scale + (scale < 1.f ? Vec3f(3.f, -2.f, 1.f) : Vec3f(0.f));
    const Aabb b = s.bounds();
    const float size = length(b.extent());
    Pcg32 rng(33);
    std::vector<Ray> rays;
    for (size_t i = sized(3000, 100000); i > 0; --i) {
      const Vec3f target = b.lo + b.extent() * Vec3f(rng.next_float(), rng.next_float(), rng.next_float());
      const Vec3f away = normalize(Vec3f(rng.next_float() - 0.5f, rng.next_float() - 0.5f, rng.next_float() - 0.5f));
      const Vec3f org = target + away * (size * std::pow(10.f, 1.f + 6.f * rng.next_float()));
      rays.push_back(Ray{org, 0.f, normalize(target - org), INFINITY});
    }
    expect_agrees_with_brute(s, rays, {}, "torus of size " + std::to_string(size) + " seen from afar");
  }
}

}  // namespace
}  // namespace cutrace::verify
