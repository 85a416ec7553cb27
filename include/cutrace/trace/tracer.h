#pragma once
/// \file tracer.h
/// Batch ray queries over a scene on a chosen backend (host API).
///
///   cutrace::Tracer tracer(scene, {cutrace::DeviceKind::Cuda});
///   tracer.closest_hit(rays.data(), rays.size(), hits.data());   // host arrays
///
/// The CPU backend runs on all cores; the CUDA backend copies host arrays in and out, or takes
/// device pointers through the *_device calls. Asking for CUDA where no usable device exists
/// throws cutrace::Error — never a silent fallback to the CPU.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "cutrace/accel/accel.h"
#include "cutrace/accel/bvh_wide_cpu.h"
#include "cutrace/accel/leaf.h"
#include "cutrace/builders/builder.h"
#include "cutrace/scene/scene.h"
#include "cutrace/trace/refine_t.h"

namespace cutrace {

enum class DeviceKind : uint8_t { Cpu, Cuda };

/// The lecture's three ways to map GPU threads to brute-force work (ignored on the CPU):
/// - RayPerThread: each thread owns a ray and loops over all triangles ("свой луч, свой треугольник");
/// - SharedTriangles: each thread owns a ray; the block stages triangles in shared memory tile by
///   tile and every thread tests the whole tile ("свой луч, общий треугольник");
/// - RayPerBlock: a block owns one ray, each thread a slice of the triangles, and a min-reduction
///   over the block picks the nearest hit ("общий луч, свой треугольник").
enum class BruteMapping : uint8_t { RayPerThread = 0, SharedTriangles = 1, RayPerBlock = 2 };

/// How a query is organised into kernels (the lecture's "архитектура рейтрейсера"; structures other
/// than brute force):
/// - Megakernel: one kernel per query, one thread per ray, traversal and intersection together;
/// - Persistent: the same per-ray code in a grid sized to fill the GPU once, each warp fetching the
///   next 32 rays from a global counter until none are left (Aila & Laine 2009);
/// - Wavefront: traversal and intersection split into two kernels with ray queues between them; a
///   ray's traversal state (stack) lives in global memory between launches. BVH only (`bvh`).
/// On the CPU, Megakernel and Persistent are the same loop (worker threads always fetch ray
/// chunks dynamically) and Wavefront runs the same two stages over the batch in turn.
enum class TraceKernel : uint8_t { Megakernel = 0, Persistent = 1, Wavefront = 2 };

/// How the CPU backend traverses `bvh` (the other structures always run their own traversal):
/// - Auto: the 8-wide SIMD BVH (accel/bvh_wide_cpu.h) with the widest instruction set the CPU runs;
/// - Scalar: bvh.h's one-ray binary traversal, the reference the wide path is tested against;
/// - Portable, Avx2: the wide BVH with that instruction set's kernels (an error where the CPU or
///   the build lacks it).
enum class CpuTraversal : uint8_t { Auto = 0, Scalar = 1, Portable = 2, Avx2 = 3 };

struct TraceOptions {
  DeviceKind device = DeviceKind::Cpu;
  AccelKind accel = AccelKind::Brute;  ///< acceleration structure
  BuildOptions build;                  ///< its build parameters
  /// Ray–triangle test. The structures other than brute force use the watertight test; asking
  /// them for another is an error.
  TriangleAlgo triangle = TriangleAlgo::Watertight;
  BruteMapping mapping = BruteMapping::RayPerThread;
  TraceKernel kernel = TraceKernel::Megakernel;  ///< kernel organisation (not brute force)
  uint32_t threads = 0;  ///< CPU worker threads; 0 = all hardware threads
  /// Nonzero: batches whose size is a multiple of it are images of rays in row-major order of this
  /// width (camera rays), traced on the GPU one 8×4 pixel tile per warp (trace/tile_order.h). Only
  /// the order threads take rays in changes, never the results.
  uint32_t image_width = 0;
  /// Which CUDA device (`cuda:N`; declared after `accel`, so `{device, accel}` initialises those two); every call of a CUDA Tracer runs on it, setting it for the
  /// call and restoring the caller's current device after, so Tracers on several devices can live
  /// in one process. The CPU is one device: 0.
  int device_index = 0;
  CpuTraversal cpu_traversal = CpuTraversal::Auto;  ///< CPU backend, bvh only
  /// Instanced scenes: the mask of every ray whose call gives no per-ray masks (InstanceArrays);
  /// a ray sees an instance when ray mask & Instance::mask ≠ 0 (as Embree's and OptiX's masks).
  uint32_t ray_mask = 0xFFFFFFFFu;
  /// Refine the t of every returned hit (closest hits, listed hits) from the hit triangle's plane
  /// in double precision (trace/refine_t.h), so t carries the error of t rather than of the
  /// coordinates. Only t changes, never hit or miss or the primitive. docs/queries.md.
  bool refine_t = true;
  /// Tracer::update_vertices: a refit structure is rebuilt when its SAH cost after the refit
  /// exceeds this multiple of its cost at the last build (≥ 1; infinity: never rebuild).
  double rebuild_ratio = 1.5;
};

const char* to_string(DeviceKind d);
const char* to_string(TriangleAlgo a);
const char* to_string(BruteMapping m);
const char* to_string(TraceKernel k);
const char* to_string(CpuTraversal t);
/// Parse "cpu"/"cuda" (also "cpu:0"/"cuda:0"; another index is an error: see the two-argument
/// parse_device), "lecture"/"moller-trumbore"/"watertight", "ray-per-thread"/"shared-triangles"/
/// "ray-per-block"; throw cutrace::Error listing the choices otherwise.
DeviceKind parse_device(const std::string& s);
TriangleAlgo parse_triangle_algo(const std::string& s);
BruteMapping parse_mapping(const std::string& s);
/// "megakernel", "persistent", "wavefront".
TraceKernel parse_trace_kernel(const std::string& s);
/// "cpu", "cpu:0", "cuda" (= "cuda:0"), "cuda:N", "gpu", "gpu:N": the kind and the index; throws
/// cutrace::Error for anything else, a malformed or negative index, or a CPU index other than 0.
/// (Whether cuda:N exists is checked where the device is used: check_device.)
DeviceKind parse_device(const std::string& s, int* index);
/// "cpu" or "cuda:N".
std::string device_string(DeviceKind d, int index);
/// Throws cutrace::Error unless device `index` of kind `d` exists: CUDA usable and
/// 0 ≤ index < the number of CUDA devices, or index 0 for the CPU.
void check_device(DeviceKind d, int index);
/// Number of usable CUDA devices (0 without CUDA).
int cuda_device_count();
/// "auto", "scalar", "portable", "avx2".
CpuTraversal parse_cpu_traversal(const std::string& s);

/// Throws cutrace::Error when the options do not go together: a triangle test other than the
/// watertight one with a structure, --kernel other than megakernel with brute force, or the
/// wavefront kernels with a structure other than bvh, a CPU traversal other than auto with a
/// structure other than bvh or on CUDA. (The Tracer checks this first.)
void check_trace_options(const TraceOptions& opt);

/// Whether a CUDA device can be used; when not, `reason` says why (no driver, no device, build
/// without CUDA, …).
bool cuda_available(std::string* reason = nullptr);
/// "NVIDIA H100 80GB HBM3, 132 SMs, CC 9.0, driver 13.0" or the reason there is none.
std::string cuda_device_description();
/// "Intel(R) Xeon(R) Processor, 16 threads": the CPU model (/proc/cpuinfo) and the worker threads a
/// CPU query runs on (`threads`, 0 = all hardware threads). The `card` of CPU benchmark records.
std::string cpu_description(unsigned threads);

/// Timing of the last query, measured around the trace kernels (CUDA events) or the CPU loop.
struct TraceTiming {
  double trace_ms = 0.0;
};

/// Resources of the trace kernel a query launches (CUDA attribute and occupancy APIs) — the
/// lecture's register/occupancy table for today's GPU. All zero on the CPU backend.
struct KernelInfo {
  std::string name;             ///< which kernel: mapping or structure, any-hit or closest-hit
  int registers = 0;            ///< per thread
  size_t local_bytes = 0;       ///< per thread: stack frame and spills (local memory)
  size_t shared_bytes = 0;      ///< static shared memory per block
  int block_threads = 0;        ///< threads per block launched
  int active_blocks_per_sm = 0; ///< resident blocks per SM at that block size
  int active_warps_per_sm = 0;
  int max_warps_per_sm = 0;     ///< the SM's limit: occupancy = active / max
};

/// What the last Tracer::update_vertices or update_instances did (update_instances: rebuilt, the top
/// level's SAH cost before in sah_cost_build, the rebuild with its uploads in rebuild_ms).
struct UpdateStats {
  bool refit = false;    ///< the boxes were refit over the structure's topology (bvh, bvh-stackless, cwbvh)
  bool rebuilt = false;  ///< the structure was built anew: another kind, or the SAH cost past rebuild_ratio
  double sah_cost_build = -1.0;  ///< SAH cost at the last build before this update (< 0: not applicable)
  double sah_cost_refit = -1.0;  ///< SAH cost after the refit (< 0: no refit)
  double refit_ms = 0.0;    ///< the refit: its kernels (CUDA events) on the GPU, host time on the CPU
  double rebuild_ms = 0.0;  ///< the rebuild (host time, uploads included)
};

/// Per-call options of the multi-hit queries.
struct HitFilter {
  /// Leave out hits whose geometric normal points along the ray (accel/faces.h): a triangle seen
  /// from behind (its vertices clockwise), a sphere hit from inside.
  bool cull_back_faces = false;
};

/// One hit of list_hits: which ray, and the hit.
struct ListedHit {
  Hit hit;
  uint32_t ray;
};
static_assert(sizeof(ListedHit) == 20, "ListedHit is the raw list record (docs/raw_rays.md)");

/// Per-call arrays of the queries on instanced scenes (Scene::instances; docs/instancing.md), in
/// the memory of the call (host, or device for the _device calls).
struct InstanceArrays {
  const uint32_t* ray_masks = nullptr;  ///< n ray masks, or null: TraceOptions::ray_mask for every ray
  uint32_t* instance_ids = nullptr;     ///< closest hit: n instance ids out (kInvalidId on a miss), or null
};

/// The structure a Tracer traces, where its backend keeps it (host memory for a CPU Tracer, the
/// device's for a CUDA one), for code that runs the shared per-ray traversal (`trace_ray`,
/// accel/leaf.h) inside its own loops or kernels — the renderer's megakernel — instead of holding a
/// second copy of the scene. Valid while the Tracer lives and until update_vertices changes it.
struct TraceView {
  AccelKind kind = AccelKind::Brute;
  const BuiltAccel* built = nullptr;  ///< host: the View bytes (BuiltAccel::view_as(blob)) and the re-basing frame
  const uint8_t* blob = nullptr;      ///< the structure's blob in the backend's memory
  /// The primitive records (structure order, with their ids) and the id → slot map, backend memory.
  RefineView records;
  /// A CPU Tracer tracing bvh in the 8-wide layout (accel/bvh_wide_cpu.h): that layout and the
  /// instruction set of its kernels; the binary View is then not what the queries run.
  bool wide = false;
  WideBvhView wide_view;
  CpuIsa wide_isa = CpuIsa::Portable;
};

class Backend;
class Walker;
struct FaceTable;

class Tracer {
 public:
  /// Prepares `scene` for tracing on `opt.device` (uploads on CUDA). Throws cutrace::Error, or
  /// OutOfMemoryError with needed/free bytes.
  explicit Tracer(const Scene& scene, const TraceOptions& opt = {});
  /// Traces a structure built beforehand (build_accel, load_structure) instead of building one;
  /// its kind replaces opt.accel.
  Tracer(BuiltAccel built, const TraceOptions& opt);
  /// A Tracer over the structure saved in `path` (builders/structure_file.h; with `scene`, the file
  /// must hold that scene's primitives). opt.accel and opt.build.bvh_builder are taken from the file.
  /// Throws cutrace::Error naming the file for a bad or mismatched one.
  static std::unique_ptr<Tracer> load(const std::string& path, const TraceOptions& opt = {}, const Scene* scene = nullptr);
  ~Tracer();
  Tracer(const Tracer&) = delete;
  Tracer& operator=(const Tracer&) = delete;

