// Two-level scenes (accel/instances.h) on the CPU backend: every structure's instanced traversal
// against the flattened scene ray for ray (ids mapped), an identity instance against the plain
// Tracer bit for bit, visibility masks, bad transforms, and glTF / JSON scenes that keep instances.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "cutrace/accel/structures.h"
#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/core/rng.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/point_queries.h"
#include "cutrace/trace/ray_io.h"
#include "cutrace/trace/tracer.h"
#include "oracle_rays.h"
#include "reference.h"
#include "test_util.h"

using namespace cutrace;

namespace {

/// A rotation about a random axis, a scale per axis in ±[0.5, 2) (mirroring included) and a
/// translation to `at`.
Transform3x4 random_transform(Pcg32& rng, Vec3f at) {
  const Vec3f axis = normalize(Vec3f(rng.next_float() - 0.5f, rng.next_float() - 0.5f, rng.next_float() - 0.5f) + Vec3f(1e-3f));
  const double angle = 6.283185307179586 * rng.next_float();
  const double c = std::cos(angle), s = std::sin(angle), C = 1.0 - c;
  const double x = axis.x, y = axis.y, z = axis.z;
  const double r[3][3] = {{c + x * x * C, x * y * C - z * s, x * z * C + y * s},
                          {y * x * C + z * s, c + y * y * C, y * z * C - x * s},
                          {z * x * C - y * s, z * y * C + x * s, c + z * z * C}};
  double scale[3];
  for (double& k : scale) k = (0.5 + 1.5 * rng.next_float()) * (rng.next_float() < 0.2f ? -1.0 : 1.0);
  Transform3x4 t;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) t.m[i][j] = float(r[i][j] * scale[j]);
  t.m[0][3] = at.x;
  t.m[1][3] = at.y;
  t.m[2][3] = at.z;
  return t;
}

/// Three meshes (an icosphere, a torus, the knot of tests/data) placed `count` times on a jittered
/// grid with overlaps, and a ground grid of the scene's own (traced as one more instance).
Scene instanced_scene(size_t count, uint64_t seed, bool own_geometry = true) {
  Scene s;
  s.meshes.push_back(make_icosphere(Vec3f(0.f), 1.f, 2));
  s.meshes.push_back(make_torus(Vec3f(0.2f, 0.f, 0.f), 1.f, 0.35f, 24, 12));
  s.meshes.push_back(load_scene(test::data_path("meshes/knot.ply")));
  Pcg32 rng(seed);
  for (size_t i = 0; i < count; ++i) {
    const Vec3f at(2.5f * float(i % 4) + rng.next_float(), 2.5f * float((i / 4) % 4) + rng.next_float(), 2.f * float(i / 16));
    Instance in;
    in.mesh = uint32_t(i % s.meshes.size());
    in.transform = random_transform(rng, at);
    s.instances.push_back(in);
  }
  if (own_geometry) {
    s = [&] {
      Scene ground = make_quad_grid(6, 12.f);
      for (Vec3f& p : ground.positions) p = Vec3f(p.x + 4.f, p.z + 4.f, -1.5f);
      ground.meshes = s.meshes;
      ground.instances = s.instances;
      return ground;
    }();
  }
  return s;
}

/// First flattened primitive id of each instance (and of the scene's own geometry, last):
/// Scene::flattened puts instance 0's triangles first.
std::vector<uint32_t> first_ids(const Scene& s) {
  std::vector<uint32_t> first;
  uint32_t next = 0;
  for (const Instance& in : s.instances) {
    first.push_back(next);
    next += s.meshes[in.mesh].num_triangles();
  }
  first.push_back(next);
  return first;
}

/// The instanced answers with primitive ids mapped to the flattened scene's.
test::Answers instanced_answers(Tracer& t, const Scene& s, const std::vector<Ray>& rays, const uint32_t* masks = nullptr) {
  test::Answers a;
  a.hits.assign(rays.size(), Hit{-1.f, 123u, 0.f, 0.f});
  a.occluded.assign(rays.size(), 9);
  std::vector<uint32_t> ids(rays.size(), 77u);
  t.closest_hit_instances(rays.data(), rays.size(), a.hits.data(), InstanceArrays{masks, ids.data()});
  t.any_hit_instances(rays.data(), rays.size(), a.occluded.data(), InstanceArrays{masks, nullptr});
  const std::vector<uint32_t> first = first_ids(s);
  for (size_t i = 0; i < rays.size(); ++i) {
    Hit& h = a.hits[i];
    EXPECT_EQ(h.valid(), ids[i] != kInvalidId) << "ray " << i;
    if (h.valid()) {
      EXPECT_LT(ids[i], first.size()) << "ray " << i;
      if (ids[i] < first.size()) h.prim += first[ids[i]];
    }
  }
  return a;
}

/// Distances in double to flattened triangle `prim`: from the point at parameter t of `r` to the
/// triangle (`to_triangle`), and from the line of `r` to the triangle's edges (`line_to_edges`:
/// how far the line passes from where a nearby line would miss the triangle).
struct PointDistances {
  double to_triangle, line_to_edges;
};
PointDistances distances_at(const Scene& flat, uint32_t prim, const Ray& r, double t) {
  using D3 = std::array<double, 3>;
  auto sub = [](const D3& a, const D3& b) { return D3{a[0] - b[0], a[1] - b[1], a[2] - b[2]}; };
  auto dot = [](const D3& a, const D3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; };
  D3 v[3];
  for (int k = 0; k < 3; ++k) {
    const Vec3f q = flat.positions[flat.indices[3 * prim + k]];
    v[k] = {q.x, q.y, q.z};
  }
  const D3 p{double(r.org.x) + t * r.dir.x, double(r.org.y) + t * r.dir.y, double(r.org.z) + t * r.dir.z};
  auto to_segment = [&](const D3& a, const D3& b) {
    const D3 ab = sub(b, a), ap = sub(p, a);
    const double l2 = dot(ab, ab);
    const double s = l2 > 0.0 ? std::clamp(dot(ap, ab) / l2, 0.0, 1.0) : 0.0;
    const D3 d{ap[0] - s * ab[0], ap[1] - s * ab[1], ap[2] - s * ab[2]};
    return std::sqrt(dot(d, d));
  };
  const double edges = std::min({to_segment(v[0], v[1]), to_segment(v[1], v[2]), to_segment(v[2], v[0])});
  const D3 o{r.org.x, r.org.y, r.org.z}, d{r.dir.x, r.dir.y, r.dir.z};
  auto line_to_segment = [&](const D3& a, const D3& b) {
    // min over s and u in [0, 1] of |o + s·d − (a + u·(b − a))|: a convex quadratic, so a clamped u
    // is optimal on its boundary
    const D3 ab = sub(b, a), ao = sub(o, a);
    const double dd = dot(d, d), de = dot(d, ab), ee = dot(ab, ab), dw = dot(d, ao), ew = dot(ab, ao);
    const double den = dd * ee - de * de;
    double u = den > 0.0 ? (dd * ew - de * dw) / den : 0.0;
    u = std::clamp(u, 0.0, 1.0);
    const D3 q{a[0] + u * ab[0], a[1] + u * ab[1], a[2] + u * ab[2]};
    const D3 oq = sub(q, o);
    const double sl = dot(oq, d) / dd;
    const D3 gap{oq[0] - sl * d[0], oq[1] - sl * d[1], oq[2] - sl * d[2]};
    return std::sqrt(dot(gap, gap));
  };
  const double line_edges =
      std::min({line_to_segment(v[0], v[1]), line_to_segment(v[1], v[2]), line_to_segment(v[2], v[0])});
  // inside the triangle's prism: the distance to its plane
  const D3 e1 = sub(v[1], v[0]), e2 = sub(v[2], v[0]), ap = sub(p, v[0]);
  const double d11 = dot(e1, e1), d12 = dot(e1, e2), d22 = dot(e2, e2), det = d11 * d22 - d12 * d12;
  if (det > 0.0) {
    const double a1 = dot(ap, e1), a2 = dot(ap, e2);
    const double u = (d22 * a1 - d12 * a2) / det, w = (d11 * a2 - d12 * a1) / det;
    if (u >= 0.0 && w >= 0.0 && u + w <= 1.0) {
      const D3 foot{v[0][0] + u * e1[0] + w * e2[0], v[0][1] + u * e1[1] + w * e2[1], v[0][2] + u * e1[2] + w * e2[2]};
      const D3 dist = sub(p, foot);
      return {std::sqrt(dot(dist, dist)), line_edges};
    }
  }
  return {edges, line_edges};
}

