// The CPU's 8-wide SIMD BVH (accel/bvh_wide_cpu.h, src/trace/cpu/wide_kernels.*): for every
// instruction set this CPU runs, closest hits equal brute force's bit for bit (primitive, t, u, v)
// on real scenes and adversarial synthetic ones, and any-hit answers equal exactly. The scalar
// reference is held to the oracle's documented rounding (tests/oracle_rays.h: the very same hit
// when it reports the same primitive, another one only at a tie or near-tie, t within 1e-6
// relative, which its box culling against the running hit distance may decide either way; the wide
// traversal culls with a margin, kWideCullMargin, and keeps those boxes), for single rays and for
// packets of coherent rays alike. The layout holds every primitive exactly once.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <vector>

#include "builders/bvh_wide_cpu_builder.h"
#include "cutrace/core/error.h"
#include "cutrace/render/renderer.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"
#include "oracle_rays.h"
#include "test_util.h"
#include "trace/cpu/wide_kernels.h"

using namespace cutrace;

namespace {

/// The CPU traversals of bvh to compare: the scalar reference and every wide set this CPU runs.
std::vector<CpuTraversal> traversals() {
  std::vector<CpuTraversal> t = {CpuTraversal::Scalar, CpuTraversal::Auto, CpuTraversal::Portable};
  if (cpu_isa_supported(CpuIsa::Avx2)) t.push_back(CpuTraversal::Avx2);
  return t;
}

bool bitwise_equal(const Hit& a, const Hit& b) { return std::memcmp(&a, &b, sizeof(Hit)) == 0; }

/// The same primitive with the very same t, u, v; or another one at a (near-)tie.
bool agrees(const Hit& got, const Hit& ref) {
  return got.prim == ref.prim ? bitwise_equal(got, ref) : test::same_closest_hit(got, ref);
}

/// Adversarial scenes: shared edges on a grid, coincident triangles (ties by id), spheres among
/// triangles (scalar leaves), a far-away object (re-basing), slivers and degenerate triangles.
Scene adversarial(const std::string& name) {
  if (name == "grid") {
    Scene s = make_quad_grid(64, 4.f);
    s.append(make_quad_grid(9, 4.f));  // coplanar second sheet, other vertices
    return s;
  }
  if (name == "coincident") {
    Scene s;
    s.add_material("default", Material{});
    for (uint32_t i = 0; i < 300; ++i) {
      const float z = float(i % 3);  // three layers of 100 identical triangles
      s.positions.insert(s.positions.end(), {Vec3f(0, 0, z), Vec3f(1, 0, z), Vec3f(0, 1, z)});
      s.indices.insert(s.indices.end(), {3 * i, 3 * i + 1, 3 * i + 2});
      s.tri_material.push_back(0);
    }
    return s;
  }
  if (name == "spheres") {
    Scene s = make_torus(Vec3f(0.f), 1.f, 0.3f, 24, 12);
    for (int i = 0; i < 40; ++i) {
      s.spheres.push_back({Vec3f(float(i % 7) - 3.f, float(i / 7) - 3.f, 0.2f * float(i % 3)), 0.35f});
      s.sphere_material.push_back(0);
    }
    return s;
  }
  if (name == "far") return make_icosphere(Vec3f(148376.f, 1234.f, -223423.f), 1.f, 4);
  if (name == "slivers") {
    Scene s = make_uv_sphere(Vec3f(0.f), 1.f, 40, 80, 0.3f);
    const uint32_t base = uint32_t(s.positions.size());
    for (uint32_t i = 0; i < 64; ++i) {  // needles and points
      const float x = float(i) * 0.03f;
      s.positions.insert(s.positions.end(), {Vec3f(x, 0, 0), Vec3f(x + 1e-7f, 2.f, 0), Vec3f(x, 2.f, 1e-7f)});
      s.indices.insert(s.indices.end(), {base + 3 * i, base + 3 * i + 1, base + 3 * i + (i % 4 == 0 ? 0 : 2)});
      s.tri_material.push_back(0);
    }
    return s;
  }
  return load_scene(test::scene_path(name));
}

struct Case {
  std::string scene;
  size_t rays;
};

class WideBvh : public ::testing::TestWithParam<Case> {};

}  // namespace

