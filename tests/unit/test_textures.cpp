// Textures: the sampler (wrap modes, bilinear filtering, sRGB), textured renders whose pixels are
// checked against the texture at the pixel's texture coordinates, alpha-masked cut-outs for camera
// and shadow rays, normal maps (derived and glTF tangents), loader errors, and the shared textured
// glTF scenes.
#include <gtest/gtest.h>
#include <stb/stb_image_write.h>  // the test writes its own PNGs (implemented in the library)

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "../cli_run.h"
#include "cutrace/core/error.h"
#include "cutrace/render/image.h"
#include "cutrace/render/renderer.h"
#include "cutrace/render/texture.h"
#include "cutrace/scene/loaders.h"
#include "test_util.h"

using namespace cutrace;
namespace fs = std::filesystem;

namespace {

/// A PNG of RGBA8 texels (row 0 = the top of the image).
std::string png_bytes(uint32_t w, uint32_t h, const std::vector<uint8_t>& rgba) {
  std::string out;
  const auto append = [](void* ctx, void* data, int size) {
    static_cast<std::string*>(ctx)->append(static_cast<const char*>(data), size_t(size));
  };
  EXPECT_TRUE(stbi_write_png_to_func(append, &out, int(w), int(h), 4, rgba.data(), int(w * 4)));
  return out;
}

/// A 4 × 2 RGBA texture with every texel different.
const std::vector<uint8_t> kTexels = {10, 200, 30, 255,  250, 20, 90, 255,   60, 60, 220, 255,  128, 128, 128, 255,
                                      0, 0, 0, 255,      255, 255, 255, 255, 200, 100, 0, 255,  35, 170, 240, 255};
constexpr uint32_t kTexW = 4, kTexH = 2;

/// The sRGB decoding curve, in double (the reference).
double srgb(double c) { return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4); }

/// Reference bilinear lookup of kTexels at uv, written out independently of render/texture.h.
Vec3f reference_bilinear(const std::vector<uint8_t>& tex, uint32_t w, uint32_t h, double u, double v, TextureWrap mode,
                         bool srgb_decode) {
  const auto wrap = [mode](long i, long n) {
    if (mode == TextureWrap::ClampToEdge) return std::min(std::max(i, 0L), n - 1);
    if (mode == TextureWrap::MirroredRepeat) {
      const long p = ((i % (2 * n)) + 2 * n) % (2 * n);
      return p < n ? p : 2 * n - 1 - p;
    }
    return ((i % n) + n) % n;
  };
  const double x = u * w - 0.5, y = v * h - 0.5;
  const long x0 = long(std::floor(x)), y0 = long(std::floor(y));
  const double ax = x - x0, ay = y - y0;
  double out[3] = {0, 0, 0};
  for (int dy = 0; dy < 2; ++dy)
    for (int dx = 0; dx < 2; ++dx) {
      const long tx = wrap(x0 + dx, long(w)), ty = wrap(y0 + dy, long(h));
      const double wgt = (dx ? ax : 1 - ax) * (dy ? ay : 1 - ay);
      for (int c = 0; c < 3; ++c) {
        const double t = tex[(size_t(ty) * w + size_t(tx)) * 4 + c] / 255.0;
        out[c] += wgt * (srgb_decode ? srgb(t) : t);
      }
    }
  return Vec3f(float(out[0]), float(out[1]), float(out[2]));
}

/// Adds the quad a, b, c, d (counter-clockwise seen from the side it faces) with corner texture
/// coordinates ta..td and material m.
void add_quad(Scene& s, Vec3f a, Vec3f b, Vec3f c, Vec3f d, Vec2f ta, Vec2f tb, Vec2f tc, Vec2f td, uint32_t m) {
  const uint32_t base = static_cast<uint32_t>(s.positions.size());
  for (Vec3f p : {a, b, c, d}) s.positions.push_back(p);
  for (uint32_t i : {0u, 1u, 2u, 0u, 2u, 3u}) s.indices.push_back(base + i);
  for (Vec2f t : {ta, tb, tc, ta, tc, td}) s.uvs.push_back(t);
  s.tri_material.push_back(m);
  s.tri_material.push_back(m);
}

/// Camera at (0, 0, dist) looking down −z whose vertical field of view spans y ∈ [−1, 1] at z = 0.
Camera facing_camera(float dist) {
  return Camera{Vec3f(0.f, 0.f, dist), Vec3f(0.f), Vec3f(0.f, 1.f, 0.f), float(2.0 * std::atan(1.0 / dist) * 180.0 / M_PI)};
}

/// Where the centre ray of pixel (x, y) meets the plane z = 0.
Vec3f plane_point(const Camera& cam, uint32_t w, uint32_t h, uint32_t x, uint32_t y) {
  const Ray r = primary_ray(make_camera_frame(cam, w, h), x, y);
  const double t = -double(r.org.z) / r.dir.z;
  return Vec3f(float(r.org.x + t * r.dir.x), float(r.org.y + t * r.dir.y), 0.f);
}

RenderOptions whitted(uint32_t w, uint32_t h) {
  RenderOptions o;
  o.width = w;
  o.height = h;
  o.trace.threads = 2;
  return o;
}

class TempDir : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("cutrace_textures_" + std::to_string(::getpid()) + "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) const {
    const std::string p = (dir_ / name).string();
    std::ofstream(p, std::ios::binary) << text;
    return p;
  }
  fs::path dir_;
};

}  // namespace

