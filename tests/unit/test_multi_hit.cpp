// The Tracer's multi-hit queries on the CPU (closest and any hit with back-face culling, count,
// list): every structure against a brute-force reference that intersects each primitive alone.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "cutrace/accel/faces.h"
#include "cutrace/core/error.h"
#include "cutrace/core/rng.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/refine_t.h"
#include "cutrace/trace/tracer.h"

using namespace cutrace;

namespace {

constexpr AccelKind kKinds[] = {AccelKind::Brute, AccelKind::Grid,   AccelKind::HGrid, AccelKind::Bvh,
                                AccelKind::BvhStackless, AccelKind::KdTree, AccelKind::Cwbvh};

/// Two icospheres (one inside the other) and a few loose triangles and spheres: rays cross several
/// closed surfaces, from outside and inside.
Scene nested_scene() {
  Scene s = make_icosphere(Vec3f(0.f), 2.f, 2);
  const Scene inner = make_icosphere(Vec3f(0.3f, 0.f, 0.f), 0.8f, 1);
  const uint32_t base = uint32_t(s.positions.size());
  s.positions.insert(s.positions.end(), inner.positions.begin(), inner.positions.end());
  for (uint32_t i : inner.indices) s.indices.push_back(base + i);
  s.tri_material.resize(s.num_triangles(), 0);
  s.spheres.push_back({Vec3f(3.f, 0.5f, 0.f), 0.5f});
  s.spheres.push_back({Vec3f(-1.f, 0.2f, 0.3f), 0.3f});
  s.sphere_material.resize(s.spheres.size(), 0);
  return s;
}

std::vector<Ray> rays_for(size_t n, uint64_t seed) {
  std::vector<Ray> rays(n);
  Pcg32 rng(seed);
  auto r = [&] { return rng.next_float() * 2.f - 1.f; };
  for (size_t i = 0; i < n; ++i) {
    Ray& ray = rays[i];
    ray.org = (i % 3 == 0) ? Vec3f(r(), r(), r()) * 0.5f : Vec3f(r(), r(), r()) * 5.f;
    ray.dir = normalize(Vec3f(r(), r(), r()));
    ray.tmin = (i % 7 == 0) ? 0.5f : 0.f;
    ray.tmax = (i % 5 == 0) ? 3.f : INFINITY;
  }
  rays[0].dir = Vec3f(0.f);  // invalid: no hits
  return rays;
}

/// All hits of one ray, each primitive tested alone, sorted by (t, id); equal t kept once (the
/// lower id), back faces dropped with `cull`; then t refined as the Tracer refines it
/// (trace/refine_t.h), the order kept (the traversal's).
std::vector<Hit> reference_hits(const std::vector<PackedPrim>& prims, const FaceView& faces, const Ray& ray, bool cull) {
  std::vector<Hit> all;
  if (!ray_is_valid(ray)) return all;
  const TriangleIntersector<TriangleAlgo::Watertight> isect(ray);
  for (const PackedPrim& p : prims) {
    float t, u, v;
    if (p.kind == kPrimTriangle) {
      if (isect.intersect(p.p0, p.p1, p.p2, ray.tmin, ray.tmax, &t, &u, &v)) all.push_back({t, p.id, u, v});
    } else {
      // both roots: the near one, then the far one past it
      float tmin = ray.tmin;
      while (intersect_sphere(Sphere{p.p0, p.p1.x}, ray, tmin, ray.tmax, &t, &u, &v)) {
        all.push_back({t, p.id, u, v});
        tmin = std::nextafter(t, INFINITY);
      }
    }
  }
  std::sort(all.begin(), all.end(), [](const Hit& a, const Hit& b) { return hit_is_closer(a.t, a.prim, b); });
  std::vector<Hit> out;
  for (const Hit& h : all) {
    if (!out.empty() && out.back().t == h.t) continue;
    out.push_back(h);
  }
  if (cull) out.erase(std::remove_if(out.begin(), out.end(), [&](const Hit& h) { return is_back_face(faces, ray, h); }), out.end());
  const RefineView by_id{prims.data(), nullptr, uint32_t(prims.size())};
  for (Hit& h : out) refine_hit_t(by_id, ray, h);
  return out;
}

struct Faces {
  std::vector<Vec3f> normals;
  std::vector<Sphere> spheres;
  FaceView view;
  explicit Faces(const Scene& s) : spheres(s.spheres) {
    for (uint32_t i = 0; i < s.num_triangles(); ++i)
      normals.push_back(unit_triangle_normal(s.positions[s.indices[3 * i]], s.positions[s.indices[3 * i + 1]],
                                             s.positions[s.indices[3 * i + 2]]));
    view = FaceView{normals.data(), spheres.data(), s.num_triangles(), s.num_primitives()};
  }
};

}  // namespace

