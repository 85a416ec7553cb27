#pragma once
// Internal backend interface behind cutrace::Tracer; one implementation per device.
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "cutrace/accel/faces.h"
#include "cutrace/builders/instance_builder.h"
#include "cutrace/core/error.h"
#include "cutrace/trace/instanced_hits.h"
#include "cutrace/trace/tracer.h"

namespace cutrace {

/// One query of an instanced scene (accel/instances.h): closest hit into hits (+ instance_ids), or
/// any hit into occ; arrays in host or device memory as on_device says.
struct InstanceCall {
  bool any_hit;
  const Ray* rays;
  size_t n;
  const uint32_t* ray_masks;  ///< n masks, or null: ray_mask for every ray
  uint32_t ray_mask;
  Hit* hits;
  uint32_t* instance_ids;     ///< or null
  uint8_t* occ;
  TraversalStats* stats;      ///< or null
  bool on_device;
  void* stream;
};

/// What a refit did (Backend::refit).
struct RefitReport {
  double sah_cost = -1.0;  ///< SAH cost after the refit, normalised as AccelBuildStats::sah_cost
  double ms = 0.0;         ///< the refit: kernels (CUDA events) on the GPU, host time on the CPU
};

class Backend {
 public:
  virtual ~Backend() = default;
  /// Refit after primitives moved: `by_id` holds every primitive in id order (same ids and kinds
  /// as the build's). The records take their slots and the structure's boxes are recomputed over its
  /// topology (builders/refit.h). False, with nothing changed, for a structure that is not refit
  /// (the Tracer rebuilds it then).
  virtual bool refit(const std::vector<PackedPrim>& by_id, RefitReport& report) = 0;
  /// The records and id → slot map refine_hit_t reads, in the backend's memory.
  virtual RefineView refine_view() const = 0;
  /// Whether closest-hit queries refine t (trace/refine_t.h; TraceOptions::refine_t). The walks
  /// turn it off for their inner queries (they step along the traversal's t: QueryScope).
  bool refine_t = false;
  /// Instanced backends: closest hits (closest_hit, closest_hit_device) carry the flattened
  /// scene's primitive ids (InstancedSurfaces) — what the walks' inner queries ask for (QueryScope).
  bool flat_ids = false;
  /// Host arrays (the CUDA backend stages them through device buffers).
  virtual void closest_hit(const Ray* rays, size_t n, Hit* hits, TraversalStats* stats, TraceTiming& timing) = 0;
  virtual void any_hit(const Ray* rays, size_t n, uint8_t* occ, TraversalStats* stats, TraceTiming& timing) = 0;
  /// Device arrays (CUDA only).
  virtual void closest_hit_device(const Ray* d_rays, size_t n, Hit* d_hits, TraversalStats* d_stats, void* stream,
                                  TraceTiming& timing) = 0;
  virtual void any_hit_device(const Ray* d_rays, size_t n, uint8_t* d_occ, TraversalStats* d_stats, void* stream,
                              TraceTiming& timing) = 0;
  virtual size_t accel_bytes() const = 0;
  virtual const AccelBuildStats& build_stats() const = 0;
  virtual KernelInfo kernel_info(bool any_hit) const = 0;
  /// TraceOptions::image_width for the next queries (the CPU backend ignores it).
  virtual void set_image_width(uint32_t width) = 0;
  /// A query of an instanced scene (the instances backends; the others throw).
  virtual void trace_instances(const InstanceCall& call, TraceTiming& timing);
  /// Instanced backends: the top level rebuilt over `instances` (every instance in id order, over
  /// the same meshes) and traced from now on (CUDA: the top level and the records re-uploaded);
  /// the meshes' structures stay. Throws cutrace::Error, changing nothing, for a bad instance
  /// (build_top_level). The other backends throw.
  virtual void update_instances(const std::vector<Instance>& instances);
  /// Instanced backends: what the walks read of the scene (in the backend's memory; valid until
  /// the next update_instances). The others throw.
  virtual InstancedSurfaces instanced_surfaces() const;
  /// The structure in the backend's memory (Tracer::trace_view; the instances backends throw).
  virtual TraceView trace_view() const;
};

/// A backend's refine_t and flat_ids set for a scope (the walks' inner queries: unrefined, with
/// flattened ids), restored after.
class QueryScope {
 public:
  QueryScope(Backend& b, bool refine_t, bool flat_ids) : b_(b), refine_(b.refine_t), flat_(b.flat_ids) {
    b.refine_t = refine_t;
    b.flat_ids = flat_ids;
  }
  ~QueryScope() {
    b_.refine_t = refine_;
    b_.flat_ids = flat_;
  }
  QueryScope(const QueryScope&) = delete;
  QueryScope& operator=(const QueryScope&) = delete;

 private:
  Backend& b_;
  bool refine_, flat_;
};

/// id → position of each primitive among `prims` (a structure's records), or empty when every
/// primitive sits at its id (RefineView::slot_of_id null).
inline std::vector<uint32_t> slots_of_ids(const std::vector<PackedPrim>& prims) {
  std::vector<uint32_t> slot(prims.size());
  bool identity = true;
  for (size_t s = 0; s < prims.size(); ++s) {
    slot[prims[s].id] = uint32_t(s);
    identity = identity && prims[s].id == s;
  }
  if (identity) slot.clear();
  return slot;
}

/// The host tables of an instanced scene's refinement of t (refine_instanced_hit_t) and walks
/// (InstancedSurfaces): each mesh's id → slot map (slots_of_ids; empty where ids are slots), each
/// instance id's record slot, and where each instance's flattened primitive ids start.
struct InstancesRefineTables {
  std::vector<std::vector<uint32_t>> mesh_slots;
  std::vector<uint32_t> record_of_id;
  std::vector<uint32_t> first_prim;  ///< empty when the flattened ids would not fit 32 bits
  uint64_t flat_prims = 0;           ///< primitives of the flattened scene

