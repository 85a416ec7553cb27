// Path tracer: the sampler, the BSDFs' sampling against their evaluation, MIS, white-furnace
// scenes, determinism, convergence, a stored reference image, and the command-line options.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <vector>

#include "cutrace/core/error.h"
#include "cutrace/core/rng.h"
#include "cutrace/geometry/triangle.h"
#include "cutrace/render/bsdf.h"
#include "cutrace/render/image.h"
#include "cutrace/render/path.h"
#include "cutrace/render/renderer.h"
#include "cutrace/render/sampler.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"

using namespace cutrace;

namespace {

const std::string kPathReference = std::string(CUTRACE_TEST_DATA) + "/render/path_box_48x36.png";

/// Adds the quad a, b, c, d (counter-clockwise seen from the side it faces) with material m.
void add_quad(Scene& s, Vec3f a, Vec3f b, Vec3f c, Vec3f d, uint32_t m) {
  const uint32_t base = static_cast<uint32_t>(s.positions.size());
  for (Vec3f p : {a, b, c, d}) s.positions.push_back(p);
  for (uint32_t i : {0u, 1u, 2u, 0u, 2u, 3u}) s.indices.push_back(base + i);
  s.tri_material.push_back(m);
  s.tri_material.push_back(m);
}

Material diffuse(Vec3f albedo) {
  Material m;
  m.diffuse = albedo;
  return m;
}

/// A small open box: white floor and back wall, red left wall, an emitting quad under the
/// ceiling facing down, a glossy sphere and a glass sphere.
Scene test_box() {
  Scene s;
  const uint32_t white = s.add_material("white", diffuse(Vec3f(0.7f)));
  const uint32_t red = s.add_material("red", diffuse(Vec3f(0.7f, 0.1f, 0.1f)));
  Material lamp = diffuse(Vec3f(0.f));
  lamp.emission = Vec3f(8.f);
  const uint32_t light = s.add_material("light", lamp);
  Material glossy = diffuse(Vec3f(0.2f, 0.3f, 0.6f));
  glossy.specular = Vec3f(0.04f);
  glossy.roughness = 0.3f;
  const uint32_t gl = s.add_material("glossy", glossy);
  Material glass = diffuse(Vec3f(0.f));
  glass.transmission = Vec3f(1.f);
  glass.ior = 1.5f;
  glass.roughness = 0.f;
  const uint32_t gs = s.add_material("glass", glass);
  add_quad(s, Vec3f(-1, 0, 1), Vec3f(1, 0, 1), Vec3f(1, 0, -1), Vec3f(-1, 0, -1), white);    // floor, up
  add_quad(s, Vec3f(-1, 0, -1), Vec3f(1, 0, -1), Vec3f(1, 2, -1), Vec3f(-1, 2, -1), white);  // back, +z
  add_quad(s, Vec3f(-1, 0, 1), Vec3f(-1, 0, -1), Vec3f(-1, 2, -1), Vec3f(-1, 2, 1), red);    // left, +x
  add_quad(s, Vec3f(-0.3f, 1.9f, -0.3f), Vec3f(0.3f, 1.9f, -0.3f), Vec3f(0.3f, 1.9f, 0.3f), Vec3f(-0.3f, 1.9f, 0.3f),
           light);  // faces down
  s.spheres.push_back(Sphere{Vec3f(-0.4f, 0.35f, -0.2f), 0.35f});
  s.sphere_material.push_back(gl);
  s.spheres.push_back(Sphere{Vec3f(0.45f, 0.3f, 0.3f), 0.3f});
  s.sphere_material.push_back(gs);
  s.camera = Camera{Vec3f(0.f, 1.f, 4.f), Vec3f(0.f, 0.9f, 0.f), Vec3f(0.f, 1.f, 0.f), 40.f};
  return s;
}

RenderOptions path_options(uint32_t w, uint32_t h, uint32_t spp) {
  RenderOptions o;
  o.width = w;
  o.height = h;
  o.integrator = Integrator::Path;
  o.spp = spp;
  o.max_depth = 8;
  return o;
}

double rmse(const Image& a, const Image& b) {
  double s = 0.0;
  for (size_t i = 0; i < a.pixels.size(); ++i)
    for (int c = 0; c < 3; ++c) s += double(a.pixels[i][c] - b.pixels[i][c]) * (a.pixels[i][c] - b.pixels[i][c]);
  return std::sqrt(s / (3.0 * a.pixels.size()));
}

Vec3f mean_of(const Image& img) {
  Vec3f m;
  for (const Vec3f& p : img.pixels) m += p;
  return m / float(img.pixels.size());
}

/// A sphere of material m inside a uniform environment of radiance 0.5 (the white furnace).
Scene furnace(const Material& m) {
  Scene s;
  s.spheres.push_back(Sphere{Vec3f(0.f), 1.f});
  s.sphere_material.push_back(s.add_material("probe", m));
  s.background = Vec3f(0.5f);
  s.camera = Camera{Vec3f(0.f, 0.f, 3.2f), Vec3f(0.f), Vec3f(0.f, 1.f, 0.f), 30.f};  // the sphere fills the view
  return s;
}

/// Writes a grey Radiance .hdr (flat RGBE scanlines; every value's mantissa byte is >= 128, so no
/// scanline reads as run-length encoded).
bool write_grey_hdr(const std::string& path, int w, int h, const std::vector<float>& grey) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return false;
  std::fprintf(f, "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X %d\n", h, w);
  for (float v : grey) {
    int e;
    const float m = std::frexp(v, &e);
    const unsigned char b = static_cast<unsigned char>(m * 256.f);
    const unsigned char px[4] = {b, b, b, static_cast<unsigned char>(e + 128)};
    std::fwrite(px, 1, 4, f);
  }
  return std::fclose(f) == 0;
}