  /// Nearest hit of each ray (host arrays of n). Misses: t = inf, prim = kInvalidId.
  /// With `stats` (n entries), per-ray counts of nodes visited and primitives tested are written
  /// (a separate instantiation: without it, counting costs nothing).
  void closest_hit(const Ray* rays, size_t n, Hit* hits, TraversalStats* stats = nullptr);
  /// 1 when anything is hit within [tmin, tmax], else 0 (host arrays of n).
  void any_hit(const Ray* rays, size_t n, uint8_t* occluded, TraversalStats* stats = nullptr);
  /// Device-pointer variants (CUDA backend only; `stream` is a cudaStream_t or null; `d_stats`
  /// a device array of n or null).
  void closest_hit_device(const Ray* d_rays, size_t n, Hit* d_hits, void* stream = nullptr,
                          TraversalStats* d_stats = nullptr);
  void any_hit_device(const Ray* d_rays, size_t n, uint8_t* d_occluded, void* stream = nullptr,
                      TraversalStats* d_stats = nullptr);

  // ---- multi-hit queries: one closest-hit query per hit along each ray (src/trace/walk.h), the
  // same code on both backends. Host arrays (`_device`: device arrays, CUDA only).

  /// Nearest hit of each ray that the filter keeps.
  void closest_hit(const Ray* rays, size_t n, Hit* hits, const HitFilter& filter);
  /// 1 when a hit that the filter keeps lies within [tmin, tmax].
  void any_hit(const Ray* rays, size_t n, uint8_t* occluded, const HitFilter& filter);
  /// counts[i] = the hits of ray i within [tmin, tmax] that the filter keeps. Hits at the very same
  /// t count once (a ray through the edge two triangles share crosses one surface).
  void count_hits(const Ray* rays, size_t n, uint32_t* counts, const HitFilter& filter = {});
  /// Every hit of every ray, in compressed rows: splits (n + 1 entries) is filled first, then
  /// allocate(total) is called once for the array of the hits, which are written ray by ray, each
  /// ray's in t order (ray i's are [splits[i], splits[i + 1])).
  void list_hits(const Ray* rays, size_t n, uint32_t* splits, const std::function<ListedHit*(size_t)>& allocate,
                 const HitFilter& filter = {});
  void closest_hit_device(const Ray* d_rays, size_t n, Hit* d_hits, const HitFilter& filter, void* stream = nullptr);
  void any_hit_device(const Ray* d_rays, size_t n, uint8_t* d_occluded, const HitFilter& filter, void* stream = nullptr);
  void count_hits_device(const Ray* d_rays, size_t n, uint32_t* d_counts, const HitFilter& filter = {},
                         void* stream = nullptr);
  /// d_splits and the array allocate() returns are device memory.
  void list_hits_device(const Ray* d_rays, size_t n, uint32_t* d_splits,
                        const std::function<ListedHit*(size_t)>& allocate, const HitFilter& filter = {},
                        void* stream = nullptr);