/// Whether the instanced answer `got` (ids mapped) may differ from the flattened scene's `ref`
/// by rounding alone. The two intersect differently rounded rays and triangles (the transformed
/// ray, re-based in world and object space, against the mesh's triangles; the world ray against
/// the transformed triangles), so their lines lie ~`slack` apart: a hit `got` reports must lie on
/// its triangle (within slack), and where the answers disagree (not test::same_closest_hit, nor t
/// within slack), the line must pass within slack of the nearer hit's triangle's edges (grazing
/// an edge, or nearly in the triangle's plane) — the other line passed beside that triangle.
bool explained(const Scene& flat, const Ray& r, const Hit& got, const Hit& ref, double slack) {
  const double len = length(r.dir);
  auto tol = [&](const Hit& h) { return slack + 1e-5 * double(h.t) * len; };
  if (got.valid() && distances_at(flat, got.prim, r, got.t).to_triangle > tol(got)) return false;
  if (test::same_closest_hit(got, ref)) return true;
  if (got.valid() && ref.valid() && std::fabs(double(got.t) - ref.t) * len <= slack) return true;
  const Hit& nearer = got.valid() && (!ref.valid() || got.t < ref.t) ? got : ref;
  return distances_at(flat, nearer.prim, r, nearer.t).line_to_edges <= tol(nearer);
}

/// Counts instanced answers (closest and any hit) not explained by rounding (explained), and all
/// that differ; a text for the first unexplained one.
struct Comparison {
  size_t differ = 0, unexplained = 0;
  std::string first;
};
Comparison compare(const Scene& flat, const test::Answers& got, const test::Answers& ref, const std::vector<Ray>& rays) {
  const double diag = length(flat.bounds().extent());
  Comparison c;
  for (size_t i = 0; i < rays.size(); ++i) {
    const Ray& r = rays[i];
    const double slack = 2e-6 * (diag + length(r.org));
    const Hit &g = got.hits[i], &f = ref.hits[i];
    const bool closest_differs = !test::same_closest_hit(g, f);
    bool ok = explained(flat, r, g, f, slack);
    if (got.occluded[i] != ref.occluded[i]) {
      // any hit: answers differ where the closest ones do, or where a hit lies at tmax
      const double near_tmax = 1e-5 * std::fabs(r.tmax) + slack;
      ok = ok && (closest_differs || (g.valid() && std::fabs(g.t - r.tmax) <= near_tmax) ||
                  (f.valid() && std::fabs(f.t - r.tmax) <= near_tmax));
    }
    if (!closest_differs && got.occluded[i] == ref.occluded[i]) continue;
    ++c.differ;
    if (!ok && c.unexplained++ == 0) {
      char buf[400];
      std::snprintf(buf, sizeof buf, "ray %zu (org %.9g %.9g %.9g dir %.9g %.9g %.9g tmin %g tmax %g): prim %u t %.9g occ %d vs %u t %.9g occ %d",
                    i, r.org.x, r.org.y, r.org.z, r.dir.x, r.dir.y, r.dir.z, r.tmin, r.tmax, g.prim, g.t, got.occluded[i], f.prim,
                    f.t, ref.occluded[i]);
      c.first = buf;
    }
  }
  return c;
}

TraceOptions cpu(AccelKind kind) {
  TraceOptions o;
  o.accel = kind;
  return o;
}

TEST(Instances, EqualTheFlattenedSceneForEveryStructure) {
  const Scene s = instanced_scene(40, 7);
  const Scene flat = s.flattened();
  ASSERT_EQ(flat.num_triangles(), first_ids(s).back() + s.num_triangles());
  const std::vector<Ray> rays = test::oracle_rays(flat, 3000, 11);
  const test::Answers ref = test::brute_force_reference(flat, rays);
  size_t hits = 0;
  for (const Hit& h : ref.hits) hits += h.valid();
  ASSERT_GT(hits, rays.size() / 4);
  for (AccelKind kind : structure_kinds()) {
    Tracer t(s, cpu(kind));
    ASSERT_TRUE(t.instanced());
    // the oracle's rays aim at vertices and edges: differently rounded, some pass on the other side
    const Comparison c = compare(flat, instanced_answers(t, s, rays), ref, rays);
    EXPECT_EQ(c.unexplained, 0u) << to_string(kind) << ": " << c.first;
    EXPECT_LE(c.differ, rays.size() / 20) << to_string(kind);
  }
}

TEST(Instances, RandomRaysAgreeExactlyInTheirAnswers) {
  // random rays through the scene (no aimed vertices or edges): almost every answer the same
  const Scene s = instanced_scene(24, 3);
  const Scene flat = s.flattened();
  std::vector<Ray> rays(2000);
  Pcg32 rng(5);
  const Aabb b = flat.bounds();
  for (Ray& r : rays) {
    const Vec3f a = b.lo + (b.hi - b.lo) * Vec3f(rng.next_float(), rng.next_float(), rng.next_float());
    const Vec3f c = b.lo + (b.hi - b.lo) * Vec3f(rng.next_float(), rng.next_float(), rng.next_float());
    r = Ray{a - (c - a), 0.f, c - a, INFINITY};
  }
  const test::Answers ref = test::brute_force_reference(flat, rays);
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::Cwbvh, AccelKind::KdTree, AccelKind::Grid}) {
    Tracer t(s, cpu(kind));
    const Comparison c = compare(flat, instanced_answers(t, s, rays), ref, rays);
    EXPECT_EQ(c.unexplained, 0u) << to_string(kind) << ": " << c.first;
    EXPECT_LE(c.differ, rays.size() / 1000) << to_string(kind);
  }
}