TEST(TextureSampler, WrapModes) {
  EXPECT_EQ(wrap_texel(-1, 4, TextureWrap::Repeat), 3u);
  EXPECT_EQ(wrap_texel(4, 4, TextureWrap::Repeat), 0u);
  EXPECT_EQ(wrap_texel(-5, 4, TextureWrap::Repeat), 3u);
  EXPECT_EQ(wrap_texel(-1, 4, TextureWrap::ClampToEdge), 0u);
  EXPECT_EQ(wrap_texel(9, 4, TextureWrap::ClampToEdge), 3u);
  // mirrored repeat: 0 1 2 3 | 3 2 1 0 | 0 1 ...
  const uint32_t mirrored[] = {0, 1, 2, 3, 3, 2, 1, 0, 0, 1};
  for (int i = 0; i < 10; ++i) EXPECT_EQ(wrap_texel(i, 4, TextureWrap::MirroredRepeat), mirrored[i]) << i;
  EXPECT_EQ(wrap_texel(-1, 4, TextureWrap::MirroredRepeat), 0u);
  EXPECT_EQ(wrap_texel(-2, 4, TextureWrap::MirroredRepeat), 1u);
}

TEST(TextureSampler, BilinearFiltersDecodedValues) {
  // two texels, 128 and 255: halfway between them (u = 0.5) the filter averages linear values,
  // so an sRGB texture gives (srgb(128/255) + 1) / 2, a data texture (128/255 + 1) / 2
  const std::vector<uint8_t> texels = {128, 128, 128, 0, 255, 255, 255, 255};
  TextureDesc d;
  d.width = 2;
  d.height = 1;
  d.wrap_s = d.wrap_t = TextureWrap::ClampToEdge;
  const TextureView tv{texels.data(), &d, 1};
  const Vec4f lin = sample_texture(tv, 0, Vec2f{0.5f, 0.5f}, false);
  const Vec4f col = sample_texture(tv, 0, Vec2f{0.5f, 0.5f}, true);
  EXPECT_NEAR(lin.x, (128.0 / 255 + 1) / 2, 1e-6);
  EXPECT_NEAR(col.x, (srgb(128.0 / 255) + 1) / 2, 1e-6);
  EXPECT_NEAR(col.x, (0.2158605 + 1) / 2, 1e-6);
  EXPECT_NEAR(col.w, 0.5, 1e-6);  // alpha is never decoded
  // at a texel centre: the texel itself
  EXPECT_NEAR(sample_texture(tv, 0, Vec2f{0.25f, 0.5f}, true).x, srgb(128.0 / 255), 1e-6);
  // nearest: the texel holding uv
  d.nearest = 1;
  EXPECT_NEAR(sample_texture(tv, 0, Vec2f{0.49f, 0.5f}, false).x, 128.0 / 255, 1e-6);
  EXPECT_NEAR(sample_texture(tv, 0, Vec2f{0.51f, 0.5f}, false).x, 1.0, 1e-6);
  // non-finite coordinates read a texel, not memory elsewhere
  EXPECT_TRUE(std::isfinite(sample_texture(tv, 0, Vec2f{NAN, INFINITY}, false).x));
}

