// The wavefront path tracer (render/wavefront.h over host queues) against the megakernel: the same
// options give the same image bytes, AOVs and ray counts, on scenes that exercise every stage
// (area lights, textures and normal maps, alpha MASK/BLEND re-traces, an environment map), with
// every structure; and the renderer traces through the Tracer's structure (TraceView).
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <string>

#include "cutrace/core/error.h"
#include "cutrace/render/image.h"
#include "cutrace/render/renderer.h"
#include "cutrace/render/wavefront.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "cutrace/trace/tracer.h"
#include "cli_run.h"
#include "test_util.h"
#include <nlohmann/json.hpp>

using namespace cutrace;

namespace {

RenderOptions small_path(uint32_t w, uint32_t h, uint32_t spp, int depth) {
  RenderOptions o;
  o.width = w;
  o.height = h;
  o.integrator = Integrator::Path;
  o.spp = spp;
  o.max_depth = depth;
  o.seed = 7;
  o.trace.accel = AccelKind::Bvh;
  return o;
}

bool same_bytes(const Image& a, const Image& b) {
  return a.width == b.width && a.height == b.height &&
         std::memcmp(a.pixels.data(), b.pixels.data(), a.pixels.size() * sizeof(Vec3f)) == 0;
}

/// Renders with both pipelines and expects equal bytes, rays and samples; returns the image.
Image expect_pipelines_agree(const Scene& s, RenderOptions o) {
  o.pipeline = RenderPipeline::Megakernel;
  RenderStats mega_st, wave_st;
  const Image mega = render(s, o, &mega_st);
  o.pipeline = RenderPipeline::Wavefront;
  const Image wave = render(s, o, &wave_st);
  EXPECT_TRUE(same_bytes(mega, wave)) << "wavefront image differs from the megakernel's";
  EXPECT_EQ(mega_st.rays, wave_st.rays);
  EXPECT_EQ(mega_st.spp, wave_st.spp);
  EXPECT_GT(wave_st.rays, uint64_t(o.width) * o.height * o.spp);  // more than the camera rays: bounces, shadows
  return wave;
}

double mean_luminance(const Image& img) {
  double sum = 0.0;
  for (const Vec3f& p : img.pixels) sum += luminance(p);
  return sum / img.pixels.size();
}

}  // namespace

TEST(WavefrontRender, CornellBoxEqualsMegakernel) {
  CUTRACE_REQUIRE_SCENE("cornell_box/CornellBox-Original.obj");
  const Scene s = load_scene(test::scene_path("cornell_box/CornellBox-Original.obj"));
  const Image img = expect_pipelines_agree(s, small_path(24, 24, 8, 8));
  EXPECT_GT(mean_luminance(img), 0.02);  // lit, not black
}

// Every structure the renderer can trace (the Tracer's, through TraceView in the megakernel and
// its batch queries in the wavefront) gives the same bytes; the glossy box has GGX lobes.
TEST(WavefrontRender, EveryStructureEqualsMegakernel) {
  CUTRACE_REQUIRE_SCENE("cornell_box/CornellBox-Glossy.obj");
  const Scene s = load_scene(test::scene_path("cornell_box/CornellBox-Glossy.obj"));
  RenderOptions o = small_path(16, 16, 4, 6);
  o.trace.accel = AccelKind::Brute;
  const Image ref = render(s, o);
  for (AccelKind k : {AccelKind::Bvh, AccelKind::BvhStackless, AccelKind::Grid, AccelKind::HGrid, AccelKind::KdTree,
                      AccelKind::Cwbvh}) {
    SCOPED_TRACE(to_string(k));
    o.trace.accel = k;
    const Image img = expect_pipelines_agree(s, o);
    EXPECT_TRUE(same_bytes(img, ref)) << "structures disagree";
  }
  // the binary BVH traversal (not the CPU's 8-wide layout) and the linear builders
  o.trace.accel = AccelKind::Bvh;
  o.trace.cpu_traversal = CpuTraversal::Scalar;
  EXPECT_TRUE(same_bytes(expect_pipelines_agree(s, o), ref));
  o.trace.cpu_traversal = CpuTraversal::Auto;
  o.trace.build.bvh_builder = BvhBuilder::Ploc;
  EXPECT_TRUE(same_bytes(expect_pipelines_agree(s, o), ref));
}