TEST(Instances, ScalarAndWideCpuTraversalsAgree) {
  const Scene s = instanced_scene(20, 9);
  const std::vector<Ray> rays = test::oracle_rays(s.flattened(), 3000, 2);
  TraceOptions scalar = cpu(AccelKind::Bvh);
  scalar.cpu_traversal = CpuTraversal::Scalar;
  Tracer a(s, cpu(AccelKind::Bvh)), b(s, scalar);
  const test::Answers wide = instanced_answers(a, s, rays), ref = instanced_answers(b, s, rays);
  EXPECT_TRUE(test::matches(wide, ref, rays));
  EXPECT_GT(a.accel_bytes(), b.accel_bytes());  // the wide layout is counted
}

TEST(Instances, IdentityInstanceEqualsThePlainTracer) {
  // rays from within a diagonal of the mesh are re-based by neither: the very same answers; far
  // ones are re-based against the padded instance box, then the mesh's box: within rounding
  Scene mesh = load_scene(test::data_path("meshes/knot.ply"));
  Scene s;
  s.meshes.push_back(mesh);
  s.instances.push_back(Instance{});
  const std::vector<Ray> rays = test::oracle_rays(mesh, 2000, 21);
  const float diag = length(mesh.bounds().extent());
  for (AccelKind kind : structure_kinds()) {
    Tracer plain(mesh, cpu(kind)), inst(s, cpu(kind));  // both refine t, alike for the identity
    const test::Answers ref = test::answers(plain, rays);
    test::Answers got;
    got.hits.resize(rays.size());
    got.occluded.resize(rays.size());
    std::vector<uint32_t> ids(rays.size());
    inst.closest_hit_instances(rays.data(), rays.size(), got.hits.data(), InstanceArrays{nullptr, ids.data()});
    inst.any_hit_instances(rays.data(), rays.size(), got.occluded.data(), InstanceArrays{});
    size_t near = 0, differ = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      EXPECT_EQ(ids[i], got.hits[i].valid() ? 0u : kInvalidId);
      if (length(rays[i].org - mesh.bounds().center()) > 0.5f * diag) continue;
      ++near;
      const Hit &a = ref.hits[i], &b = got.hits[i];
      differ += a.prim != b.prim || !(a.t == b.t || (std::isinf(a.t) && std::isinf(b.t))) || a.u != b.u || a.v != b.v ||
                ref.occluded[i] != got.occluded[i];
    }
    EXPECT_GT(near, rays.size() / 10);
    EXPECT_EQ(differ, 0u) << to_string(kind);
    const Comparison c = compare(mesh, got, ref, rays);
    EXPECT_EQ(c.unexplained, 0u) << to_string(kind) << ": " << c.first;
  }
}

TEST(Instances, PlainQueriesAndStatisticsRunTheSameTraversal) {
  const Scene s = instanced_scene(12, 4);
  const std::vector<Ray> rays = test::oracle_rays(s.flattened(), 1000, 8);
  Tracer t(s, cpu(AccelKind::Bvh));
  std::vector<Hit> plain(rays.size()), with_ids(rays.size()), counted(rays.size());
  std::vector<TraversalStats> stats(rays.size());
  t.closest_hit(rays.data(), rays.size(), plain.data());
  t.closest_hit_instances(rays.data(), rays.size(), with_ids.data(), InstanceArrays{});
  t.closest_hit(rays.data(), rays.size(), counted.data(), stats.data());
  uint64_t nodes = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    EXPECT_EQ(plain[i].prim, with_ids[i].prim);
    EXPECT_EQ(plain[i].prim, counted[i].prim);
    nodes += stats[i].nodes;
  }
  EXPECT_GT(nodes, rays.size());
  EXPECT_GT(t.build_stats().nodes, 0u);
  EXPECT_NE(t.build_stats().details.find("13 instances of 4 meshes"), std::string::npos) << t.build_stats().details;
}

TEST(Instances, MasksSelectTheInstancesARaySees) {
  Scene s = instanced_scene(30, 13, /*own_geometry=*/false);
  for (size_t i = 0; i < s.instances.size(); ++i) s.instances[i].mask = 1u << (i % 3);
  const Scene full = s.flattened();
  const std::vector<Ray> rays = test::oracle_rays(full, 2000, 17);
  std::vector<uint32_t> masks(rays.size());
  for (size_t i = 0; i < rays.size(); ++i) masks[i] = uint32_t(i % 8);  // 0 (sees nothing) .. 7 (everything)
  for (AccelKind kind : {AccelKind::Bvh, AccelKind::BvhStackless, AccelKind::Cwbvh, AccelKind::HGrid}) {
    Tracer t(s, cpu(kind));
    const test::Answers got = instanced_answers(t, s, rays, masks.data());
    for (uint32_t m = 0; m < 8; ++m) {
      // the reference: the flattened scene of the instances mask m sees, ids mapped back
      Scene seen;
      seen.meshes = s.meshes;
      std::vector<uint32_t> first_all = first_ids(s), back;
      for (size_t i = 0; i < s.instances.size(); ++i)
        if (s.instances[i].mask & m) {
          seen.instances.push_back(s.instances[i]);
          for (uint32_t p = 0; p < s.meshes[s.instances[i].mesh].num_triangles(); ++p) back.push_back(first_all[i] + p);
        }
      std::vector<Ray> subset;
      test::Answers want, have;
      for (size_t i = m; i < rays.size(); i += 8) {
        subset.push_back(rays[i]);
        have.hits.push_back(got.hits[i]);
        have.occluded.push_back(got.occluded[i]);
      }
      if (seen.instances.empty()) {
        want.hits.assign(subset.size(), miss_hit());
        want.occluded.assign(subset.size(), 0);
      } else {
        want = test::brute_force_reference(seen.flattened(), subset);
        for (Hit& h : want.hits)
          if (h.valid()) h.prim = back[h.prim];
      }
      const Comparison c = compare(full, have, want, subset);
      EXPECT_EQ(c.unexplained, 0u) << to_string(kind) << " mask " << m << ": " << c.first;
      EXPECT_LE(c.differ, subset.size() / 20) << to_string(kind) << " mask " << m;
    }
  }
  TraceOptions none = cpu(AccelKind::Bvh);
  none.ray_mask = 0;
  Tracer blind(s, none);
  std::vector<uint8_t> occ(rays.size(), 9);
  blind.any_hit(rays.data(), rays.size(), occ.data());
  for (uint8_t o : occ) ASSERT_EQ(o, 0);
}

