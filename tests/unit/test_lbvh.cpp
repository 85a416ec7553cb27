// The linear BVH builders (lbvh.h, ploc.h, lbvh_builder.cpp) on the host: the output is the
// binary BVH of bvh.h, well formed (every primitive once, boxes enclose their children, escape
// and right-child indices, depth ≤ 64), the same with any thread count, robust to degenerate
// input, and PLOC's SAH cost is below LBVH's. Traversal results are in the accel oracle
// (test_accel_oracle.cpp: bvh/lbvh, bvh/ploc, bvh-stackless/ploc, cwbvh/ploc = brute force).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "builders/bvh_builder.h"
#include "builders/lbvh_builder.h"
#include "cutrace/builders/ploc.h"
#include "cutrace/core/error.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/trace/tracer.h"
#include "test_util.h"

using namespace cutrace;

namespace {

bool same(Vec3f a, Vec3f b) { return a.x == b.x && a.y == b.y && a.z == b.z; }

bool contains(const Aabb& outer, const Aabb& inner) {
  if (inner.empty()) return true;
  for (int a = 0; a < 3; ++a)
    if (!(outer.lo[a] <= inner.lo[a] && inner.hi[a] <= outer.hi[a])) return false;
  return true;
}

/// Walks the depth-first array and checks every invariant of bvh.h against the input boxes.
struct BvhChecker {
  const BvhBuildResult& r;
  const std::vector<Aabb>& boxes;
  std::vector<int> prim_seen;
  uint32_t next_prim = 0, max_depth = 0;

  BvhChecker(const BvhBuildResult& res, const std::vector<Aabb>& b) : r(res), boxes(b), prim_seen(b.size()) {}

  /// Checks the subtree at k; returns the index after it.
  uint32_t check(uint32_t k, uint32_t depth) {
    EXPECT_LT(k, r.nodes.size());
    if (k >= r.nodes.size()) return k + 1;
    max_depth = std::max(max_depth, depth);
    const BvhNode& n = r.nodes[k];
    if (n.is_leaf()) {
      EXPECT_LE(n.count(), kBvhMaxLeafSize);
      EXPECT_EQ(n.a, next_prim) << "leaves hold consecutive ranges in depth-first order";
      EXPECT_EQ(n.escape(), k + 1);
      Aabb exact;
      for (uint32_t p = n.a; p < n.a + n.count() && p < r.order.size(); ++p) {
        const uint32_t in = r.order[p];
        EXPECT_LT(in, boxes.size());
        if (in >= boxes.size()) continue;
        ++prim_seen[in];
        const Aabb b = std::isfinite(boxes[in].lo.x) && std::isfinite(boxes[in].hi.x) ? boxes[in] : Aabb{};
        EXPECT_TRUE(contains(n.box(), b)) << "leaf " << k;
        exact.extend(b);
      }
      EXPECT_TRUE(exact.empty() || (same(exact.lo, n.lo) && same(exact.hi, n.hi))) << "leaf box is tight, leaf " << k;
      next_prim = n.a + n.count();
      return k + 1;
    }
    const uint32_t left = k + 1;
    const uint32_t after_left = check(left, depth + 1);
    EXPECT_EQ(n.a, after_left) << "right child follows the left subtree, node " << k;
    EXPECT_TRUE(contains(n.box(), r.nodes[std::min<size_t>(left, r.nodes.size() - 1)].box()));
    EXPECT_TRUE(contains(n.box(), r.nodes[std::min<size_t>(n.a, r.nodes.size() - 1)].box()));
    const uint32_t after = check(n.a, depth + 1);
    EXPECT_EQ(n.escape(), after) << "escape index of node " << k;
    return after;
  }

  void run() {
    if (boxes.empty()) {
      EXPECT_TRUE(r.nodes.empty());
      return;
    }
    EXPECT_EQ(check(0, 1), r.nodes.size()) << "every node reached";
    EXPECT_EQ(next_prim, boxes.size());
    for (size_t i = 0; i < boxes.size(); ++i) ASSERT_EQ(prim_seen[i], 1) << "primitive " << i << " exactly once";
    EXPECT_EQ(max_depth, r.depth);
    EXPECT_LE(r.depth, kBvhMaxDepth);
    EXPECT_EQ(r.nodes.size(), 2 * r.leaves - 1);
    EXPECT_DOUBLE_EQ(r.sah_cost, bvh_sah_cost(r.nodes));
  }
};

void check_bvh(const BvhBuildResult& r, const std::vector<Aabb>& boxes) { BvhChecker(r, boxes).run(); }

bool same_nodes(const BvhBuildResult& a, const BvhBuildResult& b) {
  if (a.nodes.size() != b.nodes.size() || a.order != b.order) return false;
  for (size_t k = 0; k < a.nodes.size(); ++k) {
    const BvhNode &x = a.nodes[k], &y = b.nodes[k];
    if (!(same(x.lo, y.lo) && same(x.hi, y.hi) && x.a == y.a && x.b == y.b)) return false;
  }
  return true;
}

BuildOptions with_builder(BvhBuilder b, uint32_t leaf_size = 4) {
  BuildOptions o;
  o.bvh_builder = b;
  o.bvh_leaf_size = leaf_size;
  return o;
}

std::vector<Aabb> scene_boxes(const std::string& name) { return prim_boxes(load_scene(test::scene_path(name)).packed_primitives()); }

Aabb box_at(float x, float y, float z, float size) { return Aabb{Vec3f(x, y, z), Vec3f(x + size, y + size, z + size)}; }

const BvhBuilder kLinear[] = {BvhBuilder::Lbvh, BvhBuilder::Ploc};

}  // namespace

