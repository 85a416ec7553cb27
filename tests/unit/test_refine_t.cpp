// Precision of t (TraceOptions::refine_t, trace/refine_t.h): in a generated 80-unit scene, rays
// starting 10⁻³ in front of a triangle must get t within a few ulps of the exact t (solved in long
// double), for every structure, the culled closest hit and the listed hits; without the refinement
// the same rays are off by far more (the coordinates' error), so the test shows the difference.
// The refinement changes t only: hit or miss, the primitive and (u, v) are the traversal's.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "cutrace/accel/structures.h"
#include "cutrace/core/rng.h"
#include "cutrace/trace/refine_t.h"
#include "cutrace/trace/tracer.h"

using namespace cutrace;

namespace {

using LD = long double;

/// 3000 triangles of 0.5–2 units scattered through [−40, 40]³.
Scene scattered_scene() {
  Scene s;
  Pcg32 rng(41);
  auto u = [&] { return rng.next_float(); };
  for (uint32_t t = 0; t < 3000; ++t) {
    const Vec3f c = Vec3f(u(), u(), u()) * 80.f - Vec3f(40.f);
    const float size = 0.5f + 1.5f * u();
    for (int k = 0; k < 3; ++k) s.positions.push_back(c + (Vec3f(u(), u(), u()) - Vec3f(0.5f)) * size);
    for (uint32_t k = 0; k < 3; ++k) s.indices.push_back(3 * t + k);
  }
  s.tri_material.assign(s.num_triangles(), 0);
  return s;
}

/// Each ray aims at a random point of a random triangle from 0.5–2·10⁻³ in front of it, away from
/// grazing angles.
std::vector<Ray> near_rays(const Scene& s, size_t n) {
  std::vector<Ray> rays;
  Pcg32 rng(77);
  auto u = [&] { return double(rng.next_float()); };
  while (rays.size() < n) {
    const uint32_t t = rng.next_u32() % s.num_triangles();
    const Vec3f a = s.positions[s.indices[3 * t]], b = s.positions[s.indices[3 * t + 1]], c = s.positions[s.indices[3 * t + 2]];
    double x = u(), y = u();
    if (x + y > 1.0) x = 1.0 - x, y = 1.0 - y;
    const Vec3f d = normalize(Vec3f(float(u() - 0.5), float(u() - 0.5), float(u() - 0.5)));
    const Vec3f nrm = normalize(cross(b - a, c - a));
    if (std::fabs(dot(nrm, d)) < 0.3f) continue;
    const double t0 = 1e-3 * (0.5 + 1.5 * u());
    Ray r;
    for (int k = 0; k < 3; ++k)
      r.org[k] = float(double(a[k]) + x * (double(b[k]) - a[k]) + y * (double(c[k]) - a[k]) - t0 * double(d[k]));
    r.dir = d;
    r.tmin = 0.f;
    r.tmax = INFINITY;
    rays.push_back(r);
  }
  return rays;
}

/// The exact t of the ray on the plane of triangle `prim`: Cramer's rule for o + t·d = v0 + u·e1 + v·e2 in long double.
LD exact_t(const Scene& s, uint32_t prim, const Ray& r) {
  LD v0[3], e1[3], e2[3], w[3], d[3];
  for (int k = 0; k < 3; ++k) {
    v0[k] = s.positions[s.indices[3 * prim]][k];
    e1[k] = LD(s.positions[s.indices[3 * prim + 1]][k]) - v0[k];
    e2[k] = LD(s.positions[s.indices[3 * prim + 2]][k]) - v0[k];
    w[k] = LD(r.org[k]) - v0[k];
    d[k] = -LD(r.dir[k]);
  }
  auto det = [](const LD* a, const LD* b, const LD* c) {  // columns a, b, c
    return a[0] * (b[1] * c[2] - b[2] * c[1]) - b[0] * (a[1] * c[2] - a[2] * c[1]) + c[0] * (a[1] * b[2] - a[2] * b[1]);
  };
  return det(w, e1, e2) / det(d, e1, e2);
}

/// Error of t in ulps of the exact t (as a float).
double ulps_off(float t, LD exact) {
  const float e = float(exact);
  const double ulp = double(std::nextafter(e, INFINITY) - e);
  return double(std::fabs(LD(t) - exact)) / ulp;
}

struct Errors {
  double worst_ulps = 0.0;
  size_t near_hits = 0;  // hits at t < 0.01
};

Errors errors_of(const Scene& s, const std::vector<Ray>& rays, const Hit* hits, const uint32_t* ray_of, size_t n) {
  Errors e;
  for (size_t k = 0; k < n; ++k) {
    if (!hits[k].valid()) continue;
    e.worst_ulps = std::max(e.worst_ulps, ulps_off(hits[k].t, exact_t(s, hits[k].prim, rays[ray_of ? ray_of[k] : k])));
    e.near_hits += hits[k].t < 0.01f;
  }
  return e;
}

std::vector<Hit> closest(Tracer& tracer, const std::vector<Ray>& rays, const HitFilter& f = {}) {
  std::vector<Hit> h(rays.size());
  tracer.closest_hit(rays.data(), rays.size(), h.data(), f);
  return h;
}

constexpr double kFewUlps = 4.0;

}  // namespace