/// Runs `f`, expecting a cutrace::Error whose message holds every one of `parts`.
template <class F>
void expect_error(F&& f, std::initializer_list<const char*> parts) {
  try {
    f();
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    for (const char* p : parts) EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
  }
}

TEST(Instances, BadTransformsAndOptionsAreClearErrors) {
  Scene s = instanced_scene(3, 1, false);
  Scene nan = s;
  nan.instances[1].transform.m[2][1] = NAN;
  expect_error([&] { Tracer t(nan, cpu(AccelKind::Bvh)); }, {"instance 1", "not finite"});
  Scene singular = s;
  for (int c = 0; c < 4; ++c) singular.instances[2].transform.m[1][c] = 2.f * singular.instances[2].transform.m[0][c];
  expect_error([&] { Tracer t(singular, cpu(AccelKind::Bvh)); }, {"instance 2", "not invertible"});
  Scene flat_z = s;
  for (int c = 0; c < 3; ++c) flat_z.instances[0].transform.m[2][c] = 0.f;
  expect_error([&] { flat_z.flattened(); }, {"instance 0", "not invertible"});
  Scene missing = s;
  missing.instances[0].mesh = 9;
  expect_error([&] { Tracer t(missing, cpu(AccelKind::Bvh)); }, {"instance 0", "mesh 9 does not exist"});
  Scene spheres = s;
  spheres.meshes[0].spheres.push_back(Sphere{Vec3f(0.f), 1.f});
  expect_error([&] { Tracer t(spheres, cpu(AccelKind::Bvh)); }, {"triangles only"});
  TraceOptions persistent = cpu(AccelKind::Bvh);
  persistent.kernel = TraceKernel::Persistent;
  expect_error([&] { Tracer t(s, persistent); }, {"megakernel"});
  TraceOptions on_gpu = cpu(AccelKind::KdTree);
  on_gpu.device = DeviceKind::Cuda;
  expect_error([&] { Tracer t(s, on_gpu); }, {"instanced scenes on cuda take --accel bvh, bvh-stackless, cwbvh", "kdtree"});
  Tracer t(s, cpu(AccelKind::Bvh));
  std::vector<Ray> rays = test::oracle_rays(s.flattened(), 10, 1);
  expect_error([&] { PointQueries pq(s, cpu(AccelKind::Bvh)); }, {"flat scenes"});
  Tracer plain(s.meshes[0], cpu(AccelKind::Bvh));
  std::vector<Hit> hits(rays.size());
  expect_error([&] { plain.closest_hit_instances(rays.data(), rays.size(), hits.data(), InstanceArrays{}); }, {"no instances"});
}

/// Closest hits (with instance ids) and any hits of `t` with per-ray `masks`, as raw words.
struct RawAnswers {
  std::vector<Hit> hits;
  std::vector<uint32_t> ids;
  std::vector<uint8_t> occ;
};
RawAnswers raw_answers(Tracer& t, const std::vector<Ray>& rays, const std::vector<uint32_t>& masks) {
  RawAnswers a{std::vector<Hit>(rays.size()), std::vector<uint32_t>(rays.size()), std::vector<uint8_t>(rays.size())};
  t.closest_hit_instances(rays.data(), rays.size(), a.hits.data(), InstanceArrays{masks.data(), a.ids.data()});
  t.any_hit_instances(rays.data(), rays.size(), a.occ.data(), InstanceArrays{masks.data(), nullptr});
  return a;
}
/// Rays whose answers differ in any bit.
size_t differing(const RawAnswers& a, const RawAnswers& b) {
  size_t n = 0;
  for (size_t i = 0; i < a.hits.size(); ++i)
    n += std::memcmp(&a.hits[i], &b.hits[i], sizeof(Hit)) != 0 || a.ids[i] != b.ids[i] || a.occ[i] != b.occ[i];
  return n;
}

TEST(Instances, UpdateInstancesEqualsAFreshTracer) {
  Scene s = instanced_scene(30, 21);  // with the ground, the scene's own geometry (one more instance)
  for (size_t i = 0; i < s.instances.size(); ++i) s.instances[i].mask = 1u << (i % 3);
  Pcg32 rng(99);
  Scene moved = s, remasked;
  std::vector<Transform3x4> transforms;
  std::vector<uint32_t> new_masks;
  for (size_t i = 0; i < s.instances.size(); ++i) {
    const Vec3f at(2.5f * float((i + 3) % 4) + rng.next_float(), 2.5f * float((i / 4 + 1) % 4), 2.f * float(i / 16) + 0.5f);
    transforms.push_back(random_transform(rng, at));
    moved.instances[i].transform = transforms.back();
    new_masks.push_back(1u << ((i + 1) % 3));
  }
  remasked = moved;
  for (size_t i = 0; i < s.instances.size(); ++i) remasked.instances[i].mask = new_masks[i];
  const std::vector<Ray> rays = test::oracle_rays(s.flattened(), 1500, 31);
  std::vector<uint32_t> masks(rays.size());
  for (size_t i = 0; i < rays.size(); ++i) masks[i] = uint32_t(i % 8);
  std::vector<TraceOptions> variants;
  for (AccelKind kind : structure_kinds()) variants.push_back(cpu(kind));
  variants.push_back(cpu(AccelKind::Bvh));
  variants.back().cpu_traversal = CpuTraversal::Scalar;
  for (const TraceOptions& o : variants) {
    const std::string what = std::string(to_string(o.accel)) + "/" + to_string(o.cpu_traversal);
    Tracer t(s, o);
    const RawAnswers before = raw_answers(t, rays, masks);
    const double cost_before = t.build_stats().sah_cost;
    // the transforms only: the answers of a Tracer over the moved scene, bit for bit
    const UpdateStats& u = t.update_instances(transforms.data(), nullptr, transforms.size());
    EXPECT_TRUE(u.rebuilt);
    EXPECT_FALSE(u.refit);
    EXPECT_EQ(u.sah_cost_build, cost_before);
    EXPECT_GE(u.rebuild_ms, 0.0);
    Tracer fresh(moved, o);
    const RawAnswers after = raw_answers(t, rays, masks);
    EXPECT_EQ(differing(after, raw_answers(fresh, rays, masks)), 0u) << what;
    EXPECT_GT(differing(after, before), rays.size() / 4) << what;  // the update changed what the rays see
    EXPECT_EQ(t.build_stats().sah_cost, fresh.build_stats().sah_cost) << what;
    EXPECT_EQ(t.build_stats().nodes, fresh.build_stats().nodes) << what;
    EXPECT_EQ(t.accel_bytes(), fresh.accel_bytes()) << what;
    // then the masks only, and both back to the start
    t.update_instances(nullptr, new_masks.data(), new_masks.size());
    Tracer fresh_masks(remasked, o);
    EXPECT_EQ(differing(raw_answers(t, rays, masks), raw_answers(fresh_masks, rays, masks)), 0u) << what;
    std::vector<Transform3x4> t0;
    std::vector<uint32_t> m0;
    for (const Instance& in : s.instances) t0.push_back(in.transform), m0.push_back(in.mask);
    t.update_instances(t0.data(), m0.data(), t0.size());
    EXPECT_EQ(differing(raw_answers(t, rays, masks), before), 0u) << what;
  }
}

