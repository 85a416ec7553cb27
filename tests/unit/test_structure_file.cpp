// Saved structures (builders/structure_file.h, Tracer::load): every structure kind round-trips to
// the same bytes and the same hits as a fresh build; each kind of bad file is refused with its own
// error; device names parse and out-of-range devices are refused.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <unistd.h>
#include <thread>
#include <vector>

#include "cutrace/builders/structure_file.h"
#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/core/rng.h"
#include "cutrace/render/renderer.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"

using namespace cutrace;

namespace {

/// A torus and a few spheres: triangles and spheres, so both record kinds travel.
Scene small_scene() {
  Scene s = make_torus(Vec3f(0.f, 0.f, 0.f), 1.f, 0.35f, 24, 12);
  Pcg32 rng(7);
  for (int k = 0; k < 5; ++k) {
    s.spheres.push_back({Vec3f(rng.next_float() * 4.f - 2.f, rng.next_float() * 2.f, rng.next_float() - 0.5f), 0.25f});
    s.sphere_material.push_back(0);
  }
  return s;
}

std::vector<Ray> rays_at(const Scene& s, size_t n) {
  std::vector<Ray> rays(n);
  Pcg32 rng(11);
  const Aabb b = s.bounds();
  for (Ray& r : rays) {
    r.org = Vec3f(rng.next_float() * 8.f - 4.f, rng.next_float() * 8.f - 4.f, 5.f);
    const Vec3f to(b.lo.x + rng.next_float() * (b.hi.x - b.lo.x), b.lo.y + rng.next_float() * (b.hi.y - b.lo.y),
                   b.lo.z + rng.next_float() * (b.hi.z - b.lo.z));
    r.dir = normalize(to - r.org);
    r.tmin = 0.f;
    r.tmax = INFINITY;
  }
  return rays;
}

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("cutrace_structure_test_" + std::to_string(::getpid()) + "_" + name)).string();
}

/// Message of the cutrace::Error `f` throws ("" when it does not).
template <class F>
std::string error_of(F f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

const AccelKind kAllKinds[] = {AccelKind::Brute, AccelKind::Grid,         AccelKind::HGrid, AccelKind::Bvh,
                               AccelKind::BvhStackless, AccelKind::KdTree, AccelKind::Cwbvh};

}  // namespace

TEST(StructureFile, EveryKindRoundTripsToTheSameBytesAndHits) {
  const Scene scene = small_scene();
  const std::vector<Ray> rays = rays_at(scene, 3000);
  for (AccelKind kind : kAllKinds) {
    for (BvhBuilder builder : {BvhBuilder::Sah, BvhBuilder::Lbvh, BvhBuilder::Ploc}) {
      SCOPED_TRACE(std::string(to_string(kind)) + "/" + to_string(builder));
      BuildOptions bo;
      bo.bvh_builder = builder;
      const BuiltAccel built = build_accel(kind, scene.packed_primitives(), bo);
      const std::vector<unsigned char> bytes = encode_structure(built, builder);
      StructureFileInfo info;
      const BuiltAccel back = decode_structure(bytes, "mem", &scene, &info);
      EXPECT_EQ(info.kind, kind);
      EXPECT_EQ(info.builder, builder);
      EXPECT_EQ(info.file_bytes, bytes.size());
      ASSERT_EQ(back.prims.size(), built.prims.size());
      EXPECT_EQ(0, std::memcmp(back.prims.data(), built.prims.data(), built.prims.size() * sizeof(PackedPrim)));
      ASSERT_EQ(back.blob.size_bytes(), built.blob.size_bytes());
      EXPECT_EQ(0, std::memcmp(back.blob.data(), built.blob.data(), built.blob.size_bytes()));
      EXPECT_EQ(0, std::memcmp(back.view_bytes, built.view_bytes, sizeof(built.view_bytes)));
      EXPECT_EQ(0, std::memcmp(&back.rebase, &built.rebase, sizeof(RebaseFrame)));
      EXPECT_EQ(back.stats.nodes, built.stats.nodes);
      EXPECT_EQ(back.stats.details, built.stats.details);
      EXPECT_EQ(encode_structure(back, builder), bytes);  // deterministic: a loaded structure saves the same file

      TraceOptions opt;
      opt.accel = kind;
      opt.build = bo;
      Tracer fresh(scene, opt);
      Tracer loaded(back, TraceOptions{});
      EXPECT_EQ(loaded.options().accel, kind);
      std::vector<Hit> h1(rays.size()), h2(rays.size());
      fresh.closest_hit(rays.data(), rays.size(), h1.data());
      loaded.closest_hit(rays.data(), rays.size(), h2.data());
      EXPECT_EQ(0, std::memcmp(h1.data(), h2.data(), h1.size() * sizeof(Hit)));
      std::vector<uint8_t> o1(rays.size()), o2(rays.size());
      fresh.any_hit(rays.data(), rays.size(), o1.data());
      loaded.any_hit(rays.data(), rays.size(), o2.data());
      EXPECT_EQ(o1, o2);
      size_t hits = 0;
      for (const Hit& h : h1) hits += h.valid();
      EXPECT_GT(hits, rays.size() / 10);  // the rays do reach the geometry
      if (kind != AccelKind::Bvh && kind != AccelKind::BvhStackless && kind != AccelKind::Cwbvh) break;
    }
  }
}

