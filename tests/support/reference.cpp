#include "reference.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace cutrace::test {

std::vector<Hit> closest(Tracer& tracer, const std::vector<Ray>& rays) {
  std::vector<Hit> hits(rays.size(), Hit{-1.f, 123u, 0.f, 0.f});
  tracer.closest_hit(rays.data(), rays.size(), hits.data());
  return hits;
}

std::vector<uint8_t> occluded(Tracer& tracer, const std::vector<Ray>& rays) {
  std::vector<uint8_t> occ(rays.size(), 9);
  tracer.any_hit(rays.data(), rays.size(), occ.data());
  return occ;
}

Answers answers(Tracer& tracer, const std::vector<Ray>& rays) { return Answers{closest(tracer, rays), occluded(tracer, rays)}; }

Answers brute_force_reference(const Scene& scene, const std::vector<Ray>& rays, DeviceKind device) {
  TraceOptions opt;
  opt.device = device;
  Tracer brute(scene, opt);
  return answers(brute, rays);
}

bool same_closest_hit(const Hit& a, const Hit& ref) {
  if (!a.valid() || !ref.valid()) return a.prim == ref.prim;
  const float tol = std::max(std::fabs(ref.t), 1e-30f);
  return std::fabs(a.t - ref.t) <= (a.prim == ref.prim ? 1e-5f : 1e-4f) * tol;
}

Mismatches count_mismatches(const std::vector<Hit>& got, const std::vector<Hit>& ref, const std::vector<Ray>& rays) {
  Mismatches m;
  if (got.size() != ref.size() || ref.size() != rays.size()) {
    m.closest = std::max(got.size(), ref.size());
    m.first = "answer counts differ: " + std::to_string(got.size()) + " vs reference " + std::to_string(ref.size()) +
              " for " + std::to_string(rays.size()) + " rays";
    return m;
  }
  for (size_t i = 0; i < rays.size(); ++i) {
    if (same_closest_hit(got[i], ref[i])) continue;
    if (m.closest++ == 0) {
      const Ray& r = rays[i];
      std::ostringstream os;
      os.precision(9);
      os << "ray " << i << " (org " << r.org.x << ", " << r.org.y << ", " << r.org.z << " dir " << r.dir.x << ", "
         << r.dir.y << ", " << r.dir.z << " tmin " << r.tmin << " tmax " << r.tmax << "): prim " << got[i].prim
         << " t " << got[i].t << " vs reference prim " << ref[i].prim << " t " << ref[i].t;
      m.first = os.str();
    }
  }
  return m;
}

Mismatches count_mismatches(const Answers& got, const Answers& ref, const std::vector<Ray>& rays) {
  Mismatches m = count_mismatches(got.hits, ref.hits, rays);
  if (got.occluded.size() != ref.occluded.size()) {
    m.any = std::max(got.occluded.size(), ref.occluded.size());
    return m;
  }
  for (size_t i = 0; i < ref.occluded.size(); ++i) m.any += got.occluded[i] != ref.occluded[i];
  return m;
}

namespace {
::testing::AssertionResult verdict(const Mismatches& m, size_t rays) {
  if (m.none()) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << m.closest << " closest hits and " << m.any << " any-hit answers of " << rays
                                       << " rays differ from the reference; first: " << m.first;
}
}  // namespace

::testing::AssertionResult matches(const Answers& got, const Answers& ref, const std::vector<Ray>& rays) {
  return verdict(count_mismatches(got, ref, rays), rays.size());
}
::testing::AssertionResult matches(const std::vector<Hit>& got, const std::vector<Hit>& ref, const std::vector<Ray>& rays) {
  return verdict(count_mismatches(got, ref, rays), rays.size());
}

}  // namespace cutrace::test
