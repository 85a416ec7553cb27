// Renderer entry point and the CPU path: progressive passes of the shared per-sample function
// (Whitted or path tracing) over all cores — the megakernel loop, or the wavefront stages over host
// queues — through the Tracer's structure; the path tracer's lights and environment.
#include "cutrace/render/renderer.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <chrono>
#include <thread>

#include "cutrace/builders/structure_file.h"
#include "cutrace/core/error.h"
#include "cutrace/accel/dispatch.h"
#include "render/render_setup.h"
#include "render/wavefront_driver.h"
#include "cutrace/core/parallel.h"
#include "trace/cpu/wide_kernels.h"

namespace cutrace {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

template <class Accel, TriangleAlgo A>
struct HostTrace {
  typename Accel::View view;
  const PackedPrim* prims;
  RebaseFrame rebase;
  Hit closest(const Ray& r) const { return trace_ray<Accel, A, false, false>(view, prims, rebase, r, nullptr); }
  bool occluded(const Ray& r) const { return trace_ray<Accel, A, true, false>(view, prims, rebase, r, nullptr).valid(); }
};

/// The wide CPU BVH's per-ray queries (src/trace/cpu/wide_kernels.h).
struct WideHostTrace {
  CpuIsa isa;
  WideBvhView view;
  RebaseFrame rebase;
  Hit closest(const Ray& r) const { return wide_trace_ray(isa, view, rebase, false, r); }
  bool occluded(const Ray& r) const { return wide_trace_ray(isa, view, rebase, true, r).valid(); }
};

/// The wavefront's host executor (render/wavefront_driver.h): stages as parallel loops over the
/// worker pool, the Tracer's host queries.
struct HostExec {
  Tracer& tracer;
  unsigned threads;
  template <class T>
  using Buffer = std::vector<T>;
  template <class T>
  std::vector<T> alloc(size_t n) {
    return std::vector<T>(n);
  }
  template <class T>
  static T* ptr(std::vector<T>& b) {
    return b.data();
  }
  template <class Stage>
  void run(uint32_t n, const Stage& stage) {
    parallel_for(n, 256, threads, [&](size_t b, size_t e) {
      for (size_t i = b; i < e; ++i) stage(uint32_t(i));
    });
  }
  void closest(const Ray* rays, uint32_t n, Hit* hits) { tracer.closest_hit(rays, n, hits); }
  void any(const Ray* rays, uint32_t n, uint8_t* occluded) { tracer.any_hit(rays, n, occluded); }
  uint32_t read(const uint32_t* counter) { return *counter; }
  void write(uint32_t* counter, uint32_t v) { *counter = v; }
};

/// Paths per wave on the CPU: enough to keep every core busy in each stage, few enough to stay in
/// a few tens of MB.
constexpr uint32_t kHostWavePaths = 1u << 16;

void render_cpu(Tracer& tracer, const PixelParams& P, const RenderOptions& opt, uint32_t spp, FilmData& film_data,
                RenderStats& stats) {
  const FilmView film = film_data.film();
  const CropWindow win = render_window(opt);  // the whole image unless RenderOptions::crop
  const uint32_t height = win.height();
  const uint32_t npix = win.width() * height;
  const auto caller = std::this_thread::get_id();
  const auto t0 = Clock::now();
  uint32_t done = 0;
  const auto passes = [&](const auto& pass) {
    while (done < spp) {
      const uint32_t n = next_pass_samples(done, spp);
      pass(n);
      done += n;
      if (opt.time_limit_s > 0.0 && ms_since(t0) >= opt.time_limit_s * 1e3) break;
    }
  };
  if (opt.pipeline == RenderPipeline::Wavefront) {
    HostExec ex{tracer, opt.trace.threads};
    WavefrontTracer<HostExec> wf(ex, P, win, film.albedo != nullptr, std::min(npix, kHostWavePaths));
    passes([&](uint32_t n) {
      for (uint32_t k = done; k < done + n; ++k)
        for (uint32_t p0 = 0; p0 < npix; p0 += kHostWavePaths) {
          wf.run_wave(p0, std::min(kHostWavePaths, npix - p0), k, film);
          if (opt.progress) opt.progress((double(k - done) * npix + p0 + std::min(kHostWavePaths, npix - p0)) / npix / spp + double(done) / spp);
        }
    });
  } else {
    const auto megakernel = [&](const auto& tr) {
      passes([&](uint32_t n) {
        std::atomic<uint32_t> rows_done{0};
        parallel_for(height, 1, opt.trace.threads, [&](size_t row0, size_t row1) {
          for (size_t row = row0; row < row1; ++row) {  // of the window
            const uint32_t y = win.y0 + uint32_t(row);
            for (uint32_t x = win.x0; x < win.x1; ++x)
              for (uint32_t k = done; k < done + n; ++k) {
                PathAov a;
                uint32_t count = 0;
                const Vec3f l = pixel_sample(P, tr, x, y, k, &count, film.albedo ? &a : nullptr);
                film_add(film, row * win.width() + (x - win.x0), l, a, count);
              }
            const uint32_t r = ++rows_done;
            if (opt.progress && std::this_thread::get_id() == caller)
              opt.progress((double(done) + double(n) * r / height) / spp);
          }
        });
      });
    };
    const TraceView tv = tracer.trace_view();
    if (tv.wide) {
      // the CPU backend's default for bvh: the 8-wide SIMD layout (accel/bvh_wide_cpu.h)
      megakernel(WideHostTrace{tv.wide_isa, tv.wide_view, tv.built->rebase});
    } else {
      dispatch_render_tracer(tv.kind, opt.trace.triangle, [&](auto accel_tag, auto algo_tag) {
        using Accel = typename decltype(accel_tag)::type;
        megakernel(HostTrace<Accel, decltype(algo_tag)::value>{tv.built->view_as<typename Accel::View>(tv.blob),
                                                               tv.records.prims, tv.built->rebase});
      });
    }
  }
  stats.render_ms = ms_since(t0);
  stats.spp = done;
  stats.rays = 0;
  for (unsigned long long r : film_data.rays) stats.rays += r;
}

/// Mean of a colour texture's texels, decoded from sRGB.
Vec3f mean_texel(const TextureView& tv, uint32_t tex) {
  const TextureDesc& d = tv.textures[tex];
  double sum[3] = {0.0, 0.0, 0.0};
  for (uint32_t y = 0; y < d.height; ++y)
    for (uint32_t x = 0; x < d.width; ++x) {
      const Vec4f c = fetch_texel(tv, d, x, y, true);
      sum[0] += c.x;
      sum[1] += c.y;
      sum[2] += c.z;
    }
  const double n = double(d.width) * d.height;
  return Vec3f(float(sum[0] / n), float(sum[1] / n), float(sum[2] / n));
}

/// Throws Error when a material's texture slot names no texture of the scene, a texture's texels
/// lie outside the store, or per-corner arrays do not match the triangles.
void check_textures(const Scene& scene) {
  const TextureStore& ts = scene.textures;
  if (ts.names.size() != ts.textures.size()) throw Error("texture store: names and textures differ in number");
  for (size_t t = 0; t < ts.textures.size(); ++t) {
    const TextureDesc& d = ts.textures[t];
    uint64_t mip_texels = 0;  // levels 1 .. levels − 1, from mip_offset
    for (uint32_t l = 1; l < d.levels && l < 32; ++l) mip_texels += uint64_t(mip_side(d.width, l)) * mip_side(d.height, l);
    if (d.width == 0 || d.height == 0 || d.offset + uint64_t(d.width) * d.height > ts.texels.size() / 4 ||
        d.levels == 0 || d.levels > mip_level_count(d.width, d.height) || d.mip_offset + mip_texels > ts.texels.size() / 4 ||
        uint32_t(d.wrap_s) > 2 || uint32_t(d.wrap_t) > 2)
      throw Error("texture " + std::to_string(t) + " (" + ts.names[t] + "): size, texels, mip levels or wrap mode out of range");
  }
  for (size_t m = 0; m < scene.materials.size(); ++m) {
    const Material& mat = scene.materials[m];
    for (const TextureSlot* slot : {&mat.base_color_map, &mat.metal_rough_map, &mat.normal_map, &mat.emissive_map, &mat.occlusion_map})
      if (slot->used() && slot->texture >= ts.textures.size())
        throw Error("material " + std::to_string(m) + " (" + (m < scene.material_names.size() ? scene.material_names[m] : std::string()) + "): texture " +
                    std::to_string(slot->texture) + " does not exist (the scene has " + std::to_string(ts.textures.size()) + ")");
    if (uint32_t(mat.alpha_mode) > 2) throw Error("material " + std::to_string(m) + ": unknown alpha mode");
  }
  const auto corners = [&](size_t n, const char* what) {
    if (n != 0 && n != scene.indices.size())
      throw Error(std::string("scene: ") + std::to_string(n) + " " + what + " for " + std::to_string(scene.indices.size()) +
                  " triangle corners");
  };
  corners(scene.uvs.size(), "texture coordinates");
  corners(scene.tangents.size(), "tangents");
}

/// Power of a light as its selection weight (luminance of the emitted flux; a directional light's
/// through a disk of the scene's bounding radius).
float light_power(const RenderLight& l, float scene_radius) {
  if (l.kind == LightKind::Triangle) return kPi * l.area * luminance(l.radiance);
  if (l.kind == LightKind::Point) return 4.f * kPi * luminance(l.radiance);
  if (l.kind == LightKind::Directional) return kPi * scene_radius * scene_radius * luminance(l.radiance);
  return 2.f * kPi * (1.f - 0.5f * (l.cos_inner + l.cos_outer)) * luminance(l.radiance);
}

/// Vose's alias method: O(n) table whose entries each hold two outcomes.
std::vector<AliasEntry> build_alias_table(const std::vector<float>& weights) {
  const size_t n = weights.size();
  double total = 0.0;
  for (float w : weights) total += w;
  std::vector<AliasEntry> table(n);
  std::vector<double> scaled(n);
  std::vector<uint32_t> small, large;
  for (size_t i = 0; i < n; ++i) {
    table[i].pmf = float(weights[i] / total);
    scaled[i] = weights[i] / total * double(n);
    (scaled[i] < 1.0 ? small : large).push_back(uint32_t(i));
  }
  while (!small.empty() && !large.empty()) {
    const uint32_t s = small.back(), l = large.back();
    small.pop_back();
    table[s].prob = float(scaled[s]);
    table[s].alias = l;
    scaled[l] -= 1.0 - scaled[s];
    if (scaled[l] < 1.0) {
      large.pop_back();
      small.push_back(l);
    }
  }
  for (uint32_t i : large) table[i] = AliasEntry{1.f, i, table[i].pmf};
  for (uint32_t i : small) table[i] = AliasEntry{1.f, i, table[i].pmf};  // rounding leftovers
  return table;
}

/// Environment map CDFs: texel weight = luminance × sin θ of its row centre.
void build_environment(const std::string& path, float intensity, ShadingData& d) {
  const Image env = read_environment(path);
  const uint32_t w = env.width, h = env.height;
  d.env_texels = env.pixels;
  for (const Vec3f& t : d.env_texels)
    if (!is_finite(t) || min_component(t) < 0.f) throw Error(path + ": environment map has negative or non-finite texels");
  d.env_conditional.assign(size_t(h) * (w + 1), 0.f);
  d.env_rows.assign(h, 0.f);
  d.env_marginal.assign(h + 1, 0.f);
  double total = 0.0;
  std::vector<double> row_sum(h);
  for (uint32_t y = 0; y < h; ++y) {
    const double st = std::sin((y + 0.5) / h * double(kPi));
    double acc = 0.0;
    std::vector<double> c(w + 1, 0.0);
    for (uint32_t x = 0; x < w; ++x) {
      acc += luminance(d.env_texels[size_t(y) * w + x]) * st;
      c[x + 1] = acc;
    }
    float* cdf = d.env_conditional.data() + size_t(y) * (w + 1);
    for (uint32_t x = 0; x <= w; ++x) cdf[x] = acc > 0.0 ? float(c[x] / acc) : float(x) / float(w);
    cdf[w] = 1.f;
    row_sum[y] = acc;
    d.env_rows[y] = float(acc);
    total += acc;
  }
  if (!(total > 0.0)) throw Error(path + ": environment map is black (nothing to light the scene with)");
  double acc = 0.0;
  for (uint32_t y = 0; y < h; ++y) {
    acc += row_sum[y];
    d.env_marginal[y + 1] = float(acc / total);
  }
  d.env_marginal[h] = 1.f;
  d.light_template.env.width = w;
  d.light_template.env.height = h;
  d.light_template.env.total = float(total);
  d.light_template.env_intensity = intensity;
}

/// The path tracer's lights: emissive triangles, point and spot lights, the environment.
void build_path_lights(const Scene& scene, const RenderOptions& opt, const Camera& cam, ShadingData& d) {
  std::vector<float> weights;
  const uint32_t nt = scene.num_triangles();
  const std::vector<PackedTriangle> tris = scene.packed_triangles();
  // an emissive map scales the emission (textured_emission, per light sample): in the light's power
  // its mean texel (decoded) stands for it; a black map leaves no light
  std::vector<float> power_scale(scene.materials.size(), 1.f);
  for (size_t m = 0; m < scene.materials.size(); ++m) {
    const Material& mat = scene.materials[m];
    if (mat.emissive_map.used() && max_component(mat.emission) > 0.f)
      power_scale[m] = luminance(mat.emission * mean_texel(d.view(RefineView{}).textures, mat.emissive_map.texture)) /
                       std::max(luminance(mat.emission), 1e-30f);
  }
  std::vector<float> light_scale;  // per render light: power_scale of its material (1 for other lights)
  for (uint32_t t = 0; t < nt; ++t) {
    const Vec3f e = scene.materials[scene.tri_material[t]].emission;
    const float scale = power_scale[scene.tri_material[t]];
    if (!(max_component(e) > 0.f) || !(scale > 0.f)) continue;
    const PackedTriangle& tri = tris[t];
    RenderLight l;
    l.kind = LightKind::Triangle;
    l.prim = t;
    l.p = tri.v0;
    l.e1 = tri.v1 - tri.v0;
    l.e2 = tri.v2 - tri.v0;
    const Vec3f c = cross(l.e1, l.e2);
    l.area = 0.5f * length(c);
    if (!(l.area > 0.f) || !isfinite(l.area)) continue;
    l.n = normalize(c);
    l.radiance = e;
    d.render_lights.push_back(l);
    light_scale.push_back(scale);
  }
  const bool any_emitter = !d.render_lights.empty();
  const bool env = !opt.env_map.empty() || max_component(scene.background) > 0.f;
  std::vector<PointLight> points = !opt.lights.empty() ? opt.lights : scene.lights;
  if (points.empty() && scene.spot_lights.empty() && opt.spot_lights.empty() && scene.directional_lights.empty() &&
      !any_emitter && !env)
    points = default_lights(scene, cam);
  for (const PointLight& p : points) {
    RenderLight l;
    l.kind = LightKind::Point;
    l.p = p.position;
    l.radiance = p.intensity;
    d.render_lights.push_back(l);
  }
  std::vector<SpotLight> spots = scene.spot_lights;
  spots.insert(spots.end(), opt.spot_lights.begin(), opt.spot_lights.end());
  for (const SpotLight& s : spots) {
    if (!(length(s.direction) > 0.f) || !(s.outer_deg > 0.f && s.outer_deg <= 180.f) || !(s.inner_deg >= 0.f && s.inner_deg <= s.outer_deg))
      throw Error("spot light: direction must be non-zero and 0 <= inner <= outer <= 180 degrees");
    RenderLight l;
    l.kind = LightKind::Spot;
    l.p = s.position;
    l.n = normalize(s.direction);
    l.radiance = s.intensity;
    l.cos_outer = std::cos(s.outer_deg * kPi / 180.f);
    l.cos_inner = std::cos(s.inner_deg * kPi / 180.f);
    if (l.cos_inner <= l.cos_outer) l.cos_inner = l.cos_outer + 1e-6f;
    d.render_lights.push_back(l);
  }
  for (const DirectionalLight& dl : scene.directional_lights) {
    if (!(length(dl.direction) > 0.f)) throw Error("directional light: direction must be non-zero");
    RenderLight l;
    l.kind = LightKind::Directional;
    l.n = normalize(dl.direction);
    l.radiance = dl.irradiance;
    d.render_lights.push_back(l);
  }
  const float radius = 0.5f * length(scene.bounds().extent());
  light_scale.resize(d.render_lights.size(), 1.f);
  for (size_t i = 0; i < d.render_lights.size(); ++i) weights.push_back(light_power(d.render_lights[i], radius) * light_scale[i]);
  double total = 0.0;
  for (float w : weights) total += w;
  if (!d.render_lights.empty() && !(total > 0.0)) throw Error("every light of the scene has zero power");
  LightView& L = d.light_template;
  L.env_radiance = scene.background;
  if (!opt.env_map.empty()) {
    build_environment(opt.env_map, opt.env_intensity, d);
    L.env_select = d.render_lights.empty() ? 1.f : 0.5f;
  }
  if (!d.render_lights.empty()) {
    d.alias = build_alias_table(weights);
    if (any_emitter) {
      d.tri_area_pdf.assign(nt, 0.f);
      for (size_t i = 0; i < d.render_lights.size(); ++i)
        if (d.render_lights[i].kind == LightKind::Triangle)
          d.tri_area_pdf[d.render_lights[i].prim] = d.alias[i].pmf * (1.f - L.env_select) / d.render_lights[i].area;
    }
  }
  L.num_lights = static_cast<uint32_t>(d.render_lights.size());
}

}  // namespace

