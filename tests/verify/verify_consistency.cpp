// Verify 2 — query consistency (Embree verify's matrix): on every structure and backend, any hit
// agrees with closest hit, and results are bit-identical whatever the batch size, the ray order,
// the position of the batch inside a larger array, and whether traversal statistics are counted.
#include <algorithm>
#include <numeric>
#include <random>

#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "oracle_rays.h"
#include "test_util.h"
#include "verify_common.h"

namespace cutrace::verify {
namespace {

/// Triangles (a loaded mesh of tests/data, a torus) and spheres in one scene.
Scene consistency_scene() {
  Scene s = load_scene(test::data_path("meshes/knot.ply"));
  const Aabb b = s.bounds();
  s.append(make_torus(b.center(), 0.4f * length(b.extent()), 0.05f * length(b.extent()), 48, 16));
  for (int i = 0; i < 8; ++i) {
    s.spheres.push_back({b.lo + b.extent() * (float(i) / 8.f), 0.05f * length(b.extent())});
    s.sphere_material.push_back(0);
  }
  return s;
}

/// Counts of hits of `got` not bit-identical to `ref`.
size_t differences(const std::vector<Hit>& got, const std::vector<Hit>& ref) {
  size_t n = 0;
  for (size_t i = 0; i < ref.size(); ++i) n += !identical(got[i], ref[i]);
  return n;
}

TEST(VerifyConsistency, QueriesAgreeWhateverTheBatching) {
  const Scene scene = consistency_scene();
  const std::vector<Ray> rays = test::oracle_rays(scene, sized(20000, 1000000), 0xBEEF);
  const size_t n = rays.size();
  std::vector<size_t> shuffled(n);
  std::iota(shuffled.begin(), shuffled.end(), size_t(0));
  std::shuffle(shuffled.begin(), shuffled.end(), std::mt19937_64(42));
  for_each_tracer(scene, kAllStructures, [&](Tracer& tracer, const std::string& who) {
    const bool slow = tracer.options().accel == AccelKind::Brute && tracer.options().device == DeviceKind::Cpu;
    const std::vector<Ray> r(rays.begin(), rays.begin() + (slow ? std::min<size_t>(n, 4000) : n));
    const size_t m = r.size();
    const std::vector<Hit> ref = closest(tracer, r);
    const std::vector<uint8_t> occ = occluded(tracer, r);

    // any hit == closest hit exists within [tmin, tmax]
    size_t disagree = 0;
    for (size_t i = 0; i < m; ++i)
      disagree += occ[i] != uint8_t(ref[i].valid() && ref[i].t >= r[i].tmin && ref[i].t <= r[i].tmax);
    EXPECT_EQ(disagree, 0u) << who << ": any hit disagrees with closest hit";

    // batch sizes
    for (size_t batch : {size_t(1), size_t(7), size_t(64)}) {
      std::vector<Hit> hits(m);
      std::vector<uint8_t> o(m);
      const size_t limit = std::min(m, batch * 64);  // 64 calls each: a prefix
      for (size_t i = 0; i < limit; i += batch) {
        const size_t k = std::min(batch, limit - i);
        tracer.closest_hit(r.data() + i, k, hits.data() + i);
        tracer.any_hit(r.data() + i, k, o.data() + i);
      }
      hits.resize(limit);
      o.resize(limit);
      EXPECT_EQ(differences(hits, std::vector<Hit>(ref.begin(), ref.begin() + limit)), 0u) << who << " batch " << batch;
      EXPECT_TRUE(std::equal(o.begin(), o.end(), occ.begin())) << who << " any hit, batch " << batch;
    }

    // reversed and shuffled order
    for (int order = 0; order < 2; ++order) {
      std::vector<size_t> perm(m);
      if (order == 0) {
        for (size_t i = 0; i < m; ++i) perm[i] = m - 1 - i;
      } else {
        perm.clear();
        for (size_t i : shuffled)
          if (i < m) perm.push_back(i);
      }
      std::vector<Ray> pr(m);
      for (size_t i = 0; i < m; ++i) pr[i] = r[perm[i]];
      const std::vector<Hit> ph = closest(tracer, pr);
      const std::vector<uint8_t> po = occluded(tracer, pr);
      std::vector<Hit> back(m);
      size_t bad_occ = 0;
      for (size_t i = 0; i < m; ++i) {
        back[perm[i]] = ph[i];
        bad_occ += po[i] != occ[perm[i]];
      }
      EXPECT_EQ(differences(back, ref), 0u) << who << (order ? " shuffled" : " reversed");
      EXPECT_EQ(bad_occ, 0u) << who << (order ? " shuffled" : " reversed") << " any hit";
    }

    // the batch inside a larger array, at odd offsets (Ray and Hit need only float alignment, so
    // the batch starts off any 16- or 32-byte boundary); the guards around it stay untouched
    const Hit guard{-1.f, 12345u, 7.f, 7.f};
    for (size_t offset : {size_t(1), size_t(3), size_t(17)}) {
      std::vector<Ray> big(m + 2 * offset + 5);
      std::copy(r.begin(), r.end(), big.begin() + offset);
      std::vector<Hit> hits(big.size(), guard);
      std::vector<uint8_t> o(big.size(), 0xAB);
      const size_t half = m / 2;  // two sub-range calls
      tracer.closest_hit(big.data() + offset, half, hits.data() + offset);
      tracer.closest_hit(big.data() + offset + half, m - half, hits.data() + offset + half);
      tracer.any_hit(big.data() + offset, m, o.data() + offset);
      EXPECT_EQ(differences(std::vector<Hit>(hits.begin() + offset, hits.begin() + offset + m), ref), 0u)
          << who << " offset " << offset;
      EXPECT_TRUE(std::equal(occ.begin(), occ.end(), o.begin() + offset)) << who << " offset " << offset;
      size_t touched = 0;
      for (size_t i = 0; i < big.size(); ++i)
        if (i < offset || i >= offset + m) touched += !identical(hits[i], guard) || o[i] != 0xAB;
      EXPECT_EQ(touched, 0u) << who << ": wrote outside the batch";
    }

    // counting traversal statistics changes nothing
    std::vector<Hit> counted(m);
    std::vector<TraversalStats> stats(m);
    tracer.closest_hit(r.data(), m, counted.data(), stats.data());
    EXPECT_EQ(differences(counted, ref), 0u) << who << " with statistics";
    report("consistency_" + who, std::to_string(m) + " rays, " + std::to_string(disagree) + " any/closest disagreements");
  });
}

}  // namespace
}  // namespace cutrace::verify
