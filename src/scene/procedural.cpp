// Procedural meshes: UV sphere, icosphere, torus, quad grid. Vertices are shared wherever the
// surface is continuous (seams, poles, subdivision midpoints), so the closed meshes are closed in
// the index sense: every edge belongs to exactly two triangles, with opposite directions.

#include "cutrace/scene/procedural.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "cutrace/core/error.h"
#include "cutrace/core/rng.h"

namespace cutrace {
namespace {

constexpr double kPi = 3.14159265358979323846;

/// Throws unless `vertices` and 3·`triangles` fit 32-bit indices.
/// (Counted in double so that the products of the callers' 32-bit arguments cannot overflow.)
void check_counts(const char* what, double vertices, double triangles) {
  constexpr double kMax = std::numeric_limits<uint32_t>::max();
  if (vertices > kMax || 3.0 * triangles > kMax)
    throw Error(std::string(what) + ": " + std::to_string(triangles) + " triangles exceed 32-bit indices");
}

/// center + offset, rounded once to float.
Vec3f place(Vec3f center, double ox, double oy, double oz) {
  return Vec3f(static_cast<float>(center.x + ox), static_cast<float>(center.y + oy),
               static_cast<float>(center.z + oz));
}

void add_triangle(std::vector<uint32_t>& idx, uint32_t a, uint32_t b, uint32_t c) {
  idx.insert(idx.end(), {a, b, c});
}

/// Two triangles of the quad a, b, c, d (counter-clockwise seen from outside).
void add_quad(std::vector<uint32_t>& idx, uint32_t a, uint32_t b, uint32_t c, uint32_t d) {
  add_triangle(idx, a, b, c);
  add_triangle(idx, a, c, d);
}

/// Wraps vertex and index arrays into a Scene with the one material "default".
Scene make_mesh(std::vector<Vec3f> positions, std::vector<uint32_t> indices) {
  Scene scene;
  scene.positions = std::move(positions);
  scene.indices = std::move(indices);
  const uint32_t m = scene.add_material("default", Material{});
  scene.tri_material.assign(scene.num_triangles(), m);
  return scene;
}

}  // namespace

Scene make_uv_sphere(Vec3f center, float radius, uint32_t rings, uint32_t segments, float jitter,
                     uint64_t seed) {
  if (rings < 2 || segments < 3)
    throw Error("make_uv_sphere: need rings >= 2 and segments >= 3, got " + std::to_string(rings) + " and " +
                std::to_string(segments));
  if (!(radius > 0.f)) throw Error("make_uv_sphere: radius must be positive");
  if (!(jitter >= 0.f && jitter < 1.f)) throw Error("make_uv_sphere: jitter must be in [0, 1)");
  check_counts("make_uv_sphere", 2.0 + double(rings - 1) * segments, 2.0 * segments * (rings - 1));
  const uint32_t nv = 2 + (rings - 1) * segments;

  // vertex 0 the north pole (+y), then rings 1..rings-1 of `segments` vertices, then the south pole
  Pcg32 rng(seed);
  std::vector<Vec3f> pos;
  pos.reserve(nv);
  auto push = [&](double x, double y, double z) {
    const double r = double(radius) * (1.0 + double(jitter) * (2.0 * rng.next_float() - 1.0));
    pos.push_back(place(center, r * x, r * y, r * z));
  };
  push(0.0, 1.0, 0.0);
  for (uint32_t i = 1; i < rings; ++i) {
    const double theta = kPi * i / rings;
    for (uint32_t j = 0; j < segments; ++j) {
      const double phi = 2.0 * kPi * j / segments;
      push(std::sin(theta) * std::cos(phi), std::cos(theta), std::sin(theta) * std::sin(phi));
    }
  }
  push(0.0, -1.0, 0.0);

  const uint32_t south = nv - 1;
  auto ring_vertex = [&](uint32_t i, uint32_t j) { return 1 + (i - 1) * segments + j % segments; };
  std::vector<uint32_t> idx;
  idx.reserve(6 * uint64_t(segments) * (rings - 1));
  for (uint32_t j = 0; j < segments; ++j) {
    add_triangle(idx, 0, ring_vertex(1, j + 1), ring_vertex(1, j));
    for (uint32_t i = 1; i + 1 < rings; ++i)
      add_quad(idx, ring_vertex(i, j), ring_vertex(i, j + 1), ring_vertex(i + 1, j + 1), ring_vertex(i + 1, j));
    add_triangle(idx, ring_vertex(rings - 1, j), ring_vertex(rings - 1, j + 1), south);
  }
  return make_mesh(std::move(pos), std::move(idx));
}

Scene make_icosphere(Vec3f center, float radius, uint32_t levels) {
  if (!(radius > 0.f)) throw Error("make_icosphere: radius must be positive");
  const double split = std::ldexp(1.0, 2 * static_cast<int>(std::min(levels, 64u)));  // 4^levels
  check_counts("make_icosphere", 10.0 * split + 2.0, 20.0 * split);

  // icosahedron: the cyclic permutations of (0, ±1, ±φ); faces are the vertex triples at mutual
  // distance 2 (the edge length), oriented outwards
  const double phi = 0.5 * (1.0 + std::sqrt(5.0));
  std::vector<double> unit;  // xyz per vertex, on the unit sphere
  const double norm = std::sqrt(1.0 + phi * phi);
  for (int axis = 0; axis < 3; ++axis)
    for (double s1 : {-1.0, 1.0})
      for (double s2 : {-phi, phi}) {
        double p[3];
        p[axis] = 0.0;
        p[(axis + 1) % 3] = s1;
        p[(axis + 2) % 3] = s2;
        unit.insert(unit.end(), {p[0] / norm, p[1] / norm, p[2] / norm});
      }
  auto at = [&](uint32_t v, int k) { return unit[3 * v + k]; };
  auto dist2 = [&](uint32_t a, uint32_t b) {
    double d = 0.0;
    for (int k = 0; k < 3; ++k) d += (at(a, k) - at(b, k)) * (at(a, k) - at(b, k));
    return d;
  };
  const double edge2 = 4.0 / (norm * norm);
  std::vector<uint32_t> idx;
  for (uint32_t a = 0; a < 12; ++a)
    for (uint32_t b = a + 1; b < 12; ++b)
      for (uint32_t c = b + 1; c < 12; ++c) {
        if (dist2(a, b) > 1.1 * edge2 || dist2(b, c) > 1.1 * edge2 || dist2(a, c) > 1.1 * edge2) continue;
        // orientation: (b - a) × (c - a) · (a + b + c) > 0 means outwards
        double e1[3], e2[3], s[3];
        for (int k = 0; k < 3; ++k) {
          e1[k] = at(b, k) - at(a, k);
          e2[k] = at(c, k) - at(a, k);
          s[k] = at(a, k) + at(b, k) + at(c, k);
        }
        const double vol = (e1[1] * e2[2] - e1[2] * e2[1]) * s[0] + (e1[2] * e2[0] - e1[0] * e2[2]) * s[1] +
                           (e1[0] * e2[1] - e1[1] * e2[0]) * s[2];
        if (vol > 0.0)
          add_triangle(idx, a, b, c);
        else
          add_triangle(idx, a, c, b);
      }

  // subdivision: each triangle into four; an edge's midpoint is created once and shared
  for (uint32_t level = 0; level < levels; ++level) {
    std::unordered_map<uint64_t, uint32_t> midpoint;
    auto mid = [&](uint32_t a, uint32_t b) {
      const uint64_t key = a < b ? (uint64_t(a) << 32 | b) : (uint64_t(b) << 32 | a);
      auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      double m[3], len = 0.0;
      for (int k = 0; k < 3; ++k) {
        m[k] = at(a, k) + at(b, k);
        len += m[k] * m[k];
      }
      len = std::sqrt(len);
      const uint32_t v = static_cast<uint32_t>(unit.size() / 3);
      unit.insert(unit.end(), {m[0] / len, m[1] / len, m[2] / len});
      midpoint.emplace(key, v);
      return v;
    };
    std::vector<uint32_t> next;
    next.reserve(4 * idx.size());
    for (size_t t = 0; t < idx.size(); t += 3) {
      const uint32_t a = idx[t], b = idx[t + 1], c = idx[t + 2];
      const uint32_t ab = mid(a, b), bc = mid(b, c), ca = mid(c, a);
      add_triangle(next, a, ab, ca);
      add_triangle(next, b, bc, ab);
      add_triangle(next, c, ca, bc);
      add_triangle(next, ab, bc, ca);
    }
    idx = std::move(next);
  }

  std::vector<Vec3f> pos(unit.size() / 3);
  for (size_t v = 0; v < pos.size(); ++v)
    pos[v] = place(center, radius * unit[3 * v], radius * unit[3 * v + 1], radius * unit[3 * v + 2]);
  return make_mesh(std::move(pos), std::move(idx));
}

Scene make_torus(Vec3f center, float major_radius, float minor_radius, uint32_t major_segments,
                 uint32_t minor_segments) {
  if (major_segments < 3 || minor_segments < 3) throw Error("make_torus: need at least 3 segments each way");
  if (!(minor_radius > 0.f && major_radius > minor_radius))
    throw Error("make_torus: need major_radius > minor_radius > 0");
  check_counts("make_torus", double(major_segments) * minor_segments, 2.0 * major_segments * minor_segments);
  const uint32_t nv = major_segments * minor_segments;

  // vertex (i, j): angle 2πi/major about y, angle 2πj/minor about the tube's centre line
  std::vector<Vec3f> pos;
  pos.reserve(nv);
  for (uint32_t i = 0; i < major_segments; ++i) {
    const double phi = 2.0 * kPi * i / major_segments;
    for (uint32_t j = 0; j < minor_segments; ++j) {
      const double theta = 2.0 * kPi * j / minor_segments;
      const double ring = major_radius + minor_radius * std::cos(theta);
      pos.push_back(place(center, ring * std::cos(phi), minor_radius * std::sin(theta), ring * std::sin(phi)));
    }
  }
  auto vertex = [&](uint32_t i, uint32_t j) { return (i % major_segments) * minor_segments + j % minor_segments; };
  std::vector<uint32_t> idx;
  idx.reserve(6 * nv);
  for (uint32_t i = 0; i < major_segments; ++i)
    for (uint32_t j = 0; j < minor_segments; ++j)
      add_quad(idx, vertex(i, j), vertex(i, j + 1), vertex(i + 1, j + 1), vertex(i + 1, j));
  return make_mesh(std::move(pos), std::move(idx));
}

Scene make_quad_grid(uint32_t n, float size) {
  if (n < 1) throw Error("make_quad_grid: need n >= 1");
  if (!(size > 0.f)) throw Error("make_quad_grid: size must be positive");
  check_counts("make_quad_grid", (n + 1.0) * (n + 1.0), 2.0 * n * n);
  const uint32_t nv = (n + 1) * (n + 1);

  // vertex (i, j) at (size·i/n, size·j/n, 0)
  std::vector<Vec3f> pos;
  pos.reserve(nv);
  for (uint32_t j = 0; j <= n; ++j)
    for (uint32_t i = 0; i <= n; ++i)
      pos.push_back(place(Vec3f(), double(size) * i / n, double(size) * j / n, 0.0));
  auto vertex = [&](uint32_t i, uint32_t j) { return j * (n + 1) + i; };
  std::vector<uint32_t> idx;
  idx.reserve(6 * uint64_t(n) * n);
  for (uint32_t j = 0; j < n; ++j)
    for (uint32_t i = 0; i < n; ++i)
      add_quad(idx, vertex(i, j), vertex(i + 1, j), vertex(i + 1, j + 1), vertex(i, j + 1));
  return make_mesh(std::move(pos), std::move(idx));
}

Scene make_instance_grid(const Scene& mesh, uint32_t count, uint64_t seed) {
  if (mesh.num_triangles() == 0 || mesh.num_spheres() != 0 || mesh.has_instances())
    throw Error("instance grid: the mesh must hold triangles only (no spheres, no instances)");
  if (count == 0) throw Error("instance grid: at least one instance");
  Scene out;
  out.meshes.push_back(mesh);
  Scene& m = out.meshes.back();
  m.lights.clear();
  m.spot_lights.clear();
  m.directional_lights.clear();
  m.camera.reset();
  const Aabb b = mesh.bounds();
  const Vec3f c = b.center();
  const double diag = double(length(b.extent()));
  const uint32_t side = uint32_t(std::ceil(std::sqrt(double(count))));
  Pcg32 rng(seed);
  auto unit = [&] { return 2.0 * double(rng.next_float()) - 1.0; };
  for (uint32_t i = 0; i < count; ++i) {
    double axis[3] = {unit(), unit(), unit() + 1e-3};
    const double len = std::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    for (double& a : axis) a /= len;
    const double angle = 3.141592653589793 * unit(), co = std::cos(angle), si = std::sin(angle), k = 1.0 - co;
    const double x = axis[0], y = axis[1], z = axis[2];
    const double r[3][3] = {{co + x * x * k, x * y * k - z * si, x * z * k + y * si},
                            {y * x * k + z * si, co + y * y * k, y * z * k - x * si},
                            {z * x * k - y * si, z * y * k + x * si, co + z * z * k}};
    const double scale = 1.0 + 0.2 * unit();
    const double at[3] = {0.6 * diag * double(i % side), 0.6 * diag * double(i / side), 0.25 * diag * unit()};
    // about the mesh's centre: p ↦ at + s·R·(p − c)
    Instance in;
    for (int row = 0; row < 3; ++row) {
      double shift = at[row];
      for (int col = 0; col < 3; ++col) {
        in.transform.m[row][col] = float(scale * r[row][col]);
        shift -= scale * r[row][col] * double(c[col]);
      }
      in.transform.m[row][3] = float(shift);
    }
    out.instances.push_back(in);
  }
  return out;
}

}  // namespace cutrace