ShadingView ShadingData::view(const RefineView& records) const {
  ShadingView v;
  v.prims = records.prims;
  v.slot_of_id = records.slot_of_id;
  v.num_tris = num_tris;
  v.tri_material = tri_material.data();
  v.normals = normals.empty() ? nullptr : normals.data();
  v.uvs = uvs.empty() ? nullptr : uvs.data();
  v.tangents = tangents.empty() ? nullptr : tangents.data();
  v.textures.texels = texels.empty() ? nullptr : texels.data();
  v.textures.textures = textures.empty() ? nullptr : textures.data();
  v.textures.count = static_cast<uint32_t>(textures.size());
  v.alpha_tested = alpha_tested;
  v.sphere_material = sphere_material.data();
  v.materials = materials.data();
  v.ggx_albedo = ggx_albedo.empty() ? nullptr : ggx_albedo.data();
  v.lights = lights.data();
  v.num_lights = static_cast<uint32_t>(lights.size());
  v.ambient = ambient;
  v.background = background;
  v.surface_epsilon = surface_epsilon;
  return v;
}

LightView ShadingData::light_view() const {
  LightView L = light_template;
  L.lights = render_lights.data();
  L.alias = alias.data();
  L.tri_area_pdf = tri_area_pdf.empty() ? nullptr : tri_area_pdf.data();
  if (!env_texels.empty()) {
    L.env.texels = env_texels.data();
    L.env.marginal = env_marginal.data();
    L.env.conditional = env_conditional.data();
    L.env.row_integral = env_rows.data();
  }
  return L;
}