TEST(Instances, BadInstanceUpdatesChangeNothing) {
  const Scene s = instanced_scene(6, 5);
  const std::vector<Ray> rays = test::oracle_rays(s.flattened(), 500, 3);
  const std::vector<uint32_t> masks(rays.size(), ~0u);
  Tracer t(s, cpu(AccelKind::Bvh));
  const RawAnswers before = raw_answers(t, rays, masks);
  std::vector<Transform3x4> tr;
  for (const Instance& in : s.instances) tr.push_back(in.transform);
  for (Transform3x4& x : tr) x.m[0][3] += 0.5f;
  std::vector<Transform3x4> nan = tr, singular = tr;
  nan[4].m[1][2] = NAN;
  for (int c = 0; c < 3; ++c) singular[2].m[2][c] = 0.f;
  expect_error([&] { t.update_instances(nan.data(), nullptr, nan.size()); }, {"update_instances", "instance 4", "not finite"});
  expect_error([&] { t.update_instances(singular.data(), nullptr, singular.size()); },
               {"update_instances", "instance 2", "not invertible"});
  expect_error([&] { t.update_instances(tr.data(), nullptr, tr.size() - 1); }, {"update_instances", "5 instances given", "has 6"});
  expect_error([&] { t.update_instances(tr.data(), nullptr, tr.size() + 1); }, {"7 instances given"});  // the ground is not one
  expect_error([&] { t.update_instances(nullptr, nullptr, tr.size()); }, {"update_instances", "both are null"});
  EXPECT_EQ(differing(raw_answers(t, rays, masks), before), 0u);
  Tracer plain(s.meshes[0], cpu(AccelKind::Bvh));
  expect_error([&] { plain.update_instances(tr.data(), nullptr, 1); }, {"update_instances", "no instances"});
  expect_error([&] { t.update_vertices(s.positions.data(), s.positions.size()); }, {"update_vertices", "instances"});
}

/// Precision of t through the instance transforms (refine_instanced_hit_t), as the flat scenes'
/// test_refine_t: 600 triangles of 0.5–2 units in [−6, 6]³, placed 12 times by random rotations,
/// mirrorings and scales across [−40, 40]³; each ray aims from 0.5–2·10⁻³ in front at a random
/// point of a random placed triangle.
TEST(Instances, RefinedTCarriesTheErrorOfT) {
  using LD = long double;
  Scene mesh;
  Pcg32 rng(41);
  auto u = [&] { return rng.next_float(); };
  for (uint32_t t = 0; t < 600; ++t) {
    const Vec3f c = Vec3f(u(), u(), u()) * 12.f - Vec3f(6.f);
    const float size = 0.5f + 1.5f * u();
    for (int k = 0; k < 3; ++k) mesh.positions.push_back(c + (Vec3f(u(), u(), u()) - Vec3f(0.5f)) * size);
    for (uint32_t k = 0; k < 3; ++k) mesh.indices.push_back(3 * t + k);
  }
  Scene s;
  s.meshes.push_back(mesh);
  for (int i = 0; i < 12; ++i) {
    Instance in;
    in.transform = random_transform(rng, Vec3f(u(), u(), u()) * 80.f - Vec3f(40.f));
    s.instances.push_back(in);
  }
  // a placed vertex in long double (the instance's exact geometry)
  auto world = [&](uint32_t inst, uint32_t vertex, int axis) {
    const float(&m)[4] = s.instances[inst].transform.m[axis];
    const Vec3f p = mesh.positions[vertex];
    return LD(m[0]) * p.x + LD(m[1]) * p.y + LD(m[2]) * p.z + LD(m[3]);
  };
  std::vector<Ray> rays;
  std::vector<uint32_t> aimed;
  while (rays.size() < 3000) {
    const uint32_t inst = rng.next_u32() % 12, t = rng.next_u32() % mesh.num_triangles();
    LD v[3][3];
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a) v[k][a] = world(inst, mesh.indices[3 * t + k], a);
    double x = u(), y = u();
    if (x + y > 1.0) x = 1.0 - x, y = 1.0 - y;
    const Vec3f d = normalize(Vec3f(u() - 0.5f, u() - 0.5f, u() - 0.5f));
    const Vec3f e1(float(v[1][0] - v[0][0]), float(v[1][1] - v[0][1]), float(v[1][2] - v[0][2]));
    const Vec3f e2(float(v[2][0] - v[0][0]), float(v[2][1] - v[0][1]), float(v[2][2] - v[0][2]));
    if (std::fabs(dot(normalize(cross(e1, e2)), d)) < 0.3f) continue;
    const LD t0 = 1e-3L * (0.5L + 1.5L * u());
    Ray r{Vec3f(0.f), 0.f, d, INFINITY};
    for (int a = 0; a < 3; ++a) r.org[a] = float(v[0][a] + x * (v[1][a] - v[0][a]) + y * (v[2][a] - v[0][a]) - t0 * d[a]);
    rays.push_back(r);
    aimed.push_back(inst);
  }
  // the exact t of ray r on the plane of instance inst's triangle prim (Cramer's rule in long double)
  auto exact_t = [&](uint32_t inst, uint32_t prim, const Ray& r) {
    LD v0[3], e1[3], e2[3], w[3], d[3];
    for (int a = 0; a < 3; ++a) {
      v0[a] = world(inst, mesh.indices[3 * prim], a);
      e1[a] = world(inst, mesh.indices[3 * prim + 1], a) - v0[a];
      e2[a] = world(inst, mesh.indices[3 * prim + 2], a) - v0[a];
      w[a] = LD(r.org[a]) - v0[a];
      d[a] = -LD(r.dir[a]);
    }
    auto det = [](const LD* a, const LD* b, const LD* c) {
      return a[0] * (b[1] * c[2] - b[2] * c[1]) - b[0] * (a[1] * c[2] - a[2] * c[1]) + c[0] * (a[1] * b[2] - a[2] * b[1]);
    };
    return det(w, e1, e2) / det(d, e1, e2);
  };
  auto worst_ulps = [&](const std::vector<Hit>& hits, const std::vector<uint32_t>& ids, size_t* near) {
    double worst = 0.0;
    *near = 0;
    for (size_t i = 0; i < hits.size(); ++i) {
      if (!hits[i].valid()) continue;
      const LD exact = exact_t(ids[i], hits[i].prim, rays[i]);
      const float e = float(exact);
      worst = std::max(worst, double(std::fabs(LD(hits[i].t) - exact)) / double(std::nextafter(e, INFINITY) - e));
      *near += hits[i].t < 0.01f && ids[i] == aimed[i];
    }
    return worst;
  };
  std::vector<TraceOptions> variants;
  for (AccelKind kind : structure_kinds()) variants.push_back(cpu(kind));
  variants.push_back(cpu(AccelKind::Bvh));
  variants.back().cpu_traversal = CpuTraversal::Scalar;
  for (TraceOptions o : variants) {
    const std::string what = std::string(to_string(o.accel)) + "/" + to_string(o.cpu_traversal);
    Tracer refined(s, o);
    o.refine_t = false;
    Tracer raw(s, o);
    std::vector<Hit> a(rays.size()), b(rays.size()), plain(rays.size());
    std::vector<uint32_t> ia(rays.size()), ib(rays.size());
    refined.closest_hit_instances(rays.data(), rays.size(), a.data(), InstanceArrays{nullptr, ia.data()});
    raw.closest_hit_instances(rays.data(), rays.size(), b.data(), InstanceArrays{nullptr, ib.data()});
    refined.closest_hit(rays.data(), rays.size(), plain.data());
    size_t near_a = 0, near_b = 0;
    EXPECT_LE(worst_ulps(a, ia, &near_a), 4.0) << what;
    EXPECT_GT(worst_ulps(b, ib, &near_b), 100.0) << what << ": the traversal's t was expected to carry the coordinates' error";
    EXPECT_GT(near_a, rays.size() * 9 / 10) << what;
    for (size_t i = 0; i < rays.size(); ++i) {  // only t changed; the plain query refines alike
      ASSERT_EQ(ia[i], ib[i]) << what << " ray " << i;
      ASSERT_EQ(a[i].prim, b[i].prim) << what << " ray " << i;
      ASSERT_EQ(a[i].u, b[i].u) << what << " ray " << i;
      ASSERT_EQ(a[i].v, b[i].v) << what << " ray " << i;
      ASSERT_EQ(std::memcmp(&a[i], &plain[i], sizeof(Hit)), 0) << what << " ray " << i;
    }
  }
}