TEST(RefineT, ClosestHitsNearTheOriginComeBackWithinAFewUlps) {
  const Scene s = scattered_scene();
  const std::vector<Ray> rays = near_rays(s, 4000);
  for (const StructureInfo& row : kStructureTable) {
    SCOPED_TRACE(row.name);
    TraceOptions opt;
    opt.accel = row.kind;
    Tracer refined(s, opt);
    opt.refine_t = false;
    Tracer raw(s, opt);
    const std::vector<Hit> a = closest(refined, rays), b = closest(raw, rays);
    const Errors ea = errors_of(s, rays, a.data(), nullptr, a.size()), eb = errors_of(s, rays, b.data(), nullptr, b.size());
    EXPECT_GT(ea.near_hits, rays.size() * 9 / 10);
    EXPECT_LE(ea.worst_ulps, kFewUlps);
    EXPECT_GT(eb.worst_ulps, 100.0) << "the traversal's own t was expected to carry the coordinates' error";
    for (size_t i = 0; i < rays.size(); ++i) {  // only t changed
      ASSERT_EQ(a[i].prim, b[i].prim) << "ray " << i;
      ASSERT_EQ(a[i].u, b[i].u) << "ray " << i;
      ASSERT_EQ(a[i].v, b[i].v) << "ray " << i;
    }
  }
}

TEST(RefineT, WalkedAndListedHitsAreRefinedToo) {
  const Scene s = scattered_scene();
  const std::vector<Ray> rays = near_rays(s, 2000);
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::KdTree}) {
    SCOPED_TRACE(to_string(kind));
    TraceOptions opt;
    opt.accel = kind;
    Tracer tracer(s, opt);
    // culled closest hits: a walk of queries on the traversal's t, refined at the end
    const std::vector<Hit> culled = closest(tracer, rays, HitFilter{true});
    const Errors ec = errors_of(s, rays, culled.data(), nullptr, culled.size());
    EXPECT_GT(ec.near_hits, rays.size() / 3);
    EXPECT_LE(ec.worst_ulps, kFewUlps);
    std::vector<uint32_t> splits(rays.size() + 1);
    std::vector<ListedHit> listed;
    tracer.list_hits(rays.data(), rays.size(), splits.data(), [&](size_t m) {
      listed.resize(m);
      return listed.data();
    });
    std::vector<Hit> hits;
    std::vector<uint32_t> ray_of;
    for (const ListedHit& l : listed) {
      hits.push_back(l.hit);
      ray_of.push_back(l.ray);
    }
    const Errors el = errors_of(s, rays, hits.data(), ray_of.data(), hits.size());
    EXPECT_GT(el.near_hits, rays.size() * 9 / 10);
    EXPECT_LE(el.worst_ulps, kFewUlps);
    for (size_t i = 0; i < rays.size(); ++i)  // still in t order
      for (uint32_t k = splits[i] + 1; k < splits[i + 1]; ++k) EXPECT_LE(listed[k - 1].hit.t, listed[k].hit.t) << "ray " << i;
    // the first listed hit of a ray is its closest hit, same t
    const std::vector<Hit> first = closest(tracer, rays);
    for (size_t i = 0; i < rays.size(); ++i)
      if (splits[i + 1] > splits[i]) {
        EXPECT_EQ(listed[splits[i]].hit.prim, first[i].prim) << "ray " << i;
        EXPECT_EQ(listed[splits[i]].hit.t, first[i].t) << "ray " << i;
      }
  }
}