FilmView FilmData::film() {
  FilmView f;
  f.sum = sum.data();
  f.rays = rays.data();
  if (!albedo.empty()) {
    f.albedo = albedo.data();
    f.normal = normal.data();
    f.depth = depth.data();
    f.depth_hits = depth_hits.data();
  }
  return f;
}

PixelParams make_pixel_params(const ShadingData& data, const RefineView& records, const CameraFrame& frame,
                              const RenderOptions& opt) {
  PixelParams P;
  P.shade = data.view(records);
  // a pixel's cone spread angle, α = atan(2 tan(fov / 2) / height) (Akenine-Möller et al. 2021)
  P.shade.pixel_spread = opt.mipmaps ? float(std::atan(2.0 * frame.tan_half / frame.height)) : 0.f;
  P.lights = data.light_view();
  P.frame = frame;
  P.integrator = opt.integrator;
  P.max_depth = opt.max_depth;
  P.seed = opt.seed;
  P.pixel_centre = opt.integrator == Integrator::Whitted && resolved_spp(opt) == 1;
  return P;
}

uint32_t next_pass_samples(uint32_t done, uint32_t spp) {
  const uint32_t want = done == 0 ? 1u : done;
  return std::min(want, spp - done);
}

CropWindow render_window(const RenderOptions& opt) { return opt.crop ? *opt.crop : CropWindow{0, 0, opt.width, opt.height}; }