  // ---- instanced scenes (a Tracer over a Scene with instances; docs/instancing.md). Hits carry the
  // primitive id within the instance's mesh; the instance id comes out in InstanceArrays. The plain
  // closest_hit/any_hit calls above run the same traversal with TraceOptions::ray_mask and drop
  // the instance ids. The multi-hit (HitFilter) queries give flattened ids (docs/instancing.md).

  /// Whether the Tracer traces a two-level scene.
  bool instanced() const { return instanced_; }
  /// Nearest hit of each ray among the instances its mask sees (host arrays; instanced Tracers only).
  void closest_hit_instances(const Ray* rays, size_t n, Hit* hits, const InstanceArrays& arrays,
                             TraversalStats* stats = nullptr);
  /// 1 when an instance the ray's mask sees is hit within [tmin, tmax] (host arrays).
  void any_hit_instances(const Ray* rays, size_t n, uint8_t* occluded, const InstanceArrays& arrays);
  /// Device-array variants (CUDA backend only).
  void closest_hit_instances_device(const Ray* d_rays, size_t n, Hit* d_hits, const InstanceArrays& arrays,
                                    void* stream = nullptr);
  void any_hit_instances_device(const Ray* d_rays, size_t n, uint8_t* d_occluded, const InstanceArrays& arrays,
                                void* stream = nullptr);
  /// Moves the scene's vertices: `positions` (count entries) replaces Scene::positions; the
  /// triangles' vertex indices and the spheres stay. bvh, bvh-stackless and cwbvh are refit
  /// (builders/refit.h; on the GPU for bvh and bvh-stackless) and rebuilt when the SAH cost after
  /// the refit exceeds opt.rebuild_ratio × the cost at build; other structures are rebuilt.
  /// Throws cutrace::Error, changing nothing, when count is not the scene's vertex count, a position
  /// is not finite, or the Tracer was made from a structure rather than a Scene.
  const UpdateStats& update_vertices(const Vec3f* positions, size_t count);
  /// Instanced Tracers: new transforms (`transforms`, or null to keep them) and/or masks (`masks`,
  /// or null) for the scene's `count` instances, in id order. The meshes' structures stay; the top
  /// level is rebuilt over the new world boxes (build_top_level) and, on CUDA, it and the instance
  /// records are uploaded again. The answers are then those of a Tracer made from the scene with
  /// the new instances. Throws cutrace::Error, changing nothing, when the Tracer has no instances,
  /// both arrays are null, count is not the scene's instance count, or a transform is not finite
  /// or not invertible (the error names the instance).
  const UpdateStats& update_instances(const Transform3x4* transforms, const uint32_t* masks, size_t count);
  const UpdateStats& last_update() const { return update_; }

