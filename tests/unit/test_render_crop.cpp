// Crop windows (RenderOptions::crop, `cutrace render --crop`): a window holds exactly the pixels the
// full render gives there, so tiles rendered apart assemble into the full frame bit for bit; windows
// that are empty or reach outside the image are errors naming the window.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "cutrace/core/error.h"
#include "cutrace/render/image.h"
#include "cutrace/render/renderer.h"
#include "cutrace/scene/loaders.h"

using namespace cutrace;

namespace {

/// The full-frame options the tests crop: the demo room with the path tracer (several samples per
/// pixel, a thin lens, AOVs: every random dimension of a pixel sample in use) or Whitted.
RenderOptions options(Integrator integrator) {
  RenderOptions o;
  o.width = 37;  // odd sizes: tiles of 8 or 16 do not divide them
  o.height = 23;
  o.integrator = integrator;
  o.seed = 11;
  o.trace.threads = 2;
  if (integrator == Integrator::Path) {
    o.spp = 6;  // passes of 1, 1, 2, 2
    o.max_depth = 5;
    o.aperture = 0.02f;
  }
  return o;
}

/// Everything a render produces: the image and, for the path tracer, the AOVs.
struct Rendered {
  Image color, albedo, normal;
  std::vector<float> depth;
};

Rendered render_frame(const Scene& s, RenderOptions o, std::optional<CropWindow> crop) {
  Rendered f;
  o.crop = crop;
  if (o.integrator == Integrator::Path) {
    o.aov_albedo = &f.albedo;
    o.aov_normal = &f.normal;
    o.aov_depth = &f.depth;
  }
  f.color = render(s, o);
  return f;
}

/// Pixel (x, y) of the window `w` of `tile` equals pixel (x, y) of `full` in every byte.
void expect_window_equal(const Rendered& tile, const CropWindow& w, const Rendered& full, uint32_t full_width, bool aov) {
  ASSERT_EQ(tile.color.width, w.width());
  ASSERT_EQ(tile.color.height, w.height());
  for (uint32_t y = w.y0; y < w.y1; ++y)
    for (uint32_t x = w.x0; x < w.x1; ++x) {
      const size_t t = size_t(y - w.y0) * w.width() + (x - w.x0), f = size_t(y) * full_width + x;
      ASSERT_EQ(std::memcmp(&tile.color.pixels[t], &full.color.pixels[f], sizeof(Vec3f)), 0) << x << "," << y;
      if (!aov) continue;
      ASSERT_EQ(std::memcmp(&tile.albedo.pixels[t], &full.albedo.pixels[f], sizeof(Vec3f)), 0) << x << "," << y;
      ASSERT_EQ(std::memcmp(&tile.normal.pixels[t], &full.normal.pixels[f], sizeof(Vec3f)), 0) << x << "," << y;
      ASSERT_EQ(std::memcmp(&tile.depth[t], &full.depth[f], sizeof(float)), 0) << x << "," << y;
    }
}

}  // namespace

TEST(RenderCrop, WindowsHoldTheFullRendersPixels) {
  const Scene s = load_scene("demo");
  for (Integrator integrator : {Integrator::Whitted, Integrator::Path}) {
    const RenderOptions o = options(integrator);
    const Rendered full = render_frame(s, o, std::nullopt);
    const bool aov = integrator == Integrator::Path;
    // one pixel in a corner and inside, a row, a column, a window touching the right and bottom
    // edges, and the whole image
    for (const CropWindow& w : {CropWindow{0, 0, 1, 1}, CropWindow{36, 22, 37, 23}, CropWindow{17, 9, 18, 10},
                                CropWindow{0, 11, 37, 12}, CropWindow{20, 0, 21, 23}, CropWindow{5, 3, 37, 23},
                                CropWindow{0, 0, 37, 23}}) {
      SCOPED_TRACE(std::string(to_string(integrator)) + " window " + std::to_string(w.x0) + "," + std::to_string(w.y0) +
                   "," + std::to_string(w.x1) + "," + std::to_string(w.y1));
      expect_window_equal(render_frame(s, o, w), w, full, o.width, aov);
    }
  }
}

// The wavefront pipeline's windows (its waves run over the window's pixels) hold the megakernel's
// full-frame pixels too, including a window spanning several CPU waves' worth of rows.
TEST(RenderCrop, WavefrontWindowsHoldTheMegakernelsPixels) {
  const Scene s = load_scene("demo");
  const RenderOptions o = options(Integrator::Path);
  const Rendered full = render_frame(s, o, std::nullopt);
  RenderOptions wf = o;
  wf.pipeline = RenderPipeline::Wavefront;
  for (const CropWindow& w : {CropWindow{0, 0, 1, 1}, CropWindow{36, 22, 37, 23}, CropWindow{0, 11, 37, 12},
                              CropWindow{20, 0, 21, 23}, CropWindow{5, 3, 37, 23}, CropWindow{0, 0, 37, 23}}) {
    SCOPED_TRACE("window " + std::to_string(w.x0) + "," + std::to_string(w.y0) + "," + std::to_string(w.x1) + "," +
                 std::to_string(w.y1));
    expect_window_equal(render_frame(s, wf, w), w, full, o.width, true);
  }
}

