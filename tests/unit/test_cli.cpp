// The cutrace command: exit codes and messages for good and bad input, and no partial output.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "cutrace/accel/structures.h"
#include "cutrace/core/rng.h"
#include "cutrace/scene/camera.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/trace/ray_io.h"
#include "cutrace/trace/tracer.h"
#include "cli_run.h"
#include "test_util.h"
#include <unistd.h>

namespace fs = std::filesystem;

namespace {

bool has_files(const fs::path& d) { return fs::directory_iterator(d) != fs::directory_iterator(); }

}  // namespace

TEST(Cli, HelpForEachCommand) {
  for (const char* c : {"--help", "render --help", "info --help", "bench --help", "trace --help"}) {
    const CliRun r = run_cli(c);
    EXPECT_EQ(r.code, 0) << c << "\n" << r.output;
    EXPECT_NE(r.output.find("Usage"), std::string::npos) << c;
  }
}

TEST(Cli, RendersDemoToPngAndExr) {
  const fs::path d = temp_dir("ok");
  for (const char* ext : {"png", "exr"}) {
    const fs::path out = d / (std::string("demo.") + ext);
    const CliRun r = run_cli("render demo -o " + out.string() + " --width 48 --height 32 --device cpu");
    EXPECT_EQ(r.code, 0) << r.output;
    EXPECT_TRUE(fs::exists(out));
    EXPECT_GT(fs::file_size(out), 100u);
    EXPECT_NE(r.output.find("Mrays/s"), std::string::npos) << r.output;  // the summary
  }
  fs::remove_all(d);
}

TEST(Cli, InfoPrintsTheScene) {
  const CliRun r = run_cli("info demo");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("triangles"), std::string::npos);
  EXPECT_NE(r.output.find("materials"), std::string::npos);
  const CliRun j = run_cli("info demo --json");
  EXPECT_EQ(j.code, 0);
  EXPECT_NE(j.output.find("\"triangles\""), std::string::npos);
}

TEST(Cli, UnknownOptionIsAUsageError) {
  const CliRun r = run_cli("render demo -o x.png --no-such-option");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("no-such-option"), std::string::npos) << r.output;
  EXPECT_EQ(run_cli("").code, 2);
  EXPECT_EQ(run_cli("frobnicate").code, 2);
  EXPECT_EQ(run_cli("render demo").code, 2);  // -o is required
}

TEST(Cli, MissingSceneFileFailsCleanly) {
  const fs::path d = temp_dir("missing");
  const CliRun r = run_cli("render /nonexistent/scene.obj -o " + (d / "x.png").string());
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("/nonexistent/scene.obj"), std::string::npos) << r.output;
  EXPECT_FALSE(has_files(d));
  fs::remove_all(d);
}

TEST(Cli, MalformedSceneNamesFileAndLine) {
  const fs::path d = temp_dir("malformed");
  {
    std::ofstream f(d / "bad.obj");
    f << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n";
  }
  const CliRun r = run_cli("render " + (d / "bad.obj").string() + " -o " + (d / "x.png").string());
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("bad.obj:4"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(d / "x.png"));
  fs::remove_all(d);
}

TEST(Cli, BadOptionValuesAreErrors) {
  const fs::path d = temp_dir("values");
  const std::string out = " -o " + (d / "x.png").string();
  for (const char* bad : {"--device tpu", "--max-depth 99", "--max-depth -1", "--width 0", "--camera 1,2,3",
                          "--camera 1,2,x,4,5,6", "--triangle fastest", "--light 1,2"}) {
    const CliRun r = run_cli(std::string("render demo") + out + " " + bad);
    EXPECT_NE(r.code, 0) << bad;
    EXPECT_NE(r.output.find("error"), std::string::npos) << bad << "\n" << r.output;
  }
  const CliRun r = run_cli("render demo -o " + (d / "x.jpg").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find(".png or .exr"), std::string::npos) << r.output;
  EXPECT_FALSE(has_files(d));
  fs::remove_all(d);
}