TEST(StructureFile, TracerLoadReadsTheFileAndTakesKindAndBuilderFromIt) {
  const Scene scene = small_scene();
  BuildOptions bo;
  bo.bvh_builder = BvhBuilder::Ploc;
  const std::string path = temp_path("load.ctstruct");
  save_structure(path, build_accel(AccelKind::Cwbvh, scene.packed_primitives(), bo), BvhBuilder::Ploc);
  TraceOptions opt;
  opt.accel = AccelKind::Grid;  // replaced by the file's
  const auto tracer = Tracer::load(path, opt, &scene);
  EXPECT_EQ(tracer->options().accel, AccelKind::Cwbvh);
  EXPECT_EQ(tracer->options().build.bvh_builder, BvhBuilder::Ploc);
  TraceOptions fresh_opt;
  fresh_opt.accel = AccelKind::Cwbvh;
  fresh_opt.build = bo;
  Tracer fresh(scene, fresh_opt);
  const std::vector<Ray> rays = rays_at(scene, 500);
  std::vector<Hit> h1(rays.size()), h2(rays.size());
  fresh.closest_hit(rays.data(), rays.size(), h1.data());
  tracer->closest_hit(rays.data(), rays.size(), h2.data());
  EXPECT_EQ(0, std::memcmp(h1.data(), h2.data(), h1.size() * sizeof(Hit)));
  std::filesystem::remove(path);
}

TEST(StructureFile, RenderWithALoadedStructureEqualsARenderThatBuilds) {
  const Scene scene = demo_scene();
  RenderOptions opt;
  opt.width = 48;
  opt.height = 32;
  opt.trace.accel = AccelKind::Bvh;
  const Image built = render(scene, opt);
  const std::vector<unsigned char> bytes =
      encode_structure(build_accel(AccelKind::Bvh, scene.packed_primitives(), opt.trace.build), BvhBuilder::Sah);
  RenderOptions with = opt;
  with.trace.accel = AccelKind::Brute;  // the structure's kind wins
  with.structure = std::make_shared<const BuiltAccel>(decode_structure(bytes, "mem", &scene));
  RenderStats st;
  const Image loaded = render(scene, with, &st);
  ASSERT_EQ(loaded.pixels.size(), built.pixels.size());
  EXPECT_EQ(0, std::memcmp(loaded.pixels.data(), built.pixels.data(), built.pixels.size() * sizeof(Vec3f)));
  EXPECT_EQ(st.build_ms, 0.0);
  // a structure of another scene is refused
  RenderOptions other = opt;
  const Scene torus = small_scene();
  other.structure = std::make_shared<const BuiltAccel>(build_accel(AccelKind::Bvh, torus.packed_primitives()));
  EXPECT_NE(error_of([&] { render(scene, other); }).find("not this scene's structure"), std::string::npos);
}

TEST(StructureFile, RefusesBadFilesEachWithItsOwnReason) {
  const Scene scene = small_scene();
  const std::vector<unsigned char> good = encode_structure(build_accel(AccelKind::Bvh, scene.packed_primitives()), BvhBuilder::Sah);
  auto refusal = [&](std::vector<unsigned char> bytes, const Scene* s = nullptr) {
    return error_of([&] { decode_structure(bytes, "f.ctstruct", s); });
  };
  auto expect_refusal = [&](const std::vector<unsigned char>& bytes, const char* words, const Scene* s = nullptr) {
    const std::string e = refusal(bytes, s);
    EXPECT_NE(e.find("f.ctstruct: "), std::string::npos) << e;
    EXPECT_NE(e.find(words), std::string::npos) << "expected '" << words << "' in: " << e;
  };
  ASSERT_EQ(refusal(good), "");

  expect_refusal({}, "not a cutrace structure file");
  std::vector<unsigned char> b = good;
  b[0] = 'X';
  expect_refusal(b, "not a cutrace structure file");
  b = good;
  b[8] = 2;  // version field
  expect_refusal(b, "structure format version 2, this cutrace reads version 1");
  expect_refusal(std::vector<unsigned char>(good.begin(), good.begin() + 60), "truncated");
  expect_refusal(std::vector<unsigned char>(good.begin(), good.end() - 16), "truncated");
  b = good;
  b.push_back(0);
  expect_refusal(b, "bytes past the end");
  b = good;
  b[60] ^= 1;  // a statistics field of the header
  expect_refusal(b, "header checksum mismatch");
  b = good;
  b[b.size() / 2] ^= 0x10;  // inside the blob or the records
  expect_refusal(b, "contents checksum mismatch");
  b = good;
  b.back() ^= 1;  // last byte (details text)
  expect_refusal(b, "contents checksum mismatch");

  // another scene: other primitives
  Scene moved = scene;
  moved.positions[3].x += 0.5f;
  expect_refusal(good, "not this scene's structure", &moved);
  Scene fewer = scene;
  fewer.spheres.pop_back();
  fewer.sphere_material.pop_back();
  expect_refusal(good, "the scene has", &fewer);

  EXPECT_NE(error_of([&] { load_structure(temp_path("missing.ctstruct")); }).find("cannot open"), std::string::npos);
  EXPECT_NE(error_of([&] { Tracer::load(temp_path("missing.ctstruct")); }).find("cannot open"), std::string::npos);
}