/// Uniform direction on the sphere.
Vec3f uniform_sphere(Vec2f u) {
  const float z = 1.f - 2.f * u.x, r = std::sqrt(std::fmax(0.f, 1.f - z * z)), phi = 2.f * kPi * u.y;
  return Vec3f(r * std::cos(phi), r * std::sin(phi), z);
}

}  // namespace

TEST(Sampler, SobolPrefixesAreStratified) {
  // the first 2^k points of each scrambled pair fall one per elementary interval of 2^k cells
  for (uint32_t pixel : {0u, 17u, 12345u}) {
    PixelSampler probe(3, pixel, 0);
    for (int dim = 0; dim < 4; ++dim) {
      const uint32_t n = 64;
      std::vector<int> cols(n, 0), rows(n, 0), grid(64, 0);
      for (uint32_t i = 0; i < n; ++i) {
        PixelSampler s(3, pixel, i);
        s.dim = uint32_t(dim);
        const Vec2f u = s.next_2d();
        ASSERT_GE(u.x, 0.f);
        ASSERT_LT(u.x, 1.f);
        ++cols[int(u.x * n)];
        ++rows[int(u.y * n)];
        ++grid[int(u.x * 8) * 8 + int(u.y * 8)];
      }
      for (uint32_t i = 0; i < n; ++i) {
        EXPECT_EQ(cols[i], 1) << "dim " << dim;
        EXPECT_EQ(rows[i], 1) << "dim " << dim;
        EXPECT_EQ(grid[i], 1) << "dim " << dim;
      }
    }
    (void)probe;
  }
}

TEST(Sampler, PixelsAndDimensionsDecorrelate) {
  PixelSampler a(0, 1, 0), b(0, 2, 0), c(1, 1, 0);
  const Vec2f ua = a.next_2d(), ub = b.next_2d(), uc = c.next_2d(), ua2 = a.next_2d();
  EXPECT_NE(ua.x, ub.x);
  EXPECT_NE(ua.x, uc.x);
  EXPECT_NE(ua.x, ua2.x);
}

TEST(Mis, PowerHeuristicWeightsSumToOne) {
  Pcg32 rng(5);
  for (int i = 0; i < 1000; ++i) {
    const float a = rng.next_float() * 10.f, b = rng.next_float() * 10.f;
    if (a + b == 0.f) continue;
    EXPECT_NEAR(power_heuristic(a, b) + power_heuristic(b, a), 1.f, 1e-6f);
  }
}

