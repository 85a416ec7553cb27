// cutrace trace --query: every query's raw output equals the library's answer on the same scene,
// and bad combinations of options are errors that write nothing.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "cutrace/core/file_io.h"
#include "cutrace/core/rng.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/trace/point_queries.h"
#include "cutrace/trace/ray_io.h"
#include "test_util.h"

namespace fs = std::filesystem;
using namespace cutrace;

namespace {

int run_cli(const std::string& args, std::string* output = nullptr) {
  const std::string cmd = std::string(CUTRACE_CLI_PATH) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return -1;
  std::string out;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int status = pclose(p);
  if (output) *output = out;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::vector<unsigned char> bytes_of(const fs::path& p) { return read_file_bytes(p.string()); }

uint32_t u32_at(const std::vector<unsigned char>& b, size_t off) {
  uint32_t x;
  std::memcpy(&x, b.data() + off, 4);  // the test runs on little-endian hosts, as CI does
  return x;
}
float f32_at(const std::vector<unsigned char>& b, size_t off) {
  float x;
  std::memcpy(&x, b.data() + off, 4);
  return x;
}

struct CliQueries : ::testing::Test {
  fs::path dir;
  Scene scene;
  std::vector<Ray> rays;
  std::vector<Vec3f> points;

  void SetUp() override {
    dir = fs::temp_directory_path() / ("cutrace_cli_queries_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    scene = load_scene("demo");
    const Aabb b = scene.bounds();
    Pcg32 rng(4);
    auto in_box = [&] {
      return b.lo + b.extent() * Vec3f(rng.next_float(), rng.next_float(), rng.next_float());
    };
    for (int i = 0; i < 300; ++i) {
      const Vec3f o = in_box(), t = in_box();
      rays.push_back({o, 0.f, t - o, INFINITY});
      points.push_back(in_box());
    }
    write_rays((dir / "r.rays").string(), rays.data(), rays.size());
    std::vector<unsigned char> pb(points.size() * 12);
    std::memcpy(pb.data(), points.data(), pb.size());
    write_file_atomic((dir / "p.points").string(), pb);
  }
  void TearDown() override { fs::remove_all(dir); }
  std::string path(const char* name) const { return (dir / name).string(); }
};

}  // namespace

TEST_F(CliQueries, RayQueriesEqualTheTracer) {
  Tracer tracer(scene);
  const size_t n = rays.size();
  const HitFilter cull{true};
  ASSERT_EQ(run_cli("trace demo -q --rays " + path("r.rays") + " --query closest --cull-back-faces -o " + path("c.hits")), 0);
  std::vector<Hit> want(n);
  tracer.closest_hit(rays.data(), n, want.data(), cull);
  const std::vector<Hit> got = read_hits(path("c.hits"));
  ASSERT_EQ(got.size(), n);
  for (size_t i = 0; i < n; ++i) EXPECT_EQ(got[i].prim, want[i].prim);

  ASSERT_EQ(run_cli("trace demo -q --rays " + path("r.rays") + " --query count -o " + path("n.count")), 0);
  std::vector<uint32_t> counts(n);
  tracer.count_hits(rays.data(), n, counts.data());
  const auto cb = bytes_of(path("n.count"));
  ASSERT_EQ(cb.size(), 4 * n);
  size_t total = 0;
  for (size_t i = 0; i < n; ++i) {
    total += counts[i];
    EXPECT_EQ(u32_at(cb, 4 * i), counts[i]);
  }
  EXPECT_GT(total, n);  // rays inside the scene box cross several surfaces

  ASSERT_EQ(run_cli("trace demo -q --rays " + path("r.rays") + " --query list -o " + path("l.list")), 0);
  const auto lb = bytes_of(path("l.list"));
  ASSERT_EQ(lb.size(), total * kRawListedBytes);
  size_t k = 0;
  for (uint32_t i = 0; i < n; ++i)
    for (uint32_t j = 0; j < counts[i]; ++j, ++k) {
      EXPECT_EQ(u32_at(lb, k * 20), i);
      if (j) {
        EXPECT_GT(f32_at(lb, k * 20 + 4), f32_at(lb, (k - 1) * 20 + 4));  // in t order
      }
    }
  ASSERT_EQ(run_cli("trace demo -q --rays " + path("r.rays") + " --query any -o " + path("a.occ")), 0);
  EXPECT_EQ(read_occlusion(path("a.occ")).size(), n);
}

TEST_F(CliQueries, PointQueriesEqualTheLibrary) {
  PointQueries pq(scene);
  Tracer tracer(scene);
  const size_t n = points.size();
  ASSERT_EQ(run_cli("trace demo -q --points " + path("p.points") + " --query closest-point -o " + path("c.cpts")), 0);
  std::vector<PointHit> hits(n);
  pq.closest_points(points.data(), n, hits.data());
  const auto cb = bytes_of(path("c.cpts"));
  ASSERT_EQ(cb.size(), n * kRawClosestPointBytes);
  for (size_t i = 0; i < n; ++i) {
    EXPECT_EQ(f32_at(cb, 24 * i), hits[i].point.x);
    EXPECT_EQ(u32_at(cb, 24 * i + 12), hits[i].prim);
  }
  ASSERT_EQ(run_cli("trace demo -q --points " + path("p.points") + " --query signed-distance --nsamples 3 -o " + path("s.f32")), 0);
  std::vector<float> sd(n);
  signed_distances(pq, tracer, points.data(), n, InsideTest::Parity, 3, sd.data());
  const auto sb = bytes_of(path("s.f32"));
  ASSERT_EQ(sb.size(), 4 * n);
  for (size_t i = 0; i < n; ++i) EXPECT_EQ(f32_at(sb, 4 * i), sd[i]);
  ASSERT_EQ(run_cli("trace demo -q --points " + path("p.points") + " --query occupancy --inside winding -o " + path("o.occ")), 0);
  std::vector<uint8_t> in(n);
  inside(pq, tracer, points.data(), n, InsideTest::Winding, 1, in.data());
  EXPECT_EQ(read_occlusion(path("o.occ")), in);
}

TEST_F(CliQueries, BadCombinationsWriteNothing) {
  const std::string r = " --rays " + path("r.rays"), p = " --points " + path("p.points"), o = " -o " + path("out");
  for (const std::string args : {"--query distance" + r, "--query closest" + p, "--query nearest" + r,
                                 "--query occupancy --nsamples 4" + p, "--query occupancy --inside vote" + p,
                                 "--query distance --cull-back-faces" + p, "--query count --any-hit" + r}) {
    std::string out;
    EXPECT_EQ(run_cli("trace demo " + args + o, &out), 1) << args;
    EXPECT_NE(out.find("error"), std::string::npos) << args << "\n" << out;
    EXPECT_FALSE(fs::exists(path("out"))) << args;
  }
}

// The closest-point query kind of `cutrace bench`: one validated record per view next to the rays'.
TEST_F(CliQueries, BenchClosestPointKind) {
  const std::string scenes = test::scenes_dir();
  if (!fs::exists(scenes + "/teapot.ply") || !fs::exists(scenes + "/views.json"))
    GTEST_SKIP() << "shared scenes not found at " << scenes << " (set CUTRACE_SCENES)";
  std::string out;
  ASSERT_EQ(run_cli("bench --scenes-dir " + scenes + " --scene teapot --device cpu --query rays,closest-point --points 3000"
                    " --width 32 --height 32 --runs 1 --validate 200 -o " + path("b.jsonl"), &out), 0) << out;
  std::ifstream f(path("b.jsonl"));
  std::string line;
  size_t rays = 0, points = 0;
  while (std::getline(f, line)) {
    EXPECT_NE(line.find("\"validation\":\"ok\""), std::string::npos) << line;
    rays += line.find("\"query\":\"rays\"") != std::string::npos;
    points += line.find("\"query\":\"closest-point\"") != std::string::npos && line.find("\"mpoints_per_s\"") != std::string::npos;
  }
  EXPECT_EQ(rays, 1u);
  EXPECT_EQ(points, 1u);
  EXPECT_EQ(run_cli("bench --scenes-dir " + scenes + " --scene teapot --device cpu --query nearest -o " + path("x.jsonl")), 1);
  EXPECT_FALSE(fs::exists(path("x.jsonl")));
}
