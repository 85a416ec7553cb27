// Renderer: a small deterministic render of the demo scene against a stored reference image,
// and the behaviour of the integrator's options.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "cutrace/core/error.h"
#include "cutrace/render/image.h"
#include "cutrace/render/renderer.h"
#include "cutrace/render/whitted.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "test_util.h"

using namespace cutrace;

namespace {

const std::string kReference = std::string(CUTRACE_TEST_DATA) + "/render/demo_80x60.png";

Image render_demo(uint32_t threads) {
  RenderOptions opt;
  opt.width = 80;
  opt.height = 60;
  opt.trace.threads = threads;
  return render(demo_scene(), opt);
}

}  // namespace

// Tolerance: the reference was rendered by this code on x86-64 with g++; a pixel may differ by at
// most 2/255 per channel (rounding differences between compilers or fma use), at most 0.5% of
// pixels may differ more (edge pixels flipping between two triangles), and the mean absolute
// difference must stay under 0.5/255.
TEST(Render, DemoMatchesStoredReference) {
  const Image img = render_demo(0);
  if (std::getenv("CUTRACE_UPDATE_REFERENCES")) write_image(kReference, img);
  const Image ref = read_png(kReference);
  ASSERT_EQ(ref.width, img.width);
  ASSERT_EQ(ref.height, img.height);
  size_t large = 0;
  double sum = 0.0;
  for (size_t i = 0; i < img.pixels.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      const int a = linear_to_srgb8(img.pixels[i][c]), b = linear_to_srgb8(ref.pixels[i][c]);
      sum += std::abs(a - b);
      if (std::abs(a - b) > 2) ++large;
    }
  EXPECT_LE(large, img.pixels.size() * 3 / 200);
  EXPECT_LT(sum / (3.0 * img.pixels.size()), 0.5);
}

TEST(Render, ThreadCountDoesNotChangeTheImage) {
  const Image a = render_demo(1), b = render_demo(3);
  for (size_t i = 0; i < a.pixels.size(); ++i) {
    ASSERT_EQ(a.pixels[i].x, b.pixels[i].x) << i;
    ASSERT_EQ(a.pixels[i].y, b.pixels[i].y) << i;
    ASSERT_EQ(a.pixels[i].z, b.pixels[i].z) << i;
  }
}

TEST(Render, DepthAddsReflectionsAndCountsRays) {
  RenderOptions opt;
  opt.width = 40;
  opt.height = 30;
  opt.max_depth = 0;
  RenderStats s0, s5;
  const Image a = render(demo_scene(), opt, &s0);
  opt.max_depth = 5;
  const Image b = render(demo_scene(), opt, &s5);
  EXPECT_GE(s0.rays, 40u * 30u);  // at least one primary ray per pixel, plus shadow rays
  EXPECT_GT(s5.rays, s0.rays);    // mirror and glass spawn more rays
  double diff = 0.0;
  for (size_t i = 0; i < a.pixels.size(); ++i) diff += length(a.pixels[i] - b.pixels[i]);
  EXPECT_GT(diff, 1.0);
}

TEST(Render, ShadowsDarkenOccludedPoints) {
  // a floor quad and a blocker between it and the light: the point under the blocker is dark
  Scene s = make_quad_grid(1, 2.f);  // z = 0 plane, [0,2]^2, facing +z
  s.spheres.push_back({Vec3f(1.f, 1.f, 1.f), 0.3f});
  s.sphere_material.push_back(0);
  s.lights.push_back({Vec3f(1.f, 1.f, 3.f), Vec3f(9.f)});
  s.ambient = Vec3f(0.f);
  RenderOptions opt;
  opt.width = opt.height = 33;
  Camera cam;
  cam.eye = Vec3f(1.3f, 1.f, 4.f);
  cam.target = Vec3f(1.3f, 1.f, 0.f);
  cam.vfov_deg = 40.f;
  opt.camera = cam;
  const Image img = render(s, opt);
  // the image centre sees the floor at (1.3, 1): in the sphere's shadow cone? (light at x=1, the
  // sphere's shadow on z=0 has radius ~0.45 around (1, 1)) — yes: dark
  EXPECT_LT(max_component(img.at(16, 16)), 1e-6f);
  // pixel column 3 sees the floor at x ≈ 0.15, 0.85 from the shadow's centre: lit
  EXPECT_GT(max_component(img.at(3, 16)), 0.05f);
}

TEST(Render, RejectsBadOptions) {
  const Scene s = demo_scene();
  RenderOptions opt;
  opt.width = 0;
  EXPECT_THROW(render(s, opt), Error);
  opt.width = 8;
  opt.max_depth = 17;
  EXPECT_THROW(render(s, opt), Error);
  opt.max_depth = 2;
  Camera c;
  c.eye = c.target = Vec3f(1.f);
  opt.camera = c;
  EXPECT_THROW(render(s, opt), Error);
  EXPECT_THROW(render(Scene{}, RenderOptions{}), Error);  // empty scene
}

TEST(Render, CornellBoxSphereFromSharedScenes) {
  CUTRACE_REQUIRE_SCENE("cornell_box/CornellBox-Sphere.obj");
  const Scene s = load_scene(test::scene_path("cornell_box/CornellBox-Sphere.obj"));
  RenderOptions opt;
  opt.width = 48;
  opt.height = 48;
  RenderStats st;
  const Image img = render(s, opt, &st);
  EXPECT_EQ(st.num_lights, 1u);  // a point light from the emissive ceiling quad
  double mean = 0.0;
  for (const auto& p : img.pixels) mean += (p.x + p.y + p.z) / 3.0;
  mean /= img.pixels.size();
  EXPECT_GT(mean, 0.02);  // lit, not black
  EXPECT_LT(mean, 2.0);   // not blown out
}

TEST(Render, ShadingNormalsAreInterpolated) {
  // one triangle with corner normals tilted apart: the shading normal at a hit is their
  // barycentric blend, while the geometric normal stays the face's
  const PackedPrim tri = pack_triangle(Vec3f(0, 0, 0), Vec3f(1, 0, 0), Vec3f(0, 1, 0), 0);
  const Vec3f corners[3] = {normalize(Vec3f(-1, 0, 1)), normalize(Vec3f(1, 0, 1)), Vec3f(0, 0, 1)};
  const uint32_t mat = 0;
  ShadingView v;
  v.prims = &tri;
  v.num_tris = 1;
  v.tri_material = &mat;
  v.normals = corners;
  const Ray r{Vec3f(0.5f, 0.25f, 1.f), 0.f, Vec3f(0, 0, -1), INFINITY};
  const Hit h{1.f, 0u, 0.5f, 0.25f};  // weights 0.25, 0.5, 0.25
  const SurfacePoint p = surface_point(v, r, h);
  const Vec3f expect = normalize(corners[0] * 0.25f + corners[1] * 0.5f + corners[2] * 0.25f);
  EXPECT_NEAR(p.ns.x, expect.x, 1e-6f);
  EXPECT_NEAR(p.ns.z, expect.z, 1e-6f);
  EXPECT_FLOAT_EQ(p.n.z, 1.f);
  v.normals = nullptr;  // no normals: shading normal = geometric normal
  EXPECT_FLOAT_EQ(surface_point(v, r, h).ns.x, 0.f);
}