// Every BSDF: the estimate of ∫ f |cos| dω from its own importance sampling equals the one from
// uniform sphere sampling of eval() (so sample, eval and pdf agree), and ∫ pdf over the sphere ≤ 1.
TEST(Bsdf, SamplingMatchesEvaluation) {
  std::vector<Material> mats;
  mats.push_back(diffuse(Vec3f(0.8f)));
  Material layered = diffuse(Vec3f(0.5f));
  layered.specular = Vec3f(0.2f);
  layered.roughness = 0.4f;
  mats.push_back(layered);
  Material metal = diffuse(Vec3f(0.f));
  metal.mirror = Vec3f(0.9f, 0.6f, 0.3f);
  metal.fresnel_mirror = 1;
  metal.roughness = 0.5f;
  mats.push_back(metal);
  Material white_metal = metal;  // no Fresnel falloff: compensated, it keeps all the energy
  white_metal.mirror = Vec3f(1.f);
  white_metal.fresnel_mirror = 0;
  mats.push_back(white_metal);
  Material glass = diffuse(Vec3f(0.f));
  glass.transmission = Vec3f(1.f);
  glass.ior = 1.5f;
  glass.roughness = 0.5f;
  mats.push_back(glass);
  // each material without and with the multiple-scattering compensation (conductors only use it)
  for (size_t mi = 0; mi < 2 * mats.size(); ++mi) {
    const Bsdf b = make_bsdf(mats[mi % mats.size()], mi < mats.size() ? nullptr : ggx_albedo_table().data());
    for (float cos_o : {0.9f, 0.4f, -0.6f}) {
      if (cos_o < 0.f && b.kind != BsdfKind::Dielectric) continue;
      const Vec3f wo(std::sqrt(1.f - cos_o * cos_o), 0.f, cos_o);
      const uint32_t n = 1u << 17;
      double is = 0.0, uni = 0.0, pdf_int = 0.0, energy = 0.0;
      for (uint32_t i = 0; i < n; ++i) {
        PixelSampler s(11, uint32_t(mi), i);
        const float ul = s.next_1d();
        BsdfSample bs;
        if (b.sample(wo, ul, s.next_2d(), &bs)) {
          is += luminance(bs.weight);
          // energy leaving: transmitted radiance is scaled by 1/η² (etap = η_t/η_i), undo it
          const float etap = bs.wi.z * wo.z < 0.f ? (wo.z > 0.f ? b.eta : 1.f / b.eta) : 1.f;
          energy += luminance(bs.weight) * etap * etap;
        }
        const Vec3f wi = uniform_sphere(s.next_2d());
        float pdf;
        const Vec3f f = b.eval(wo, wi, &pdf);
        uni += luminance(f) * 4.0 * kPi;
        pdf_int += pdf * 4.0 * kPi;
      }
      is /= n;
      uni /= n;
      pdf_int /= n;
      energy /= n;
      EXPECT_NEAR(is, uni, 0.02 + 0.02 * uni) << "material " << mi << " cos_o " << cos_o;
      EXPECT_LE(pdf_int, 1.02) << "material " << mi << " cos_o " << cos_o;
      EXPECT_LE(energy, 1.0 + 1e-3) << "material " << mi << " cos_o " << cos_o << " gains energy";
    }
  }
}

TEST(Bsdf, SmoothDielectricConservesEnergy) {
  Material glass = diffuse(Vec3f(0.f));
  glass.transmission = Vec3f(1.f);
  glass.ior = 1.5f;
  glass.roughness = 0.f;
  const Bsdf b = make_bsdf(glass);
  const Vec3f wo = normalize(Vec3f(0.5f, 0.f, 0.8f));
  // reflection weight 1 with probability F, transmission 1/η² with probability 1 − F
  double e = 0.0;
  const int n = 4096;
  for (int i = 0; i < n; ++i) {
    PixelSampler s(1, 0, uint32_t(i));
    BsdfSample bs;
    ASSERT_TRUE(b.sample(wo, s.next_1d(), s.next_2d(), &bs));
    EXPECT_TRUE(bs.delta);
    e += bs.wi.z > 0.f ? luminance(bs.weight) : luminance(bs.weight) * 1.5 * 1.5;
  }
  EXPECT_NEAR(e / n, 1.0, 1e-4);
}

// White furnace: a diffuse sphere of albedo 1 in a uniform environment is invisible.
TEST(PathFurnace, DiffuseSphereVanishes) {
  RenderOptions o = path_options(24, 24, 16);
  o.max_depth = 64;
  const Image img = render(furnace(diffuse(Vec3f(1.f))), o);
  for (const Vec3f& p : img.pixels)
    for (int c = 0; c < 3; ++c) ASSERT_NEAR(p[c], 0.5f, 1e-4f);
}

// At normal incidence the visible normals are distributed as D(m) cos θ_m, of which a fraction
// α² / (1 + α²) lies beyond 45°, where the mirrored direction falls below the horizon.
TEST(Bsdf, VisibleNormalsAtNormalIncidence) {
  for (float alpha : {0.1f, 0.25f, 0.6f}) {
    const uint32_t n = 1u << 16;
    uint32_t beyond = 0;
    for (uint32_t i = 0; i < n; ++i) {
      PixelSampler s(2, 0, i);
      const Vec3f m = ggx_sample_visible(Vec3f(0.f, 0.f, 1.f), alpha, s.next_2d());
      ASSERT_NEAR(length(m), 1.f, 1e-4f);
      if (m.z * m.z < 0.5f) ++beyond;
    }
    EXPECT_NEAR(double(beyond) / n, alpha * alpha / (1.0 + alpha * alpha), 3e-3) << "alpha " << alpha;
  }
}