  const TraceOptions& options() const { return opt_; }
  /// Sets TraceOptions::image_width for the next queries (0: rays in the order given).
  void set_image_width(uint32_t width);
  const TraceTiming& last_timing() const { return timing_; }
  /// Bytes of acceleration data on the backend's device (structure + primitive records).
  size_t accel_bytes() const;
  /// Build statistics of the structure.
  const AccelBuildStats& build_stats() const;
  /// Resources and occupancy of the kernel that closest_hit (any_hit = false) or any_hit launches.
  KernelInfo kernel_info(bool any_hit) const;
  /// The structure and primitive records in the backend's memory (TraceView). Throws
  /// cutrace::Error for an instanced Tracer (two levels: no single structure to hand out).
  TraceView trace_view() const;

 private:
  TraceOptions opt_;
  TraceTiming timing_;
  std::unique_ptr<Backend> backend_;
  std::unique_ptr<const FaceTable> faces_;  ///< normals and spheres in id order (culling)
  std::unique_ptr<Walker> walker_;  ///< made on the first multi-hit query
  bool instanced_ = false;          ///< a two-level scene (backend_ is an instances backend)
  size_t scene_instances_ = 0;      ///< Scene::instances.size() (placed_ may add the scene's own geometry)
  std::vector<Instance> placed_;    ///< every instance as the top level is built over now, id order
  Walker& walker();
  void trace_instances(bool any_hit, const Ray* rays, size_t n, Hit* hits, uint8_t* occ, const InstanceArrays& arrays,
                       TraversalStats* stats, bool on_device, void* stream);
  std::unique_ptr<Scene> geometry_;  ///< positions, indices, spheres of the scene (update_vertices)
  double build_sah_cost_ = -1.0;     ///< SAH cost at the last build
  UpdateStats update_;
  /// Builds opt_.accel over `prims` (id order) on the backend's device: the backend anew.
  void build(std::vector<PackedPrim> prims);
};

}  // namespace cutrace