uint32_t resolved_spp(const RenderOptions& opt) {
  if (opt.spp > 0) return opt.spp;
  return opt.integrator == Integrator::Path ? 64u : 1u;
}

RenderPipeline parse_pipeline(const std::string& s) {
  if (s == "megakernel") return RenderPipeline::Megakernel;
  if (s == "wavefront") return RenderPipeline::Wavefront;
  throw Error("unknown pipeline '" + s + "' (choices: megakernel, wavefront)");
}

const char* to_string(RenderPipeline p) { return p == RenderPipeline::Wavefront ? "wavefront" : "megakernel"; }

Integrator parse_integrator(const std::string& s) {
  if (s == "whitted") return Integrator::Whitted;
  if (s == "path") return Integrator::Path;
  throw Error("unknown integrator '" + s + "' (choices: whitted, path)");
}

const char* to_string(Integrator i) { return i == Integrator::Path ? "path" : "whitted"; }

void check_crop_window(const CropWindow& c, uint32_t width, uint32_t height, const char* what) {
  if (c.x0 < c.x1 && c.y0 < c.y1 && c.x1 <= width && c.y1 <= height) return;
  const std::string text = std::to_string(c.x0) + "," + std::to_string(c.y0) + "," + std::to_string(c.x1) + "," + std::to_string(c.y1);
  const std::string size = std::to_string(width) + "x" + std::to_string(height);
  if (!(c.x0 < c.x1 && c.y0 < c.y1))
    throw Error(std::string(what) + " " + text + " (X0,Y0,X1,Y1) is empty: it needs X0 < X1 and Y0 < Y1");
  throw Error(std::string(what) + " " + text + " (X0,Y0,X1,Y1) reaches outside the " + size + " image (X1 <= " +
              std::to_string(width) + ", Y1 <= " + std::to_string(height) + ")");
}