/// Every hit of every ray (list_hits) as one vector per ray.
std::vector<std::vector<Hit>> listed(Tracer& t, const std::vector<Ray>& rays, const HitFilter& f) {
  std::vector<uint32_t> splits(rays.size() + 1);
  std::vector<ListedHit> all;
  t.list_hits(rays.data(), rays.size(), splits.data(), [&](size_t m) {
    all.resize(m);
    return all.data();
  }, f);
  std::vector<std::vector<Hit>> out(rays.size());
  for (size_t i = 0; i < rays.size(); ++i)
    for (uint32_t k = splits[i]; k < splits[i + 1]; ++k) {
      EXPECT_EQ(all[k].ray, i);
      out[i].push_back(all[k].hit);
    }
  return out;
}

TEST(Instances, MultiHitQueriesEqualTheFlattenedScene) {
  // the multi-hit queries number primitives as the flattened scene does (instance-major, the own
  // geometry last): random rays through the scene, with and without back-face culling
  Scene s = instanced_scene(24, 17);
  s.spheres.push_back(Sphere{Vec3f(4.f, 4.f, 0.5f), 1.2f});  // the own geometry's sphere, hit from outside and inside
  const Scene flat = s.flattened();
  ASSERT_EQ(flat.num_spheres(), 1u);
  std::vector<Ray> rays(800);
  Pcg32 rng(23);
  const Aabb b = flat.bounds();
  const float diag = length(b.extent());
  for (Ray& r : rays) {
    const Vec3f a = b.lo + (b.hi - b.lo) * Vec3f(rng.next_float(), rng.next_float(), rng.next_float());
    const Vec3f c = b.lo + (b.hi - b.lo) * Vec3f(rng.next_float(), rng.next_float(), rng.next_float());
    r = Ray{a - (c - a), 0.f, c - a, INFINITY};
  }
  Tracer ref(flat, cpu(AccelKind::Bvh));
  std::vector<TraceOptions> variants;
  for (AccelKind kind : structure_kinds()) variants.push_back(cpu(kind));
  variants.push_back(cpu(AccelKind::Bvh));
  variants.back().cpu_traversal = CpuTraversal::Scalar;
  for (bool cull : {false, true}) {
    const HitFilter f{cull};
    std::vector<uint32_t> want_counts(rays.size());
    ref.count_hits(rays.data(), rays.size(), want_counts.data(), f);
    const std::vector<std::vector<Hit>> want_lists = listed(ref, rays, f);
    std::vector<Hit> want_closest(rays.size());
    std::vector<uint8_t> want_any(rays.size());
    ref.closest_hit(rays.data(), rays.size(), want_closest.data(), f);
    ref.any_hit(rays.data(), rays.size(), want_any.data(), f);
    uint64_t total = 0;
    for (uint32_t c : want_counts) total += c;
    EXPECT_GT(total, cull ? rays.size() * 2 / 3 : rays.size() * 3 / 2);
    for (const TraceOptions& o : variants) {
      const std::string what = std::string(to_string(o.accel)) + "/" + to_string(o.cpu_traversal) + (cull ? " culled" : "");
      Tracer t(s, o);
      std::vector<uint32_t> counts(rays.size());
      t.count_hits(rays.data(), rays.size(), counts.data(), f);
      const std::vector<std::vector<Hit>> lists = listed(t, rays, f);
      std::vector<Hit> closest(rays.size());
      std::vector<uint8_t> any(rays.size());
      t.closest_hit(rays.data(), rays.size(), closest.data(), f);
      t.any_hit(rays.data(), rays.size(), any.data(), f);
      // rounded differently (world triangles vs transformed rays), a ray through an edge may count
      // another crossing: rare on random rays, and the rest equal
      size_t differ = 0;
      for (size_t i = 0; i < rays.size(); ++i) {
        const bool same_count = counts[i] == want_counts[i] && lists[i].size() == want_lists[i].size();
        const bool same_closest = closest[i].prim == want_closest[i].prim && any[i] == want_any[i];
        if (!same_count || !same_closest) {
          ++differ;
          continue;
        }
        ASSERT_EQ(lists[i].size(), counts[i]) << what << " ray " << i;
        const float tol = 1e-5f * (diag + length(rays[i].org)) / length(rays[i].dir);
        for (size_t k = 0; k < lists[i].size(); ++k) {
          EXPECT_EQ(lists[i][k].prim, want_lists[i][k].prim) << what << " ray " << i << " hit " << k;
          EXPECT_NEAR(lists[i][k].t, want_lists[i][k].t, tol) << what << " ray " << i << " hit " << k;
          if (k > 0) {
            EXPECT_LE(lists[i][k - 1].t, lists[i][k].t) << what << " ray " << i;
          }
        }
        if (closest[i].valid()) {
          EXPECT_NEAR(closest[i].t, want_closest[i].t, tol) << what << " ray " << i;
        }
        if (!lists[i].empty()) {
          EXPECT_EQ(std::memcmp(&lists[i][0], &closest[i], sizeof(Hit)), 0) << what << " ray " << i;
        }
      }
      EXPECT_LE(differ, rays.size() / 200) << what;
    }
  }
  // culling leaves hits out, and the non-culled filtered closest hit carries flattened ids too
  Tracer t(s, cpu(AccelKind::Bvh));
  std::vector<uint32_t> all(rays.size()), front(rays.size());
  t.count_hits(rays.data(), rays.size(), all.data());
  t.count_hits(rays.data(), rays.size(), front.data(), HitFilter{true});
  uint64_t na = 0, nf = 0;
  for (size_t i = 0; i < rays.size(); ++i) na += all[i], nf += front[i];
  EXPECT_LT(nf, na * 3 / 4);
  EXPECT_GT(nf, na / 4);
  std::vector<Hit> local(rays.size()), flat_ids(rays.size());
  std::vector<uint32_t> ids(rays.size());
  t.closest_hit_instances(rays.data(), rays.size(), local.data(), InstanceArrays{nullptr, ids.data()});
  t.closest_hit(rays.data(), rays.size(), flat_ids.data(), HitFilter{});
  const std::vector<uint32_t> first = first_ids(s);
  for (size_t i = 0; i < rays.size(); ++i)
    if (local[i].valid()) {
      ASSERT_EQ(flat_ids[i].prim, first[ids[i]] + local[i].prim) << "ray " << i;
      ASSERT_EQ(flat_ids[i].t, local[i].t) << "ray " << i;
    }
  // after update_instances the walks see the new placement
  std::vector<Transform3x4> moved;
  for (const Instance& in : s.instances) {
    moved.push_back(in.transform);
    moved.back().m[2][3] += 0.75f;
  }
  t.update_instances(moved.data(), nullptr, moved.size());
  Scene s2 = s;
  for (size_t i = 0; i < moved.size(); ++i) s2.instances[i].transform = moved[i];
  Tracer fresh(s2, cpu(AccelKind::Bvh));
  std::vector<uint32_t> c1(rays.size()), c2(rays.size());
  t.count_hits(rays.data(), rays.size(), c1.data(), HitFilter{true});
  fresh.count_hits(rays.data(), rays.size(), c2.data(), HitFilter{true});
  EXPECT_EQ(c1, c2);
  EXPECT_NE(c1, front);
}