TEST(Devices, ParseNamesAndIndices) {
  int index = -1;
  EXPECT_EQ(parse_device("cpu", &index), DeviceKind::Cpu);
  EXPECT_EQ(index, 0);
  EXPECT_EQ(parse_device("cpu:0", &index), DeviceKind::Cpu);
  EXPECT_EQ(parse_device("cuda", &index), DeviceKind::Cuda);
  EXPECT_EQ(index, 0);
  EXPECT_EQ(parse_device("cuda:3", &index), DeviceKind::Cuda);
  EXPECT_EQ(index, 3);
  EXPECT_EQ(parse_device("gpu:1", &index), DeviceKind::Cuda);
  EXPECT_EQ(index, 1);
  EXPECT_EQ(device_string(DeviceKind::Cuda, 2), "cuda:2");
  EXPECT_EQ(device_string(DeviceKind::Cpu, 0), "cpu");
  for (const char* bad : {"cuda:", "cuda:x", "cuda:-1", "cuda:1x", "tpu:0", "cpu:1"})
    EXPECT_NE(error_of([&] { parse_device(bad, &index); }), "") << bad;
  EXPECT_NE(error_of([&] { parse_device("cpu:1", &index); }).find("the CPU is one device"), std::string::npos);
  // the one-argument form (no index to return) refuses an index other than 0: never cuda:1 → cuda:0
  EXPECT_EQ(parse_device("cuda:0"), DeviceKind::Cuda);
  EXPECT_NE(error_of([] { parse_device("cuda:1"); }).find("no device index is taken here"), std::string::npos);
}

TEST(Devices, OutOfRangeDevicesAreRefused) {
  EXPECT_EQ(error_of([] { check_device(DeviceKind::Cpu, 0); }), "");
  EXPECT_NE(error_of([] { check_device(DeviceKind::Cpu, 1); }).find("does not exist"), std::string::npos);
  const int n = cuda_device_count();
  const std::string e = error_of([&] { check_device(DeviceKind::Cuda, n); });
  EXPECT_NE(e, "");
  if (n > 0) EXPECT_NE(e.find("this machine has " + std::to_string(n)), std::string::npos) << e;
  else EXPECT_NE(e.find("none is usable"), std::string::npos) << e;
  const Scene scene = small_scene();
  TraceOptions opt;
  opt.device_index = 1;
  EXPECT_NE(error_of([&] { Tracer t(scene, opt); }).find("cpu:1 does not exist"), std::string::npos);
  opt.device = DeviceKind::Cuda;
  opt.device_index = n;
  EXPECT_NE(error_of([&] { Tracer t(scene, opt); }), "");
}

TEST(Devices, SeveralTracersInOneProcessUsedFromSeveralThreadsAgree) {
  // The CPU side of several devices per process: independent Tracers (built and loaded), each used
  // from its own thread at the same time, answer as one Tracer used alone.
  const Scene scene = small_scene();
  const std::vector<Ray> rays = rays_at(scene, 4000);
  TraceOptions opt;
  opt.accel = AccelKind::Bvh;
  opt.threads = 1;
  Tracer alone(scene, opt);
  std::vector<Hit> want(rays.size());
  alone.closest_hit(rays.data(), rays.size(), want.data());
  const std::vector<unsigned char> file = encode_structure(build_accel(AccelKind::Bvh, scene.packed_primitives()), BvhBuilder::Sah);
  Tracer built(scene, opt), loaded(decode_structure(file, "mem", &scene), opt);
  std::vector<Hit> a(rays.size()), b(rays.size());
  std::thread ta([&] { for (int k = 0; k < 5; ++k) built.closest_hit(rays.data(), rays.size(), a.data()); });
  std::thread tb([&] { for (int k = 0; k < 5; ++k) loaded.closest_hit(rays.data(), rays.size(), b.data()); });
  ta.join();
  tb.join();
  EXPECT_EQ(0, std::memcmp(a.data(), want.data(), want.size() * sizeof(Hit)));
  EXPECT_EQ(0, std::memcmp(b.data(), want.data(), want.size() * sizeof(Hit)));
}