void check_render_options(const RenderOptions& opt) {
  if (opt.width == 0 || opt.height == 0 || opt.width > 32768 || opt.height > 32768)
    throw Error("image size " + std::to_string(opt.width) + "x" + std::to_string(opt.height) +
                " is out of range (1..32768 on each side)");
  if (opt.crop) check_crop_window(*opt.crop, opt.width, opt.height);
  const int depth_limit = opt.integrator == Integrator::Path ? kMaxPathDepth : kMaxRenderDepth;
  if (opt.max_depth < 0 || opt.max_depth > depth_limit)
    throw Error("max_depth " + std::to_string(opt.max_depth) + " is out of range (0.." + std::to_string(depth_limit) +
                " for the " + (opt.integrator == Integrator::Path ? "path" : "whitted") + " integrator)");
  if (opt.spp > (1u << 24)) throw Error("spp " + std::to_string(opt.spp) + " is out of range (1..16777216)");
  if (!(opt.time_limit_s >= 0.0) || !std::isfinite(opt.time_limit_s)) throw Error("time limit must be a finite number of seconds >= 0");
  if (!(opt.aperture >= 0.f) || !std::isfinite(opt.aperture)) throw Error("aperture must be a finite radius >= 0");
  if (!(opt.focus_distance >= 0.f) || !std::isfinite(opt.focus_distance)) throw Error("focus distance must be finite and >= 0");
  if (!(opt.env_intensity >= 0.f) || !std::isfinite(opt.env_intensity)) throw Error("environment intensity must be finite and >= 0");
  if (opt.integrator == Integrator::Whitted && (!opt.env_map.empty() || !opt.spot_lights.empty()))
    throw Error("environment maps and spot lights need the path integrator (--integrator path)");
  if (opt.integrator == Integrator::Whitted && (opt.aov_albedo || opt.aov_normal || opt.aov_depth))
    throw Error("AOVs (albedo, normal, depth) need the path integrator (--integrator path)");
  if (opt.integrator == Integrator::Whitted && opt.pipeline == RenderPipeline::Wavefront)
    throw Error("the wavefront pipeline runs the path integrator only (--integrator path, or --pipeline megakernel)");
}