TEST(Cli, UnwritableOutputLeavesNothing) {
  const CliRun r = run_cli("render demo -o /nonexistent-dir/x.png --width 8 --height 8 --device cpu");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("/nonexistent-dir/x.png"), std::string::npos) << r.output;
}

TEST(Cli, CudaWithoutDeviceIsAnErrorNotAFallback) {
  if (cutrace::cuda_available()) GTEST_SKIP() << "a CUDA device is present";
  const fs::path d = temp_dir("cuda");
  const CliRun r = run_cli("render demo -o " + (d / "x.png").string() + " --device cuda --width 8 --height 8");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("CUDA device requested but none is usable"), std::string::npos) << r.output;
  EXPECT_FALSE(has_files(d));
  fs::remove_all(d);
}

TEST(Cli, InfoReportsStructureStatistics) {
  const CliRun r = run_cli("info demo --accel bvh --accel brute");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("build ms"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("bvh"), std::string::npos);
  const CliRun j = run_cli("info demo --json --accel bvh");
  EXPECT_NE(j.output.find("\"sah_cost\""), std::string::npos) << j.output;
  EXPECT_NE(j.output.find("\"bytes_per_triangle\""), std::string::npos);
  EXPECT_EQ(run_cli("info demo --accel octree").code, 1);
}

TEST(Cli, BvhBuildersInInfoRenderAndBench) {
  CUTRACE_REQUIRE_SCENE("views.json");
  const CliRun r = run_cli("info demo --accel bvh,cwbvh --builder sah,lbvh,ploc");
  EXPECT_EQ(r.code, 0) << r.output;
  for (const char* name : {"bvh/sah", "bvh/lbvh", "bvh/ploc", "cwbvh/ploc", "PLOC (radius 16"})
    EXPECT_NE(r.output.find(name), std::string::npos) << name << "\n" << r.output;
  EXPECT_EQ(run_cli("info demo --accel bvh --builder median").code, 1);
  const fs::path d = temp_dir("builder");
  const CliRun img = run_cli("render demo -o " + (d / "x.png").string() + " --width 16 --height 12 --device cpu -q --builder ploc");
  EXPECT_EQ(img.code, 0) << img.output;
  const fs::path out = d / "r.jsonl";
  const CliRun b = run_cli("bench --scenes-dir " + cutrace::test::scenes_dir() +
                           " --scene teapot --device cpu --accel bvh,grid --builder lbvh,ploc --width 32 --height 32 --runs 1 "
                           "--validate 100 -o " + out.string());
  ASSERT_EQ(b.code, 0) << b.output;
  std::ifstream f(out);
  std::string line, all;
  size_t n = 0;
  while (std::getline(f, line)) {
    all += line;
    ++n;
  }
  EXPECT_EQ(n, 3u);  // bvh with each builder, grid once
  EXPECT_NE(all.find("\"builder\":\"ploc\""), std::string::npos) << all;
  EXPECT_NE(all.find("\"builder\":null"), std::string::npos) << all;
  fs::remove_all(d);
}

TEST(Cli, RendersWithEveryStructure) {
  const fs::path d = temp_dir("accel");
  for (const cutrace::StructureInfo& row : cutrace::kStructureTable) {
    const std::string a = row.name;
    const CliRun r = run_cli("render demo -o " + (d / "x.png").string() + " --width 16 --height 12 --device cpu -q --accel " + a);
    EXPECT_EQ(r.code, 0) << a << "\n" << r.output;
  }
  const CliRun r = run_cli("render demo -o " + (d / "x.png").string() + " --accel bvh --triangle lecture --device cpu");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("--accel brute only"), std::string::npos) << r.output;
  fs::remove_all(d);
}