TEST(MultiHit, EveryStructureMatchesTheReference) {
  const Scene s = nested_scene();
  const std::vector<PackedPrim> prims = s.packed_primitives();
  const Faces faces(s);
  const std::vector<Ray> rays = rays_for(600, 11);
  const size_t n = rays.size();
  for (AccelKind kind : kKinds) {
    TraceOptions opt;
    opt.accel = kind;
    Tracer tracer(s, opt);
    for (bool cull : {false, true}) {
      SCOPED_TRACE(std::string(to_string(kind)) + (cull ? " culled" : ""));
      const HitFilter f{cull};
      std::vector<uint32_t> counts(n), splits(n + 1);
      std::vector<ListedHit> listed;
      std::vector<Hit> closest(n);
      std::vector<uint8_t> occ(n);
      tracer.count_hits(rays.data(), n, counts.data(), f);
      tracer.list_hits(rays.data(), n, splits.data(), [&](size_t total) {
        listed.resize(total);
        return listed.data();
      }, f);
      tracer.closest_hit(rays.data(), n, closest.data(), f);
      tracer.any_hit(rays.data(), n, occ.data(), f);
      size_t total = 0, multi = 0;
      for (size_t i = 0; i < n; ++i) {
        const std::vector<Hit> ref = reference_hits(prims, faces.view, rays[i], cull);
        std::vector<Hit> ref_listed = ref;  // lists come in the refined t order
        std::stable_sort(ref_listed.begin(), ref_listed.end(), [](const Hit& a, const Hit& b) { return hit_is_closer(a.t, a.prim, b); });
        ASSERT_EQ(counts[i], ref.size()) << "ray " << i;
        ASSERT_EQ(splits[i], total);
        ASSERT_EQ(splits[i + 1] - splits[i], ref.size()) << "ray " << i;
        for (size_t k = 0; k < ref.size(); ++k) {
          const ListedHit& l = listed[splits[i] + k];
          EXPECT_EQ(l.ray, i);
          EXPECT_EQ(l.hit.prim, ref_listed[k].prim) << "ray " << i << " hit " << k;
          EXPECT_EQ(l.hit.t, ref_listed[k].t) << "ray " << i << " hit " << k;
        }
        const Hit want = ref.empty() ? miss_hit() : ref[0];
        EXPECT_EQ(closest[i].prim, want.prim) << "ray " << i;
        EXPECT_EQ(closest[i].t, want.t) << "ray " << i;
        EXPECT_EQ(occ[i], ref.empty() ? 0 : 1) << "ray " << i;
        total += ref.size();
        multi += ref.size() >= 2;
      }
      EXPECT_EQ(splits[n], total);
      EXPECT_GT(multi, cull ? 0 : n / 10);  // the scene does exercise the walk
    }
  }
}

TEST(MultiHit, ClosedSurfacesCountsHaveTheParityOfInside) {
  // a ray from inside a closed mesh crosses it an odd number of times; culled, only the exit
  // from inside is a back face, so the culled count is the parity's complement of front faces
  const Scene s = make_icosphere(Vec3f(0.f), 1.f, 3);
  Tracer tracer(s, TraceOptions{});
  std::vector<Ray> rays = {{Vec3f(0.f), 0.f, normalize(Vec3f(1.f, 2.f, 3.f)), INFINITY},
                           {Vec3f(5.f, 0.1f, 0.2f), 0.f, Vec3f(-1.f, 0.f, 0.f), INFINITY}};
  std::vector<uint32_t> counts(2), culled(2);
  tracer.count_hits(rays.data(), 2, counts.data());
  tracer.count_hits(rays.data(), 2, culled.data(), HitFilter{true});
  EXPECT_EQ(counts[0], 1u);
  EXPECT_EQ(counts[1], 2u);
  EXPECT_EQ(culled[0], 0u);  // leaving the sphere: a back face
  EXPECT_EQ(culled[1], 1u);
}

TEST(MultiHit, EmptyBatchesAndDeviceArraysOnTheCpu) {
  const Scene s = make_icosphere(Vec3f(0.f), 1.f, 1);
  Tracer tracer(s, TraceOptions{});
  uint32_t splits[1] = {7};
  size_t asked = 99;
  tracer.list_hits(nullptr, 0, splits, [&](size_t total) {
    asked = total;
    return static_cast<ListedHit*>(nullptr);
  });
  EXPECT_EQ(splits[0], 0u);
  EXPECT_EQ(asked, 0u);
  tracer.count_hits(nullptr, 0, nullptr);
  uint32_t c = 0;
  Ray r{Vec3f(0.f), 0.f, Vec3f(1.f, 0.f, 0.f), INFINITY};
  EXPECT_THROW(tracer.count_hits_device(&r, 1, &c), Error);
}