  static InstancesRefineTables of(const BuiltInstances& b) {
    InstancesRefineTables t;
    for (const BuiltAccel& m : b.meshes) t.mesh_slots.push_back(slots_of_ids(m.prims));
    t.index_records(b.records);
    for (const Instance& in : b.instances) {
      t.first_prim.push_back(uint32_t(t.flat_prims));
      t.flat_prims += b.meshes[in.mesh].prims.size();
    }
    t.first_prim.push_back(uint32_t(t.flat_prims));
    if (t.flat_prims >= kInvalidId) t.first_prim.clear();
    return t;
  }
  /// Throws cutrace::Error unless the flattened ids fit (the walks need them).
  void require_flat_ids() const {
    if (first_prim.empty())
      throw Error("the multi-hit queries number an instanced scene's primitives as its flattened scene does, and " +
                  std::to_string(flat_prims) + " primitives do not fit 32-bit ids");
  }
  /// record_of_id from a top level's records (after update_instances, the new ones).
  void index_records(const std::vector<InstanceRecord>& records) {
    record_of_id.assign(records.size(), 0u);
    for (size_t k = 0; k < records.size(); ++k) record_of_id[records[k].id] = uint32_t(k);
  }
};

/// Triangle normals and spheres in primitive-id order (host), made from the scene by the Tracer.
struct FaceTable {
  std::vector<Vec3f> tri_normal;
  std::vector<Sphere> spheres;

  static FaceTable of(const Scene& scene);
  FaceView view() const {
    return {tri_normal.data(), spheres.data(), uint32_t(tri_normal.size()), uint32_t(tri_normal.size() + spheres.size())};
  }
};

/// One multi-hit call: the rays (host or device memory) and where it runs.
struct WalkCall {
  const Ray* rays;
  size_t n;
  bool cull;
  bool on_device;
  void* stream;
};

/// The multi-hit queries of src/trace/walk.h over a backend's closest-hit query.
class Walker {
 public:
  virtual ~Walker() = default;
  virtual void closest(const WalkCall& c, Hit* out, TraceTiming& timing) = 0;
  virtual void any(const WalkCall& c, uint8_t* out, TraceTiming& timing) = 0;
  virtual void count(const WalkCall& c, uint32_t* out, TraceTiming& timing) = 0;
  virtual void list(const WalkCall& c, uint32_t* splits, const std::function<ListedHit*(size_t)>& allocate,
                    TraceTiming& timing) = 0;
};

std::unique_ptr<Backend> make_cpu_backend(BuiltAccel built, const TraceOptions& opt);
/// Throws cutrace::Error when CUDA is not usable (or the build has no CUDA).
std::unique_ptr<Backend> make_cuda_backend(BuiltAccel built, const TraceOptions& opt);
/// Builds opt.accel on the GPU (builds_on_device(opt)) over `prims` (id order) and traces there.
std::unique_ptr<Backend> make_cuda_backend_built_on_device(std::vector<PackedPrim> prims, const TraceOptions& opt);

/// Two-level scenes: the top level and the meshes' structures on the host (CPU; bvh traced in the
/// wide layout unless TraceOptions::cpu_traversal is scalar) or uploaded (CUDA: bvh,
/// bvh-stackless, cwbvh), megakernel organisation.
std::unique_ptr<Backend> make_cpu_instances_backend(BuiltInstances built, const TraceOptions& opt);
std::unique_ptr<Backend> make_cuda_instances_backend(BuiltInstances built, const TraceOptions& opt);

/// What the walks read of a flat scene: the FaceTable's faces (in the walker's memory) and the
/// backend's refine_view.
struct FlatWalk {
  using Faces = FaceView;
  using Refine = RefineView;
  static Refine refine(const Backend& b) { return b.refine_view(); }
};
/// Of a two-level scene: the instanced backend's InstancedSurfaces for both (hits with flattened ids).
struct InstancedWalk {
  using Faces = InstancedSurfaces;
  using Refine = InstancedSurfaces;
  static Refine refine(const Backend& b) { return b.instanced_surfaces(); }
};

/// The walks on the host (parallel_for over `threads`) over `backend`'s host queries.
std::unique_ptr<Walker> make_host_walker(Backend& backend, const FaceTable& faces, unsigned threads);
/// The walks as kernels over `backend`'s device queries (uploads the faces); host arrays are staged.
std::unique_ptr<Walker> make_device_walker(Backend& backend, const FaceTable& faces);
/// The same over an instanced backend (InstancedWalk): the Tracer makes a new one after update_instances.
std::unique_ptr<Walker> make_instanced_host_walker(Backend& backend, unsigned threads);
std::unique_ptr<Walker> make_instanced_device_walker(Backend& backend);

/// Whether a CUDA Tracer builds its structure on the GPU: bvh, bvh-stackless and cwbvh with the
/// lbvh or ploc builder.
inline bool builds_on_device(const TraceOptions& opt) {
  const bool binary = opt.accel == AccelKind::Bvh || opt.accel == AccelKind::BvhStackless || opt.accel == AccelKind::Cwbvh;
  return opt.device == DeviceKind::Cuda && binary && opt.build.bvh_builder != BvhBuilder::Sah;
}

}  // namespace cutrace