// A tiny benchmark run keeps the harness from rotting: teapot, 64×64, CPU, every ray kind.
TEST(Cli, BenchTinyRunWritesValidatedRecords) {
  CUTRACE_REQUIRE_SCENE("views.json");
  const fs::path d = temp_dir("bench");
  const fs::path out = d / "r.jsonl";
  const CliRun r = run_cli("bench --scenes-dir " + cutrace::test::scenes_dir() +
                           " --scene teapot --device cpu --accel brute,bvh --ray-kind primary,shadow,ao,diffuse --width 64 "
                           "--height 64 --runs 2 --validate 300 -o " + out.string());
  ASSERT_EQ(r.code, 0) << r.output;
  std::ifstream f(out);
  std::string line;
  size_t n = 0;
  while (std::getline(f, line)) {
    ++n;
    for (const char* key : {"\"scene\":\"teapot\"", "\"validation\":\"ok\"", "\"mrays_per_s\"", "\"card\"", "\"commit\"",
                            "\"nodes_per_ray\"", "\"prims_per_ray\"", "\"build_ms\"", "\"accel_bytes\""})
      EXPECT_NE(line.find(key), std::string::npos) << key << " in " << line;
  }
  EXPECT_EQ(n, 8u);  // 2 structures × 4 ray kinds
  fs::remove_all(d);
}

// The kernel-organisation and builder axes: every (structure, builder, organisation) gets its own
// validated record; wavefront is skipped, with a message, for structures other than bvh.
TEST(Cli, BenchKernelAndBuilderAxes) {
  CUTRACE_REQUIRE_SCENE("views.json");
  const fs::path d = temp_dir("bench_axes");
  const fs::path out = d / "r.jsonl";
  const CliRun r = run_cli("bench --scenes-dir " + cutrace::test::scenes_dir() +
                           " --scene teapot --device cpu --accel bvh,kdtree --kernel megakernel,wavefront --builder sah,ploc"
                           " --ray-kind primary,shadow --width 48 --height 48 --runs 1 --validate 200 -o " + out.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("no wavefront kernels for kdtree"), std::string::npos) << r.output;
  std::ifstream f(out);
  std::string line;
  size_t n = 0, wavefront = 0, ploc = 0;
  while (std::getline(f, line)) {
    ++n;
    EXPECT_NE(line.find("\"validation\":\"ok\""), std::string::npos) << line;
    wavefront += line.find("\"kernel_variant\":\"wavefront\"") != std::string::npos;
    ploc += line.find("\"builder\":\"ploc\"") != std::string::npos;
  }
  EXPECT_EQ(n, 10u);        // (bvh: 2 builders × 2 organisations + kdtree: 1) × 2 ray kinds
  EXPECT_EQ(wavefront, 4u);  // bvh only, both builders
  EXPECT_EQ(ploc, 4u);
  const CliRun bad = run_cli("bench --scenes-dir " + cutrace::test::scenes_dir() + " --scene teapot --device cpu --kernel fastest -o " +
                             (d / "x.jsonl").string());
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.output.find("megakernel, persistent or wavefront"), std::string::npos) << bad.output;
  EXPECT_FALSE(fs::exists(d / "x.jsonl"));
  fs::remove_all(d);
}

TEST(Cli, HostOutOfMemoryIsAClearErrorWithNothingWritten) {
  // 150 MB of address space cannot hold the Dragon's 871k triangles and their BVH build
  const std::string dragon = cutrace::test::scene_path("dragon.ply");
  if (!fs::exists(dragon)) GTEST_SKIP() << "no " << dragon;
  const fs::path d = temp_dir("hostoom");
  const fs::path out = d / "dragon.png";
  const std::string cmd = "ulimit -v 150000 && " + std::string(CUTRACE_CLI_PATH) + " render " + dragon + " -o " + out.string() +
                          " --device cpu --width 64 --height 64 --threads 2 -q 2>&1";
  FILE* p = popen(("sh -c '" + cmd + "'").c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string output;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) output.append(buf.data(), n);
  const int status = pclose(p);
  ASSERT_TRUE(WIFEXITED(status)) << output;  // no crash, no signal
  EXPECT_EQ(WEXITSTATUS(status), 3) << output;
  EXPECT_NE(output.find("out of host memory"), std::string::npos) << output;
  EXPECT_FALSE(has_files(d)) << "a failed render left a file";
}

namespace {

std::vector<unsigned char> file_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<unsigned char>(std::istreambuf_iterator<char>(f), {});
}