TEST(TextureSampler, StoreDecodesPngRowsTopFirstAndRefusesBadData) {
  TextureStore ts;
  uint32_t w = 0, h = 0;
  const uint64_t off = ts.add_image(png_bytes(kTexW, kTexH, kTexels), "tex.png", &w, &h);
  EXPECT_EQ(off, 0u);
  EXPECT_EQ(w, kTexW);
  EXPECT_EQ(h, kTexH);
  EXPECT_EQ(ts.texels, kTexels);
  try {
    ts.add_image("not an image at all", "broken.png", &w, &h);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("broken.png: texture: not a PNG or JPEG"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ts.add_image("", "empty.png", &w, &h), Error);
  const std::string png = png_bytes(kTexW, kTexH, kTexels);
  EXPECT_THROW(ts.add_image(png.substr(0, png.size() / 2), "truncated.png", &w, &h), Error);
  EXPECT_EQ(ts.texels.size(), kTexels.size());  // nothing half-added
}

// A quad filling the view, emitting its texture (Whitted at the pixel centres: radiance = the
// emissive map's value there), texture coordinates from −0.5 to 1.5 so every wrap mode shows.
TEST(TexturedRender, PixelsEqualTheTextureAtTheirCoordinates) {
  for (TextureWrap mode : {TextureWrap::Repeat, TextureWrap::ClampToEdge, TextureWrap::MirroredRepeat}) {
    Scene s;
    uint32_t w, h;
    const uint64_t off = s.textures.add_image(png_bytes(kTexW, kTexH, kTexels), "tex.png", &w, &h);
    Material m;
    m.diffuse = Vec3f(0.f);
    m.emission = Vec3f(1.f);
    m.emissive_map.texture = s.textures.add_texture(off, w, h, mode, mode, false, "tex.png", true);
    const uint32_t mat = s.add_material("emitter", m);
    // (x, y) ↦ uv = (x + 0.5, 0.5 − y) · ... : u = −0.5 at x = −1, 1.5 at x = 1; v = −0.5 at the top
    add_quad(s, Vec3f(-1, -1, 0), Vec3f(1, -1, 0), Vec3f(1, 1, 0), Vec3f(-1, 1, 0), Vec2f{-0.5f, 1.5f}, Vec2f{1.5f, 1.5f},
             Vec2f{1.5f, -0.5f}, Vec2f{-0.5f, -0.5f}, mat);
    s.ambient = Vec3f(0.f);
    const Camera cam = facing_camera(3.f);
    RenderOptions o = whitted(24, 24);
    o.camera = cam;
    o.lights = {PointLight{Vec3f(0, 0, 5), Vec3f(0.f)}};
    const Image img = render(s, o);
    for (uint32_t y = 0; y < 24; ++y)
      for (uint32_t x = 0; x < 24; ++x) {
        const Vec3f p = plane_point(cam, 24, 24, x, y);
        const Vec3f want = reference_bilinear(kTexels, kTexW, kTexH, p.x + 0.5, 0.5 - p.y, mode, true);
        const Vec3f got = img.pixels[size_t(y) * 24 + x];
        for (int c = 0; c < 3; ++c) ASSERT_NEAR(got[c], want[c], 2e-4) << "wrap " << int(mode) << " pixel " << x << "," << y;
      }
  }
}

// MTL map_Kd / map_Ke with -s and -o, OBJ vt flipped to the image's top-left origin.
TEST_F(TempDir, ObjMapsAndFlippedTextureCoordinates) {
  write("tex.png", png_bytes(kTexW, kTexH, kTexels));
  write("m.mtl", "newmtl lit\nKd 0.5 0.5 0.5\nKe 1 1 1\nmap_Kd tex.png\nmap_Ke -s 2 2 -o 0.25 0 tex.png\n");
  const std::string obj = write("q.obj",
                                "mtllib m.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                                "usemtl lit\nf 1/1 2/2 3/3 4/4\n");
  const Scene s = load_obj(obj);
  ASSERT_EQ(s.uvs.size(), 6u);
  // corner 0 is vertex 1, vt (0, 0): the bottom of the image, v = 1 once flipped
  EXPECT_EQ(s.uvs[0].x, 0.f);
  EXPECT_EQ(s.uvs[0].y, 1.f);
  EXPECT_EQ(s.uvs[2].y, 0.f);  // vt (1, 1): the top row
  const Material& m = s.materials[s.tri_material[0]];
  ASSERT_TRUE(m.base_color_map.used());
  ASSERT_TRUE(m.emissive_map.used());
  EXPECT_EQ(s.textures.size(), 2u);
  // -s 2 2 -o 0.25 0 on OBJ's (u, v) = u' = 2u + 0.25, v' = 2v; flipped: v_f' = 2 v_f − 1
  const Vec2f t = slot_uv(m.emissive_map, Vec2f{0.5f, 0.25f});
  EXPECT_NEAR(t.x, 1.25f, 1e-6);
  EXPECT_NEAR(t.y, -0.5f, 1e-6);

  // the render's emission is Ke × the map at the transformed coordinates (diffuse off: Kd × map_Kd
  // then only adds the lit term, so the light is black)
  RenderOptions o = whitted(16, 16);
  const Camera cam = facing_camera(3.f);
  o.camera = cam;
  o.lights = {PointLight{Vec3f(0, 0, 5), Vec3f(0.f)}};
  Scene dark = s;
  dark.ambient = Vec3f(0.f);
  const Image img = render(dark, o);
  for (uint32_t y = 0; y < 16; y += 3)
    for (uint32_t x = 0; x < 16; x += 3) {
      const Vec3f p = plane_point(cam, 16, 16, x, y);
      const double u = (p.x + 1) / 2, v = (1 - p.y) / 2;  // the scene's (flipped) coordinates
      const Vec3f want = reference_bilinear(kTexels, kTexW, kTexH, 2 * u + 0.25, 2 * v - 1, TextureWrap::Repeat, true);
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(img.pixels[size_t(y) * 16 + x][c], want[c], 2e-4) << x << "," << y;
    }
}

namespace {

/// A mask quad at z = 0 over x, y ∈ [−1, 1] (left half alpha 0, right half 1: a 2 × 1 texture with
/// nearest filtering) in front of a large white receiver at z = −1, lit by a point light at
/// (0, 0, 3) between the camera and the mask; without the mask, a quad outside the view and the
/// light's paths stands in for it.
Scene mask_scene(bool with_mask, AlphaMode mode) {
  Scene s;
  s.ambient = Vec3f(0.f);
  Material white;
  white.diffuse = Vec3f(0.8f);
  const uint32_t recv = s.add_material("receiver", white);
  add_quad(s, Vec3f(-4, -4, -1), Vec3f(4, -4, -1), Vec3f(4, 4, -1), Vec3f(-4, 4, -1), Vec2f{}, Vec2f{}, Vec2f{}, Vec2f{}, recv);
  if (with_mask) {
    uint32_t w, h;
    const uint64_t off = s.textures.add_image(png_bytes(2, 1, {255, 255, 255, 0, 255, 255, 255, 255}), "mask.png", &w, &h);
    Material m;
    m.diffuse = Vec3f(0.6f, 0.1f, 0.1f);
    m.alpha_mode = mode;
    m.alpha_cutoff = 0.5f;
    m.base_color_map.texture = s.textures.add_texture(off, w, h, TextureWrap::ClampToEdge, TextureWrap::ClampToEdge, true, "mask.png", true);
    const uint32_t mask = s.add_material("mask", m);
    add_quad(s, Vec3f(-1, -1, 0), Vec3f(1, -1, 0), Vec3f(1, 1, 0), Vec3f(-1, 1, 0), Vec2f{0, 1}, Vec2f{1, 1}, Vec2f{1, 0},
             Vec2f{0, 0}, mask);
  } else {
    // a small opaque quad out of every ray's way keeps the scene's bounds (and so the ray offsets) alike
    add_quad(s, Vec3f(-4, -4, 0), Vec3f(-3.5f, -4, 0), Vec3f(-3.5f, -3.5f, 0), Vec3f(-4, -3.5f, 0), Vec2f{}, Vec2f{}, Vec2f{},
             Vec2f{}, recv);
  }
  s.lights.push_back({Vec3f(0, 0, 3), Vec3f(20.f)});
  return s;
}

}  // namespace

// Through the cut-out half, camera rays reach the receiver and the receiver's shadow rays reach the
// light: those pixels equal the render without the mask. Where alpha is 1 the mask is seen; with
// alpha mode OPAQUE it is seen (and casts its shadow) everywhere.
TEST(AlphaMask, CutOutIsSeeThroughForCameraAndShadowRays) {
  for (Integrator integ : {Integrator::Whitted, Integrator::Path}) {
    RenderOptions o = whitted(32, 32);
    o.camera = facing_camera(4.f);
    o.integrator = integ;
    if (integ == Integrator::Path) {
      o.spp = 4;
      o.max_depth = 1;  // direct light only: bounce rays that reach the (black-emitting) mask add nothing
    }
    const Image masked = render(mask_scene(true, AlphaMode::Mask), o);
    const Image open = render(mask_scene(false, AlphaMode::Mask), o);
    const Image opaque = render(mask_scene(true, AlphaMode::Opaque), o);
    uint32_t left_lit = 0;
    for (uint32_t y = 1; y < 31; ++y)
      for (uint32_t x = 1; x < 31; ++x) {
        const size_t i = size_t(y) * 32 + x;
        if (x < 15) {  // the cut-out half (x < 0 on the mask; its shadow rays cross it at 3/4 of x)
          for (int c = 0; c < 3; ++c) ASSERT_EQ(masked.pixels[i][c], open.pixels[i][c]) << to_string(integ) << " " << x << "," << y;
          EXPECT_NE(opaque.pixels[i].y, open.pixels[i].y);
          left_lit += open.pixels[i].y > 0.01f;
        } else if (x > 16) {
          EXPECT_NE(masked.pixels[i].x, open.pixels[i].x) << x << "," << y;  // the mask itself
          EXPECT_EQ(masked.pixels[i].x, opaque.pixels[i].x);
        }
      }
    EXPECT_EQ(left_lit, 14u * 30u) << "the receiver is lit through the cut-out";
  }
}

// BLEND: stochastic coverage — over many samples, a pixel seen through a BLEND layer of alpha a
// averages a × the layer + (1 − a) × what is behind it.
TEST(AlphaMask, BlendAveragesCoverage) {
  Scene s;
  s.ambient = Vec3f(0.f);
  Material back;
  back.diffuse = Vec3f(0.f);
  back.emission = Vec3f(0.f, 1.f, 0.f);
  add_quad(s, Vec3f(-4, -4, -1), Vec3f(4, -4, -1), Vec3f(4, 4, -1), Vec3f(-4, 4, -1), Vec2f{}, Vec2f{}, Vec2f{}, Vec2f{},
           s.add_material("back", back));
  Material glassy;
  glassy.diffuse = Vec3f(0.f);
  glassy.emission = Vec3f(1.f, 0.f, 0.f);
  glassy.alpha = 0.25f;
  glassy.alpha_mode = AlphaMode::Blend;
  add_quad(s, Vec3f(-1, -1, 0), Vec3f(1, -1, 0), Vec3f(1, 1, 0), Vec3f(-1, 1, 0), Vec2f{}, Vec2f{}, Vec2f{}, Vec2f{},
           s.add_material("blend", glassy));
  RenderOptions o = whitted(8, 8);
  o.camera = facing_camera(4.f);
  o.integrator = Integrator::Path;
  o.spp = 256;
  o.max_depth = 0;
  const Image img = render(s, o);
  double red = 0, green = 0;
  for (const Vec3f& p : img.pixels) {
    red += p.x;
    green += p.y;
  }
  red /= img.pixels.size();
  green /= img.pixels.size();
  EXPECT_NEAR(red, 0.25, 0.02);
  EXPECT_NEAR(green, 0.75, 0.02);
}

namespace {

/// A quad facing +z over x, y ∈ [−1, 1] (u along +x, v down the image = along −y), white Lambert,
/// its normal map one texel of tangent-space normal nt; a distant light along `to_light`.
Scene normal_map_scene(Vec3f nt, Vec3f to_light, const Vec4f* tangent) {
  Scene s;
  s.ambient = Vec3f(0.f);
  uint32_t w, h;
  const auto enc = [](float x) { return uint8_t(std::lround((0.5f + 0.5f * x) * 255.f)); };
  const uint64_t off = s.textures.add_image(png_bytes(1, 1, {enc(nt.x), enc(nt.y), enc(nt.z), 255}), "n.png", &w, &h);
  Material m;
  m.diffuse = Vec3f(1.f);
  m.normal_map.texture = s.textures.add_texture(off, w, h, TextureWrap::Repeat, TextureWrap::Repeat, false, "n.png", false);
  add_quad(s, Vec3f(-1, -1, 0), Vec3f(1, -1, 0), Vec3f(1, 1, 0), Vec3f(-1, 1, 0), Vec2f{0, 1}, Vec2f{1, 1}, Vec2f{1, 0},
           Vec2f{0, 0}, s.add_material("bumpy", m));
  if (tangent) s.tangents.assign(6, *tangent);
  s.lights.push_back({normalize(to_light) * 1000.f, Vec3f(1e6f)});
  return s;
}

/// Whitted's Lambert term at the centre pixel of a 9 × 9 render: I / d² × cos.
float centre_shading(const Scene& s) {
  RenderOptions o = whitted(9, 9);
  o.camera = facing_camera(3.f);
  return render(s, o).pixels[4 * 9 + 4].x;
}

/// The texel's normal as the sampler decodes it (8-bit, linear), normalized.
Vec3f decoded(Vec3f nt) {
  const auto q = [](float x) { return 2.f * (std::lround((0.5f + 0.5f * x) * 255.f) / 255.f) - 1.f; };
  return normalize(Vec3f(q(nt.x), q(nt.y), q(nt.z)));
}

}  // namespace

// The tangent frame: x along ∂p/∂u (+x here), y up the image (+y), z the surface normal. A normal
// map tilted towards +x (red) or +y (green) brightens the quad for a light on that side by exactly
// the cosine of the tilted normal; a glTF tangent with w = −1 flips the y axis.
TEST(NormalMap, TiltsShadingByTheTangentSpaceNormal) {
  const float s30 = 0.5f, c30 = std::sqrt(3.f) / 2.f;
  const Vec3f flat(0, 0, 1), red(s30, 0, c30), green(0, s30, c30);
  const Vec3f light_x = normalize(Vec3f(1, 0, 1)), light_y = normalize(Vec3f(0, 1, 1));
  const auto expect = [](Vec3f n, Vec3f l) { return std::max(0.f, dot(n, l)); };  // I / d² = 1
  EXPECT_NEAR(centre_shading(normal_map_scene(flat, light_x, nullptr)), expect(decoded(flat), light_x), 2e-3);
  EXPECT_NEAR(centre_shading(normal_map_scene(red, light_x, nullptr)), expect(decoded(red), light_x), 2e-3);
  EXPECT_NEAR(centre_shading(normal_map_scene(green, light_y, nullptr)), expect(decoded(green), light_y), 2e-3);
  EXPECT_GT(centre_shading(normal_map_scene(red, light_x, nullptr)), centre_shading(normal_map_scene(flat, light_x, nullptr)) + 0.1f);
  // glTF tangents: (1, 0, 0, +1) is the frame derived above; w = −1 turns green towards −y
  const Vec4f plus{1, 0, 0, 1}, minus{1, 0, 0, -1};
  EXPECT_NEAR(centre_shading(normal_map_scene(green, light_y, &plus)), expect(decoded(green), light_y), 2e-3);
  const Vec3f g = decoded(green);
  EXPECT_NEAR(centre_shading(normal_map_scene(green, light_y, &minus)), expect(Vec3f(g.x, -g.y, g.z), light_y), 2e-3);
}

TEST_F(TempDir, BadTextureFilesAndIndicesGiveClearErrors) {
  const auto message = [](auto&& f) {
    try {
      f();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  write("junk.png", "this is no PNG");
  write("tex.png", png_bytes(kTexW, kTexH, kTexels));
  const std::string quad = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nusemtl a\nf 1/1 2/2 3/3\n";
  const auto obj_with = [&](const std::string& mtl) {
    write("m.mtl", "newmtl a\n" + mtl + "\n");
    return load_obj(write("q.obj", "mtllib m.mtl\n" + quad));
  };
  std::string e = message([&] { obj_with("map_Kd junk.png"); });
  EXPECT_NE(e.find("m.mtl:2: map_Kd:"), std::string::npos) << e;
  EXPECT_NE(e.find("junk.png: texture: not a PNG or JPEG"), std::string::npos) << e;
  e = message([&] { obj_with("map_Kd missing.png"); });
  EXPECT_NE(e.find("m.mtl:2: map_Kd: cannot open file"), std::string::npos) << e;
  EXPECT_NE(e.find("missing.png"), std::string::npos) << e;
  e = message([&] { obj_with("map_Kd -blendu off tex.png"); });
  EXPECT_NE(e.find("option -blendu is not supported"), std::string::npos) << e;
  e = message([&] { obj_with("map_Kd ../../tex.png"); });
  EXPECT_NE(e.find("outside the scene folder"), std::string::npos) << e;
  e = message([&] {
    write("m.mtl", "newmtl a\nmap_Kd tex.png\n");
    load_obj(write("q.obj", "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n"));
  });
  EXPECT_NE(e.find("q.obj:6: face without texture coordinates"), std::string::npos) << e;

  // glTF: a texture index past the file's textures, a texture whose image is missing or broken
  std::string bin;
  const float pos[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0}, uv[6] = {0, 0, 1, 0, 0, 1};
  bin.append(reinterpret_cast<const char*>(pos), sizeof pos);
  bin.append(reinterpret_cast<const char*>(uv), sizeof uv);
  write("t.bin", bin);
  const auto gltf_with = [&](const std::string& texture_json, int index) {
    const std::string json = R"({"asset":{"version":"2.0"},"buffers":[{"uri":"t.bin","byteLength":60}],
      "bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":24}],
      "accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]},
                   {"bufferView":1,"componentType":5126,"count":3,"type":"VEC2"}],
      "meshes":[{"primitives":[{"attributes":{"POSITION":0,"TEXCOORD_0":1},"material":0}]}],
      "nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}],)" + texture_json +
                             R"(,"materials":[{"pbrMetallicRoughness":{"baseColorTexture":{"index":)" + std::to_string(index) + "}}}]}";
    return load_gltf(write("t.gltf", json));
  };
  const Scene ok = gltf_with(R"("images":[{"uri":"tex.png"}],"textures":[{"source":0}])", 0);
  EXPECT_EQ(ok.textures.size(), 1u);
  EXPECT_EQ(ok.uvs.size(), 3u);
  e = message([&] { gltf_with(R"("images":[{"uri":"tex.png"}],"textures":[{"source":0}])", 3); });
  EXPECT_NE(e.find("t.gltf: material 0 baseColorTexture: texture 3 does not exist (the file has 1)"), std::string::npos) << e;
  e = message([&] { gltf_with(R"("images":[{"uri":"junk.png"}],"textures":[{"source":0}])", 0); });
  EXPECT_NE(e.find("junk.png: texture: not a PNG or JPEG"), std::string::npos) << e;
  e = message([&] { gltf_with(R"("images":[{"uri":"nothere.png"}],"textures":[{"source":0}])", 0); });
  EXPECT_NE(e.find("cannot open file"), std::string::npos) << e;
  e = message([&] { gltf_with(R"("images":[{"uri":"tex.png"}],"textures":[{"source":2}])", 0); });
  EXPECT_NE(e.find("image 2 does not exist"), std::string::npos) << e;

  // the renderer checks slots of scenes built in code
  Scene s = ok;
  s.materials[0].normal_map.texture = 7;
  e = message([&] { render(s, whitted(4, 4)); });
  EXPECT_NE(e.find("texture 7 does not exist (the scene has 1)"), std::string::npos) << e;
}

TEST(TexturedGltf, SharedScenesLoadAndRender) {
  for (const char* rel : {"texture_coordinate_test/TextureCoordinateTest.gltf", "glass_vase_flowers/GlassVaseFlowers.gltf",
                          "toy_car/ToyCar.gltf"}) {
    CUTRACE_REQUIRE_SCENE(rel);
    const Scene s = load_scene(test::scene_path(rel));
    EXPECT_GT(s.textures.size(), 0u) << rel;
    EXPECT_EQ(s.uvs.size(), s.indices.size()) << rel;
    RenderOptions o = whitted(24, 24);
    o.integrator = Integrator::Path;
    o.spp = 2;
    o.max_depth = 3;
    const Image img = render(s, o);
    double sum = 0;
    for (const Vec3f& p : img.pixels) {
      ASSERT_TRUE(is_finite(p)) << rel;
      sum += p.x + p.y + p.z;
    }
    EXPECT_GT(sum, 0.0) << rel;
  }
}

// TextureCoordinateTest: each square's base colour factor tints the white template; seen from +z the
// four squares must sit top left (yellow), top right (orange), bottom left (blue), bottom right
// (green) — AOV albedo at each quadrant's centre of the squares' area.
TEST(TexturedGltf, TextureCoordinateTestSquaresSitWhereTheyShould) {
  CUTRACE_REQUIRE_SCENE("texture_coordinate_test/TextureCoordinateTest.gltf");
  const Scene s = load_scene(test::scene_path("texture_coordinate_test/TextureCoordinateTest.gltf"));
  ASSERT_EQ(s.textures.size(), 1u);
  RenderOptions o = whitted(64, 64);
  o.integrator = Integrator::Path;
  o.spp = 1;
  o.max_depth = 0;
  o.camera = Camera{Vec3f(0, 0, 5), Vec3f(0, 0, 0), Vec3f(0, 1, 0), 2.f * float(std::atan(1.4 / 5.0) * 180.0 / M_PI)};
  Image albedo;
  o.aov_albedo = &albedo;
  render(s, o);
  // the squares span ±(0.2 .. 1.2); the view spans ±1.4: a square's middle (±0.7) is at pixel 32 ± 16
  const auto at = [&](int x, int y) { return albedo.pixels[size_t(y) * 64 + x]; };
  const Vec3f tl = at(16, 16), tr = at(48, 16), bl = at(16, 48), br = at(48, 48);
  EXPECT_GT(tl.x, 0.5f); EXPECT_GT(tl.y, 0.5f); EXPECT_LT(tl.z, 0.2f);   // yellow
  EXPECT_GT(tr.x, 0.5f); EXPECT_LT(tr.y, 0.2f);                         // orange
  EXPECT_GT(bl.z, 0.5f); EXPECT_LT(bl.x, 0.1f);                         // blue
  EXPECT_GT(br.y, 0.5f); EXPECT_LT(br.x, 0.1f); EXPECT_LT(br.z, 0.1f);   // green
}

namespace {

/// An n × n checkerboard of single black and white texels.
std::vector<uint8_t> checkerboard(uint32_t n) {
  std::vector<uint8_t> t(size_t(n) * n * 4, 255);
  for (uint32_t y = 0; y < n; ++y)
    for (uint32_t x = 0; x < n; ++x)
      if ((x + y) % 2 == 0) t[(size_t(y) * n + x) * 4] = t[(size_t(y) * n + x) * 4 + 1] = t[(size_t(y) * n + x) * 4 + 2] = 0;
  return t;
}

/// Mean and variance of the red channel of an image.
std::pair<double, double> red_mean_variance(const Image& img) {
  double s = 0.0, s2 = 0.0;
  const size_t n = size_t(img.width) * img.height;
  for (size_t i = 0; i < n; ++i) {
    const double r = img.pixels[i].x;
    s += r;
    s2 += r * r;
  }
  const double mean = s / n;
  return {mean, s2 / n - mean * mean};
}

}  // namespace

TEST(TextureMip, CheckerboardAveragesToGreyInTheColourSpaceOfItsUse) {
  TextureStore ts;
  uint32_t w, h;
  const uint64_t off = ts.add_image(png_bytes(8, 8, checkerboard(8)), "check.png", &w, &h);
  const uint32_t col = ts.add_texture(off, w, h, TextureWrap::Repeat, TextureWrap::Repeat, false, "check.png", true);
  const uint32_t dat = ts.add_texture(off, w, h, TextureWrap::Repeat, TextureWrap::Repeat, false, "check.png", false);
  const TextureView tv{ts.texels.data(), ts.textures.data(), uint32_t(ts.size())};
  for (uint32_t t : {col, dat}) {
    const TextureDesc& d = ts.textures[t];
    ASSERT_EQ(d.levels, 4u);  // 8, 4, 2, 1
    for (uint32_t l = 1; l < 4; ++l) {
      const TextureLevel lv = texture_level(d, l);
      EXPECT_EQ(lv.width, 8u >> l);
      EXPECT_EQ(lv.height, 8u >> l);
      // every texel of levels ≥ 1 is the mean: 0.5 in linear values (sRGB 188, data 128)
      for (uint32_t y = 0; y < lv.height; ++y)
        for (uint32_t x = 0; x < lv.width; ++x) {
          const Vec4f c = fetch_texel(tv, lv, x, y, t == col);
          EXPECT_NEAR(c.x, 0.5, 0.004) << t << " level " << l;
          EXPECT_NEAR(c.w, 1.0, 1e-6);
          EXPECT_EQ(tv.texels[(lv.offset + y * lv.width + x) * 4], t == col ? 188 : 128);
        }
    }
  }
  // the coarsest level through the sampler: any lod at or beyond it reads the mean
  EXPECT_NEAR(sample_texture(tv, col, Vec2f{0.3f, 0.7f}, true, 3.f).x, 0.5, 0.004);
  EXPECT_NEAR(sample_texture(tv, col, Vec2f{0.3f, 0.7f}, true, 40.f).x, 0.5, 0.004);
  // one copy of the texels: the image, then the two chains of 16 + 4 + 1 texels
  EXPECT_EQ(ts.texels.size(), size_t(64 + 2 * 21) * 4);
}

TEST(TextureMip, NonPowerOfTwoLevelsKeepTheMeanAndAppendMovesThem) {
  std::vector<uint8_t> img(5 * 3 * 4);
  double mean = 0.0;
  for (size_t i = 0; i < img.size(); ++i) {
    img[i] = uint8_t((i * 37 + 11) % 251);
    if (i % 4 == 0) mean += img[i] / 255.0 / 15.0;
  }
  TextureStore ts;
  uint32_t w, h;
  const uint64_t off = ts.add_image(png_bytes(5, 3, img), "npot.png", &w, &h);
  const uint32_t t = ts.add_texture(off, w, h, TextureWrap::ClampToEdge, TextureWrap::ClampToEdge, false, "npot.png", false);
  const TextureDesc& d = ts.textures[t];
  ASSERT_EQ(d.levels, 3u);  // 5 × 3, 2 × 1, 1 × 1
  EXPECT_EQ(mip_level_count(5, 3), 3u);
  EXPECT_EQ(texture_level(d, 1).width, 2u);
  EXPECT_EQ(texture_level(d, 1).height, 1u);
  EXPECT_EQ(texture_level(d, 2).width, 1u);
  EXPECT_EQ(texture_level(d, 2).height, 1u);
  EXPECT_EQ(ts.texels.size(), size_t(15 + 2 + 1) * 4);
  const TextureView tv{ts.texels.data(), ts.textures.data(), 1};
  // the box filter of the odd sides weights every texel alike: the 1 × 1 level is the image's mean
  EXPECT_NEAR(fetch_texel(tv, texture_level(d, 2), 0, 0, false).x, mean, 0.5 / 255 + 1e-6);
  // level 1's two texels: columns [0, 2.5) and [2.5, 5), rows all three
  double left = 0.0;
  for (uint32_t y = 0; y < 3; ++y)
    left += (img[(y * 5 + 0) * 4] + img[(y * 5 + 1) * 4] + 0.5 * img[(y * 5 + 2) * 4]) / 255.0 / 7.5;
  EXPECT_NEAR(fetch_texel(tv, texture_level(d, 1), 0, 0, false).x, left, 0.5 / 255 + 1e-6);
  // appended behind another store, the levels move with the image
  TextureStore two;
  two.add_image(png_bytes(8, 8, checkerboard(8)), "check.png", &w, &h);
  const uint32_t moved = two.append(ts);
  const TextureView tv2{two.texels.data(), two.textures.data(), uint32_t(two.size())};
  for (float lod : {0.f, 0.5f, 1.f, 1.7f, 2.f})
    EXPECT_EQ(sample_texture(tv2, moved, Vec2f{0.4f, 0.6f}, false, lod).x, sample_texture(tv, t, Vec2f{0.4f, 0.6f}, false, lod).x) << lod;
  EXPECT_THROW(ts.add_texture(off, 7, 3, TextureWrap::Repeat, TextureWrap::Repeat, false, "npot.png", false), Error);
}

TEST(TextureMip, TrilinearMixesTwoLevels) {
  TextureStore ts;
  uint32_t w, h;
  const uint64_t off = ts.add_image(png_bytes(8, 8, checkerboard(8)), "check.png", &w, &h);
  const uint32_t t = ts.add_texture(off, w, h, TextureWrap::Repeat, TextureWrap::Repeat, false, "check.png", false);
  const TextureView tv{ts.texels.data(), ts.textures.data(), 1};
  const Vec2f at{1.5f / 8, 0.5f / 8};  // centre of texel (1, 0): white
  const float l0 = sample_texture(tv, t, at, false, 0.f).x, l1 = sample_texture(tv, t, at, false, 1.f).x;
  EXPECT_EQ(l0, 1.f);
  EXPECT_NEAR(l1, 128.f / 255, 1e-6);
  EXPECT_NEAR(sample_texture(tv, t, at, false, 0.25f).x, 0.75f * l0 + 0.25f * l1, 1e-6);
  // no footprint (−∞, NaN) or magnification: level 0 with the texture's own filter, as before
  EXPECT_EQ(sample_texture(tv, t, at, false, -INFINITY).x, l0);
  EXPECT_EQ(sample_texture(tv, t, at, false, NAN).x, l0);
  EXPECT_EQ(sample_texture(tv, t, at, false, -3.f).x, l0);
}

// The ray cone's level of detail: −∞ without a spread, one level more per doubled distance, more
// at a grazing angle, and ½ log2 of the texels per world area.
TEST(TextureMip, RayConeLodGrowsWithDistance) {
  PackedPrim tri[1] = {};
  tri[0].p0 = Vec3f(0, 0, 0);
  tri[0].p1 = Vec3f(2, 0, 0);
  tri[0].p2 = Vec3f(0, 2, 0);
  const Vec2f uv[3] = {{0, 0}, {1, 0}, {0, 1}};
  ShadingView s;
  s.prims = tri;
  s.num_tris = 1;
  s.uvs = uv;
  SurfacePoint sp;
  sp.n = Vec3f(0, 0, 1);
  const Ray r{Vec3f(0.5f, 0.5f, 10.f), 0.f, Vec3f(0, 0, -1), INFINITY};
  EXPECT_EQ(cone_width_at_hit(s, r, Hit{4.f, 0, 0.25f, 0.25f}, 0.f), -1.f);  // no spread: no cone
  s.pixel_spread = 1e-3f;
  float prev = -INFINITY;
  for (float t : {1.f, 2.f, 4.f, 8.f, 16.f}) {
    const Hit hit{t, 0, 0.25f, 0.25f};
    const float w = cone_width_at_hit(s, r, hit, 0.f);
    EXPECT_FLOAT_EQ(w, 1e-3f * t);
    const float lod = hit_lod_base(s, r, hit, sp, w);
    // uv area / world area = 1 / 4: lod = log2(width) − 1
    EXPECT_NEAR(lod, std::log2(1e-3 * t) - 1.0, 1e-5);
    if (t > 1.f) {
      EXPECT_GT(lod, prev);
      EXPECT_NEAR(lod - prev, 1.0, 1e-5);
    }
    prev = lod;
  }
  // grazing incidence widens the footprint: cos 60° adds one level
  const Ray tilted{Vec3f(0.5f, 0.5f, 10.f), 0.f, Vec3f(std::sqrt(3.f) / 2, 0, -0.5f), INFINITY};
  const Hit hit{4.f, 0, 0.25f, 0.25f};
  EXPECT_NEAR(hit_lod_base(s, tilted, hit, sp, 4e-3f) - hit_lod_base(s, r, hit, sp, 4e-3f), 1.0, 1e-5);
  EXPECT_EQ(hit_lod_base(s, r, hit, sp, -1.f), -INFINITY);  // the cone ended (diffuse bounce)
  // a 256 × 256 texture adds 8 levels
  TextureDesc d;
  d.width = d.height = 256;
  const TextureView tv{nullptr, &d, 1};
  TextureSlot slot;
  slot.texture = 0;
  EXPECT_NEAR(slot_lod(tv, slot, -2.f), 6.f, 1e-6);
  slot.xf[0] = slot.xf[4] = 4.f;  // tiled 4 × 4: 16× the texels per unit
  EXPECT_NEAR(slot_lod(tv, slot, -2.f), 8.f, 1e-6);
}

// A fine checkerboard far away (about 10 texels per pixel): point-sampled at level 0 its pixels
// alias into black and white; mip-mapped they are close to the mean, 0.5 in linear values.
TEST(TextureMip, FarCheckerboardRendersNearItsMean) {
  Scene s;
  uint32_t w, h;
  const uint64_t off = s.textures.add_image(png_bytes(8, 8, checkerboard(8)), "check.png", &w, &h);
  Material m;
  m.diffuse = Vec3f(0.f);
  m.emission = Vec3f(1.f);
  m.emissive_map.texture = s.textures.add_texture(off, w, h, TextureWrap::Repeat, TextureWrap::Repeat, false, "check.png", true);
  const uint32_t mat = s.add_material("checker", m);
  // ±2 around the view's ±1, so the path tracer's filtered samples never leave it
  add_quad(s, Vec3f(-2, -2, 0), Vec3f(2, -2, 0), Vec3f(2, 2, 0), Vec3f(-2, 2, 0), Vec2f{0, 64}, Vec2f{64, 64}, Vec2f{64, 0},
           Vec2f{0, 0}, mat);
  s.ambient = Vec3f(0.f);
  for (Integrator integ : {Integrator::Whitted, Integrator::Path}) {
    RenderOptions o = whitted(24, 24);
    o.camera = facing_camera(3.f);
    o.integrator = integ;
    o.spp = 1;
    o.lights = {PointLight{Vec3f(0, 0, 5), Vec3f(0.f)}};
    const auto [mip_mean, mip_var] = red_mean_variance(render(s, o));
    o.mipmaps = false;
    const auto [raw_mean, raw_var] = red_mean_variance(render(s, o));
    EXPECT_NEAR(mip_mean, 0.5, 0.01) << int(integ);
    EXPECT_LT(mip_var, 1e-4) << int(integ);
    EXPECT_GT(raw_var, 0.01) << int(integ);  // aliasing: pixels from black to white
  }
}

// `cutrace render --no-mipmaps` reads level 0: the far checkerboard of an OBJ aliases with it and
// not without it.
TEST_F(TempDir, NoMipmapsFlagReadsLevelZero) {
  write("check.png", png_bytes(8, 8, checkerboard(8)));
  write("m.mtl", "newmtl c\nKd 0 0 0\nKe 1 1 1\nmap_Ke check.png\n");
  const std::string obj = write("q.obj", "mtllib m.mtl\nv -2 -2 0\nv 2 -2 0\nv 2 2 0\nv -2 2 0\nvt 0 0\nvt 64 0\nvt 64 64\n"
                                         "vt 0 64\nusemtl c\nf 1/1 2/2 3/3 4/4\n");
  double var[2];
  for (int off = 0; off < 2; ++off) {
    const std::string out = (dir_ / (off ? "raw.exr" : "mip.exr")).string();
    const CliRun r = run_cli("render " + obj + " -o " + out + " --width 24 --height 24 --device cpu -q --camera 0,0,3,0,0,0," +
                             std::to_string(2.0 * std::atan(1.0 / 3.0) * 180.0 / M_PI) + (off ? " --no-mipmaps" : ""));
    ASSERT_EQ(r.code, 0) << r.output;
    var[off] = red_mean_variance(read_exr(out)).second;
  }
  EXPECT_LT(var[0], 1e-4);
  EXPECT_GT(var[1], 0.01);
}