// White furnace for rough conductors: a sphere of reflectance 1 (no Fresnel falloff) in a uniform
// environment of radiance 0.5 renders 0.5 within 0.5 % in the mean and 10 % per pixel at roughness
// 0.25, 0.5 and 1 — the multiple-scattering compensation returns what the single-scattering lobe
// loses (without it the means are 0.4955, 0.446 and 0.203), and the wavefront pipeline on two
// threads gives the megakernel's bytes. A smooth one returns the environment exactly.
TEST(PathFurnace, RoughConductorSphereVanishes) {
  Material m = diffuse(Vec3f(0.f));
  m.mirror = Vec3f(1.f);
  RenderOptions o = path_options(24, 24, 64);
  o.max_depth = 64;
  for (float r : {0.25f, 0.5f, 1.f}) {
    m.roughness = r;
    const Image img = render(furnace(m), o);
    for (const Vec3f& p : img.pixels) ASSERT_NEAR(p.x, 0.5f, 0.5f * 0.1f) << "roughness " << r;
    EXPECT_NEAR(mean_of(img).x, 0.5f, 0.5f * 0.005f) << "roughness " << r;
    // the compensated lobe keeps the wavefront's bytes equal to the megakernel's
    RenderOptions w = o;
    w.pipeline = RenderPipeline::Wavefront;
    w.trace.threads = 2;
    const Image wf = render(furnace(m), w);
    ASSERT_EQ(wf.pixels.size(), img.pixels.size());
    for (size_t i = 0; i < img.pixels.size(); ++i)
      for (int c = 0; c < 3; ++c) ASSERT_EQ(wf.pixels[i][c], img.pixels[i][c]) << "roughness " << r << " pixel " << i;
  }
  m.roughness = 0.f;
  const Image smooth = render(furnace(m), o);
  for (const Vec3f& p : smooth.pixels) ASSERT_NEAR(p.x, 0.5f, 1e-4f);
}

// The albedo table that drives the compensation, read bilinearly between its nodes, against an
// independent estimate: a midpoint sum of the single-scattering lobe's eval() (F = 1) over the
// hemisphere in (θ, φ). Within 2·10⁻³ away from grazing, 10⁻² at μ = 0.05; the lobe alone loses
// energy (E < 1) and the compensated one keeps E · (1 + (1 − E) / E) = 1.
TEST(Bsdf, GgxAlbedoTableMatchesIndependentEstimate) {
  const float* table = ggx_albedo_table().data();
  for (float alpha : {0.0625f, 0.3f, 0.7f, 1.f})
    for (float mu : {0.05f, 0.5f, 0.9f, 1.f}) {
      Bsdf b;
      b.kind = BsdfKind::Conductor;
      b.f0 = Vec3f(1.f);
      b.schlick_f = false;
      b.alpha = alpha;
      b.p_spec = 1.f;
      const Vec3f wo(std::sqrt(1.f - mu * mu), 0.f, mu);
      const int nt = 512, np = 1024;  // fine in φ: near grazing the lobe is narrow across the plane of incidence
      double e = 0.0;
      for (int i = 0; i < nt; ++i) {
        const double th = 0.5 * kPi * (i + 0.5) / nt;
        for (int j = 0; j < np; ++j) {
          const double ph = kPi * (j + 0.5) / np;  // the lobe is symmetric about the xz plane
          float pdf;
          const Vec3f wi(float(std::sin(th) * std::cos(ph)), float(std::sin(th) * std::sin(ph)), float(std::cos(th)));
          e += b.eval(wo, wi, &pdf).x * std::sin(th);
        }
      }
      e *= 2.0 * (0.5 * kPi / nt) * (kPi / np);
      const float t = ggx_albedo(table, mu, alpha);
      EXPECT_NEAR(t, e, mu < 0.1f ? 1e-2 : 2e-3) << "alpha " << alpha << " mu " << mu;
      EXPECT_LT(e, 1.0);
      b.albedo_table = table;
      EXPECT_NEAR(t * b.multiscatter_scale(mu).x, 1.f, 1e-5f);
    }
}

TEST(PathRender, SameSeedSameBytesAcrossThreadCounts) {
  RenderOptions o = path_options(32, 24, 8);
  o.seed = 7;
  o.trace.threads = 1;
  const Image a = render(test_box(), o);
  o.trace.threads = 3;
  const Image b = render(test_box(), o);
  ASSERT_EQ(a.pixels.size(), b.pixels.size());
  for (size_t i = 0; i < a.pixels.size(); ++i)
    for (int c = 0; c < 3; ++c) ASSERT_EQ(a.pixels[i][c], b.pixels[i][c]) << i;
  o.seed = 8;
  const Image d = render(test_box(), o);
  EXPECT_GT(rmse(a, d), 0.0);
}