/// A glTF of two meshes: mesh 0 (a triangle) used by three nodes, one of them a child with its
/// parent's transform composed, mesh 1 (a quad) by one node.
std::string repeated_mesh_gltf() {
  // buffer: 4 vertices (float3) then 6 indices (uint16) + 4 bytes padding
  std::vector<float> v = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
  std::vector<uint16_t> idx = {0, 1, 2, 2, 1, 3};
  std::string bytes(reinterpret_cast<const char*>(v.data()), v.size() * 4);
  bytes.append(reinterpret_cast<const char*>(idx.data()), idx.size() * 2);
  static const char* kB64 = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string b64;
  for (size_t i = 0; i < bytes.size(); i += 3) {
    uint32_t w = uint32_t(uint8_t(bytes[i])) << 16;
    if (i + 1 < bytes.size()) w |= uint32_t(uint8_t(bytes[i + 1])) << 8;
    if (i + 2 < bytes.size()) w |= uint32_t(uint8_t(bytes[i + 2]));
    b64 += kB64[(w >> 18) & 63];
    b64 += kB64[(w >> 12) & 63];
    b64 += i + 1 < bytes.size() ? kB64[(w >> 6) & 63] : '=';
    b64 += i + 2 < bytes.size() ? kB64[w & 63] : '=';
  }
  return R"({"asset": {"version": "2.0"}, "scene": 0,
  "scenes": [{"nodes": [0, 1, 3]}],
  "nodes": [{"mesh": 0, "translation": [0, 0, -2]},
            {"mesh": 0, "translation": [3, 0, -2], "scale": [2, 2, 2], "children": [2]},
            {"mesh": 0, "translation": [0, 1, 0], "rotation": [0, 0, 0.7071068, 0.7071068]},
            {"mesh": 1, "translation": [-3, 0, -2]}],
  "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]},
             {"primitives": [{"attributes": {"POSITION": 0}, "indices": 2}]}],
  "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
                {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
                {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}],
  "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 12}],
  "buffers": [{"byteLength": 60, "uri": "data:application/octet-stream;base64,)" +
         b64 + R"("}]})";
}

TEST(Instances, GltfNodesSharingAMeshLoadAsInstances) {
  const std::string text = repeated_mesh_gltf();
  const Scene flat = load_gltf_from_memory(text, "repeat.gltf", ".");
  LoadOptions keep;
  keep.keep_instances = true;
  const Scene inst = load_gltf_from_memory(text, "repeat.gltf", ".", keep);
  EXPECT_FALSE(flat.has_instances());
  EXPECT_EQ(flat.num_triangles(), 5u);  // three triangles and a quad
  ASSERT_EQ(inst.meshes.size(), 1u);    // the shared triangle, stored once
  EXPECT_EQ(inst.meshes[0].num_triangles(), 1u);
  EXPECT_EQ(inst.instances.size(), 3u);
  EXPECT_EQ(inst.num_triangles(), 2u);  // the quad, used once, stays in the scene's own mesh
  const Scene again = inst.flattened();
  ASSERT_EQ(again.num_triangles(), 5u);
  // the same triangles as the flattened load (in another order: instances first)
  std::vector<Ray> rays;
  Pcg32 rng(3);
  for (int i = 0; i < 2000; ++i)
    rays.push_back(Ray{Vec3f(-4.f + 10.f * rng.next_float(), -1.f + 5.f * rng.next_float(), 3.f), 0.f, Vec3f(0.f, 0.f, -1.f), INFINITY});
  Tracer a(flat, cpu(AccelKind::Bvh)), b(inst, cpu(AccelKind::Bvh));
  std::vector<uint8_t> oa(rays.size()), ob(rays.size());
  a.any_hit(rays.data(), rays.size(), oa.data());
  b.any_hit_instances(rays.data(), rays.size(), ob.data(), InstanceArrays{});
  size_t differ = 0, hit = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    differ += oa[i] != ob[i];
    hit += oa[i];
  }
  EXPECT_GT(hit, 100u);
  EXPECT_LE(differ, 2u);  // rays through an edge may round to either side
  EXPECT_EQ(b.build_stats().details.find("two levels: 4 instances of 2 meshes"), 0u) << b.build_stats().details;
}