/// The teapot's standard view as views.json gives it.
cutrace::Camera teapot_camera() {
  std::ifstream f(cutrace::test::scene_path("views.json"));
  const auto v = nlohmann::json::parse(f).at("teapot");
  auto vec = [&](const char* k) { return cutrace::Vec3f(v[k][0].get<float>(), v[k][1].get<float>(), v[k][2].get<float>()); };
  return cutrace::Camera{vec("eye"), vec("target"), vec("up"), v["vfov"].get<float>()};
}

}  // namespace

// `cutrace trace` returns exactly what the library's Tracer returns for the same rays and structure.
TEST(Cli, TraceMatchesTheTracer) {
  CUTRACE_REQUIRE_SCENE("teapot.ply");
  using namespace cutrace;
  const fs::path d = temp_dir("trace");
  const std::string scene_file = test::scene_path("teapot.ply");
  const CameraFrame frame = make_camera_frame(teapot_camera(), 48, 32);
  std::vector<Ray> rays;
  for (uint32_t j = 0; j < 32; ++j)
    for (uint32_t i = 0; i < 48; ++i) rays.push_back(primary_ray(frame, i, j));
  Pcg32 rng(3);
  for (int k = 0; k < 500; ++k) {  // rays from inside the teapot's box, bounded and not
    auto f = [&] { return rng.next_float() * 2.f - 1.f; };
    rays.push_back(Ray{Vec3f(f() * 40.f, 40.f + f() * 30.f, f() * 40.f), 0.f, normalize(Vec3f(f(), f(), f())),
                       k % 2 ? INFINITY : 30.f});
  }
  write_rays((d / "in.rays").string(), rays.data(), rays.size());
  const Scene scene = load_scene(scene_file);
  for (const char* accel : {"bvh", "kdtree"}) {
    TraceOptions opt;
    opt.accel = parse_accel(accel);
    Tracer tracer(scene, opt);
    std::vector<Hit> want(rays.size());
    tracer.closest_hit(rays.data(), rays.size(), want.data());
    std::vector<uint8_t> want_occ(rays.size());
    tracer.any_hit(rays.data(), rays.size(), want_occ.data());

    const CliRun r = run_cli("trace " + scene_file + " --rays " + (d / "in.rays").string() + " --out " +
                             (d / "out.hits").string() + " --device cpu --threads 2 --accel " + accel);
    ASSERT_EQ(r.code, 0) << r.output;
    for (const char* word : {"rays 2036", "hits", "mean t", "trace", "Mrays/s"})
      EXPECT_NE(r.output.find(word), std::string::npos) << word << " in " << r.output;
    const std::vector<Hit> got = read_hits((d / "out.hits").string());
    ASSERT_EQ(got.size(), rays.size());
    size_t nhit = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      EXPECT_EQ(got[i].prim, want[i].prim) << accel << " ray " << i;
      EXPECT_EQ(got[i].t, want[i].t) << accel << " ray " << i;
      EXPECT_EQ(got[i].u, want[i].u);
      EXPECT_EQ(got[i].v, want[i].v);
      nhit += want[i].valid();
    }
    EXPECT_NE(r.output.find("hits " + std::to_string(nhit) + " "), std::string::npos) << r.output;
    EXPECT_GT(nhit, 100u);

    const CliRun o = run_cli("trace " + scene_file + " --rays " + (d / "in.rays").string() + " --out " +
                             (d / "out.occ").string() + " --device cpu --any-hit --accel " + accel);
    ASSERT_EQ(o.code, 0) << o.output;
    EXPECT_NE(o.output.find("occluded"), std::string::npos) << o.output;
    const std::vector<uint8_t> occ = read_occlusion((d / "out.occ").string());
    EXPECT_EQ(occ, want_occ);
  }
  fs::remove_all(d);
}

