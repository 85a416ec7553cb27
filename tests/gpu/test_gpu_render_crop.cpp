// Crop windows on the GPU: the kernel's threads cover the window only (offsets and sizes that are not
// multiples of its 16x8 thread tiles) and every pixel is the one the full CUDA render gives there,
// bit for bit, the AOVs too; tiles rendered apart assemble into the full frame.
#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "cutrace/render/renderer.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/trace/tracer.h"

using namespace cutrace;

namespace {

RenderOptions crop_opts(Integrator integrator) {
  RenderOptions o;
  o.width = 75;
  o.height = 41;
  o.integrator = integrator;
  o.seed = 4;
  o.trace.device = DeviceKind::Cuda;
  if (integrator == Integrator::Path) {
    o.spp = 8;
    o.max_depth = 5;
    o.aperture = 0.02f;
  }
  return o;
}

}  // namespace

TEST(GpuCrop, WindowsHoldTheFullRendersPixels) {
  std::string why;
  if (!cuda_available(&why)) GTEST_SKIP() << "no CUDA device: " << why;
  const Scene s = load_scene("demo");
  for (Integrator integrator : {Integrator::Whitted, Integrator::Path}) {
    const bool aov = integrator == Integrator::Path;
    RenderOptions o = crop_opts(integrator);
    Image full_albedo, full_normal, albedo, normal;
    std::vector<float> full_depth, depth;
    if (aov) {
      o.aov_albedo = &full_albedo;
      o.aov_normal = &full_normal;
      o.aov_depth = &full_depth;
    }
    const Image full = render(s, o);
    if (aov) {
      o.aov_albedo = &albedo;
      o.aov_normal = &normal;
      o.aov_depth = &depth;
    }
    for (const CropWindow& w : {CropWindow{0, 0, 1, 1}, CropWindow{74, 40, 75, 41}, CropWindow{3, 5, 40, 30},
                                CropWindow{17, 0, 75, 41}, CropWindow{0, 20, 75, 21}, CropWindow{0, 0, 75, 41}}) {
      SCOPED_TRACE(std::string(to_string(integrator)) + " window " + std::to_string(w.x0) + "," + std::to_string(w.y0) +
                   "," + std::to_string(w.x1) + "," + std::to_string(w.y1));
      o.crop = w;
      const Image tile = render(s, o);
      ASSERT_EQ(tile.width, w.width());
      ASSERT_EQ(tile.height, w.height());
      for (uint32_t y = w.y0; y < w.y1; ++y)
        for (uint32_t x = w.x0; x < w.x1; ++x) {
          const size_t t = size_t(y - w.y0) * w.width() + (x - w.x0), f = size_t(y) * o.width + x;
          ASSERT_EQ(std::memcmp(&tile.pixels[t], &full.pixels[f], sizeof(Vec3f)), 0) << x << "," << y;
          if (!aov) continue;
          ASSERT_EQ(std::memcmp(&albedo.pixels[t], &full_albedo.pixels[f], sizeof(Vec3f)), 0) << x << "," << y;
          ASSERT_EQ(std::memcmp(&normal.pixels[t], &full_normal.pixels[f], sizeof(Vec3f)), 0) << x << "," << y;
          ASSERT_EQ(std::memcmp(&depth[t], &full_depth[f], sizeof(float)), 0) << x << "," << y;
        }
    }
  }
}
