#pragma once
// Settings and helpers of the verify suite (in the spirit of Embree's verify): sizes from
// CUTRACE_VERIFY_SCALE ("ci", the default, or "full"), backends from CUTRACE_VERIFY_DEVICES
// ("cpu", the default, or a comma list such as "cpu,cuda"), every structure on every backend.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "cutrace/accel/structures.h"
#include "cutrace/builders/builder.h"
#include "cutrace/core/error.h"
#include "cutrace/scene/scene.h"
#include "cutrace/trace/tracer.h"
#include "reference.h"

namespace cutrace::verify {

/// Whether the suite runs at CI sizes or at the full sizes (CUTRACE_VERIFY_SCALE).
inline bool full_scale() {
  const char* env = std::getenv("CUTRACE_VERIFY_SCALE");
  return env && std::string(env) == "full";
}

/// `ci` at CI scale, `full` at full scale.
inline size_t sized(size_t ci, size_t full) { return full_scale() ? full : ci; }

/// The backends CUTRACE_VERIFY_DEVICES asks for, in order; throws cutrace::Error on an unknown name.
inline std::vector<DeviceKind> requested_devices() {
  const char* env = std::getenv("CUTRACE_VERIFY_DEVICES");
  std::stringstream list(env && *env ? env : "cpu");
  std::vector<DeviceKind> out;
  for (std::string name; std::getline(list, name, ',');)
    if (!name.empty()) out.push_back(parse_device(name));
  return out;
}

/// The requested backends that can run here: CUDA only when a device is usable (that a requested
/// CUDA device is missing is the failure of VerifySettings.RequestedDevicesAreUsable).
inline std::vector<DeviceKind> devices() {
  std::vector<DeviceKind> out;
  for (DeviceKind d : requested_devices())
    if (d == DeviceKind::Cpu || cuda_available()) out.push_back(d);
  return out;
}

/// Every acceleration structure, brute force first (the table of accel/structures.h).
inline const std::vector<AccelKind> kAllStructures = structure_kinds();
/// The structures other than brute force (for scenes too large to brute-force at CI size).
inline const std::vector<AccelKind> kStructures = structure_kinds(/*with_brute=*/false);

/// Records `key = value` as a test property and prints it.
inline void report(const std::string& key, const std::string& value) {
  ::testing::Test::RecordProperty(key, value);
  std::printf("[ verify   ] %s = %s\n", key.c_str(), value.c_str());
  std::fflush(stdout);
}

/// "cpu/bvh" etc.
inline std::string label(DeviceKind d, AccelKind a) { return std::string(to_string(d)) + "/" + to_string(a); }

/// Runs body(tracer, label) for every usable requested backend and every structure of `kinds`; a
/// structure that fails to build is reported and left out.
template <class Kinds, class F>
void for_each_tracer(const Scene& scene, const Kinds& kinds, F&& body, const BuildOptions& build = {}) {
  for (DeviceKind d : devices())
    for (AccelKind a : kinds) {
      TraceOptions opt;
      opt.device = d;
      opt.accel = a;
      opt.build = build;
      std::unique_ptr<Tracer> tracer;
      try {
        tracer = std::make_unique<Tracer>(scene, opt);
      } catch (const Error& e) {
        report(label(d, a) + "_build_failed", e.what());
        continue;
      }
      body(*tracer, label(d, a));
    }
}

/// Closest hits and any-hit answers of `rays` in one call (the support library's).
using test::closest;
using test::occluded;

/// Bitwise equality of two hits (t, prim, u, v).
inline bool identical(const Hit& a, const Hit& b) { return std::memcmp(&a, &b, sizeof(Hit)) == 0; }

/// Whether every edge of the mesh (vertices welded by exact position, zero-area triangles left out)
/// is used exactly once in each direction: the mesh is closed, manifold and consistently wound.
inline bool is_closed_manifold(const Scene& s) {
  std::map<std::tuple<float, float, float>, uint32_t> weld;
  std::vector<uint32_t> id(s.positions.size());
  for (size_t i = 0; i < s.positions.size(); ++i) {
    const Vec3f p = s.positions[i];
    id[i] = weld.emplace(std::make_tuple(p.x, p.y, p.z), uint32_t(weld.size())).first->second;
  }
  std::map<std::pair<uint32_t, uint32_t>, int> directed;
  for (size_t t = 0; t + 2 < s.indices.size(); t += 3) {
    const uint32_t v[3] = {id[s.indices[t]], id[s.indices[t + 1]], id[s.indices[t + 2]]};
    if (v[0] == v[1] || v[1] == v[2] || v[0] == v[2]) continue;
    for (int k = 0; k < 3; ++k) ++directed[{v[k], v[(k + 1) % 3]}];
  }
  for (const auto& [edge, n] : directed) {
    const auto back = directed.find({edge.second, edge.first});
    if (n != 1 || back == directed.end() || back->second != 1) return false;
  }
  return !directed.empty();
}

}  // namespace cutrace::verify
