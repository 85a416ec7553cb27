#pragma once
/// \file renderer.h
/// Renders a scene with the Whitted integrator on the CPU (all cores) or the GPU (host API).

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>

#include "cutrace/render/image.h"
#include "cutrace/scene/scene.h"
#include "cutrace/trace/tracer.h"

namespace cutrace {

struct RenderOptions {
  uint32_t width = 640, height = 480;
  int max_depth = 5;                 ///< reflection/refraction bounces, 0..kMaxRenderDepth
  TraceOptions trace;                ///< device, triangle test, CPU threads
  std::optional<Camera> camera;      ///< overrides the scene's camera
  std::vector<PointLight> lights;    ///< overrides the scene's lights when not empty
  /// A structure built (or loaded, builders/structure_file.h) beforehand over this scene's
  /// primitives: used instead of building trace.accel, so a sequence of frames builds once. Its
  /// kind replaces trace.accel; the renderer checks that it holds the scene's primitives.
  std::shared_ptr<const BuiltAccel> structure;
  /// Called with the fraction done (0..1) from the calling thread, at least at the end.
  std::function<void(double)> progress;
};

struct RenderStats {
  double setup_ms = 0.0;   ///< building the structure and uploading the scene for the backend
  double build_ms = 0.0;   ///< of which building the acceleration structure
  double render_ms = 0.0;  ///< tracing and shading every pixel
  uint64_t rays = 0;       ///< rays traced: primary + shadow + reflected + refracted
  Camera camera;           ///< the camera used
  uint32_t num_lights = 0;
};

/// Renders `scene`; throws cutrace::Error on bad options or device trouble (never falls back).
Image render(const Scene& scene, const RenderOptions& opt, RenderStats* stats = nullptr);

}  // namespace cutrace
