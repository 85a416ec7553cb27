#include "oracle_rays.h"

#include <algorithm>
#include <cmath>

#include "cutrace/core/rng.h"

namespace cutrace::test {

std::vector<Ray> oracle_rays(const Scene& s, size_t n, uint64_t seed) {
  std::vector<Ray> rays;
  rays.reserve(n);
  Pcg32 rng(seed);
  auto u = [&] { return rng.next_float(); };
  auto r = [&] { return rng.next_float() * 2.f - 1.f; };
  const Aabb b = s.bounds();
  const Vec3f c = b.center();
  const float diag = std::max(length(b.extent()), 1e-3f);
  auto outside = [&] { return c + normalize(Vec3f(r(), r(), r()) + Vec3f(1e-3f)) * diag; };
  auto inside = [&] { return b.lo + b.extent() * Vec3f(u(), u(), u()); };
  const uint32_t ntri = s.num_triangles();
  auto vertex = [&](uint32_t t, int k) { return s.positions[s.indices[3 * t + k]]; };
  while (rays.size() < n) {
    const uint32_t kind = rng.next_u32() % 6;
    Ray ray{Vec3f(), 0.f, Vec3f(0.f, 0.f, 1.f), INFINITY};
    if (kind <= 1 || ntri == 0) {  // random, through the bounds
      ray.org = outside();
      ray.dir = normalize(inside() - ray.org);
    } else if (kind <= 3) {  // at a vertex or an edge midpoint, sometimes along an axis
      const uint32_t t = rng.next_u32() % ntri;
      const int k = int(rng.next_u32() % 3);
      const Vec3f target = (rng.next_u32() & 1) ? vertex(t, k) : (vertex(t, k) + vertex(t, (k + 1) % 3)) * 0.5f;
      if (rng.next_u32() % 3 == 0) {
        const int axis = int(rng.next_u32() % 3);
        Vec3f d;
        d[axis] = (rng.next_u32() & 1) ? 1.f : -1.f;
        ray.dir = d;
        ray.org = target - d * diag;
      } else {
        ray.org = outside();
        ray.dir = normalize(target - ray.org);
      }
    } else if (kind == 4) {  // grazing: inside a triangle's plane, through its centroid
      const uint32_t t = rng.next_u32() % ntri;
      const Vec3f v0 = vertex(t, 0), v1 = vertex(t, 1), v2 = vertex(t, 2);
      const Vec3f e = v1 - v0;
      const Vec3f cen = (v0 + v1 + v2) / 3.f;
      ray.dir = length(e) > 0.f ? normalize(e + (v2 - v0) * (0.3f * r())) : Vec3f(1.f, 0.f, 0.f);
      ray.org = cen - ray.dir * diag;
    } else {  // from inside, random direction, sometimes with zero components
      ray.org = inside();
      Vec3f d(r(), r(), r());
      if (rng.next_u32() & 1) d[int(rng.next_u32() % 3)] = 0.f;
      if (!(length(d) > 0.f)) d = Vec3f(0.f, 1.f, 0.f);
      ray.dir = normalize(d);
    }
    if (rng.next_u32() % 8 == 0) ray.tmax = diag * u();
    rays.push_back(ray);
  }
  return rays;
}

}  // namespace cutrace::test
