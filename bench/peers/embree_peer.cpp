// embree_peer — Intel Embree 3 (the system's libembree, never a copy in this repository) measured
// on exactly cutrace's rays: the scene through cutrace's loader, the rays from a raw `.rays` file
// (docs/raw_rays.md, e.g. written by `cutrace bench --save-rays`), traced on N std::threads over
// tiles of rays with single-ray, packet or stream queries, validated against cutrace's answers
// to the same rays, and recorded as `cutrace bench` records (accel "embree").
//
//   embree_peer SCENE --rays DIR/conference-primary.rays --reference DIR/conference-primary-bvh.hits
//               --results embree.jsonl --threads 16 --width 1920 --height 1080
#include <embree3/rtcore.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fcntl.h>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include "cli_util.h"  // apps/cli: split_list, utc_now, median
#include "cutrace/core/error.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/trace/ray_io.h"
#include "cutrace/trace/tracer.h"
#include "cutrace/core/parallel.h"

#ifndef CUTRACE_GIT_COMMIT
#define CUTRACE_GIT_COMMIT "unknown"
#endif

namespace {

using namespace cutrace;
using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// ---- Embree device and scene ------------------------------------------------------------------

/// Bytes the device holds, from Embree's memory monitor (called concurrently by build threads).
struct MemoryMonitor {
  std::atomic<int64_t> bytes{0}, peak{0};
  static bool callback(void* self, ssize_t delta, bool /*post*/) {
    auto* m = static_cast<MemoryMonitor*>(self);
    const int64_t now = m->bytes.fetch_add(delta) + delta;
    for (int64_t p = m->peak.load(); now > p && !m->peak.compare_exchange_weak(p, now);) {
    }
    return true;
  }
};

void on_embree_error(void*, RTCError code, const char* what) {
  std::fprintf(stderr, "embree_peer: Embree error %d: %s\n", int(code), what ? what : "");
}

class EmbreeDevice {
 public:
  explicit EmbreeDevice(unsigned threads) {
    const std::string config = "threads=" + std::to_string(threads);
    device_ = rtcNewDevice(config.c_str());
    if (!device_) throw Error("Embree: rtcNewDevice(\"" + config + "\") failed (error " + std::to_string(int(rtcGetDeviceError(nullptr))) + ")");
    rtcSetDeviceErrorFunction(device_, on_embree_error, nullptr);
    rtcSetDeviceMemoryMonitorFunction(device_, MemoryMonitor::callback, &memory_);
  }
  ~EmbreeDevice() { rtcReleaseDevice(device_); }
  EmbreeDevice(const EmbreeDevice&) = delete;
  EmbreeDevice& operator=(const EmbreeDevice&) = delete;

  RTCDevice get() const { return device_; }
  MemoryMonitor& memory() { return memory_; }
  ssize_t property(RTCDeviceProperty p) const { return rtcGetDeviceProperty(device_, p); }
  std::string version() const {
    const ssize_t v = property(RTC_DEVICE_PROPERTY_VERSION);  // 31305 = 3.13.5
    return std::to_string(v / 10000) + "." + std::to_string(v / 100 % 100) + "." + std::to_string(v % 100);
  }
  void check(const char* what) const {
    const RTCError e = rtcGetDeviceError(device_);
    if (e != RTC_ERROR_NONE) throw Error(std::string("Embree: ") + what + " failed (error " + std::to_string(int(e)) + ")");
  }