TEST(Instances, JsonMeshInstances) {
  const std::string dir = ::testing::TempDir() + "instances_json/";
  std::string cmd = "mkdir -p " + dir;
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  const std::string mesh = test::data_path("meshes/knot.ply");
  const std::string path = dir + "scene.json";
  std::ofstream(path) << R"({"meshes": [{"path": ")" << mesh << R"(", "instances": [
      {"transform": {"translate": [0, 0, 0]}},
      {"transform": {"translate": [3, 0, 0], "rotate": [30, 0, 1, 0], "scale": [1, 2, 1]}, "mask": 2},
      {"matrix": [1, 0, 0, 0, 0, 1, 0, 4, 0, 0, 1, 0, 0, 0, 0, 1]}]}],
    "spheres": [{"center": [0, -3, 0], "radius": 0.5}]})";
  LoadOptions keep;
  keep.keep_instances = true;
  const Scene inst = load_scene(path, keep);
  const uint32_t knot = load_scene(mesh).num_triangles();
  ASSERT_EQ(inst.meshes.size(), 1u);
  ASSERT_EQ(inst.instances.size(), 3u);
  EXPECT_EQ(inst.instances[1].mask, 2u);
  EXPECT_EQ(inst.num_spheres(), 1u);
  std::ofstream(dir + "masked.json") << R"({"meshes": [{"path": ")" << mesh << R"(", "instances": [{"mask": 2}]}]})";
  expect_error([&] { load_scene(dir + "masked.json"); }, {"masked.json", "meshes[0].instances[0].mask", "kept"});
  // without masks, the flattened load holds the same triangles as flattening the kept instances
  std::ofstream(dir + "plain.json") << R"({"meshes": [{"path": ")" << mesh << R"(", "instances": [
      {}, {"transform": {"translate": [3, 0, 0], "scale": [1, 2, 1]}}]}]})";
  const Scene flat = load_scene(dir + "plain.json");
  EXPECT_EQ(flat.num_triangles(), 2 * knot);
  const Scene kept = load_scene(dir + "plain.json", keep).flattened();
  ASSERT_EQ(kept.positions.size(), flat.positions.size());
  for (size_t i = 0; i < flat.positions.size(); ++i) ASSERT_EQ(kept.positions[i].x, flat.positions[i].x) << i;
  std::ofstream(dir + "singular.json") << R"({"meshes": [{"path": ")" << mesh
                                       << R"(", "instances": [{"transform": {"scale": [1, 0, 1]}}]}]})";
  expect_error([&] { load_scene(dir + "singular.json", keep); }, {"singular.json", "instances[0]", "not invertible"});
  std::ofstream(dir + "both.json") << R"({"meshes": [{"path": ")" << mesh
                                   << R"(", "transform": {"scale": [2, 2, 2]}, "instances": [{}]}]})";
  expect_error([&] { load_scene(dir + "both.json", keep); }, {"both.json", "per instance"});
}

TEST(Instances, TraceCommandWritesInstanceIds) {
  const std::string dir = ::testing::TempDir() + "instances_cli/";
  ASSERT_EQ(std::system(("mkdir -p " + dir).c_str()), 0);
  const std::string mesh = test::data_path("meshes/knot.ply");
  std::ofstream(dir + "s.json") << R"({"meshes": [{"path": ")" << mesh << R"(", "instances": [
      {}, {"transform": {"translate": [0, 0, -4]}, "mask": 2}]}]})";
  std::vector<Ray> rays;
  for (int i = 0; i < 64; ++i) rays.push_back(Ray{Vec3f(-1.f + i / 32.f, 0.05f, 6.f), 0.f, Vec3f(0.f, 0.f, -1.f), INFINITY});
  write_rays(dir + "r.rays", rays.data(), rays.size());
  const std::string cli = std::string(CUTRACE_CLI_PATH) + " trace " + dir + "s.json -q --device cpu --keep-instances --rays " +
                          dir + "r.rays -o " + dir + "h.hits --instance-ids " + dir + "i.u32";
  ASSERT_EQ(std::system(cli.c_str()), 0);
  LoadOptions keep;
  keep.keep_instances = true;
  Tracer t(load_scene(dir + "s.json", keep), cpu(AccelKind::Bvh));
  std::vector<Hit> want(rays.size());
  std::vector<uint32_t> ids(rays.size());
  t.closest_hit_instances(rays.data(), rays.size(), want.data(), InstanceArrays{nullptr, ids.data()});
  const std::vector<Hit> got = read_hits(dir + "h.hits");
  const std::string raw = read_file_string(dir + "i.u32");
  ASSERT_EQ(got.size(), rays.size());
  ASSERT_EQ(raw.size(), 4 * rays.size());
  size_t hits = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    uint32_t id;
    std::memcpy(&id, raw.data() + 4 * i, 4);
    EXPECT_EQ(id, ids[i]);
    EXPECT_EQ(got[i].prim, want[i].prim);
    hits += id == 0;
  }
  EXPECT_GT(hits, 0u);
  // mask 1 sees instance 0 only: no hit may come from instance 1
  ASSERT_EQ(std::system((cli + " --ray-mask 1").c_str()), 0);
  const std::string masked = read_file_string(dir + "i.u32");
  for (size_t i = 0; i < rays.size(); ++i) EXPECT_NE(masked[4 * i], 1) << i;
  EXPECT_NE(std::system((std::string(CUTRACE_CLI_PATH) + " trace " + dir + "s.json -q --rays " + dir + "r.rays -o " + dir +
                         "h.hits --instance-ids " + dir + "i.u32 2>/dev/null").c_str()),
            0);  // --instance-ids without --keep-instances
  // the multi-hit queries from the command line: the flattened scene's counts
  ASSERT_EQ(std::system((std::string(CUTRACE_CLI_PATH) + " trace " + dir + "s.json -q --device cpu --keep-instances --query count "
                         "--cull-back-faces --rays " + dir + "r.rays -o " + dir + "c.u32").c_str()),
            0);
  Tracer flat(load_scene(dir + "s.json", keep).flattened(), cpu(AccelKind::Bvh));
  std::vector<uint32_t> counts(rays.size());
  flat.count_hits(rays.data(), rays.size(), counts.data(), HitFilter{true});
  const std::string counted = read_file_string(dir + "c.u32");
  ASSERT_EQ(counted.size(), 4 * rays.size());
  uint64_t total = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    uint32_t c;
    std::memcpy(&c, counted.data() + 4 * i, 4);
    EXPECT_EQ(c, counts[i]) << "ray " << i;
    total += c;
  }
  EXPECT_GT(total, 0u);
}

}  // namespace