TEST(Cli, TraceRejectsATruncatedRaysFileAndWritesNothing) {
  const fs::path d = temp_dir("trace_bad");
  {
    std::ofstream f(d / "bad.rays", std::ios::binary);
    f << std::string(70, '\0');
  }
  const CliRun r = run_cli("trace demo --rays " + (d / "bad.rays").string() + " --out " + (d / "out.hits").string());
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find((d / "bad.rays").string()), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("70 bytes"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(d / "out.hits"));
  EXPECT_EQ(run_cli("trace demo --rays " + (d / "none.rays").string() + " --out " + (d / "out.hits").string()).code, 1);
  EXPECT_EQ(run_cli("trace demo --rays " + (d / "bad.rays").string()).code, 2);  // --out is required
  fs::remove_all(d);
}

TEST(Cli, TraceOfNoRaysWritesAnEmptyFile) {
  const fs::path d = temp_dir("trace_empty");
  { std::ofstream f(d / "empty.rays"); }
  const CliRun r = run_cli("trace demo --device cpu --rays " + (d / "empty.rays").string() + " --out " + (d / "o.hits").string());
  EXPECT_EQ(r.code, 0) << r.output;
  ASSERT_TRUE(fs::exists(d / "o.hits"));
  EXPECT_EQ(fs::file_size(d / "o.hits"), 0u);
  fs::remove_all(d);
}

// A failed run leaves no output and no temporary file, and an existing output file untouched.
TEST(Cli, TraceFailureLeavesNothingHalfWritten) {
  using namespace cutrace;
  const fs::path d = temp_dir("trace_fail");
  const Ray ray{Vec3f(0.f, 0.f, 5.f), 0.f, Vec3f(0.f, 0.f, -1.f), INFINITY};
  write_rays((d / "in.rays").string(), &ray, 1);
  {
    std::ofstream f(d / "old.hits");
    f << "previous";
  }
  const CliRun a = run_cli("trace /nonexistent/scene.ply --rays " + (d / "in.rays").string() + " --out " + (d / "old.hits").string());
  EXPECT_EQ(a.code, 1) << a.output;
  EXPECT_NE(a.output.find("/nonexistent/scene.ply"), std::string::npos) << a.output;
  const CliRun b = run_cli("trace demo --device cpu --rays " + (d / "in.rays").string() + " --out " + (d / "no-dir" / "o.hits").string());
  EXPECT_EQ(b.code, 1) << b.output;
  EXPECT_NE(b.output.find("no-dir"), std::string::npos) << b.output;
  const CliRun c = run_cli("trace demo --device cpu --rays " + (d / "in.rays").string() + " --out " + (d / "in.rays").string());
  EXPECT_EQ(c.code, 1) << c.output;
  const auto old = file_bytes(d / "old.hits");
  EXPECT_EQ(std::string(old.begin(), old.end()), "previous");
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(d)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"in.rays", "old.hits"}));
  EXPECT_EQ(fs::file_size(d / "in.rays"), cutrace::kRawRayBytes);
  fs::remove_all(d);
}