ShadingData prepare_shading(const Scene& scene, const RenderOptions& opt, Camera* cam_out) {
  check_render_options(opt);
  if (scene.num_primitives() == 0) throw Error("scene has no geometry");
  if (scene.materials.empty()) throw Error("scene has no materials");
  const Camera cam = opt.camera ? *opt.camera : (scene.camera ? *scene.camera : default_camera(scene));
  if (!is_finite(cam.eye) || !is_finite(cam.target) || !(length(cam.target - cam.eye) > 0.f) ||
      !(cam.vfov_deg > 0.f && cam.vfov_deg < 180.f) || !(length(cross(cam.target - cam.eye, cam.up)) > 0.f))
    throw Error("camera is degenerate (eye = target, up parallel to the view, or vfov outside (0, 180))");
  *cam_out = cam;
  ShadingData d;
  d.num_tris = scene.num_triangles();
  const AccelKind kind = opt.structure ? opt.structure->kind : opt.trace.accel;
  if (kind != AccelKind::Brute && opt.trace.triangle != TriangleAlgo::Watertight)
    throw Error(std::string("the ") + to_string(opt.trace.triangle) + " triangle test is available with --accel brute only; '" +
                to_string(kind) + "' uses the watertight test");
  if (opt.structure) check_structure_matches(*opt.structure, scene, "the given structure");
  d.tri_material = scene.tri_material;
  if (scene.normals.size() == scene.indices.size()) d.normals = scene.normals;
  check_textures(scene);
  // texture coordinates and tangents are read only through texture maps: untextured scenes skip them
  const bool textured = std::any_of(scene.materials.begin(), scene.materials.end(),
                                    [](const Material& m) { return m.has_textures(); });
  if (textured) {
    if (scene.uvs.size() == scene.indices.size()) d.uvs = scene.uvs;
    if (scene.tangents.size() == scene.indices.size()) d.tangents = scene.tangents;
    d.texels = scene.textures.texels;
    d.textures = scene.textures.textures;
  }
  for (const Material& m : scene.materials) d.alpha_tested |= m.alpha_mode != AlphaMode::Opaque ? 1u : 0u;
  d.sphere_material = scene.sphere_material;
  d.materials = scene.materials;
  if (opt.integrator == Integrator::Whitted)
    d.lights = !opt.lights.empty() ? opt.lights : (!scene.lights.empty() ? scene.lights : default_lights(scene, cam));
  d.ambient = scene.ambient;
  d.surface_epsilon = kSurfaceEpsilonRelative * length(scene.bounds().extent());
  d.background = scene.background;
  if (opt.integrator == Integrator::Path) {
    build_path_lights(scene, opt, cam, d);
    // the albedo table serves conductors (a textured glTF material may turn into one per hit)
    if (std::any_of(scene.materials.begin(), scene.materials.end(),
                    [](const Material& m) { return m.is_mirror() || m.has_textures(); }))
      d.ggx_albedo = ggx_albedo_table();
  }
  return d;
}