 private:
  RTCDevice device_ = nullptr;
  MemoryMonitor memory_;
};

struct BuiltScene {
  RTCScene scene = nullptr;
  double build_ms = 0.0;
  int64_t bytes = 0, peak_bytes = 0;  ///< held after the build (buffers + BVH); peak during it
};

/// One triangle geometry holding the scene's triangles in id order, so Embree's primID is
/// cutrace's primitive id. Timed from geometry creation to the end of rtcCommitScene.
BuiltScene build_scene(EmbreeDevice& dev, const Scene& s, RTCBuildQuality quality, bool robust) {
  MemoryMonitor& mem = dev.memory();
  const int64_t before = mem.bytes.load();
  mem.peak = before;
  BuiltScene b;
  const auto t0 = Clock::now();
  b.scene = rtcNewScene(dev.get());
  rtcSetSceneBuildQuality(b.scene, quality);
  rtcSetSceneFlags(b.scene, robust ? RTC_SCENE_FLAG_ROBUST : RTC_SCENE_FLAG_NONE);
  RTCGeometry g = rtcNewGeometry(dev.get(), RTC_GEOMETRY_TYPE_TRIANGLE);
  rtcSetGeometryBuildQuality(g, quality);
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                                        s.positions.size()));
  auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                             3 * sizeof(unsigned), s.num_triangles()));
  dev.check("allocating the geometry buffers");
  for (size_t i = 0; i < s.positions.size(); ++i) {
    v[3 * i] = s.positions[i].x;
    v[3 * i + 1] = s.positions[i].y;
    v[3 * i + 2] = s.positions[i].z;
  }
  std::copy(s.indices.begin(), s.indices.end(), idx);
  rtcCommitGeometry(g);
  rtcAttachGeometry(b.scene, g);
  rtcReleaseGeometry(g);
  rtcCommitScene(b.scene);
  b.build_ms = ms_since(t0);
  dev.check("rtcCommitScene");
  b.bytes = mem.bytes.load() - before;
  b.peak_bytes = mem.peak.load() - before;
  return b;
}

// ---- queries ----------------------------------------------------------------------------------

enum class Api { Single, Packet4, Packet8, Packet16, Stream };

struct ApiInfo {
  Api api;
  const char* name;     ///< as given on the command line
  const char* closest;  ///< the Embree call, for the record
  const char* any;
};
constexpr ApiInfo kApis[] = {
    {Api::Single, "1", "rtcIntersect1", "rtcOccluded1"},
    {Api::Packet4, "4", "rtcIntersect4", "rtcOccluded4"},
    {Api::Packet8, "8", "rtcIntersect8", "rtcOccluded8"},
    {Api::Packet16, "16", "rtcIntersect16", "rtcOccluded16"},
    {Api::Stream, "1M", "rtcIntersect1M", "rtcOccluded1M"},
};
const ApiInfo& parse_api(const std::string& s) {
  for (const ApiInfo& a : kApis)
    if (s == a.name) return a;
  throw Error("--api: unknown '" + s + "' (choose 1, 4, 8, 16 or 1M)");
}

Hit to_hit(float tfar, unsigned geom, unsigned prim, float u, float v) {
  return geom == RTC_INVALID_GEOMETRY_ID ? miss_hit() : Hit{tfar, prim, u, v};
}

template <int N> struct Packet;
template <> struct Packet<4> {
  using RayHit = RTCRayHit4;
  static void intersect(const int* m, RTCScene s, RTCIntersectContext* c, RayHit* r) { rtcIntersect4(m, s, c, r); }
  static void occluded(const int* m, RTCScene s, RTCIntersectContext* c, RayHit* r) { rtcOccluded4(m, s, c, &r->ray); }
};
template <> struct Packet<8> {
  using RayHit = RTCRayHit8;
  static void intersect(const int* m, RTCScene s, RTCIntersectContext* c, RayHit* r) { rtcIntersect8(m, s, c, r); }
  static void occluded(const int* m, RTCScene s, RTCIntersectContext* c, RayHit* r) { rtcOccluded8(m, s, c, &r->ray); }
};
template <> struct Packet<16> {
  using RayHit = RTCRayHit16;
  static void intersect(const int* m, RTCScene s, RTCIntersectContext* c, RayHit* r) { rtcIntersect16(m, s, c, r); }
  static void occluded(const int* m, RTCScene s, RTCIntersectContext* c, RayHit* r) { rtcOccluded16(m, s, c, &r->ray); }
};

struct Query {
  RTCScene scene;
  RTCIntersectContextFlags flags;
  bool any_hit;
  const Ray* rays;
  Hit* hits;
  uint8_t* occ;
};

void fill_single(RTCRay& r, const Ray& x) {
  r.org_x = x.org.x, r.org_y = x.org.y, r.org_z = x.org.z, r.tnear = x.tmin;
  r.dir_x = x.dir.x, r.dir_y = x.dir.y, r.dir_z = x.dir.z, r.time = 0.f;
  r.tfar = x.tmax, r.mask = ~0u, r.id = 0, r.flags = 0;
}

