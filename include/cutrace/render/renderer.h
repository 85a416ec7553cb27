#pragma once
/// \file renderer.h
/// Renders a scene on the CPU (all cores) or the GPU (host API) with the Whitted integrator or the
/// path tracer (render/path.h); both backends run the same per-sample function (pixel_sample).

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>

#include "cutrace/render/image.h"
#include "cutrace/render/path.h"
#include "cutrace/scene/scene.h"
#include "cutrace/trace/tracer.h"

namespace cutrace {

/// A rectangle of pixels of a width × height image: x0 <= x < x1, y0 <= y < y1.
struct CropWindow {
  uint32_t x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  CT_HD uint32_t width() const { return x1 - x0; }
  CT_HD uint32_t height() const { return y1 - y0; }
};
/// How the path tracer is organised into kernels (the lecture's kernel architecture, for shading):
/// - Megakernel: one thread (CPU: one loop iteration) per pixel runs every bounce of its samples,
///   tracing each ray through the structure inside the same kernel;
/// - Wavefront: stages over queues of paths (render/wavefront.h: generate, extend, shade, shadow,
///   accumulate), the extension and shadow queues traced by the Tracer's batch queries. The path
///   integrator only. Both give the same image bytes for the same options on one backend.
enum class RenderPipeline : uint8_t { Megakernel = 0, Wavefront = 1 };

struct RenderOptions {
  uint32_t width = 640, height = 480;
  /// When set, only this window of the width × height image is rendered and returned (the image
  /// and the AOVs are crop.width() × crop.height()); every pixel is the one the full render gives
  /// there, bit for bit (its samples depend only on the seed, the pixel and the sample index), so
  /// tiles rendered apart assemble into the full frame (docs/distributed.md). It must lie inside
  /// the image and not be empty. With a time limit a window may stop after other passes than the
  /// full image would.
  std::optional<CropWindow> crop;
  Integrator integrator = Integrator::Whitted;
  RenderPipeline pipeline = RenderPipeline::Megakernel;  ///< the path tracer's kernel organisation
  /// Whitted: reflection/refraction depth, 0..kMaxRenderDepth. Path: bounces, 0..kMaxPathDepth
  /// (0: emitters and the environment seen directly).
  int max_depth = 5;
  /// Samples per pixel; 0: the integrator's default (Whitted 1, the pixel centre; path 64).
  uint32_t spp = 0;
  /// Progressive stop: when > 0, no new pass of samples starts after this many seconds
  /// (the image then has fewer than `spp` samples; RenderStats::spp says how many).
  double time_limit_s = 0.0;
  uint32_t seed = 0;                 ///< sampler seed: same seed, options and device → same image
  float aperture = 0.f;              ///< thin lens radius in world units (0: pinhole)
  float focus_distance = 0.f;        ///< distance in focus (0: the camera's eye–target distance)
  std::string env_map;               ///< equirectangular .hdr/.exr environment (path), or empty
  float env_intensity = 1.f;         ///< scale of env_map's radiance
  std::vector<SpotLight> spot_lights;  ///< added to the scene's lights (path)
  /// Mip-mapped texture filtering: the level of detail from each camera ray's cone (and on through
  /// delta bounces; render/whitted.h). Off: every texture lookup reads level 0 (bilinear).
  bool mipmaps = true;
  /// Device, structure, builder, triangle test, CPU threads of the render's Tracer (its
  /// `refine_t` is not used: render hits are never refined, so both pipelines see the same t).
  TraceOptions trace;
  std::optional<Camera> camera;      ///< overrides the scene's camera
  std::vector<PointLight> lights;    ///< overrides the scene's lights when not empty
  /// A structure built (or loaded, builders/structure_file.h) beforehand over this scene's
  /// primitives: the render's Tracer traces it instead of building trace.accel, so a sequence of
  /// frames builds once. Its kind replaces trace.accel; the renderer checks that it holds the
  /// scene's primitives.
  std::shared_ptr<const BuiltAccel> structure;
  /// Called with the fraction done (0..1) from the calling thread, at least at the end.
  std::function<void(double)> progress;
  /// When set, the first-hit albedo, normal and depth (path tracer) are averaged into these.
  Image* aov_albedo = nullptr;
  Image* aov_normal = nullptr;
  std::vector<float>* aov_depth = nullptr;
};

struct RenderStats {
  double setup_ms = 0.0;   ///< building the structure and uploading the scene for the backend
  double build_ms = 0.0;   ///< of which building the acceleration structure
  double render_ms = 0.0;  ///< tracing and shading every pixel
  uint64_t rays = 0;       ///< rays traced: primary + shadow + reflected + refracted
  Camera camera;           ///< the camera used
  uint32_t num_lights = 0;  ///< lights the integrator samples (point, spot, emissive triangles)
  uint32_t spp = 0;         ///< samples per pixel rendered
};

/// "megakernel" | "wavefront"; throws cutrace::Error naming the choices otherwise.
RenderPipeline parse_pipeline(const std::string& s);
const char* to_string(RenderPipeline p);

/// "whitted" | "path"; throws cutrace::Error naming the choices otherwise.
Integrator parse_integrator(const std::string& s);
const char* to_string(Integrator i);

/// Throws cutrace::Error unless `crop` is non-empty and inside a width × height image; the message
/// names the window as `what` (the option it came from).
void check_crop_window(const CropWindow& crop, uint32_t width, uint32_t height, const char* what = "crop window");

/// Throws cutrace::Error for options out of range (size, depth, spp, time, lens, environment
/// intensity, features the integrator lacks); render() calls it first.
void check_render_options(const RenderOptions& opt);

/// Renders `scene` (one with instances flattened first: Scene::flattened, docs/instancing.md); throws
/// cutrace::Error on bad options or device trouble (never falls back).
Image render(const Scene& scene, const RenderOptions& opt, RenderStats* stats = nullptr);

}  // namespace cutrace
