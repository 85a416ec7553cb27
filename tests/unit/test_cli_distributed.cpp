// The command line beyond one process: `cutrace build` and --structure, `render --frames --shard`
// (N shards together = one run, reruns skip finished frames, --shard auto from SLURM and
// Kubernetes variables) and --device cuda:N.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <string>

#include "cli_run.h"
#include "cutrace/core/file_io.h"
#include "cutrace/trace/tracer.h"

namespace fs = std::filesystem;

namespace {

std::string bytes_of(const fs::path& p) {
  const auto b = cutrace::read_file_bytes(p.string());
  return std::string(b.begin(), b.end());
}

/// Five cameras around the demo scene, in CAMERAS.json form.
fs::path write_cameras(const fs::path& dir) {
  const fs::path p = dir / "cameras.json";
  std::ofstream f(p);
  f << R"([
  {"eye": [0.0, 0.0, 3.4], "target": [0, 0, 0], "vfov": 40},
  {"eye": [0.5, 0.1, 3.2], "target": [0, 0, 0], "vfov": 45, "light": [0.2, 0.7, 0.5]},
  {"eye": [-0.5, -0.1, 3.0], "target": [0, 0.1, 0], "up": [0.1, 1, 0], "vfov": 50},
  {"eye": [0.3, 0.3, 2.8], "target": [0, 0, 0], "vfov": 40},
  {"eye": [-0.2, 0.2, 3.3], "target": [0, -0.1, 0], "vfov": 35, "light": [-0.3, 0.6, 0.4]}
])";
  return p;
}

std::set<std::string> files_in(const fs::path& d) {
  std::set<std::string> out;
  for (const auto& e : fs::directory_iterator(d)) out.insert(e.path().filename().string());
  return out;
}

const char* kSize = "--width 24 --height 16 -q";

}  // namespace