// Textures, normal maps, alpha MASK leaves and BLEND glass: the wavefront's alpha stages re-trace
// exactly the layers AlphaTestedTrace skips (same rays counted, same bytes), for extension and
// shadow rays.
TEST(WavefrontRender, TexturedAlphaTestedGltfEqualsMegakernel) {
  CUTRACE_REQUIRE_SCENE("glass_vase_flowers/GlassVaseFlowers.gltf");
  const Scene s = load_scene(test::scene_path("glass_vase_flowers/GlassVaseFlowers.gltf"));
  RenderOptions o = small_path(24, 24, 4, 6);
  Image albedo_m, albedo_w;
  o.aov_albedo = &albedo_m;
  o.pipeline = RenderPipeline::Megakernel;
  RenderStats ms, ws;
  const Image mega = render(s, o, &ms);
  o.aov_albedo = &albedo_w;
  o.pipeline = RenderPipeline::Wavefront;
  const Image wave = render(s, o, &ws);
  EXPECT_TRUE(same_bytes(mega, wave));
  EXPECT_TRUE(same_bytes(albedo_m, albedo_w));
  EXPECT_EQ(ms.rays, ws.rays);
  EXPECT_GT(mean_luminance(wave), 0.0);
}

TEST(WavefrontRender, TexturedUvGltfEqualsMegakernel) {
  CUTRACE_REQUIRE_SCENE("texture_coordinate_test/TextureCoordinateTest.gltf");
  const Scene s = load_scene(test::scene_path("texture_coordinate_test/TextureCoordinateTest.gltf"));
  expect_pipelines_agree(s, small_path(32, 32, 4, 4));
}

// An environment map (importance-sampled NEE, MIS against escaping BSDF samples), a sphere, AOVs,
// two passes and a thread count other than the default's.
TEST(WavefrontRender, EnvironmentMapAndAovsEqualMegakernel) {
  CUTRACE_REQUIRE_SCENE("envmaps/studio_small_03_1k.hdr");
  const std::string env = test::scene_path("envmaps/studio_small_03_1k.hdr");
  Scene s = load_scene("demo");
  RenderOptions o = small_path(20, 16, 3, 5);
  o.env_map = env;
  o.env_intensity = 0.5f;
  o.trace.threads = 2;
  Image a_m, n_m, a_w, n_w;
  std::vector<float> d_m, d_w;
  o.aov_albedo = &a_m;
  o.aov_normal = &n_m;
  o.aov_depth = &d_m;
  RenderStats ms, ws;
  const Image mega = render(s, o, &ms);
  o.pipeline = RenderPipeline::Wavefront;
  o.aov_albedo = &a_w;
  o.aov_normal = &n_w;
  o.aov_depth = &d_w;
  const Image wave = render(s, o, &ws);
  EXPECT_TRUE(same_bytes(mega, wave));
  EXPECT_TRUE(same_bytes(a_m, a_w));
  EXPECT_TRUE(same_bytes(n_m, n_w));
  ASSERT_EQ(d_m.size(), d_w.size());
  EXPECT_EQ(std::memcmp(d_m.data(), d_w.data(), d_m.size() * sizeof(float)), 0);
  EXPECT_EQ(ms.rays, ws.rays);
  EXPECT_EQ(ws.spp, 3u);
}

// Waves smaller than the image (more pixels than one host wave holds) and the time limit's pass
// structure: still the megakernel's bytes.
TEST(WavefrontRender, SeveralWavesPerSampleEqualMegakernel) {
  const Scene s = load_scene("demo");
  expect_pipelines_agree(s, small_path(300, 240, 1, 3));  // 72,000 pixels > 65,536 paths per wave
}