// The error against a high-spp reference falls like 1/sqrt(spp) (or faster: the sampler is
// quasi-random): 16× the samples give at least 3× less RMSE.
TEST(PathRender, ConvergesWithSamples) {
  const Scene s = test_box();
  RenderOptions o = path_options(24, 18, 1024);
  o.seed = 1;
  const Image ref = render(s, o);
  o.seed = 2;
  o.spp = 4;
  const double e4 = rmse(render(s, o), ref);
  o.spp = 16;
  const double e16 = rmse(render(s, o), ref);
  o.spp = 64;
  const double e64 = rmse(render(s, o), ref);
  EXPECT_LT(e16, e4);
  EXPECT_LT(e64, e16);
  EXPECT_LT(e64 * 3.0, e4);
  EXPECT_GT(e64 * 20.0, e4);  // not suspiciously faster than Monte Carlo can be (e.g. all black)
}

// Direct light from an area light reached by BSDF sampling alone equals the MIS combination of
// light and BSDF samples (the weights of the two strategies sum to one for every path).
TEST(PathRender, NeeAndBsdfSamplingAgree) {
  Scene s;
  const uint32_t white = s.add_material("white", diffuse(Vec3f(0.8f)));
  Material lamp = diffuse(Vec3f(0.f));
  lamp.emission = Vec3f(4.f);
  const uint32_t light = s.add_material("light", lamp);
  add_quad(s, Vec3f(-1, 0, 1), Vec3f(1, 0, 1), Vec3f(1, 0, -1), Vec3f(-1, 0, -1), white);
  add_quad(s, Vec3f(-0.5f, 1.f, -0.5f), Vec3f(0.5f, 1.f, -0.5f), Vec3f(0.5f, 1.f, 0.5f), Vec3f(-0.5f, 1.f, 0.5f), light);
  std::vector<PackedTriangle> tris = s.packed_triangles();
  struct Brute {
    const std::vector<PackedTriangle>* tris;
    Hit closest(const Ray& r) const {
      Hit h = miss_hit();
      TriangleIntersector<TriangleAlgo::Watertight> isect(r);
      for (uint32_t i = 0; i < tris->size(); ++i) {
        float t, u, v;
        const PackedTriangle& p = (*tris)[i];
        if (isect.intersect(p.v0, p.v1, p.v2, r.tmin, h.t < r.tmax ? h.t : r.tmax, &t, &u, &v)) h = Hit{t, i, u, v};
      }
      return h;
    }
    bool occluded(const Ray& r) const { return closest(r).valid(); }
  } tracer{&tris};
  const std::vector<PackedPrim> prims = s.packed_primitives();
  ShadingView sv;
  sv.prims = prims.data();
  sv.num_tris = uint32_t(tris.size());
  sv.tri_material = s.tri_material.data();
  sv.materials = s.materials.data();
  // the light quad as two triangle lights, chosen by area (equal power)
  std::vector<RenderLight> lights;
  for (uint32_t t = 2; t < 4; ++t) {
    RenderLight l;
    l.kind = LightKind::Triangle;
    l.prim = t;
    l.p = tris[t].v0;
    l.e1 = tris[t].v1 - tris[t].v0;
    l.e2 = tris[t].v2 - tris[t].v0;
    l.area = 0.5f * length(cross(l.e1, l.e2));
    l.n = normalize(cross(l.e1, l.e2));
    l.radiance = lamp.emission;
    lights.push_back(l);
  }
  const std::vector<AliasEntry> alias = {{1.f, 0, 0.5f}, {1.f, 1, 0.5f}};
  std::vector<float> area_pdf(4, 0.f);
  area_pdf[2] = 0.5f / lights[0].area;
  area_pdf[3] = 0.5f / lights[1].area;
  LightView mis;
  mis.lights = lights.data();
  mis.alias = alias.data();
  mis.num_lights = 2;
  mis.tri_area_pdf = area_pdf.data();
  const LightView bsdf_only;  // no lights to sample: emitters count only when BSDF samples hit them
  for (Vec3f p : {Vec3f(0.1f, 0.f, 0.2f), Vec3f(0.8f, 0.f, -0.7f)}) {
    const Ray ray{p + Vec3f(0.f, 0.5f, 0.5f), 0.f, normalize(Vec3f(0.f, -0.5f, -0.5f)), INFINITY};
    double a = 0.0, b = 0.0, b2 = 0.0;
    const uint32_t n = 1u << 16;
    for (uint32_t i = 0; i < n; ++i) {
      PixelSampler s1(9, 0, i), s2(9, 0, i);
      a += luminance(path_radiance(sv, mis, tracer, ray, s1, 1, nullptr, nullptr));
      const double lb = luminance(path_radiance(sv, bsdf_only, tracer, ray, s2, 1, nullptr, nullptr));
      b += lb;
      b2 += lb * lb;
    }
    a /= n;
    b /= n;
    const double sigma = std::sqrt((b2 / n - b * b) / n);
    EXPECT_GT(a, 0.1);
    EXPECT_NEAR(a, b, 4.0 * sigma + 1e-3) << "at " << p.x << "," << p.z;
  }
}