TEST(CliDistributed, BuildThenRenderAndTraceWithTheStructure) {
  const fs::path d = temp_dir("build");
  const std::string s = (d / "demo.ctstruct").string();
  CliRun r = run_cli("build demo --accel kdtree -o " + s);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("kdtree"), std::string::npos) << r.output;
  ASSERT_TRUE(fs::exists(s));
  ASSERT_EQ(run_cli(std::string("render demo --accel kdtree ") + kSize + " -o " + (d / "built.exr").string()).code, 0);
  r = run_cli(std::string("render demo --structure ") + s + " " + kSize + " -o " + (d / "loaded.exr").string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(bytes_of(d / "built.exr"), bytes_of(d / "loaded.exr"));

  // a file that is not a structure, and another scene's structure: refused, nothing written
  std::ofstream(d / "junk.ctstruct") << "not a structure";
  r = run_cli(std::string("render demo --structure ") + (d / "junk.ctstruct").string() + " " + kSize + " -o " +
              (d / "x.exr").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("not a cutrace structure file"), std::string::npos) << r.output;
  std::ofstream(d / "tri.obj") << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  ASSERT_EQ(run_cli("build " + (d / "tri.obj").string() + " -o " + (d / "quad.ctstruct").string()).code, 0);
  r = run_cli("render demo --structure " + (d / "quad.ctstruct").string() + " " + kSize + " -o " + (d / "y.exr").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("not this scene's structure"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(d / "x.exr"));
  EXPECT_FALSE(fs::exists(d / "y.exr"));
  r = run_cli("build demo -o " + (d / "nofolder" / "a.ctstruct").string());
  EXPECT_EQ(r.code, 1) << r.output;
  fs::remove_all(d);
}

TEST(CliDistributed, ShardsTogetherMakeExactlyTheFramesOfOneRun) {
  const fs::path d = temp_dir("shards");
  const std::string cams = write_cameras(d).string();
  const std::string one = (d / "one" / "f_%03d.exr").string(), sharded = (d / "sharded" / "f_%03d.exr").string();
  fs::create_directories(d / "one");
  fs::create_directories(d / "sharded");
  CliRun r = run_cli("render demo --frames " + cams + " " + kSize + " -o '" + one + "'");
  ASSERT_EQ(r.code, 0) << r.output;
  for (int i = 0; i < 3; ++i) {
    r = run_cli("render demo --frames " + cams + " --shard " + std::to_string(i) + "/3 " + kSize + " -o '" + sharded + "'");
    ASSERT_EQ(r.code, 0) << r.output;
  }
  const std::set<std::string> want = {"f_000.exr", "f_001.exr", "f_002.exr", "f_003.exr", "f_004.exr"};
  EXPECT_EQ(files_in(d / "one"), want);
  EXPECT_EQ(files_in(d / "sharded"), want);
  for (const auto& f : want) EXPECT_EQ(bytes_of(d / "one" / f), bytes_of(d / "sharded" / f)) << f;
  EXPECT_NE(bytes_of(d / "one" / "f_000.exr"), bytes_of(d / "one" / "f_001.exr"));

  // frame 0 of a --frames run is what a single render with that camera gives
  r = run_cli(std::string("render demo --camera 0,0,3.4,0,0,0,40 --up 0,1,0 ") + kSize + " -o " + (d / "single.exr").string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(bytes_of(d / "single.exr"), bytes_of(d / "one" / "f_000.exr"));

  // a rerun renders only what is missing
  const auto kept = fs::last_write_time(d / "one" / "f_001.exr");
  fs::remove(d / "one" / "f_002.exr");
  fs::remove(d / "one" / "f_004.exr");
  r = run_cli("render demo --frames " + cams + " --width 24 --height 16 -o '" + one + "'");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("2 rendered, 3 already there"), std::string::npos) << r.output;
  EXPECT_EQ(files_in(d / "one"), want);
  EXPECT_EQ(fs::last_write_time(d / "one" / "f_001.exr"), kept);
  for (const auto& f : want) EXPECT_EQ(bytes_of(d / "one" / f), bytes_of(d / "sharded" / f)) << f;
  fs::remove_all(d);
}

TEST(CliDistributed, ShardAutoReadsSlurmAndKubernetesVariables) {
  const fs::path d = temp_dir("auto");
  const std::string cams = write_cameras(d).string();
  auto frames = [&](const std::string& env, const std::string& shard, const std::string& sub) {
    fs::create_directories(d / sub);
    const CliRun r = run_cli("render demo --frames " + cams + " --shard " + shard + " " + kSize + " -o '" +
                                 (d / sub / "%d.exr").string() + "'",
                             env);
    EXPECT_EQ(r.code, 0) << r.output;
    return files_in(d / sub);
  };
  EXPECT_EQ(frames("SLURM_ARRAY_TASK_ID=1 SLURM_ARRAY_TASK_COUNT=2", "auto", "slurm"),
            (std::set<std::string>{"1.exr", "3.exr"}));
  EXPECT_EQ(frames("SLURM_ARRAY_TASK_ID=3 SLURM_ARRAY_TASK_MIN=1 SLURM_ARRAY_TASK_COUNT=3", "auto", "slurm_min"),
            (std::set<std::string>{"2.exr"}));
  EXPECT_EQ(frames("JOB_COMPLETION_INDEX=0", "auto/2", "k8s"), (std::set<std::string>{"0.exr", "2.exr", "4.exr"}));
  EXPECT_EQ(frames("JOB_COMPLETION_INDEX=2 CUTRACE_SHARD_COUNT=4", "auto", "k8s_env"), (std::set<std::string>{"2.exr"}));

  struct Bad {
    std::string env, shard, words;
  } bad[] = {
      {"env -u SLURM_ARRAY_TASK_ID -u JOB_COMPLETION_INDEX", "auto", "neither SLURM_ARRAY_TASK_ID"},
      {"JOB_COMPLETION_INDEX=1", "auto", "use --shard auto/N"},
      {"SLURM_ARRAY_TASK_ID=1 SLURM_ARRAY_TASK_COUNT=2", "auto/3", "SLURM_ARRAY_TASK_COUNT is 2"},
      {"SLURM_ARRAY_TASK_ID=x SLURM_ARRAY_TASK_COUNT=2", "auto", "is not a non-negative integer"},
      {"", "3/3", "not below the count"},
      {"", "1/0", "positive integer"},
      {"", "a/2", "expected I/N"},
  };
  for (const Bad& b : bad) {
    fs::create_directories(d / "bad");
    const CliRun r = run_cli("render demo --frames " + cams + " --shard " + b.shard + " " + kSize + " -o '" +
                                 (d / "bad" / "%d.exr").string() + "'",
                             b.env);
    EXPECT_EQ(r.code, 1) << b.shard << ": " << r.output;
    EXPECT_NE(r.output.find(b.words), std::string::npos) << b.shard << ": " << r.output;
    EXPECT_TRUE(files_in(d / "bad").empty());
  }
  fs::remove_all(d);
}

TEST(CliDistributed, FramesRefuseBadPatternsAndCameraFiles) {
  const fs::path d = temp_dir("frames_bad");
  const std::string cams = write_cameras(d).string();
  CliRun r = run_cli("render demo --frames " + cams + " " + kSize + " -o " + (d / "same.exr").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("exactly one %d conversion"), std::string::npos) << r.output;
  r = run_cli("render demo --frames " + cams + " " + kSize + " -o '" + (d / "f_%s.exr").string() + "'");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("only %d"), std::string::npos) << r.output;
  r = run_cli("render demo --shard 0/2 " + std::string(kSize) + " -o " + (d / "a.exr").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("--shard needs --frames"), std::string::npos) << r.output;
  std::ofstream(d / "bad.json") << R"([{"eye": [0, 0, 3], "target": [0, 0, 0]}])";
  r = run_cli("render demo --frames " + (d / "bad.json").string() + " " + kSize + " -o '" + (d / "%d.exr").string() + "'");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("camera 0: missing 'vfov'"), std::string::npos) << r.output;
  r = run_cli("render demo --frames " + cams + " --camera 0,0,3,0,0,0 " + kSize + " -o '" + (d / "%d.exr").string() + "'");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("--frames"), std::string::npos) << r.output;
  EXPECT_EQ(files_in(d), (std::set<std::string>{"cameras.json", "bad.json"}));
  fs::remove_all(d);
}

TEST(CliDistributed, DeviceIndicesAreCheckedEverywhere) {
  const fs::path d = temp_dir("devices");
  CliRun r = run_cli(std::string("render demo --device cpu:1 ") + kSize + " -o " + (d / "a.png").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("the CPU is one device"), std::string::npos) << r.output;
  r = run_cli(std::string("render demo --device cuda:x ") + kSize + " -o " + (d / "a.png").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("index after ':'"), std::string::npos) << r.output;
  const int n = cutrace::cuda_device_count();
  r = run_cli("render demo --device cuda:" + std::to_string(n) + " " + kSize + " -o " + (d / "a.png").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("cuda:" + std::to_string(n)), std::string::npos) << r.output;
  r = run_cli("render demo --device cpu:0 " + std::string(kSize) + " -o " + (d / "b.png").string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_FALSE(fs::exists(d / "a.png"));
  fs::remove_all(d);
}