/// Coherent rays in groups of eight, which the wide traversal traces as packets (as every group of
/// eight with at least four valid rays; the random rays after them as well): a camera's rows (24×16 rays toward the scene) and segments from a grid of points
/// inside the scene box to one light beyond a corner (shadow rays); every fifth group has an invalid
/// ray in lane 3 (packets of the valid rays). Multiples of eight from the start of the ray array.
std::vector<Ray> packet_rays(const Scene& s) {
  std::vector<Ray> rays;
  const Aabb b = s.bounds();
  const Vec3f c = b.center(), e = b.extent();
  const float diag = length(e);
  const Vec3f eye = c + Vec3f(0.31f, 0.27f, 1.f) * (1.5f * diag);
  for (int j = 0; j < 16; ++j)
    for (int i = 0; i < 24; ++i) {
      const Vec3f target = c + Vec3f(e.x * (float(i) / 23.f - 0.5f), e.y * (float(j) / 15.f - 0.5f), 0.f);
      rays.push_back(Ray{eye, 0.f, normalize(target - eye), INFINITY});
    }
  const Vec3f light = b.hi + e * 0.4f;
  for (int j = 0; j < 16; ++j)
    for (int i = 0; i < 24; ++i) {
      const Vec3f o = b.lo + Vec3f(e.x * (float(i) + 0.5f) / 24.f, e.y * (float(j) + 0.5f) / 16.f, e.z * 0.5f);
      const Vec3f d = light - o;
      rays.push_back(Ray{o, 0.f, normalize(d), length(d)});
    }
  for (size_t g = 0; g < rays.size() / 8; g += 5) rays[8 * g + 3].tmax = -1.f;
  return rays;
}

TEST_P(WideBvh, EveryTraversalEqualsBruteForce) {
  const Case c = GetParam();
  const Scene s = adversarial(c.scene);
  std::vector<Ray> rays = packet_rays(s);
  const std::vector<Ray> random = test::oracle_rays(s, c.rays, 0xB16B00B5);
  rays.insert(rays.end(), random.begin(), random.end());
  // rays along the axes through every vertex of a few triangles: exact edge and vertex hits
  for (uint32_t t = 0; t < std::min<uint32_t>(s.num_triangles(), 64); ++t)
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a) {
        Vec3f d;
        d[a] = (t + k) % 2 ? 1.f : -1.f;
        const Vec3f p = s.positions[s.indices[3 * t + k]];
        rays.push_back(Ray{p - d * 10.f, 0.f, d, INFINITY});
      }
  Tracer brute(s, TraceOptions{});
  std::vector<Hit> ref(rays.size());
  std::vector<uint8_t> ref_occ(rays.size());
  brute.closest_hit(rays.data(), rays.size(), ref.data());
  brute.any_hit(rays.data(), rays.size(), ref_occ.data());
  size_t hits = 0;
  for (const Hit& h : ref) hits += h.valid();
  EXPECT_GT(hits, rays.size() / 20) << "the rays must reach the geometry";
  for (CpuTraversal trav : traversals()) {
    TraceOptions opt;
    opt.accel = AccelKind::Bvh;
    opt.cpu_traversal = trav;
    Tracer tracer(s, opt);
    std::vector<Hit> got(rays.size());
    std::vector<uint8_t> occ(rays.size());
    std::vector<TraversalStats> stats(rays.size());
    tracer.closest_hit(rays.data(), rays.size(), got.data());
    tracer.any_hit(rays.data(), rays.size(), occ.data());
    size_t bad = 0, bad_occ = 0, exact = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      exact += bitwise_equal(got[i], ref[i]);
      // the wide traversals keep tie boxes (kWideCullMargin): on these rays every hit is brute force's
      const bool ok = trav == CpuTraversal::Scalar ? agrees(got[i], ref[i]) : bitwise_equal(got[i], ref[i]);
      if (!ok && bad++ < 3)
        ADD_FAILURE() << to_string(trav) << " on " << c.scene << ", ray " << i << ": prim " << got[i].prim << " t "
                      << got[i].t << " u " << got[i].u << " v " << got[i].v << " vs brute prim " << ref[i].prim << " t "
                      << ref[i].t << " u " << ref[i].u << " v " << ref[i].v;
      bad_occ += occ[i] != ref_occ[i];
    }
    EXPECT_EQ(bad, 0u) << to_string(trav) << " on " << c.scene;
    std::printf("  %-8s on %s: %zu of %zu closest hits bitwise equal to brute force's\n", to_string(trav), c.scene.c_str(),
                exact, rays.size());
    EXPECT_EQ(bad_occ, 0u) << to_string(trav) << " any-hit on " << c.scene;
    // the statistics instantiation returns the same hits, and counts work
    tracer.closest_hit(rays.data(), rays.size(), got.data(), stats.data());
    uint64_t nodes = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      ASSERT_TRUE(agrees(got[i], ref[i])) << to_string(trav) << " with statistics, ray " << i;
      nodes += stats[i].nodes;
    }
    EXPECT_GT(nodes, 0u);
  }
}