TEST(PathRender, TimeLimitStopsEarlyAndReportsSamples) {
  RenderOptions o = path_options(16, 12, 1u << 20);
  o.time_limit_s = 0.2;
  RenderStats st;
  const Image img = render(test_box(), o, &st);
  EXPECT_GE(st.spp, 1u);
  EXPECT_LT(st.spp, 1u << 20);
  EXPECT_GT(mean_of(img).x, 0.f);
}

TEST(PathRender, ThinLensBlursOutOfFocus) {
  RenderOptions o = path_options(32, 24, 32);
  const Image sharp = render(test_box(), o);
  o.aperture = 0.2f;
  o.focus_distance = 1.f;  // far in front of the scene
  const Image blurred = render(test_box(), o);
  EXPECT_GT(rmse(sharp, blurred), 0.01);
}

TEST(PathRender, AovsHoldFirstHitAlbedoNormalDepth) {
  RenderOptions o = path_options(16, 12, 4);
  Image albedo, normal;
  std::vector<float> depth;
  o.aov_albedo = &albedo;
  o.aov_normal = &normal;
  o.aov_depth = &depth;
  render(test_box(), o);
  ASSERT_EQ(depth.size(), 16u * 12u);
  // the centre looks at the floor or back wall: white albedo 0.7, depth between 3 and 6
  const size_t c = 6 * 16 + 8;
  EXPECT_GT(depth[c], 2.f);
  EXPECT_LT(depth[c], 6.f);
  EXPECT_GT(length(normal.pixels[c]), 0.5f);
  EXPECT_GT(max_component(albedo.pixels[c]), 0.f);
  o.integrator = Integrator::Whitted;
  EXPECT_THROW(render(test_box(), o), Error);
}

TEST(PathRender, BadOptionsAreErrors) {
  RenderOptions o = path_options(8, 8, 4);
  o.max_depth = kMaxPathDepth + 1;
  EXPECT_THROW(render(test_box(), o), Error);
  o = path_options(8, 8, 4);
  o.aperture = -1.f;
  EXPECT_THROW(render(test_box(), o), Error);
  o = path_options(8, 8, 4);
  o.env_map = "no_such_file.hdr";
  EXPECT_THROW(render(test_box(), o), Error);
  o = path_options(8, 8, 4);
  o.env_map = std::string(CUTRACE_TEST_DATA) + "/render/demo_80x60.png";
  EXPECT_THROW(render(test_box(), o), Error);
  EXPECT_THROW(parse_integrator("photon"), Error);
}

// The CPU image of the test box against a stored reference (rendered by this code, x86-64 g++):
// per channel at most 3/255 off for all but 1 % of the pixels, mean absolute difference < 0.5/255.
TEST(PathRender, MatchesStoredReference) {
  RenderOptions o = path_options(48, 36, 64);
  o.seed = 3;
  const Image img = render(test_box(), o);
  if (std::getenv("CUTRACE_UPDATE_REFERENCES")) write_image(kPathReference, img);
  const Image ref = read_png(kPathReference);
  ASSERT_EQ(ref.width, img.width);
  size_t large = 0;
  double sum = 0.0;
  for (size_t i = 0; i < img.pixels.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      const int a = linear_to_srgb8(img.pixels[i][c]), b = linear_to_srgb8(ref.pixels[i][c]);
      sum += std::abs(a - b);
      if (std::abs(a - b) > 3) ++large;
    }
  EXPECT_LE(large, img.pixels.size() * 3 / 100);
  EXPECT_LT(sum / (3.0 * img.pixels.size()), 0.5);
}