TEST(MortonCode, BitsInterleaveAndDepthBudget) {
  EXPECT_EQ(spread_bits3(0b111u), 0b1001001ull);
  EXPECT_EQ(spread_bits3(0xFFFFu), 0x0000249249249249ull);
  MortonFrame f = morton_frame(Aabb{Vec3f(0.f), Vec3f(1.f)}, 2);
  EXPECT_EQ(morton_code(f, box_at(0.f, 0.f, 0.f, 0.f)), 0u);
  EXPECT_EQ(morton_code(f, box_at(1.f, 0.f, 0.f, 0.f)), spread_bits3(3));       // x top cell
  EXPECT_EQ(morton_code(f, box_at(0.f, 1.f, 0.f, 0.f)), spread_bits3(3) << 1);  // y
  EXPECT_EQ(morton_code(f, Aabb{}), 0u);                                       // empty box
  // 1 + 3·bits + index bits ≤ depth limit
  EXPECT_EQ(morton_bits_per_axis(871414, 64), 14u);  // 20 index bits
  EXPECT_EQ(morton_bits_per_axis((1u << 27) - 1, 64), 12u);
  EXPECT_EQ(morton_bits_per_axis(2, 64), 16u);
  EXPECT_EQ(morton_bits_per_axis((1u << 27) - 1, 34), 2u);
}

TEST(LinearBvh, WellFormedOnSharedScenes) {
  for (const char* name : {"teapot.ply", "bunny.ply", "conference.ply", "cornell_box/CornellBox-Sphere.obj"}) {
    CUTRACE_REQUIRE_SCENE_IF_SHARED(name);
    const auto boxes = scene_boxes(name);
    for (BvhBuilder b : kLinear)
      for (uint32_t leaf : {1u, 4u, 15u}) {
        SCOPED_TRACE(std::string(name) + " " + to_string(b) + " leaf " + std::to_string(leaf));
        const BvhBuildResult r = build_binary_bvh(boxes, with_builder(b, leaf));
        check_bvh(r, boxes);
        if (leaf == 15) {
          EXPECT_LT(r.nodes.size(), boxes.size());  // multi-primitive leaves
        }
      }
  }
}

TEST(LinearBvh, SameTreeWithAnyThreadCount) {
  CUTRACE_REQUIRE_SCENE("bunny.ply");
  const auto boxes = scene_boxes("bunny.ply");
  for (BvhBuilder b : kLinear) {
    BuildOptions one = with_builder(b), all = with_builder(b);
    one.threads = 1;
    all.threads = 7;
    EXPECT_TRUE(same_nodes(build_binary_bvh(boxes, one), build_binary_bvh(boxes, all))) << to_string(b);
  }
}

// PLOC improves on the radix tree: lower SAH cost on every real scene (the quality step's point).
TEST(LinearBvh, PlocCostsLessThanLbvh) {
  for (const char* name : {"conference.ply", "dragon.ply", "sponza.ply", "bunny.ply"}) {
    CUTRACE_REQUIRE_SCENE_IF_SHARED(name);
    const auto boxes = scene_boxes(name);
    const BvhBuildResult sah = build_binary_bvh(boxes, with_builder(BvhBuilder::Sah));
    const BvhBuildResult lbvh = build_binary_bvh(boxes, with_builder(BvhBuilder::Lbvh));
    const BvhBuildResult ploc = build_binary_bvh(boxes, with_builder(BvhBuilder::Ploc));
    std::printf("[ sah      ] %-16s %8zu prims: SAH cost sah %.2f lbvh %.2f ploc %.2f (%u iterations), depth %u/%u/%u\n", name,
                boxes.size(), sah.sah_cost, lbvh.sah_cost, ploc.sah_cost, ploc.iterations, sah.depth, lbvh.depth, ploc.depth);
    EXPECT_LT(ploc.sah_cost, lbvh.sah_cost) << name;
    EXPECT_LT(ploc.sah_cost, 1.5 * sah.sah_cost) << name;  // near the top-down SAH build
    EXPECT_FALSE(ploc.depth_fallback) << name;
  }
}