/// Rays [b, e) one at a time (rtcIntersect1 / rtcOccluded1). Invalid rays (ray_is_valid, as
/// cutrace decides) are misses and are not handed to Embree.
void trace_single(const Query& q, size_t b, size_t e) {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = q.flags;
  for (size_t i = b; i < e; ++i) {
    const bool valid = ray_is_valid(q.rays[i]);
    RTCRayHit rh;
    fill_single(rh.ray, q.rays[i]);
    if (q.any_hit) {
      if (valid) rtcOccluded1(q.scene, &ctx, &rh.ray);
      q.occ[i] = valid && rh.ray.tfar == -INFINITY;
    } else {
      rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
      if (valid) rtcIntersect1(q.scene, &ctx, &rh);
      q.hits[i] = to_hit(rh.ray.tfar, rh.hit.geomID, rh.hit.primID, rh.hit.u, rh.hit.v);
    }
  }
}

/// Rays [b, e) in packets of N consecutive rays (the last one masked), invalid rays masked off.
template <int N>
void trace_packets(const Query& q, size_t b, size_t e) {
  using P = Packet<N>;
  alignas(64) typename P::RayHit rh;
  alignas(64) int mask[N];
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = q.flags;
  for (size_t p = b; p < e; p += N) {
    const size_t m = std::min<size_t>(N, e - p);
    for (size_t k = 0; k < size_t(N); ++k) {
      const Ray x = k < m ? q.rays[p + k] : Ray{Vec3f(0.f), 1.f, Vec3f(0.f, 0.f, 1.f), 0.f};
      mask[k] = k < m && ray_is_valid(x) ? -1 : 0;
      rh.ray.org_x[k] = x.org.x, rh.ray.org_y[k] = x.org.y, rh.ray.org_z[k] = x.org.z, rh.ray.tnear[k] = x.tmin;
      rh.ray.dir_x[k] = x.dir.x, rh.ray.dir_y[k] = x.dir.y, rh.ray.dir_z[k] = x.dir.z, rh.ray.time[k] = 0.f;
      rh.ray.tfar[k] = x.tmax, rh.ray.mask[k] = ~0u, rh.ray.id[k] = unsigned(k), rh.ray.flags[k] = 0;
      rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
    }
    if (q.any_hit) {
      P::occluded(mask, q.scene, &ctx, &rh);
      for (size_t k = 0; k < m; ++k) q.occ[p + k] = mask[k] && rh.ray.tfar[k] == -INFINITY;
    } else {
      P::intersect(mask, q.scene, &ctx, &rh);
      for (size_t k = 0; k < m; ++k)
        q.hits[p + k] = mask[k] ? to_hit(rh.ray.tfar[k], rh.hit.geomID[k], rh.hit.primID[k], rh.hit.u[k], rh.hit.v[k])
                                : miss_hit();
    }
  }
}

/// Rays [b, e) as one ray stream (rtcIntersect1M / rtcOccluded1M); invalid rays get tnear > tfar,
/// which Embree skips, and are reported as misses.
void trace_stream(const Query& q, size_t b, size_t e) {
  thread_local std::vector<RTCRayHit> rh;
  rh.resize(e - b);
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = q.flags;
  for (size_t i = b; i < e; ++i) {
    RTCRayHit& r = rh[i - b];
    fill_single(r.ray, q.rays[i]);
    if (!ray_is_valid(q.rays[i])) r.ray.tnear = 0.f, r.ray.tfar = -1.f;
    r.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  }
  if (q.any_hit) rtcOccluded1M(q.scene, &ctx, &rh[0].ray, unsigned(e - b), sizeof(RTCRayHit));
  else rtcIntersect1M(q.scene, &ctx, rh.data(), unsigned(e - b), sizeof(RTCRayHit));
  for (size_t i = b; i < e; ++i) {
    const RTCRayHit& r = rh[i - b];
    const bool valid = ray_is_valid(q.rays[i]);
    if (q.any_hit) q.occ[i] = valid && r.ray.tfar == -INFINITY;
    else q.hits[i] = valid ? to_hit(r.ray.tfar, r.hit.geomID, r.hit.primID, r.hit.u, r.hit.v) : miss_hit();
  }
}