TEST(WavefrontRender, OptionErrors) {
  EXPECT_EQ(parse_pipeline("wavefront"), RenderPipeline::Wavefront);
  EXPECT_EQ(parse_pipeline("megakernel"), RenderPipeline::Megakernel);
  EXPECT_STREQ(to_string(RenderPipeline::Wavefront), "wavefront");
  try {
    parse_pipeline("sorted");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("megakernel, wavefront"), std::string::npos) << e.what();
  }
  RenderOptions o;
  o.pipeline = RenderPipeline::Wavefront;  // with the Whitted integrator
  try {
    render(load_scene("demo"), o);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("path integrator"), std::string::npos) << e.what();
  }
}

// The Tracer hands out its structure where its backend keeps it; an instanced Tracer refuses.
TEST(TraceView, RecordsAreTheTracersOwn) {
  const Scene s = load_scene("demo");
  TraceOptions opt;
  opt.accel = AccelKind::Bvh;
  Tracer tr(s, opt);
  const TraceView v = tr.trace_view();
  EXPECT_EQ(v.kind, AccelKind::Bvh);
  ASSERT_NE(v.built, nullptr);
  EXPECT_EQ(v.records.num_prims, s.num_primitives());
  EXPECT_EQ(v.records.prims, v.built->prims.data());  // no copy
  EXPECT_TRUE(v.wide);  // the CPU's default traversal of bvh
  for (uint32_t id = 0; id < v.records.num_prims; ++id) {
    const uint32_t slot = v.records.slot_of_id ? v.records.slot_of_id[id] : id;
    ASSERT_EQ(v.records.prims[slot].id, id);
  }
  opt.cpu_traversal = CpuTraversal::Scalar;
  EXPECT_FALSE(Tracer(s, opt).trace_view().wide);
  Scene inst;
  inst.meshes.push_back(make_icosphere(Vec3f(0.f), 1.f, 1));
  inst.instances.push_back(Instance{});
  TraceOptions iopt;
  iopt.accel = AccelKind::Bvh;
  Tracer ti(inst, iopt);
  EXPECT_THROW(ti.trace_view(), Error);
}

// `cutrace render --pipeline wavefront` writes the megakernel's image; --record appends one JSON line
// per render with the rates; bad values exit non-zero and leave no file.
TEST(WavefrontRender, CommandLine) {
  namespace fs = std::filesystem;
  const fs::path d = temp_dir("wavefront");
  const std::string common = " --width 12 --height 10 --device cpu -q --spp 2 --max-depth 3 ";
  const std::string rec = (d / "render.jsonl").string();
  for (const char* p : {"megakernel", "wavefront"}) {
    const CliRun r = run_cli("render demo -o " + (d / (std::string(p) + ".exr")).string() + common + "--integrator path --pipeline " +
                             p + " --record " + rec);
    ASSERT_EQ(r.code, 0) << r.output;
  }
  const Image a = read_exr((d / "megakernel.exr").string()), b = read_exr((d / "wavefront.exr").string());
  EXPECT_EQ(a.pixels.size(), 120u);
  EXPECT_TRUE(same_bytes(a, b));
  std::ifstream f(rec);
  std::string line;
  std::vector<nlohmann::json> lines;
  while (std::getline(f, line)) lines.push_back(nlohmann::json::parse(line));
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0]["pipeline"], "megakernel");
  EXPECT_EQ(lines[1]["pipeline"], "wavefront");
  for (const auto& l : lines) {
    EXPECT_EQ(l["record"], "render");
    EXPECT_EQ(l["spp"], 2);
    EXPECT_GT(l["samples_per_s"].get<double>(), 0.0);
    EXPECT_GT(l["mrays_per_s"].get<double>(), 0.0);
    EXPECT_EQ(l["rays"], lines[0]["rays"]);
  }
  fs::remove_all(d);
  fs::create_directories(d);
  for (const char* bad : {"--integrator path --pipeline sorted", "--pipeline wavefront --integrator whitted"}) {
    const CliRun r = run_cli("render demo -o " + (d / "x.png").string() + common + bad + " --record " + rec);
    EXPECT_NE(r.code, 0) << bad;
    EXPECT_TRUE(fs::is_empty(d)) << bad << " left a file";
  }
  fs::remove_all(d);
}