TEST(LinearBvh, DegenerateInput) {
  for (BvhBuilder b : kLinear) {
    SCOPED_TRACE(to_string(b));
    const BuildOptions opt = with_builder(b);
    check_bvh(build_binary_bvh({}, opt), {});
    const std::vector<Aabb> one = {box_at(1.f, 2.f, 3.f, 1.f)};
    const BvhBuildResult r1 = build_binary_bvh(one, opt);
    check_bvh(r1, one);
    EXPECT_EQ(r1.nodes.size(), 1u);
    const std::vector<Aabb> two = {box_at(0.f, 0.f, 0.f, 1.f), box_at(5.f, 0.f, 0.f, 1.f)};
    check_bvh(build_binary_bvh(two, with_builder(b, 1)), two);
    // NaN and infinite boxes become empty: kept in the order, enclosed by nothing
    std::vector<Aabb> nan = {box_at(0.f, 0.f, 0.f, 1.f), box_at(NAN, 0.f, 0.f, 1.f), box_at(2.f, 0.f, 0.f, 1.f),
                             Aabb{Vec3f(-INFINITY), Vec3f(INFINITY)}, box_at(4.f, 4.f, 4.f, 1.f)};
    for (int i = 0; i < 40; ++i) nan.push_back(box_at(float(i), 1.f, 0.f, 0.5f));
    const BvhBuildResult rn = build_binary_bvh(nan, with_builder(b, 1));
    check_bvh(rn, nan);
    EXPECT_TRUE(same(rn.nodes[0].lo, Vec3f(0.f, 0.f, 0.f)));
    EXPECT_TRUE(same(rn.nodes[0].hi, Vec3f(39.5f, 5.f, 5.f)));
    const std::vector<Aabb> all_nan(5, box_at(NAN, NAN, NAN, 1.f));
    const BvhBuildResult ra = build_binary_bvh(all_nan, with_builder(b, 1));
    check_bvh(ra, all_nan);
    EXPECT_TRUE(ra.nodes[0].box().empty());
  }
}

// 100k coincident boxes: every Morton code and every merge distance ties; the index tie-break
// (LBVH) and the pair hash (PLOC) keep the tree balanced.
TEST(LinearBvh, CoincidentPrimitivesGiveABalancedTree) {
  const std::vector<Aabb> same(100000, box_at(1.f, 1.f, 1.f, 0.5f));
  for (BvhBuilder b : kLinear) {
    const BvhBuildResult r = build_binary_bvh(same, with_builder(b));
    check_bvh(r, same);
    EXPECT_LE(r.depth, 40u) << to_string(b);
    EXPECT_FALSE(r.depth_fallback);
  }
}

// Adversarial chains. A long thin line of 100k equal boxes stays shallow. Boxes doubling in size
// along a line make PLOC merge one cluster at a time (a caterpillar 120 deep): the build keeps the
// LBVH tree over the same codes instead, whose depth the Morton bits bound.
TEST(LinearBvh, DepthStaysWithinTheLimitOnChains) {
  std::vector<Aabb> line;
  for (int i = 0; i < 100000; ++i) line.push_back(Aabb{Vec3f(float(i), 0.f, 0.f), Vec3f(float(i) + 1.f, 1e-3f, 1e-3f)});
  std::vector<Aabb> doubling;
  for (int k = -60; k < 60; ++k) {
    const float lo = std::ldexp(1.f, k), hi = std::ldexp(1.f, k + 1);
    doubling.push_back(Aabb{Vec3f(lo, 0.f, 0.f), Vec3f(hi, hi, hi)});
  }
  for (BvhBuilder b : kLinear) {
    SCOPED_TRACE(to_string(b));
    const BvhBuildResult r = build_binary_bvh(line, with_builder(b, 1));
    check_bvh(r, line);
    EXPECT_LE(r.depth, 40u);
    for (uint32_t limit : {64u, 34u}) {
      BuildOptions opt = with_builder(b, 1);
      opt.max_depth = limit;
      const BvhBuildResult d = build_binary_bvh(doubling, opt);
      check_bvh(d, doubling);
      EXPECT_LE(d.depth, limit);
      EXPECT_EQ(d.depth_fallback, b == BvhBuilder::Ploc);
    }
  }
}

TEST(LinearBvh, RejectsBadOptions) {
  const std::vector<Aabb> boxes = {box_at(0.f, 0.f, 0.f, 1.f)};
  for (BvhBuilder b : kLinear) {
    BuildOptions o = with_builder(b, 16);
    EXPECT_THROW(build_binary_bvh(boxes, o), Error);
    o = with_builder(b);
    o.max_depth = 65;
    EXPECT_THROW(build_binary_bvh(boxes, o), Error);
  }
}

TEST(LinearBvh, TracerStatisticsNameTheBuilder) {
  CUTRACE_REQUIRE_SCENE("teapot.ply");
  const Scene s = load_scene(test::scene_path("teapot.ply"));
  for (BvhBuilder b : kLinear) {
    TraceOptions opt;
    opt.accel = AccelKind::Bvh;
    opt.build.bvh_builder = b;
    Tracer t(s, opt);
    EXPECT_NE(t.build_stats().details.find(b == BvhBuilder::Lbvh ? "LBVH" : "PLOC"), std::string::npos);
    EXPECT_GT(t.build_stats().sah_cost, 1.0);
    EXPECT_EQ(t.build_stats().prim_refs, s.num_primitives());
    opt.accel = AccelKind::Cwbvh;
    Tracer w(s, opt);
    EXPECT_NE(w.build_stats().details.find(to_string(b)), std::string::npos);
  }
}
