#pragma once
// Host-side preparation shared by the CPU and CUDA render paths.
#include <vector>

#include "cutrace/render/renderer.h"
#include "cutrace/builders/builder.h"
#include "cutrace/geometry/primitive.h"
#include "cutrace/render/path.h"
#include "cutrace/accel/dispatch.h"

namespace cutrace {

/// Shading arrays in host memory; view() points into them. The geometry is not among them: shading
/// reads the Tracer's primitive records (TraceView::records).
struct ShadingData {
  uint32_t num_tris = 0;
  std::vector<uint32_t> tri_material, sphere_material;
  std::vector<Vec3f> normals;        // per-corner shading normals, or empty
  std::vector<Vec2f> uvs;            // per-corner texture coordinates, or empty
  std::vector<Vec4f> tangents;       // per-corner tangents, or empty
  std::vector<uint8_t> texels;       // the scene's TextureStore
  std::vector<TextureDesc> textures;
  uint32_t alpha_tested = 0;         // some material is alpha MASK or BLEND
  std::vector<Material> materials;
  std::vector<float> ggx_albedo;     // path tracer: the GGX albedo table (render/bsdf.h), else empty
  std::vector<PointLight> lights;
  Vec3f ambient, background;
  float surface_epsilon = 0.f;
  // path tracer lights (empty for Whitted)
  std::vector<RenderLight> render_lights;
  std::vector<AliasEntry> alias;
  std::vector<float> tri_area_pdf;     // per triangle, or empty when no triangle emits
  std::vector<Vec3f> env_texels;       // environment map, or empty
  std::vector<float> env_marginal, env_conditional, env_rows;
  LightView light_template;            // scalars of the light view (pointers unset)
  /// The shading view over the host arrays and the Tracer's records (host or device memory).
  ShadingView view(const RefineView& records) const;
  /// The light view over the host arrays.
  LightView light_view() const;
};

/// The pixel parameters of a render with the host arrays and the Tracer's records (the CUDA path
/// swaps in device pointers for the shading arrays).
PixelParams make_pixel_params(const ShadingData& data, const RefineView& records, const CameraFrame& frame,
                              const RenderOptions& opt);

/// Passes of a progressive render: 1, 1, 2, 4, … samples per pixel, the last cut to `spp`.
uint32_t next_pass_samples(uint32_t done, uint32_t spp);

/// Calls fn(AccelTag<Accel>{}, AlgoTag<A>{}) for the structure and triangle test a render uses:
/// every test with brute force, the watertight test with the other structures.
template <class Fn>
void dispatch_render_tracer(AccelKind kind, TriangleAlgo algo, Fn&& fn) {
  dispatch_accel(kind, [&](auto accel_tag) {
    using Accel = typename decltype(accel_tag)::type;
    if constexpr (std::is_same<Accel, BruteForceAccel>::value)
      dispatch_triangle_algo(algo, [&](auto algo_tag) { fn(accel_tag, algo_tag); });
    else
      fn(accel_tag, AlgoTag<TriangleAlgo::Watertight>{});
  });
}

/// The pixels a render computes: opt.crop, or the whole width × height image.
CropWindow render_window(const RenderOptions& opt);

/// Samples per pixel the options ask for (resolving 0 to the integrator's default).
uint32_t resolved_spp(const RenderOptions& opt);

/// Validates options, resolves camera and lights, gathers the shading arrays.
ShadingData prepare_shading(const Scene& scene, const RenderOptions& opt, Camera* cam_out);

/// Per-pixel sums of a render in host memory; film() points into them.
struct FilmData {
  std::vector<Vec3f> sum, albedo, normal;  // AOV sums empty without AOVs
  std::vector<float> depth;
  std::vector<uint32_t> depth_hits;
  std::vector<unsigned long long> rays;
  FilmView film();
};

/// GPU path (render_cuda.cu): renders `spp` samples per pixel (fewer when the time limit stops it;
/// stats.spp says how many) with opt.pipeline through `tracer` (a CUDA Tracer: its device copy of
/// the structure) into the film's sums; throws cutrace::Error when CUDA is not usable.
void render_cuda(const ShadingData& data, Tracer& tracer, const PixelParams& params, const RenderOptions& opt,
                 uint32_t spp, FilmData& film, RenderStats& stats);

}  // namespace cutrace
