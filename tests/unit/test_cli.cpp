// The cutrace command: exit codes and messages for good and bad input, and no partial output.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "cutrace/trace/tracer.h"
#include "test_util.h"
#include <unistd.h>

namespace fs = std::filesystem;

namespace {

struct CliRun {
  int code;
  std::string output;  // stdout + stderr
};

CliRun run_cli(const std::string& args) {
  const std::string cmd = std::string(CUTRACE_CLI_PATH) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return {-1, "popen failed"};
  std::string out;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int status = pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("cutrace_cli_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

bool has_files(const fs::path& d) { return fs::directory_iterator(d) != fs::directory_iterator(); }

}  // namespace

TEST(Cli, HelpForEachCommand) {
  for (const char* c : {"--help", "render --help", "info --help"}) {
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
  for (const char* a : {"brute", "grid", "hgrid", "bvh", "bvh-stackless", "kdtree", "cwbvh"}) {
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
