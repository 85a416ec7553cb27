// GPU path tracer (the CUDA megakernel running render/path.h): the same image as the CPU up to float
// rounding, the same bytes for the same seed, and an environment map sampled on the device.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <string>

#include "cutrace/render/renderer.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/trace/tracer.h"
#include "test_util.h"

using namespace cutrace;

namespace {

#define REQUIRE_GPU_FOR_PATHS()                                              \
  do {                                                                       \
    std::string why;                                                         \
    if (!cuda_available(&why)) GTEST_SKIP() << "no CUDA device: " << why;   \
  } while (0)

RenderOptions path_opts(DeviceKind device) {
  RenderOptions o;
  o.width = 64;
  o.height = 48;
  o.integrator = Integrator::Path;
  o.spp = 16;
  o.max_depth = 6;
  o.seed = 5;
  o.trace.device = device;
  return o;
}

/// Mean absolute difference per channel and the fraction of pixels differing by more than 0.05.
void compare(const Image& a, const Image& b, double* mean_abs, double* bad_fraction) {
  double sum = 0.0;
  size_t bad = 0;
  for (size_t i = 0; i < a.pixels.size(); ++i) {
    const Vec3f d = vabs(a.pixels[i] - b.pixels[i]);
    sum += d.x + d.y + d.z;
    if (max_component(d) > 0.05f) ++bad;
  }
  *mean_abs = sum / (3.0 * a.pixels.size());
  *bad_fraction = double(bad) / a.pixels.size();
}

}  // namespace

// Same samples on both backends: paths agree except where float rounding (device sinf/cosf/sqrtf
// against glibc's) sends a path another way — a few pixels, small on average.
TEST(GpuPath, DemoMatchesCpu) {
  REQUIRE_GPU_FOR_PATHS();
  const Scene s = load_scene("demo");
  const Image cpu = render(s, path_opts(DeviceKind::Cpu));
  RenderStats st;
  const Image gpu = render(s, path_opts(DeviceKind::Cuda), &st);
  EXPECT_EQ(st.spp, 16u);
  EXPECT_GT(st.rays, 64u * 48u * 16u);
  double mean_abs, bad;
  compare(cpu, gpu, &mean_abs, &bad);
  EXPECT_LT(mean_abs, 0.01);
  EXPECT_LT(bad, 0.05);
}

TEST(GpuPath, SameSeedSameBytes) {
  REQUIRE_GPU_FOR_PATHS();
  const Scene s = load_scene("demo");
  const Image a = render(s, path_opts(DeviceKind::Cuda)), b = render(s, path_opts(DeviceKind::Cuda));
  for (size_t i = 0; i < a.pixels.size(); ++i)
    for (int c = 0; c < 3; ++c) ASSERT_EQ(a.pixels[i][c], b.pixels[i][c]) << i;
}

TEST(GpuPath, EnvironmentMapMatchesCpu) {
  REQUIRE_GPU_FOR_PATHS();
  const std::string env = std::string(CUTRACE_SCENES_DEFAULT) + "/envmaps/studio_small_03_1k.hdr";
  if (!std::filesystem::exists(env)) GTEST_SKIP() << env << " not found";
  const Scene s = load_scene("demo");
  RenderOptions c = path_opts(DeviceKind::Cpu), g = path_opts(DeviceKind::Cuda);
  c.env_map = g.env_map = env;
  const Image cpu = render(s, c);
  const Image gpu = render(s, g);
  double mean_abs, bad;
  compare(cpu, gpu, &mean_abs, &bad);
  EXPECT_LT(mean_abs, 0.02);
  EXPECT_LT(bad, 0.08);
}

// Textures on the device: the texel array and descriptors copied like the other buffers and read by
// the same sampler; alpha-masked leaves (MASK), a BLEND vase and normal maps (Glass Vase), base colour,
// metallic-roughness, normal and emissive maps with KHR_texture_transform (Toy Car).
TEST(GpuPath, TexturedGltfMatchesCpu) {
  REQUIRE_GPU_FOR_PATHS();
  for (const char* rel : {"glass_vase_flowers/GlassVaseFlowers.gltf", "toy_car/ToyCar.gltf"}) {
    CUTRACE_REQUIRE_SCENE(rel);
    const Scene s = load_scene(test::scene_path(rel));
    const Image cpu = render(s, path_opts(DeviceKind::Cpu));
    const Image gpu = render(s, path_opts(DeviceKind::Cuda));
    double mean_abs, bad;
    compare(cpu, gpu, &mean_abs, &bad);
    EXPECT_LT(mean_abs, 0.02) << rel;
    EXPECT_LT(bad, 0.08) << rel;
  }
}

// The wavefront pipeline on the device (a kernel per stage, queues in device memory, the Tracer's
// device queries) gives the megakernel's bytes for the same options: the Cornell box, alpha-tested
// and textured glTFs, an environment map with AOVs; the GPU-built BVH (lbvh) as well.
TEST(GpuPath, WavefrontEqualsMegakernel) {
  REQUIRE_GPU_FOR_PATHS();
  const auto same = [](const Image& a, const Image& b) {
    return a.pixels.size() == b.pixels.size() && std::memcmp(a.pixels.data(), b.pixels.data(), a.pixels.size() * sizeof(Vec3f)) == 0;
  };
  const auto check = [&](const Scene& s, RenderOptions o, const char* what) {
    Image albedo_m, albedo_w;
    o.aov_albedo = &albedo_m;
    RenderStats ms, ws;
    o.pipeline = RenderPipeline::Megakernel;
    const Image mega = render(s, o, &ms);
    o.pipeline = RenderPipeline::Wavefront;
    o.aov_albedo = &albedo_w;
    const Image wave = render(s, o, &ws);
    EXPECT_TRUE(same(mega, wave)) << what;
    EXPECT_TRUE(same(albedo_m, albedo_w)) << what;
    EXPECT_EQ(ms.rays, ws.rays) << what;
  };
  RenderOptions o = path_opts(DeviceKind::Cuda);
  o.trace.accel = AccelKind::Bvh;
  check(load_scene("demo"), o, "demo");
  const std::string env = std::string(CUTRACE_SCENES_DEFAULT) + "/envmaps/studio_small_03_1k.hdr";
  if (std::filesystem::exists(env)) {
    RenderOptions e = o;
    e.env_map = env;
    check(load_scene("demo"), e, "demo + environment map");
  }
  for (const char* rel : {"cornell_box/CornellBox-Original.obj", "glass_vase_flowers/GlassVaseFlowers.gltf",
                          "toy_car/ToyCar.gltf"}) {
    if (!test::have_scene(rel)) continue;
    const Scene s = load_scene(test::scene_path(rel));
    check(s, o, rel);
    RenderOptions l = o;
    l.trace.build.bvh_builder = BvhBuilder::Lbvh;  // built on the device
    check(s, l, rel);
    RenderOptions c = o;
    c.trace.accel = AccelKind::Cwbvh;
    check(s, c, rel);
  }
}
