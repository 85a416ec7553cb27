// Re-basing of far ray origins (accel/rebase.h): which rays move, where to, and that it makes a
// tiny triangle seen from afar hit exactly where the given ray's exact line crosses it, alike for
// every structure.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "cutrace/accel/brute_force.h"
#include "cutrace/builders/builder.h"
#include "cutrace/core/rng.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/scene/scene.h"
#include "cutrace/trace/tracer.h"

namespace cutrace {
namespace {

RebaseFrame unit_frame() { return RebaseFrame::around(Aabb{Vec3f(-1.f), Vec3f(1.f)}); }  // the box [-1, 1]^3

bool same_ray(const Ray& a, const Ray& b) {
  return a.org.x == b.org.x && a.org.y == b.org.y && a.org.z == b.org.z && a.dir.x == b.dir.x && a.dir.y == b.dir.y &&
         a.dir.z == b.dir.z && a.tmin == b.tmin && a.tmax == b.tmax;
}

TEST(Rebase, NearMissingAndUnframedRaysAreLeftAsGiven) {
  const RebaseFrame f = unit_frame();
  const Ray near{Vec3f(0.2f, 0.1f, -4.f), 0.f, Vec3f(0.f, 0.f, 1.f), INFINITY};  // entry 3 away, diagonal 3.46
  const Ray miss{Vec3f(5.f, 0.f, -1e6f), 0.f, Vec3f(0.f, 0.f, 1.f), INFINITY};
  const Ray behind{Vec3f(0.f, 0.f, 1e6f), 0.f, Vec3f(0.f, 0.f, 1.f), INFINITY};
  const Ray inside{Vec3f(0.5f, 0.f, 0.f), 0.f, Vec3f(1.f, 0.f, 0.f), INFINITY};
  for (const Ray& given : {near, miss, behind, inside}) {
    Ray r = given;
    EXPECT_EQ(rebase_ray(f, r), 0.f);
    EXPECT_TRUE(same_ray(r, given));
  }
  // the shift depends on the line only: a ray that ends long before the box moves too, and its
  // interval becomes empty
  Ray cut{Vec3f(0.f, 0.f, -1e6f), 0.f, Vec3f(0.f, 0.f, 1.f), 10.f};
  EXPECT_GT(rebase_ray(f, cut), 0.f);
  EXPECT_FALSE(cut.tmin <= cut.tmax);
  Ray r{Vec3f(0.f, 0.f, -1e6f), 0.f, Vec3f(0.f, 0.f, 1.f), INFINITY};
  const Ray given = r;
  EXPECT_EQ(rebase_ray(RebaseFrame{}, r), 0.f);  // empty box: nothing is re-based
  EXPECT_TRUE(same_ray(r, given));
}

TEST(Rebase, FarRaysStartHalfADiagonalBeforeTheBoxOnTheSameLine) {
  const RebaseFrame f = unit_frame();
  Pcg32 rng(5);
  int crossing = 0;
  for (int k = 0; k < 1000; ++k) {
    const Vec3f target(rng.next_float() - 0.5f, rng.next_float() - 0.5f, rng.next_float() - 0.5f);
    const Vec3f away = normalize(Vec3f(rng.next_float() - 0.5f, rng.next_float() - 0.5f, rng.next_float() - 0.5f));
    const float dist = std::pow(10.f, 1.f + 8.f * rng.next_float());  // 10 … 10^9 from the box
    const float scale = std::pow(2.f, float(int(rng.next_u32() % 21) - 10));  // direction length 2^-10 … 2^10
    const Ray given{target + away * dist, 0.f, (target - (target + away * dist)) * (scale / dist), 1e30f};
    // far away the rounded origin and direction may pass beside the box: keep the rays whose
    // exact line crosses it with a chord of at least 1 % of its size
    double lo = 0.0, hi = 1e300;
    for (int a = 0; a < 3; ++a) {
      const double t_lo = (double(f.box.lo[a]) - double(given.org[a])) / double(given.dir[a]);
      const double t_hi = (double(f.box.hi[a]) - double(given.org[a])) / double(given.dir[a]);
      lo = std::max(lo, std::min(t_lo, t_hi));
      hi = std::min(hi, std::max(t_lo, t_hi));
    }
    if (!((hi - lo) * double(length(given.dir)) > 0.02)) continue;
    ++crossing;
    Ray r = given;
    const float s = rebase_ray(f, r);
    ASSERT_GT(s, 0.f);
    // the new origin: on the given line (to the rounding of its own coordinates), half a diagonal
    // before the box, and the interval shifted with it
    double off[3], along = 0.0, d2 = 0.0;
    for (int a = 0; a < 3; ++a) off[a] = double(r.org[a]) - double(given.org[a]);
    for (int a = 0; a < 3; ++a) d2 += double(given.dir[a]) * double(given.dir[a]);
    for (int a = 0; a < 3; ++a) along += off[a] * double(given.dir[a]);
    along /= d2;
    double across2 = 0.0;
    for (int a = 0; a < 3; ++a) {
      const double e = off[a] - along * double(given.dir[a]);
      across2 += e * e;
    }
    EXPECT_LE(std::sqrt(across2), 4e-7 * double(length(r.org)) + 1e-30) << k;
    EXPECT_NEAR(along, double(s), 1e-6 * double(s)) << k;
    float t0, t1;
    ASSERT_TRUE(intersect_box(f.box, BoxRay(r), r.tmin, r.tmax, &t0, &t1)) << k;
    // half a diagonal before the box, or up to a float step of the shift more (rounded down)
    EXPECT_GE(t0 * length(r.dir), 0.5f * f.reach - 1e-3f) << k;
    EXPECT_LE(t0 * length(r.dir), 0.5f * f.reach + 1e-3f + 1.2e-7f * s * length(r.dir)) << k;
    EXPECT_EQ(r.tmin, 0.f);
    EXPECT_FLOAT_EQ(r.tmax, 1e30f - s);
  }
  EXPECT_GT(crossing, 800);
}

/// A triangle 1e-8 across at the origin in the plane z = 0, seen from 1e-3 away: 10^5 of its own
/// sizes, where float rounding of the given ray's origin-relative coordinates is ~6e-11, 0.6 % of
/// the triangle. Rays cross the plane near its hypotenuse; the exact crossing of each given ray
/// (double) decides whether it should hit.
TEST(Rebase, TinyTriangleSeenFromAfarIsHitWhereTheExactLineCrossesIt) {
  Scene s;
  s.add_material("default", Material{});
  const float size = 1e-8f;
  s.positions = {Vec3f(0.f, 0.f, 0.f), Vec3f(size, 0.f, 0.f), Vec3f(0.f, size, 0.f)};
  s.indices = {0, 1, 2};
  s.tri_material = {0};
  Pcg32 rng(9);
  std::vector<Ray> rays;
  std::vector<uint8_t> expect;
  while (rays.size() < 4000) {
    const Vec3f org(1e-3f * (0.5f + rng.next_float()), -1e-3f * (0.5f + rng.next_float()), -1e-3f * (0.5f + rng.next_float()));
    const float w = rng.next_float();
    const float off = size * 0.02f * (rng.next_float() - 0.5f);  // ±1 % of the triangle across the edge
    const Vec3f target(size * w + off * 0.7f, size * (1.f - w) + off * 0.7f, 0.f);
    Ray ray{org, 0.f, target - org, INFINITY};
    // the given ray's exact crossing of z = 0
    const double t = -double(ray.org.z) / double(ray.dir.z);
    const double x = double(ray.org.x) + double(ray.dir.x) * t, y = double(ray.org.y) + double(ray.dir.y) * t;
    const double margin = std::min({x, y, double(size) - x - y});  // > 0 inside
    if (std::fabs(margin) < 1e-3 * size) continue;  // too near an edge to call
    rays.push_back(ray);
    expect.push_back(margin > 0.0);
  }
  // without re-basing the float test misjudges some of them (what this test guards against)
  {
    const BuiltAccel built = build_accel(AccelKind::Brute, s.packed_primitives());
    size_t wrong = 0;
    for (size_t i = 0; i < rays.size(); ++i)
      wrong += brute_force_trace<TriangleAlgo::Watertight, false>(PrimitiveView{built.prims.data(), 1, RebaseFrame{}}, rays[i])
                   .valid() != bool(expect[i]);
    EXPECT_GT(wrong, 0u) << "the setting no longer needs re-basing";
  }
  for (AccelKind kind : {AccelKind::Brute, AccelKind::Grid, AccelKind::HGrid, AccelKind::Bvh, AccelKind::BvhStackless,
                         AccelKind::KdTree, AccelKind::Cwbvh}) {
    TraceOptions opt;
    opt.accel = kind;
    Tracer tracer(s, opt);
    std::vector<Hit> hits(rays.size());
    tracer.closest_hit(rays.data(), rays.size(), hits.data());
    size_t wrong = 0, far_t = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      wrong += hits[i].valid() != bool(expect[i]);
      if (hits[i].valid()) {
        const double t = -double(rays[i].org.z) / double(rays[i].dir.z);
        far_t += std::fabs(double(hits[i].t) - t) > 1e-6 * t;
      }
    }
    EXPECT_EQ(wrong, 0u) << to_string(kind);
    EXPECT_EQ(far_t, 0u) << to_string(kind);
  }
}

/// Walking along a re-based ray by raising tmin to the next float after each hit (how counting and
/// all-hits queries work) meets each surface once: a closed icosphere seen from 2 to 10^5 radii
/// away, lines through its inside, exactly two hits for every structure. Such a walk steps along the
/// traversal's t, so refinement is off (a refined t can lie below it: docs/queries.md, "Precision of
/// t"); the Tracer's own walks (count_hits, list_hits) do the same internally.
TEST(Rebase, WalkingAlongAFarRayMeetsEachSurfaceOnce) {
  const Scene s = make_icosphere(Vec3f(0.f), 1.f, 3);
  Pcg32 rng(17);
  std::vector<Ray> rays;
  for (int k = 0; k < 2000; ++k) {
    const Vec3f target = Vec3f(rng.next_float() - 0.5f, rng.next_float() - 0.5f, rng.next_float() - 0.5f);
    const Vec3f away = normalize(Vec3f(rng.next_float() - 0.5f, rng.next_float() - 0.5f, rng.next_float() - 0.5f));
    const Vec3f org = target + away * std::pow(10.f, 0.3f + 4.7f * rng.next_float());
    rays.push_back(Ray{org, 0.f, normalize(target - org), INFINITY});
  }
  for (AccelKind kind : {AccelKind::Brute, AccelKind::Grid, AccelKind::HGrid, AccelKind::Bvh, AccelKind::KdTree,
                         AccelKind::Cwbvh}) {
    TraceOptions opt;
    opt.accel = kind;
    opt.refine_t = false;
    Tracer tracer(s, opt);
    std::vector<Ray> walk = rays;
    std::vector<int> count(rays.size(), 0);
    std::vector<Hit> hits(rays.size());
    for (int step = 0; step < 4; ++step) {
      tracer.closest_hit(walk.data(), walk.size(), hits.data());
      for (size_t i = 0; i < walk.size(); ++i)
        if (hits[i].valid()) {
          ++count[i];
          walk[i].tmin = std::nextafter(hits[i].t, INFINITY);
        } else {
          walk[i].tmin = INFINITY;  // done: an empty interval from now on
        }
    }
    size_t wrong = 0;
    for (int c : count) wrong += c != 2;
    EXPECT_EQ(wrong, 0u) << to_string(kind);
  }
}

}  // namespace
}  // namespace cutrace