Image render(const Scene& scene, const RenderOptions& opt, RenderStats* stats_out) {
  if (scene.has_instances()) return render(scene.flattened(), opt, stats_out);  // docs/instancing.md
  RenderStats stats;
  const auto t0 = Clock::now();
  Camera cam;
  const ShadingData data = prepare_shading(scene, opt, &cam);
  stats.camera = cam;
  stats.num_lights = static_cast<uint32_t>(opt.integrator == Integrator::Path ? data.render_lights.size() : data.lights.size());
  CameraFrame frame = make_camera_frame(cam, opt.width, opt.height);
  frame.lens_radius = opt.aperture;
  frame.focus_distance = opt.focus_distance > 0.f ? opt.focus_distance : length(cam.target - cam.eye);
  // the one copy of the geometry and structure: the Tracer's (built on the GPU by the GPU builders
  // where TraceOptions asks for them). Hits are not refined (TraceOptions::refine_t): the
  // megakernel runs the traversal itself, and both pipelines must see the same t.
  TraceOptions topt = opt.trace;
  topt.refine_t = false;
  std::unique_ptr<Tracer> tracer =
      opt.structure ? std::make_unique<Tracer>(BuiltAccel(*opt.structure), topt) : std::make_unique<Tracer>(scene, topt);
  const PixelParams params = make_pixel_params(data, tracer->trace_view().records, frame, opt);
  const uint32_t spp = resolved_spp(opt);
  const bool aov = opt.aov_albedo || opt.aov_normal || opt.aov_depth;
  const CropWindow win = render_window(opt);
  const size_t npix = size_t(win.width()) * win.height();
  FilmData acc;
  acc.sum.assign(npix, Vec3f(0.f));
  acc.rays.assign(npix, 0ull);
  if (aov) {
    acc.albedo.assign(npix, Vec3f(0.f));
    acc.normal.assign(npix, Vec3f(0.f));
    acc.depth.assign(npix, 0.f);
    acc.depth_hits.assign(npix, 0u);
  }
  stats.setup_ms = ms_since(t0);
  stats.build_ms = opt.structure ? 0.0 : tracer->build_stats().build_ms;
  if (opt.trace.device == DeviceKind::Cuda)
    render_cuda(data, *tracer, params, opt, spp, acc, stats);
  else
    render_cpu(*tracer, params, opt, spp, acc, stats);
  Image img(win.width(), win.height());
  const float inv = stats.spp > 0 ? 1.f / float(stats.spp) : 0.f;
  for (size_t i = 0; i < npix; ++i) img.pixels[i] = acc.sum[i] * inv;
  if (aov) {
    if (opt.aov_albedo) {
      *opt.aov_albedo = Image(win.width(), win.height());
      for (size_t i = 0; i < npix; ++i) opt.aov_albedo->pixels[i] = acc.albedo[i] * inv;
    }
    if (opt.aov_normal) {
      *opt.aov_normal = Image(win.width(), win.height());
      for (size_t i = 0; i < npix; ++i) opt.aov_normal->pixels[i] = acc.normal[i] * inv;
    }
    if (opt.aov_depth) {
      opt.aov_depth->assign(npix, INFINITY);
      for (size_t i = 0; i < npix; ++i)
        if (acc.depth_hits[i]) (*opt.aov_depth)[i] = acc.depth[i] / float(acc.depth_hits[i]);
    }
  }
  if (opt.progress) opt.progress(1.0);
  if (stats_out) *stats_out = stats;
  return img;
}

}  // namespace cutrace