// bench --save-rays: the rays it measured (primary rays per the camera convention), each
// structure's answers, their digests in the records, and `cutrace trace` reproducing the answers.
TEST(Cli, BenchSavesTheRaysItMeasured) {
  CUTRACE_REQUIRE_SCENE("views.json");
  using namespace cutrace;
  const fs::path d = temp_dir("bench_rays");
  const fs::path dir = d / "rays";
  const CliRun r = run_cli("bench --scenes-dir " + test::scenes_dir() +
                           " --scene teapot --device cpu --accel bvh,grid --ray-kind primary,shadow,ao,diffuse --width 64 "
                           "--height 64 --runs 1 --validate 100 -o " + (d / "r.jsonl").string() + " --save-rays " + dir.string());
  ASSERT_EQ(r.code, 0) << r.output;
  // primary rays follow the camera convention exactly
  const std::vector<Ray> primary = read_rays((dir / "teapot-primary.rays").string());
  ASSERT_EQ(primary.size(), 64u * 64u);
  const CameraFrame frame = make_camera_frame(teapot_camera(), 64, 64);
  for (uint32_t j = 0; j < 64; ++j)
    for (uint32_t i = 0; i < 64; ++i) {
      const Ray want = primary_ray(frame, i, j), &got = primary[j * 64 + i];
      ASSERT_TRUE(std::memcmp(&want, &got, sizeof(Ray)) == 0) << "pixel " << i << "," << j;
    }
  std::ifstream f(d / "r.jsonl");
  std::string line;
  size_t n = 0;
  while (std::getline(f, line)) {
    ++n;
    const auto rec = nlohmann::json::parse(line);
    const std::string kind = rec["ray_kind"], accel = rec["accel"];
    const bool any = kind == "shadow" || kind == "ao";
    const fs::path rays_file = dir / ("teapot-" + kind + ".rays");
    const fs::path answer = dir / ("teapot-" + kind + "-" + accel + (any ? ".occ" : ".hits"));
    EXPECT_EQ(rec["rays_file"], rays_file.filename().string());
    EXPECT_EQ(rec["hits_file"], answer.filename().string());
    const std::vector<Ray> rays = read_rays(rays_file.string());
    EXPECT_EQ(rays.size(), rec["rays"].get<size_t>());
    EXPECT_EQ(rec["rays_digest"], rays_digest(rays.data(), rays.size()));
    ASSERT_TRUE(fs::exists(answer)) << answer;
    EXPECT_EQ(fs::file_size(answer), rays.size() * (any ? kRawOccBytes : kRawHitBytes));
    const fs::path again = d / ("again" + std::string(any ? ".occ" : ".hits"));
    const CliRun t = run_cli("trace " + test::scene_path("teapot.ply") + " --device cpu --accel " + accel + " --rays " +
                             rays_file.string() + " --out " + again.string() + (any ? " --any-hit" : ""));
    ASSERT_EQ(t.code, 0) << t.output;
    EXPECT_EQ(file_bytes(again), file_bytes(answer)) << kind << " " << accel;
  }
  EXPECT_EQ(n, 8u);
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 4u + 8u);  // a rays file per kind, an answer per kind and structure
  fs::remove_all(d);
}

// ---------------------------------------------------------------- hostile input at the front door

namespace {

void write_text(const fs::path& p, const std::string& text) { std::ofstream(p, std::ios::binary) << text; }

/// Runs `args`, expecting exit code 1 or 2 and each of `parts` in the output.
void expect_refused(const std::string& args, std::initializer_list<std::string> parts) {
  const CliRun r = run_cli(args);
  EXPECT_TRUE(r.code == 1 || r.code == 2) << args << "\nexit " << r.code << "\n" << r.output;
  EXPECT_NE(r.output.find("error"), std::string::npos) << args << "\n" << r.output;
  for (const std::string& p : parts) EXPECT_NE(r.output.find(p), std::string::npos) << args << ": '" << p << "' not in\n" << r.output;
}

}  // namespace

TEST(Cli, NumericOptionsAreCheckedAtTheFrontDoor) {
  const fs::path d = temp_dir("numbers");
  const std::string render = "render demo --device cpu -q --width 8 --height 8 -o " + (d / "x.png").string() + " ";
  for (const char* fov : {"nan", "-1", "0", "180", "inf"}) expect_refused(render + "--fov " + fov, {"--fov"});
  expect_refused(render + "--threads -3", {"--threads"});
  expect_refused(render + "--grid-lambda 0", {"--grid-lambda"});
  expect_refused(render + "--grid-lambda nan", {"--grid-lambda"});
  expect_refused(render + "--light 1,2,nan", {"--light", "nan"});
  expect_refused(render + "--light inf,2,3", {"--light"});
  expect_refused(render + "--light 1,2,3,-1", {"--light", "negative"});
  expect_refused(render + "--camera 0,0,0,0,0,0", {"camera", "eye equals target"});
  expect_refused(render + "--camera 0,0,3,0,0,0 --up 0,0,1", {"camera", "up is parallel"});
  expect_refused(render + "--camera 0,0,3,0,0,0,nan", {"--camera"});
  const std::string bench = "bench --device cpu --views " + (d / "none.json").string() + " ";
  expect_refused(bench + "--width 0", {"--width"});
  expect_refused(bench + "--height -3", {"--height"});
  expect_refused(bench + "--runs 0", {"--runs"});
  expect_refused(bench + "--validate -3", {"--validate"});
  expect_refused(bench + "--warmup -1", {"--warmup"});
  expect_refused("trace demo --rays x.rays -o y.hits --runs 0", {"--runs"});
  expect_refused("trace demo --rays x.rays -o y.hits --threads -1", {"--threads"});
  expect_refused("info demo --grid-lambda -5", {"--grid-lambda"});
  EXPECT_FALSE(has_files(d));
  fs::remove_all(d);
}

