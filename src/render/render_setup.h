#pragma once
// Host-side preparation shared by the CPU and CUDA render paths.
#include <vector>

#include "cutrace/render/renderer.h"
#include "cutrace/builders/builder.h"
#include "cutrace/geometry/primitive.h"
#include "cutrace/render/whitted.h"
#include "cutrace/trace/dispatch.h"

namespace cutrace {

/// Shading arrays in host memory; view() points into them.
struct ShadingData {
  std::vector<PackedTriangle> tris;  // for shading, in id order
  BuiltAccel accel;                  // for tracing: the structure and its primitive records
  std::vector<Sphere> spheres;
  std::vector<uint32_t> tri_material, sphere_material;
  std::vector<Vec3f> normals;        // per-corner shading normals, or empty
  std::vector<Material> materials;
  std::vector<PointLight> lights;
  Vec3f ambient, background;
  float surface_epsilon = 0.f;
  ShadingView view() const;
};

/// Calls fn(AccelTag<Accel>{}, AlgoTag<A>{}) for the structure and triangle test a render uses:
/// every test with brute force, the watertight test with the other structures.
template <class Fn>
void dispatch_render_tracer(const BuiltAccel& accel, TriangleAlgo algo, Fn&& fn) {
  dispatch_accel(accel.kind, [&](auto accel_tag) {
    using Accel = typename decltype(accel_tag)::type;
    if constexpr (std::is_same<Accel, BruteForceAccel>::value)
      dispatch_triangle_algo(algo, [&](auto algo_tag) { fn(accel_tag, algo_tag); });
    else
      fn(accel_tag, AlgoTag<TriangleAlgo::Watertight>{});
  });
}

/// Validates options, resolves camera and lights, gathers the arrays.
ShadingData prepare_shading(const Scene& scene, const RenderOptions& opt, Camera* cam_out);

/// GPU path (render_cuda.cu); throws cutrace::Error when CUDA is not usable.
Image render_cuda(const ShadingData& data, const CameraFrame& frame,
                  const RenderOptions& opt, RenderStats& stats);

}  // namespace cutrace