INSTANTIATE_TEST_SUITE_P(Scenes, WideBvh,
                         ::testing::Values(Case{"bunny.ply", 6000}, Case{"teapot.ply", 6000},
                                           Case{"cornell_box/CornellBox-Sphere.obj", 4000}, Case{"grid", 6000},
                                           Case{"coincident", 3000}, Case{"spheres", 6000}, Case{"far", 4000},
                                           Case{"slivers", 6000}),
                         [](const ::testing::TestParamInfo<Case>& info) {
                           std::string n = info.param.scene;
                           for (char& ch : n)
                             if (!isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return n;
                         });

TEST(WideBvhLayout, EveryPrimitiveOnceAndBoxesAsTheBinaryTree) {
  const Scene s = load_scene(test::scene_path("bunny.ply"));
  const BuiltAccel built = build_accel(AccelKind::Bvh, s.packed_primitives());
  const BvhView bin = built.view_as<BvhView>(built.blob.data());
  const WideBvhCpu w = build_wide_bvh_cpu(bin, built.prims.data());
  ASSERT_FALSE(w.nodes.empty());
  EXPECT_EQ(w.root, 0u);
  EXPECT_LE(w.depth, built.stats.depth);
  std::vector<int> seen(built.prims.size(), 0);
  size_t lanes = 0;
  for (const WideLeaf& l : w.leaves) {
    EXPECT_EQ(l.block_count, (l.prim_count + kTriBlockWidth - 1) / kTriBlockWidth);
    for (uint32_t i = 0; i < l.prim_count; ++i) {
      ++seen[l.prim_begin + i];
      const TriBlock& b = w.blocks[l.block_begin + i / kTriBlockWidth];
      const int lane = int(i % kTriBlockWidth);
      const PackedPrim& p = built.prims[l.prim_begin + i];
      EXPECT_EQ(b.id[lane], p.id);
      EXPECT_EQ(b.v[2][1][lane], p.p2.y);
      ++lanes;
    }
  }
  for (size_t i = 0; i < seen.size(); ++i) ASSERT_EQ(seen[i], 1) << "primitive position " << i;
  EXPECT_EQ(lanes, built.prims.size());
  size_t refs = 0;
  for (const WideNode& n : w.nodes)
    for (int k = 0; k < kWideWidth; ++k)
      if (n.child[k] != kWideNone) ++refs;
      else EXPECT_GT(n.lo[0][k], n.hi[0][k]) << "unused slots have the empty box";
  EXPECT_EQ(refs, w.nodes.size() - 1 + w.leaves.size());  // every node but the root, every leaf, once
  // the root's children are the binary nodes of largest area: together they cover the scene box
  Aabb cover;
  for (int k = 0; k < kWideWidth; ++k)
    if (w.nodes[0].child[k] != kWideNone)
      cover.extend(Aabb{Vec3f(w.nodes[0].lo[0][k], w.nodes[0].lo[1][k], w.nodes[0].lo[2][k]),
                        Vec3f(w.nodes[0].hi[0][k], w.nodes[0].hi[1][k], w.nodes[0].hi[2][k])});
  EXPECT_EQ(cover.lo.x, bin.nodes[0].lo.x);
  EXPECT_EQ(cover.hi.z, bin.nodes[0].hi.z);
}

TEST(WideBvhLayout, ArraysOnHugePageBoundariesAndLaneFill) {
  // wide_alloc: 2 MiB arrays and larger start on a 2 MiB boundary (a huge page), smaller ones on a line
  for (size_t bytes : {size_t(100), size_t(2) << 20, (size_t(5) << 20) + 17}) {
    void* p = wide_alloc(bytes);
    ASSERT_NE(p, nullptr);
    EXPECT_EQ(reinterpret_cast<uintptr_t>(p) % (bytes >= (size_t(2) << 20) ? size_t(2) << 20 : 64), 0u) << bytes;
    std::memset(p, 0xab, bytes);  // all of it is usable
    wide_free(p);
  }
  const Scene s = load_scene(test::scene_path("bunny.ply"));
  const BuiltAccel built = build_accel(AccelKind::Bvh, s.packed_primitives());
  const WideBvhCpu w = build_wide_bvh_cpu(built.view_as<BvhView>(built.blob.data()), built.prims.data());
  EXPECT_EQ(w.blocks.capacity(), w.blocks.size()) << "reserved exactly";
  EXPECT_EQ(w.leaves.capacity(), w.leaves.size()) << "reserved exactly";
  const int fill = w.lane_fill_percent();
  EXPECT_EQ(fill, int(100.0 * double(built.prims.size()) / double(w.blocks.size() * kTriBlockWidth) + 0.5));
  EXPECT_GT(fill, 25);
  EXPECT_LE(fill, 100);
}

TEST(HostMinMax, KeepFminfsNanRule) {
  const float nan = std::nanf("");
  for (float x : {-1.f, 0.f, 2.5f, INFINITY, -INFINITY}) {
    EXPECT_EQ(min_nan(nan, x), x);
    EXPECT_EQ(min_nan(x, nan), x);
    EXPECT_EQ(max_nan(nan, x), x);
    EXPECT_EQ(max_nan(x, nan), x);
    for (float y : {-3.f, 0.f, 7.f}) {
      EXPECT_EQ(min_nan(x, y), std::fmin(x, y));
      EXPECT_EQ(max_nan(x, y), std::fmax(x, y));
    }
  }
  EXPECT_TRUE(std::isnan(min_nan(nan, nan)));
  EXPECT_TRUE(std::isnan(max_nan(nan, nan)));
}

TEST(WideBvhLayout, SingleLeafAndEmptyScenes) {
  Scene one;
  one.add_material("default", Material{});
  one.positions = {Vec3f(0, 0, 0), Vec3f(1, 0, 0), Vec3f(0, 1, 0)};
  one.indices = {0, 1, 2};
  one.tri_material = {0};
  for (const Scene* s : {static_cast<const Scene*>(&one), static_cast<const Scene*>(nullptr)}) {
    const Scene empty;
    const Scene& scene = s ? *s : empty;
    TraceOptions opt;
    opt.accel = AccelKind::Bvh;
    Tracer tracer(scene, opt);
    const Ray r{Vec3f(0.25f, 0.25f, 1.f), 0.f, Vec3f(0.f, 0.f, -1.f), INFINITY};
    Hit h;
    uint8_t o = 7;
    tracer.closest_hit(&r, 1, &h);
    tracer.any_hit(&r, 1, &o);
    EXPECT_EQ(h.prim, s ? 0u : kInvalidId);
    EXPECT_EQ(o, s ? 1 : 0);
  }
}

TEST(WideBvhOptions, ParsingAndMisuse) {
  for (CpuTraversal t : {CpuTraversal::Auto, CpuTraversal::Scalar, CpuTraversal::Portable, CpuTraversal::Avx2})
    EXPECT_EQ(parse_cpu_traversal(to_string(t)), t);
  EXPECT_THROW(parse_cpu_traversal("sse"), Error);
  const Scene s = make_icosphere(Vec3f(0.f), 1.f, 1);
  TraceOptions opt;
  opt.accel = AccelKind::Grid;
  opt.cpu_traversal = CpuTraversal::Scalar;
  EXPECT_THROW(Tracer(s, opt), Error);  // bvh only
  opt.accel = AccelKind::Bvh;
  opt.cpu_traversal = CpuTraversal::Portable;
  opt.kernel = TraceKernel::Wavefront;
  EXPECT_THROW(Tracer(s, opt), Error);
  opt.kernel = TraceKernel::Megakernel;
  opt.cpu_traversal = CpuTraversal::Avx2;
  if (cpu_isa_supported(CpuIsa::Avx2)) EXPECT_NO_THROW(Tracer(s, opt));
  else EXPECT_THROW(Tracer(s, opt), Error);
  EXPECT_TRUE(cpu_isa_supported(CpuIsa::Portable));
  EXPECT_TRUE(cpu_isa_supported(best_cpu_isa()));
}

TEST(WideBvhRender, RendererUsesItAndMatchesBruteForcePixelForPixel) {
  const Scene s = load_scene(test::scene_path("cornell_box/CornellBox-Sphere.obj"));
  RenderOptions opt;
  opt.width = 64;
  opt.height = 48;
  opt.trace.accel = AccelKind::Brute;
  const Image ref = render(s, opt);
  for (CpuTraversal trav : traversals()) {
    if (trav == CpuTraversal::Scalar) continue;  // held to the tolerance only (above)
    opt.trace.accel = AccelKind::Bvh;
    opt.trace.cpu_traversal = trav;
    const Image img = render(s, opt);
    ASSERT_EQ(img.pixels.size(), ref.pixels.size());
    EXPECT_EQ(std::memcmp(img.pixels.data(), ref.pixels.data(), ref.pixels.size() * sizeof(Vec3f)), 0) << to_string(trav);
  }
}