/// One pass over all rays: tiles of `grain` rays from an atomic counter on `threads` std::threads
/// (cutrace's CPU backend's parallel_for and tile size, so both engines are scheduled alike).
double trace_all(Api api, const Query& q, size_t n, size_t grain, unsigned threads) {
  const auto t0 = Clock::now();
  parallel_for(n, grain, threads, [&](size_t b, size_t e) {
    switch (api) {
      case Api::Single: trace_single(q, b, e); break;
      case Api::Packet4: trace_packets<4>(q, b, e); break;
      case Api::Packet8: trace_packets<8>(q, b, e); break;
      case Api::Packet16: trace_packets<16>(q, b, e); break;
      case Api::Stream: trace_stream(q, b, e); break;
    }
  });
  return ms_since(t0);
}

// ---- validation against cutrace's answers ---------------------------------------------------

struct Agreement {
  size_t checked = 0, agree = 0;
  size_t t_mismatches = 0;         ///< both hit, t differs by more than the tolerance
  size_t t_same_prim = 0;          ///< of those, on the same primitive (grazing rays: ill-conditioned t)
  size_t hit_miss_mismatches = 0;  ///< one engine hits, the other misses (or occlusion differs)
  size_t prim_differences = 0;     ///< same t within the tolerance, another primitive (ties, shared edges)
  double rate() const { return checked ? double(agree) / double(checked) : 1.0; }
};

Agreement compare_hits(const std::vector<Hit>& got, const std::vector<Hit>& ref, float rel_tol) {
  Agreement a;
  a.checked = ref.size();
  for (size_t i = 0; i < ref.size(); ++i) {
    const Hit &g = got[i], &r = ref[i];
    if (g.valid() != r.valid()) {
      ++a.hit_miss_mismatches;
    } else if (!r.valid()) {
      ++a.agree;
    } else if (std::fabs(g.t - r.t) > rel_tol * std::fabs(r.t)) {
      ++a.t_mismatches;
      a.t_same_prim += g.prim == r.prim;
    } else {
      ++a.agree;
      a.prim_differences += g.prim != r.prim;
    }
  }
  return a;
}

Agreement compare_occlusion(const std::vector<uint8_t>& got, const std::vector<uint8_t>& ref) {
  Agreement a;
  a.checked = ref.size();
  for (size_t i = 0; i < ref.size(); ++i) {
    if (got[i] == ref[i]) ++a.agree;
    else ++a.hit_miss_mismatches;
  }
  return a;
}

/// Appends the records to `path` in one write (O_APPEND), so concurrent or repeated runs add whole lines.
void append_records(const std::string& path, const std::vector<nlohmann::json>& recs) {
  std::string text;
  for (const auto& r : recs) text += r.dump() + "\n";
  const fs::path p(path);
  if (p.has_parent_path()) fs::create_directories(p.parent_path());
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0666);
  if (fd < 0) throw Error(path + ": cannot open for appending");
  const ssize_t w = ::write(fd, text.data(), text.size());
  ::close(fd);
  if (w != ssize_t(text.size())) throw Error(path + ": cannot append the records");
}

struct Options {
  std::string scene, rays, reference, out, results, scene_name, kind, commit = CUTRACE_GIT_COMMIT;
  std::string qualities = "high,medium", apis = "1,8,16,1M", robust = "on", coherent = "auto";
  unsigned threads = 0;
  uint32_t width = 0, height = 0;
  int runs = 10, warmup = 2;
  size_t grain = 64;
  double min_agreement = 0.999;
  float rel_tol = 1e-4f;
  bool any_hit = false;
};