TEST(RefineT, NeighboursSharingAnEdgeAgreeOnIt) {
  // two triangles folded along the edge x = 0, rays through the shared edge nearly along the second
  // one's plane: each triangle's exact t is the edge crossing, whichever the traversal reports
  const PackedPrim a = pack_triangle(Vec3f(0.f, -1.f, 0.f), Vec3f(0.f, 1.f, 0.f), Vec3f(-1.f, 0.f, 0.f), 0);
  const PackedPrim b = pack_triangle(Vec3f(0.f, -1.f, 0.f), Vec3f(1.f, 0.f, 0.02f), Vec3f(0.f, 1.f, 0.f), 1);
  Pcg32 rng(3);
  for (int k = 0; k < 1000; ++k) {
    const Vec3f on_edge(0.f, rng.next_float() - 0.5f, 0.f);
    const Vec3f d = normalize(Vec3f(0.9f + 0.1f * rng.next_float(), rng.next_float() - 0.5f, -0.05f - 0.1f * rng.next_float()));
    const Ray r{on_edge - d * 3.f, 0.f, d, INFINITY};
    const double ta = exact_hit_t(a, r), tb = exact_hit_t(b, r);
    EXPECT_NEAR(ta, tb, 1e-6 * ta) << "ray " << k;
    EXPECT_NEAR(ta, 3.0, 1e-5) << "ray " << k;
  }
}

TEST(RefineT, StaysInsideTheRayInterval) {
  // a ray whose tmin sits at the hit: the refined t never leaves [tmin, tmax]
  const PackedPrim p = pack_triangle(Vec3f(39.f, -1.f, -1.f), Vec3f(39.f, 1.f, -1.f), Vec3f(39.f, 0.f, 1.f), 0);
  Ray r{Vec3f(38.999f, 0.f, 0.f), 0.f, Vec3f(1.f, 0.f, 0.f), 0.f};
  const double exact = exact_hit_t(p, r);
  r.tmin = r.tmax = float(exact) * 1.001f;  // an interval just past the plane
  const RefineView v{&p, nullptr, 1};
  Hit h{r.tmin, 0, 0.f, 0.f};
  refine_hit_t(v, r, h);
  EXPECT_EQ(h.t, r.tmin);
  Hit miss = miss_hit();
  refine_hit_t(v, r, miss);
  EXPECT_FALSE(miss.valid());
  EXPECT_TRUE(std::isinf(miss.t));
  // a degenerate triangle leaves t alone
  const PackedPrim flat = pack_triangle(Vec3f(1.f), Vec3f(1.f), Vec3f(1.f), 0);
  const RefineView fv{&flat, nullptr, 1};
  Hit g{0.5f, 0, 0.f, 0.f};
  r.tmin = 0.f;
  r.tmax = 1.f;
  refine_hit_t(fv, r, g);
  EXPECT_EQ(g.t, 0.5f);
}
