// The FMA form of the slab test (geometry/box.h: FmaBoxRay, intersect_box_fma) accepts every box
// the exact slab test (in double, on the same float ray) accepts, from origins inside the scene to
// far outside it, for scenes at and far from the coordinate origin — and rejects the boxes clearly
// missed (so the test fails if the pad grows loose or the form wrong).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "cutrace/core/rng.h"
#include "cutrace/geometry/box.h"

using namespace cutrace;

namespace {

// Whether the exact slab test (in double) misses `box` even grown by 32u·(M + |o|) per axis in
// world units (M bounding |coordinates|, u = 2^-24): twice the pad of the FMA form, so such a box
// is clearly missed and the FMA form must reject it too.
bool missed_by_margin(const Aabb& box, const Ray& ray, const Aabb& bounds) {
  double t0 = ray.tmin, t1 = ray.tmax;
  for (int ax = 0; ax < 3; ++ax) {
    const double m = std::max(std::fabs(double(bounds.lo[ax])), std::fabs(double(bounds.hi[ax])));
    const double grow = 32.0 * std::ldexp(1.0, -24) * (m + std::fabs(double(ray.org[ax])));
    const double ta = (double(box.lo[ax]) - grow - ray.org[ax]) / double(ray.dir[ax]);
    const double tb = (double(box.hi[ax]) + grow - ray.org[ax]) / double(ray.dir[ax]);
    t0 = std::max(t0, std::min(ta, tb));
    t1 = std::min(t1, std::max(ta, tb));
  }
  return t0 > t1 * (1.0 + 1e-6) + 1e-30;
}

}  // namespace

TEST(BoxFma, AcceptsEveryBoxTheExactTestAcceptsAndRejectsClearMisses) {
  Pcg32 rng(77);
  auto uni = [&](float a, float b) { return a + (b - a) * rng.next_float(); };
  size_t accepted = 0, missed = 0, far_total = 0, far_accepted = 0, declined = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const float size = std::exp2(uni(-10.f, 10.f));
    const Vec3f offset = trial % 2 ? Vec3f(uni(-1, 1), uni(-1, 1), uni(-1, 1)) * size * std::exp2(uni(0.f, 12.f)) : Vec3f();
    const Aabb bounds{offset - Vec3f(size, size, size), offset + Vec3f(size, size, size)};
    const Vec3f org = offset + Vec3f(uni(-1, 1), uni(-1, 1), uni(-1, 1)) * size * std::exp2(uni(-2.f, 3.f));
    for (int k = 0; k < 64; ++k) {
      Vec3f a(uni(-1, 1), uni(-1, 1), uni(-1, 1)), b(uni(-1, 1), uni(-1, 1), uni(-1, 1));
      const float shrink = std::exp2(uni(-12.f, 0.f));
      a = offset + a * size;
      b = a + (b - Vec3f(-1, -1, -1)) * size * shrink * 0.5f;
      const Aabb box{vmin(a, b), vmin(vmax(a, b), bounds.hi)};
      // rays aimed at the box, some just past its edges
      Ray ray;
      ray.org = org;
      ray.dir = normalize((box.lo + box.hi) * 0.5f + box.extent() * Vec3f(uni(-1, 1), uni(-1, 1), uni(-1, 1)) * 0.75f - org);
      if (k % 9 == 0) ray.dir.y *= 1e-7f;
      ray.tmin = k % 4 == 0 ? uni(0.f, size) : 0.f;
      ray.tmax = k % 3 == 0 ? uni(0.f, 4.f * size) : INFINITY;
      const BoxRay br(ray);
      const FmaBoxRay fr(br, bounds);
      if (!fr.ok) {
        ++declined;
        continue;
      }
      double t0 = ray.tmin, t1 = ray.tmax;
      for (int ax = 0; ax < 3; ++ax) {
        const double ta = (double(box.lo[ax]) - ray.org[ax]) / double(ray.dir[ax]);
        const double tb = (double(box.hi[ax]) - ray.org[ax]) / double(ray.dir[ax]);
        t0 = std::max(t0, std::min(ta, tb));
        t1 = std::min(t1, std::max(ta, tb));
      }
      float f0, f1;
      const bool fast = intersect_box_fma(box, fr, ray.tmin, ray.tmax, &f0, &f1);
      if (t0 <= t1) {
        ++accepted;
        missed += !fast;
        if (fast) EXPECT_LE(f0, t0) << "near distance not lowered: tmin " << ray.tmin << " dir " << ray.dir.x << "," << ray.dir.y << "," << ray.dir.z << " org " << ray.org.x << "," << ray.org.y << "," << ray.org.z << " box " << box.lo.x << "," << box.lo.y << "," << box.lo.z << " " << box.hi.x << "," << box.hi.y << "," << box.hi.z;
      } else if (missed_by_margin(box, ray, bounds)) {
        ++far_total;
        far_accepted += fast;
      }
    }
  }
  EXPECT_GT(accepted, 20000u);
  EXPECT_EQ(missed, 0u);
  EXPECT_GT(far_total, 20000u);
  EXPECT_EQ(far_accepted, 0u);
  EXPECT_LT(declined, 1000u);
}

TEST(BoxFma, DeclinesZeroDirectionComponents) {
  Ray ray;
  ray.org = Vec3f(0.f, 0.f, -5.f);
  ray.dir = Vec3f(0.f, 0.f, 1.f);
  const FmaBoxRay fr(BoxRay(ray), Aabb{Vec3f(-1, -1, -1), Vec3f(1, 1, 1)});
  EXPECT_FALSE(fr.ok);
}