int run(Options o) {
  if (o.runs < 1) throw Error("--runs must be at least 1");
  // <scene>-<kind>.rays names the scene and the kind unless told otherwise
  const std::string stem = fs::path(o.rays).stem().string();
  const size_t dash = stem.rfind('-');
  if (o.scene_name.empty()) o.scene_name = dash == std::string::npos ? stem : stem.substr(0, dash);
  if (o.kind.empty()) o.kind = dash == std::string::npos ? "unknown" : stem.substr(dash + 1);
  if (o.kind == "shadow" || o.kind == "ao") o.any_hit = true;
  const bool robust = o.robust == "on";
  if (!robust && o.robust != "off") throw Error("--robust: choose on or off");
  const bool coherent = o.coherent == "auto" ? o.kind == "primary" : o.coherent == "on";
  std::vector<std::pair<std::string, RTCBuildQuality>> qualities;
  for (const auto& q : split_list(o.qualities)) {
    if (q == "high") qualities.push_back({q, RTC_BUILD_QUALITY_HIGH});
    else if (q == "medium") qualities.push_back({q, RTC_BUILD_QUALITY_MEDIUM});
    else if (q == "low") qualities.push_back({q, RTC_BUILD_QUALITY_LOW});
    else throw Error("--quality: unknown '" + q + "' (choose high, medium, low)");
  }
  std::vector<ApiInfo> apis;
  for (const auto& a : split_list(o.apis)) apis.push_back(parse_api(a));
  if (qualities.empty() || apis.empty()) throw Error("--quality and --api need at least one value each");

  const std::vector<Ray> rays = read_rays(o.rays);
  const size_t n = rays.size();
  std::vector<Hit> ref_hits;
  std::vector<uint8_t> ref_occ;
  if (!o.reference.empty()) {
    if (o.any_hit) ref_occ = read_occlusion(o.reference);
    else ref_hits = read_hits(o.reference);
    const size_t m = o.any_hit ? ref_occ.size() : ref_hits.size();
    if (m != n)
      throw Error(o.reference + ": " + std::to_string(m) + " answers for " + std::to_string(n) + " rays in " + o.rays);
  }
  const auto t_load = Clock::now();
  const Scene scene = load_scene(o.scene);
  const double load_ms = ms_since(t_load);
  if (scene.num_spheres() > 0)
    throw Error(o.scene + ": holds " + std::to_string(scene.num_spheres()) + " spheres; the Embree peer traces triangles only");

  const unsigned threads = resolve_threads(o.threads);
  EmbreeDevice dev(threads);
  const std::string version = dev.version(), card = cpu_description(threads), digest = rays_digest(rays.data(), n);
  {  // start Embree's task scheduler outside the timed build
    Scene one;
    one.positions = {Vec3f(0.f), Vec3f(1.f, 0.f, 0.f), Vec3f(0.f, 1.f, 0.f)};
    one.indices = {0, 1, 2};
    BuiltScene warm = build_scene(dev, one, RTC_BUILD_QUALITY_MEDIUM, robust);
    rtcReleaseScene(warm.scene);
  }
  std::printf("embree_peer: Embree %s (native packets 4/8/16: %d/%d/%d), %s | %s: %u triangles | %s, %zu %s rays (%s), "
              "%u threads, tiles of %zu\n",
              version.c_str(), int(dev.property(RTC_DEVICE_PROPERTY_NATIVE_RAY4_SUPPORTED)),
              int(dev.property(RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED)),
              int(dev.property(RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED)), card.c_str(), o.scene.c_str(),
              scene.num_triangles(), o.rays.c_str(), n, o.kind.c_str(), o.any_hit ? "any hit" : "closest hit", threads,
              o.grain);

  std::vector<nlohmann::json> records;
  std::vector<Hit> hits(o.any_hit ? 0 : n), first_hits;
  std::vector<uint8_t> occ(o.any_hit ? n : 0), first_occ;
  bool all_ok = true, have_first = false;
  for (const auto& [qname, quality] : qualities) {
    BuiltScene built = build_scene(dev, scene, quality, robust);
    for (const ApiInfo& api : apis) {
      const Query q{built.scene, coherent ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT,
                    o.any_hit, rays.data(), hits.data(), occ.data()};
      for (int w = 0; w < o.warmup; ++w) trace_all(api.api, q, n, o.grain, threads);
      std::vector<double> ms, cpu_ms;  // wall time, and CPU time of the process (cutrace bench's cpu_ms_median)
      for (int r = 0; r < o.runs; ++r) {
        const double c0 = process_cpu_ms();
        ms.push_back(trace_all(api.api, q, n, o.grain, threads));
        cpu_ms.push_back(process_cpu_ms() - c0);
      }
      const double med = median(ms), cpu_med = median(cpu_ms);
      uint64_t nhit = 0;
      double sum_t = 0.0;
      for (size_t i = 0; i < n; ++i) {
        if (o.any_hit) nhit += occ[i];
        else if (hits[i].valid()) ++nhit, sum_t += hits[i].t;
      }
      const bool validated = !o.reference.empty();
      const Agreement ag = !validated ? Agreement{} : o.any_hit ? compare_occlusion(occ, ref_occ) : compare_hits(hits, ref_hits, o.rel_tol);
      const bool ok = !validated || ag.rate() >= o.min_agreement;
      all_ok = all_ok && ok;
      if (!have_first) {
        first_hits = hits;
        first_occ = occ;
        have_first = true;
      }
      double ref_mean_t = 0.0;
      uint64_t ref_nhit = 0;
      for (const Hit& h : ref_hits)
        if (h.valid()) ++ref_nhit, ref_mean_t += h.t;
      for (uint8_t b : ref_occ) ref_nhit += b;

      const std::string call = o.any_hit ? api.any : api.closest;
      nlohmann::json rec;
      rec["scene"] = o.scene_name;
      rec["triangles"] = scene.num_triangles();
      rec["accel"] = "embree";
      rec["ray_kind"] = o.kind;
      rec["variant"] = "embree-" + version + " " + call + " " + qname;
      rec["engine"] = "embree";
      rec["engine_version"] = version;
      rec["api"] = call;
      rec["build_quality"] = qname;
      rec["scene_flags"] = robust ? "robust" : "none";
      rec["context_flags"] = coherent ? "coherent" : "incoherent";
      rec["triangle_test"] = robust ? "embree-robust" : "embree";
      rec["device"] = "cpu";
      rec["card"] = card;
      rec["threads"] = threads;
      rec["tile_rays"] = o.grain;
      rec["width"] = o.width;
      rec["height"] = o.height;
      rec["rays"] = n;
      rec["hits"] = nhit;
      rec["mean_t"] = !o.any_hit && nhit ? nlohmann::json(sum_t / double(nhit)) : nlohmann::json(nullptr);
      rec["runs"] = o.runs;
      rec["warmup"] = o.warmup;
      rec["ms_median"] = med;
      rec["ms_min"] = *std::min_element(ms.begin(), ms.end());
      rec["ms_max"] = *std::max_element(ms.begin(), ms.end());
      rec["mrays_per_s"] = ok && med > 0 ? nlohmann::json(double(n) / (med * 1e3)) : nlohmann::json(nullptr);
      rec["cpu_ms_median"] = cpu_med;
      rec["cpu_mrays_per_s"] = ok && cpu_med > 0 ? nlohmann::json(double(n) / (cpu_med * 1e3)) : nlohmann::json(nullptr);
      rec["build_ms"] = built.build_ms;
      rec["load_ms"] = load_ms;
      rec["accel_bytes"] = built.bytes;  // Embree's memory monitor: geometry buffers + BVH, held after the build
      rec["accel_peak_bytes"] = built.peak_bytes;
      rec["nodes_per_ray"] = nullptr;
      rec["prims_per_ray"] = nullptr;
      rec["sah_cost"] = nullptr;
      rec["rays_file"] = fs::path(o.rays).filename().string();
      rec["rays_digest"] = digest;
      rec["reference_file"] = validated ? nlohmann::json(fs::path(o.reference).filename().string()) : nlohmann::json(nullptr);
      rec["reference_hits"] = validated ? nlohmann::json(ref_nhit) : nlohmann::json(nullptr);
      rec["reference_mean_t"] = validated && !o.any_hit && ref_nhit ? nlohmann::json(ref_mean_t / double(ref_nhit)) : nlohmann::json(nullptr);
      rec["validated_rays"] = ag.checked;
      rec["agreement"] = validated ? nlohmann::json(ag.rate()) : nlohmann::json(nullptr);
      rec["t_tolerance_relative"] = o.rel_tol;
      rec["t_mismatches"] = ag.t_mismatches;
      rec["t_mismatches_same_prim"] = ag.t_same_prim;
      rec["hit_miss_mismatches"] = ag.hit_miss_mismatches;
      rec["prim_differences"] = ag.prim_differences;
      rec["mismatches"] = ag.t_mismatches + ag.hit_miss_mismatches;
      rec["validation"] = !validated ? "none" : ok ? "ok" : "FAILED";
      rec["commit"] = o.commit;
      rec["date"] = utc_now();
      records.push_back(rec);
      std::printf("%-10s %-8s embree %-15s %-6s %9zu rays %10.3f ms %10.2f Mrays/s  build %8.1f ms %6.1f MiB  hits %llu",
                  o.scene_name.c_str(), o.kind.c_str(), call.c_str(), qname.c_str(), n, med, med > 0 ? n / (med * 1e3) : 0.0,
                  built.build_ms, built.bytes / 1048576.0, (unsigned long long)nhit);
      if (!o.any_hit) std::printf(" mean t %.7g", nhit ? sum_t / double(nhit) : 0.0);
      if (validated)
        std::printf(" | vs %s: %.5f%% agree (%zu t [%zu same prim], %zu hit/miss, %zu prim-only) %s",
                    rec["reference_file"].get<std::string>().c_str(), 100.0 * ag.rate(), ag.t_mismatches, ag.t_same_prim,
                    ag.hit_miss_mismatches, ag.prim_differences, ok ? "ok" : "FAILED");
      std::printf("\n");
      std::fflush(stdout);
    }
    rtcReleaseScene(built.scene);
  }
  if (!o.out.empty()) {  // the answers of the first quality and API
    if (o.any_hit) write_occlusion(o.out, first_occ.data(), first_occ.size());
    else write_hits(o.out, first_hits.data(), first_hits.size());
  }
  if (!o.results.empty()) append_records(o.results, records);
  return all_ok ? 0 : 4;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"embree_peer — Embree 3 on cutrace's raw rays (docs/raw_rays.md), validated against cutrace's hits"};
  Options o;
  app.add_option("scene", o.scene, "Scene file, loaded with cutrace's loader (triangles only)")->required();
  app.add_option("--rays", o.rays, "Rays file <scene>-<kind>.rays (cutrace bench --save-rays)")->required();
  app.add_option("--reference", o.reference, "cutrace's answers to the same rays (.hits, or .occ for any-hit kinds)");
  app.add_option("-o,--out", o.out, "Write Embree's answers here (first quality and API)");
  app.add_option("--results", o.results, "Append JSON-lines records (the fields of cutrace bench records) to this file");
  app.add_option("--scene-name", o.scene_name, "Scene name for the records (default: from the rays file name)");
  app.add_option("--kind", o.kind, "Ray kind: primary, shadow, ao, diffuse (default: from the rays file name)");
  app.add_flag("--any-hit", o.any_hit, "Occlusion queries (implied by the kinds shadow and ao)");
  app.add_option("--threads", o.threads, "Threads for the build and the queries (0 = all)");
  app.add_option("--width", o.width, "Image width the rays came from (for the records)");
  app.add_option("--height", o.height, "Image height the rays came from (for the records)");
  app.add_option("--runs", o.runs, "Timed runs per configuration (median reported)")->capture_default_str();
  app.add_option("--warmup", o.warmup, "Untimed runs before them")->capture_default_str();
  app.add_option("--quality", o.qualities, "Build qualities: high, medium (Embree's default), low")->capture_default_str();
  app.add_option("--api", o.apis, "Queries: 1 (rtcIntersect1), 4/8/16 (packets), 1M (ray streams of a tile)")->capture_default_str();
  app.add_option("--robust", o.robust, "RTC_SCENE_FLAG_ROBUST: on or off")->capture_default_str();
  app.add_option("--coherent", o.coherent, "RTC_INTERSECT_CONTEXT_FLAG_COHERENT: on, off, auto (on for primary rays)")
      ->capture_default_str();
  app.add_option("--tile", o.grain, "Rays per work item taken by a thread (cutrace's CPU backend: 64)")->capture_default_str();
  app.add_option("--min-agreement", o.min_agreement, "Fraction of rays that must agree with the reference")->capture_default_str();
  app.add_option("--t-tolerance", o.rel_tol, "Relative t difference still counted as agreeing")->capture_default_str();
  app.add_option("--commit", o.commit, "cutrace commit to record")->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    return run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "embree_peer: error: %s\n", e.what());
    return 1;
  }
}
