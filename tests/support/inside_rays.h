#pragma once
// Reproducible rays from inside a ball, shared by the watertightness tests (tests/unit) and the
// verify suite (tests/verify).
#include <cmath>
#include <ostream>

#include "cutrace/core/ray.h"
#include "cutrace/core/rng.h"

namespace cutrace::test {

/// Uniform unit vector (rejection sampling in the unit ball).
inline Vec3f random_unit(Pcg32& rng) {
  for (;;) {
    const Vec3f v(2.f * rng.next_float() - 1.f, 2.f * rng.next_float() - 1.f, 2.f * rng.next_float() - 1.f);
    const float l2 = dot(v, v);
    if (l2 > 1e-4f && l2 <= 1.f) return v * (1.f / std::sqrt(l2));
  }
}

/// Ray `i` of a reproducible set: origin uniform in the ball of radius 0.9 about `center`, direction
/// uniform (independent of how the set is split over threads).
inline Ray inside_ray(Vec3f center, uint32_t i) {
  Pcg32 rng(i, 7);
  Vec3f p;
  do p = Vec3f(2.f * rng.next_float() - 1.f, 2.f * rng.next_float() - 1.f, 2.f * rng.next_float() - 1.f);
  while (dot(p, p) > 1.f);
  return Ray{center + p * 0.9f, 0.f, random_unit(rng), INFINITY};
}

/// Where the closed test meshes are centred: the origin, and far from it (where float spacing is
/// coarse and a non-watertight test leaks).
struct Centre {
  const char* name;
  Vec3f center;
};
inline const Centre kCentres[] = {{"origin", Vec3f(0.f, 0.f, 0.f)}, {"far", Vec3f(148376.f, 1234.f, -223423.f)}};
inline void PrintTo(const Centre& c, std::ostream* os) { *os << c.name; }

}  // namespace cutrace::test