// `cutrace render` with the path tracer's options: the image and the AOV files on success; on bad
// options a non-zero exit and no file at all.
TEST(PathRender, CommandLineOptions) {
  namespace fs = std::filesystem;
  const fs::path d = fs::temp_directory_path() / ("cutrace_path_cli_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  const std::string out = (d / "img.png").string();
  const std::string base = std::string(CUTRACE_CLI_PATH) + " render demo -o " + out + " --width 16 --height 12 --device cpu -q ";
  const auto run = [](const std::string& cmd) { return std::system((cmd + " 2>/dev/null").c_str()); };
  ASSERT_EQ(run(base + "--integrator path --spp 2 --seed 4 --aperture 0.01 --aov albedo,normal,depth"), 0);
  for (const char* f : {"img.png", "img.albedo.exr", "img.normal.exr", "img.depth.exr"}) EXPECT_TRUE(fs::exists(d / f)) << f;
  fs::remove_all(d);
  fs::create_directories(d);
  for (const char* bad : {"--integrator photon", "--integrator path --aov foo", "--integrator path --env missing.hdr",
                          "--integrator path --env x.hdr,-1", "--max-depth 20", "--aov depth", "--spp -1",
                          "--integrator path --time nan"}) {
    EXPECT_NE(run(base + bad), 0) << bad;
    EXPECT_TRUE(fs::is_empty(d)) << bad << " left a file";
  }
  fs::remove_all(d);
}

// Environment maps through the whole pipeline (.hdr decoding, CDFs, light sampling, MIS against BSDF
// samples that escape): a diffuse sphere of albedo 1 facing the camera at its centre reflects the
// cosine-weighted mean of the map over the hemisphere around +z. A map bright above the horizon
// (2.0) and dark below (0.1) gives (2.0 + 0.1) / 2 there by symmetry; a constant map gives itself
// everywhere.
TEST(PathRender, EnvironmentMapIsImportanceSampledWithoutBias) {
  namespace fs = std::filesystem;
  const fs::path d = fs::temp_directory_path() / ("cutrace_env_" + std::to_string(::getpid()));
  fs::create_directories(d);
  const int w = 16, h = 8;
  std::vector<float> split(size_t(w) * h), flat(size_t(w) * h, 0.5f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) split[size_t(y) * w + x] = y < h / 2 ? 2.f : 0.1f;
  const std::string split_path = (d / "split.hdr").string(), flat_path = (d / "flat.hdr").string();
  ASSERT_TRUE(write_grey_hdr(split_path, w, h, split));
  ASSERT_TRUE(write_grey_hdr(flat_path, w, h, flat));
  Scene s = furnace(diffuse(Vec3f(1.f)));
  s.background = Vec3f(0.f);
  s.camera = Camera{Vec3f(0.f, 0.f, 6.f), Vec3f(0.f), Vec3f(0.f, 1.f, 0.f), 30.f};
  RenderOptions o = path_options(25, 25, 256);
  o.max_depth = 16;
  o.env_map = flat_path;
  const Image flat_img = render(s, o);
  for (const Vec3f& p : flat_img.pixels) ASSERT_NEAR(p.x, 0.5f, 0.03f);
  EXPECT_NEAR(mean_of(flat_img).x, 0.5f, 0.005f);
  o.env_map = split_path;
  o.env_intensity = 2.f;
  const Image split_img = render(s, o);
  EXPECT_NEAR(split_img.at(12, 12).x, 2.f * 1.05f, 2.f * 1.05f * 0.03f);
  // the map is seen directly around the sphere: the top row looks above the horizon
  EXPECT_NEAR(split_img.at(0, 0).x, 4.f, 0.05f);
  fs::remove_all(d);
}

// glTF's metallic-roughness materials and KHR extensions as the path tracer reads them, and
// KHR_lights_punctual lights placed by their nodes.
TEST(PathScene, GltfMaterialsAndPunctualLights) {
  const std::string gltf = R"({
    "asset": {"version": "2.0"},
    "extensionsUsed": ["KHR_lights_punctual", "KHR_materials_transmission", "KHR_materials_ior"],
    "scene": 0, "scenes": [{"nodes": [0, 1, 2, 3, 4, 5]}],
    "nodes": [
      {"mesh": 0}, {"mesh": 1}, {"mesh": 2},
      {"translation": [0, 2, 0], "extensions": {"KHR_lights_punctual": {"light": 0}}},
      {"translation": [1, 3, 0], "rotation": [-0.7071068, 0, 0, 0.7071068], "extensions": {"KHR_lights_punctual": {"light": 1}}},
      {"extensions": {"KHR_lights_punctual": {"light": 2}}}],
    "extensions": {"KHR_lights_punctual": {"lights": [
      {"type": "point", "color": [1, 0.5, 0.25], "intensity": 4},
      {"type": "spot", "intensity": 2, "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5}},
      {"type": "directional", "intensity": 3}]}},
    "materials": [
      {"pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.6, 0.4, 1], "metallicFactor": 1, "roughnessFactor": 0.7}},
      {"pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1], "metallicFactor": 0, "roughnessFactor": 0.3}},
      {"pbrMetallicRoughness": {"baseColorFactor": [0.9, 1, 0.9, 1], "roughnessFactor": 0.1},
       "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1}, "KHR_materials_ior": {"ior": 1.33}}}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]},
               {"primitives": [{"attributes": {"POSITION": 0}, "material": 1}]},
               {"primitives": [{"attributes": {"POSITION": 0}, "material": 2}]}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}],
    "bufferViews": [{"buffer": 0, "byteLength": 36}],
    "buffers": [{"byteLength": 36, "uri": "data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA"}]
  })";
  const Scene s = load_gltf_from_memory(gltf, "mem.gltf", ".");
  ASSERT_EQ(s.materials.size(), 3u);
  const Material& rough_metal = s.materials[0];
  EXPECT_FLOAT_EQ(rough_metal.roughness, 0.7f);
  EXPECT_FLOAT_EQ(rough_metal.specular.x, 0.8f);  // a rough metal reflects its base colour through the lobe
  EXPECT_FLOAT_EQ(max_component(rough_metal.diffuse), 0.f);
  EXPECT_EQ(make_bsdf(rough_metal).kind, BsdfKind::Layered);
  const Material& plastic = s.materials[1];
  EXPECT_FLOAT_EQ(plastic.specular.x, 0.04f);
  EXPECT_FLOAT_EQ(plastic.diffuse.x, 0.5f);
  const Material& glass = s.materials[2];
  EXPECT_TRUE(glass.is_glass());
  EXPECT_FLOAT_EQ(glass.ior, 1.33f);
  EXPECT_FLOAT_EQ(glass.transmission.y, 1.f);
  EXPECT_EQ(make_bsdf(glass).kind, BsdfKind::Dielectric);
  ASSERT_EQ(s.lights.size(), 1u);
  EXPECT_FLOAT_EQ(s.lights[0].position.y, 2.f);
  EXPECT_FLOAT_EQ(s.lights[0].intensity.y, 2.f);
  ASSERT_EQ(s.spot_lights.size(), 1u);
  EXPECT_NEAR(s.spot_lights[0].direction.y, -1.f, 1e-5f);  // −z turned down by the node's rotation
  EXPECT_NEAR(s.spot_lights[0].outer_deg, 0.5f * 180.f / kPi, 1e-3f);
  ASSERT_EQ(s.directional_lights.size(), 1u);
  EXPECT_NEAR(s.directional_lights[0].direction.z, -1.f, 1e-6f);
  // every light kind renders (path), and lights what it faces
  RenderOptions o = path_options(8, 8, 4);
  o.camera = Camera{Vec3f(0.3f, 0.3f, 2.f), Vec3f(0.3f, 0.3f, 0.f), Vec3f(0.f, 1.f, 0.f), 30.f};
  RenderStats st;
  const Image img = render(s, o, &st);
  EXPECT_EQ(st.num_lights, 3u);
  EXPECT_GT(mean_of(img).x, 0.f);
}

TEST(PathScene, JsonSpotLightsAndRoughness) {
  const std::string json = R"({"demo": true,
    "materials": {"brushed": {"mirror": [0.9, 0.9, 0.9], "roughness": 0.4}},
    "lights": [{"type": "spot", "position": [0, 0.9, 0], "direction": [0, -1, 0], "intensity": 3, "inner": 20, "outer": 35},
               {"position": [0, 0.5, 0]}]})";
  const Scene s = load_scene_json_from_memory(json, "mem.json", ".");
  ASSERT_EQ(s.spot_lights.size(), 1u);
  EXPECT_FLOAT_EQ(s.spot_lights[0].outer_deg, 35.f);
  EXPECT_EQ(s.lights.size(), 1u);
  bool found = false;
  for (size_t i = 0; i < s.materials.size(); ++i)
    if (s.material_names[i] == "brushed") {
      found = true;
      EXPECT_FLOAT_EQ(s.materials[i].roughness, 0.4f);
    }
  EXPECT_TRUE(found);
  for (const char* bad : {R"({"lights": [{"type": "spot", "position": [0, 1, 0], "inner": 50, "outer": 40}]})",
                          R"({"lights": [{"type": "area", "position": [0, 1, 0]}]})",
                          R"({"lights": [{"position": [0, 1, 0], "direction": [0, -1, 0]}]})",
                          R"({"materials": {"m": {"roughness": 2}}})"})
    EXPECT_THROW(load_scene_json_from_memory(bad, "bad.json", "."), Error) << bad;
}