// Tiles of 16x8 (not dividing 37x23: the last column and row of tiles are narrower) and of one
// pixel, rendered one by one and pasted, give the full frame; the thread count does not matter.
TEST(RenderCrop, TilesAssembleIntoTheFullFrame) {
  const Scene s = load_scene("demo");
  RenderOptions o = options(Integrator::Path);
  const Rendered full = render_frame(s, o, std::nullopt);
  o.trace.threads = 1;
  for (uint32_t tw : {16u, 1u}) {
    const uint32_t th = tw == 1 ? 1u : 8u;
    std::vector<Vec3f> pasted(full.color.pixels.size(), Vec3f(-1.f));
    const uint32_t y_step = tw == 1 ? 5u : th;  // one-pixel tiles: every fifth row (time)
    for (uint32_t y0 = 0; y0 < o.height; y0 += y_step)
      for (uint32_t x0 = 0; x0 < o.width; x0 += tw) {
        const CropWindow w{x0, y0, std::min(o.width, x0 + tw), std::min(o.height, y0 + th)};
        o.crop = w;
        const Image tile = render(s, o);
        ASSERT_EQ(tile.width, w.width());
        ASSERT_EQ(tile.height, w.height());
        for (uint32_t y = w.y0; y < w.y1; ++y)
          for (uint32_t x = w.x0; x < w.x1; ++x)
            pasted[size_t(y) * o.width + x] = tile.pixels[size_t(y - w.y0) * w.width() + (x - w.x0)];
      }
    for (uint32_t y = 0; y < o.height; y += y_step)
      for (uint32_t yy = y; yy < std::min(o.height, y + th); ++yy)
        for (uint32_t x = 0; x < o.width; ++x) {
          const size_t i = size_t(yy) * o.width + x;
          ASSERT_EQ(std::memcmp(&pasted[i], &full.color.pixels[i], sizeof(Vec3f)), 0) << "tile " << tw << ": " << x << "," << yy;
        }
  }
}

TEST(RenderCrop, EmptyOrOutsideWindowsAreErrors) {
  const Scene s = load_scene("demo");
  RenderOptions o = options(Integrator::Whitted);
  const auto message = [&](CropWindow w) {
    o.crop = w;
    try {
      render(s, o);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({3, 3, 3, 9}).find("crop window 3,3,3,9 (X0,Y0,X1,Y1) is empty"), std::string::npos);
  EXPECT_NE(message({5, 3, 4, 9}).find("is empty"), std::string::npos);
  EXPECT_NE(message({0, 9, 10, 2}).find("is empty"), std::string::npos);
  EXPECT_NE(message({0, 0, 38, 23}).find("reaches outside the 37x23 image"), std::string::npos);
  EXPECT_NE(message({0, 0, 37, 24}).find("reaches outside the 37x23 image"), std::string::npos);
  EXPECT_THROW(check_crop_window({0, 0, 1, 1}, 0, 0), Error);
  EXPECT_NO_THROW(check_crop_window({0, 0, 37, 23}, 37, 23));
}

// `cutrace render --crop`: the window's image, equal to that part of the full render's EXR; bad
// windows exit non-zero, name --crop, and write nothing.
TEST(RenderCrop, CommandLine) {
  namespace fs = std::filesystem;
  const fs::path d = fs::temp_directory_path() / ("cutrace_crop_cli_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  const std::string base = std::string(CUTRACE_CLI_PATH) + " render demo --width 30 --height 20 --device cpu -q ";
  const auto run = [&](const std::string& args) {
    const std::string err = (d / "stderr.txt").string();
    const int rc = std::system((base + args + " 2>" + err).c_str());
    std::string text;
    if (std::FILE* f = std::fopen(err.c_str(), "rb")) {
      char buf[4096];
      text.assign(buf, std::fread(buf, 1, sizeof buf, f));
      std::fclose(f);
    }
    fs::remove(err);
    return std::make_pair(rc, text);
  };
  ASSERT_EQ(run("--integrator path --spp 3 -o " + (d / "full.exr").string()).first, 0);
  ASSERT_EQ(run("--integrator path --spp 3 --crop 7,4,30,13 -o " + (d / "crop.exr").string()).first, 0);
  const Image full = read_exr((d / "full.exr").string()), crop = read_exr((d / "crop.exr").string());
  ASSERT_EQ(crop.width, 23u);
  ASSERT_EQ(crop.height, 9u);
  for (uint32_t y = 0; y < crop.height; ++y)
    for (uint32_t x = 0; x < crop.width; ++x)
      ASSERT_EQ(std::memcmp(&crop.pixels[size_t(y) * 23 + x], &full.pixels[size_t(y + 4) * 30 + x + 7], sizeof(Vec3f)), 0);
  fs::remove_all(d);
  fs::create_directories(d);
  const std::string out = " -o " + (d / "bad.png").string();
  for (const auto& [args, want] : std::vector<std::pair<std::string, std::string>>{
           {"--crop 0,0,31,20", "--crop 0,0,31,20 (X0,Y0,X1,Y1) reaches outside the 30x20 image"},
           {"--crop 0,0,30,21", "reaches outside the 30x20 image"},
           {"--crop 4,0,4,20", "--crop 4,0,4,20 (X0,Y0,X1,Y1) is empty"},
           {"--crop 1,2,3", "--crop: expected X0,Y0,X1,Y1 (four pixel coordinates >= 0), got '1,2,3'"},
           {"--crop 1,2,3,x", "--crop: expected X0,Y0,X1,Y1"},
           {"--crop -1,0,5,5", "--crop: expected X0,Y0,X1,Y1"},
           {"--crop 0,0,99999999999,5", "--crop: expected X0,Y0,X1,Y1"}}) {
    const auto [rc, err] = run(args + out);
    EXPECT_NE(rc, 0) << args;
    EXPECT_NE(err.find(want), std::string::npos) << args << ": " << err;
    EXPECT_TRUE(fs::is_empty(d)) << args << " left a file";
  }
  fs::remove_all(d);
}