TEST(Cli, ViewsFilesOfTheWrongShapeNameFileViewAndKey) {
  const fs::path d = temp_dir("views");
  const std::string render = "render demo --device cpu -q --width 8 --height 8 -o " + (d / "x.png").string() + " --view ";
  const std::string good = R"("mesh": "m.obj", "target": [0, 0, 0], "up": [0, 1, 0], "vfov": 40, "light": [0, 2, 0], "ao_radius": 1)";
  write_text(d / "short.json", R"({"v": {"eye": [0, 0], )" + good + "}}");
  expect_refused(render + (d / "short.json").string() + ":v", {"short.json", "view 'v'", "key 'eye'", "3 finite numbers"});
  write_text(d / "list.json", "[1, 2, 3]");
  expect_refused(render + (d / "list.json").string() + ":v", {"list.json", "expected an object"});
  write_text(d / "str.json", R"({"v": "not a view"})");
  expect_refused(render + (d / "str.json").string() + ":v", {"str.json", "view 'v'", "expected an object"});
  write_text(d / "nan.json", R"({"v": {"mesh": "m.obj", "eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0],
                                         "vfov": "wide", "light": [0, 2, 0], "ao_radius": 1}})");
  expect_refused(render + (d / "nan.json").string() + ":v", {"nan.json", "key 'vfov'", "finite number"});
  write_text(d / "same.json", R"({"v": {"eye": [0, 0, 0], )" + good + "}}");
  expect_refused(render + (d / "same.json").string() + ":v", {"same.json", "view 'v'", "eye equals target"});
  write_text(d / "missing.json", R"({"v": {"eye": [0, 0, 3]}})");
  expect_refused(render + (d / "missing.json").string() + ":v", {"missing.json", "key 'mesh'", "missing"});
  fs::remove_all(d);
}

TEST(Cli, PathsThatAreNotRegularFilesAreRefusedWithoutBlocking) {
  const fs::path d = temp_dir("fifo");
  const fs::path fifo = d / "pipe";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  fs::create_symlink(fifo, d / "pipe.obj");
  const std::string out = " -o " + (d / "x.png").string();
  expect_refused("render " + (d / "pipe.obj").string() + out, {"pipe.obj", "not a regular file (a FIFO)"});
  expect_refused("render demo --device cpu -q --view " + fifo.string() + ":v" + out, {"pipe", "a FIFO"});
  expect_refused("trace demo --rays " + fifo.string() + " -o " + (d / "x.hits").string(), {"pipe", "a FIFO"});
  expect_refused("trace demo --rays /dev/zero -o " + (d / "x.hits").string(), {"/dev/zero", "a character device"});
  expect_refused("bench --device cpu --views /dev/zero", {"/dev/zero", "a character device"});
  fs::remove(fifo);
  fs::remove(d / "pipe.obj");
  EXPECT_FALSE(has_files(d));
  fs::remove_all(d);
}

TEST(Cli, LongOutputNamesWorkAndMissingFoldersAreReportedFirst) {
  const fs::path d = temp_dir("names");
  const fs::path out = d / (std::string(251, 'i') + ".png");  // 255 bytes, the longest legal name
  const CliRun r = run_cli("render demo --device cpu -q --width 8 --height 8 -o " + out.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(out));
  EXPECT_EQ(std::distance(fs::directory_iterator(d), fs::directory_iterator()), 1) << "a temporary file was left";
  // the output folder is checked before the scene is even read
  expect_refused("render " + (d / "no-such-scene.obj").string() + " -o " + (d / "missing" / "x.png").string(),
                 {"missing", "cannot write"});
  fs::remove_all(d);
}
