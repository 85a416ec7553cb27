// cutrace::Tracer: picks the backend; names of the enums for the CLI and reports.
#include "cutrace/trace/tracer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <thread>

#include "cutrace/builders/structure_file.h"
#include "cutrace/accel/structures.h"
#include "cutrace/core/error.h"
#include "trace/backend.h"

namespace cutrace {

const char* to_string(DeviceKind d) { return d == DeviceKind::Cuda ? "cuda" : "cpu"; }
const char* to_string(TriangleAlgo a) {
  switch (a) {
    case TriangleAlgo::Lecture: return "lecture";
    case TriangleAlgo::MollerTrumbore: return "moller-trumbore";
    case TriangleAlgo::Watertight: break;
  }
  return "watertight";
}
const char* to_string(BruteMapping m) {
  switch (m) {
    case BruteMapping::SharedTriangles: return "shared-triangles";
    case BruteMapping::RayPerBlock: return "ray-per-block";
    case BruteMapping::RayPerThread: break;
  }
  return "ray-per-thread";
}

const char* to_string(TraceKernel k) {
  switch (k) {
    case TraceKernel::Persistent: return "persistent";
    case TraceKernel::Wavefront: return "wavefront";
    case TraceKernel::Megakernel: break;
  }
  return "megakernel";
}

const char* to_string(CpuTraversal t) {
  switch (t) {
    case CpuTraversal::Scalar: return "scalar";
    case CpuTraversal::Portable: return "portable";
    case CpuTraversal::Avx2: return "avx2";
    case CpuTraversal::Auto: break;
  }
  return "auto";
}

CpuTraversal parse_cpu_traversal(const std::string& s) {
  for (CpuTraversal t : {CpuTraversal::Auto, CpuTraversal::Scalar, CpuTraversal::Portable, CpuTraversal::Avx2})
    if (s == to_string(t)) return t;
  throw Error("unknown CPU traversal '" + s + "' (choose auto, scalar, portable or avx2)");
}

std::string cpu_description(unsigned threads) {
  std::ifstream f("/proc/cpuinfo");
  std::string line, model = "unknown CPU";
  while (std::getline(f, line))
    if (line.rfind("model name", 0) == 0) {
      model = line.substr(line.find(':') + 2);
      break;
    }
  const unsigned n = threads ? threads : std::max(1u, std::thread::hardware_concurrency());
  return model + ", " + std::to_string(n) + " threads";
}

DeviceKind parse_device(const std::string& s) {
  int index = 0;
  const DeviceKind d = parse_device(s, &index);
  if (index != 0) throw Error("device '" + s + "': no device index is taken here (cpu, cuda or cuda:0)");
  return d;
}

DeviceKind parse_device(const std::string& s, int* index) {
  const size_t colon = s.find(':');
  const std::string name = s.substr(0, colon);
  DeviceKind kind;
  if (name == "cpu") kind = DeviceKind::Cpu;
  else if (name == "cuda" || name == "gpu") kind = DeviceKind::Cuda;
  else throw Error("unknown device '" + s + "' (choose cpu or cuda, or cuda:N for GPU N)");
  *index = 0;
  if (colon != std::string::npos) {
    const std::string digits = s.substr(colon + 1);
    if (digits.empty() || digits.size() > 4 || digits.find_first_not_of("0123456789") != std::string::npos)
      throw Error("device '" + s + "': the index after ':' must be a number from 0 (e.g. cuda:1)");
    *index = std::stoi(digits);
  }
  if (kind == DeviceKind::Cpu && *index != 0)
    throw Error("device '" + s + "': the CPU is one device (cpu or cpu:0); its cores are set by the thread count");
  return kind;
}

std::string device_string(DeviceKind d, int index) {
  return d == DeviceKind::Cuda ? "cuda:" + std::to_string(index) : std::string("cpu");
}

void check_device(DeviceKind d, int index) {
  if (d == DeviceKind::Cpu) {
    if (index != 0) throw Error("device cpu:" + std::to_string(index) + " does not exist (the CPU is one device: cpu)");
    return;
  }
  std::string why;
  if (!cuda_available(&why))
    throw Error("CUDA device requested but none is usable (" + device_string(d, index) + "): " + why);
  const int n = cuda_device_count();
  if (index < 0 || index >= n)
    throw Error("device cuda:" + std::to_string(index) + " does not exist: this machine has " + std::to_string(n) +
                " CUDA device" + (n == 1 ? "" : "s") + " (cuda:0" + (n > 1 ? " .. cuda:" + std::to_string(n - 1) : "") + ")");
}
TriangleAlgo parse_triangle_algo(const std::string& s) {
  if (s == "lecture" || s == "simple") return TriangleAlgo::Lecture;
  if (s == "moller-trumbore" || s == "mt") return TriangleAlgo::MollerTrumbore;
  if (s == "watertight") return TriangleAlgo::Watertight;
  throw Error("unknown triangle test '" + s + "' (choose lecture, moller-trumbore or watertight)");
}
BruteMapping parse_mapping(const std::string& s) {
  if (s == "ray-per-thread") return BruteMapping::RayPerThread;
  if (s == "shared-triangles") return BruteMapping::SharedTriangles;
  if (s == "ray-per-block") return BruteMapping::RayPerBlock;
  throw Error("unknown thread mapping '" + s + "' (choose ray-per-thread, shared-triangles or ray-per-block)");
}

TraceKernel parse_trace_kernel(const std::string& s) {
  if (s == "megakernel") return TraceKernel::Megakernel;
  if (s == "persistent") return TraceKernel::Persistent;
  if (s == "wavefront") return TraceKernel::Wavefront;
  throw Error("unknown trace kernel '" + s + "' (choose megakernel, persistent or wavefront)");
}

void check_trace_options(const TraceOptions& opt) {
  if (opt.kernel == TraceKernel::Wavefront && !structure_info(opt.accel).wavefront)
    throw Error("the wavefront kernels exist for --accel " + structure_names(", ", &StructureInfo::wavefront) + " only, not '" +
                to_string(opt.accel) + "'");
  if (opt.kernel != TraceKernel::Megakernel && opt.accel == AccelKind::Brute)
    throw Error("brute force has its own thread mappings (--variant); --kernel applies to the structures");
  if (opt.cpu_traversal != CpuTraversal::Auto && (opt.accel != AccelKind::Bvh || opt.device != DeviceKind::Cpu))
    throw Error(std::string("the CPU traversal '") + to_string(opt.cpu_traversal) +
                "' applies to --accel bvh on the CPU device only");
  if ((opt.cpu_traversal == CpuTraversal::Portable || opt.cpu_traversal == CpuTraversal::Avx2) &&
      opt.kernel == TraceKernel::Wavefront)
    throw Error("the wavefront kernels run the binary BVH; the wide CPU traversals are single-ray loops");
  if (!(opt.rebuild_ratio >= 1.0))
    throw Error("the rebuild ratio must be at least 1 (infinity: never rebuild after a refit), not " +
                std::to_string(opt.rebuild_ratio));
  if (opt.accel != AccelKind::Brute && opt.triangle != TriangleAlgo::Watertight)
    throw Error(std::string("the ") + to_string(opt.triangle) + " triangle test is available with --accel brute only; '" +
                to_string(opt.accel) + "' uses the watertight test");
}

FaceTable FaceTable::of(const Scene& scene) {
  FaceTable f;
  const uint32_t nt = scene.num_triangles();
  f.tri_normal.resize(nt);
  const auto& p = scene.positions;
  const auto& ix = scene.indices;
  for (uint32_t i = 0; i < nt; ++i) f.tri_normal[i] = unit_triangle_normal(p[ix[3 * i]], p[ix[3 * i + 1]], p[ix[3 * i + 2]]);
  f.spheres = scene.spheres;
  return f;
}

void Backend::trace_instances(const InstanceCall&, TraceTiming&) {
  throw Error("this Tracer's scene has no instances: the *_instances queries need a Scene with instances");
}
InstancedSurfaces Backend::instanced_surfaces() const {
  throw Error("this Tracer's scene has no instances");
}
void Backend::update_instances(const std::vector<Instance>&) {
  throw Error("update_instances: this Tracer's scene has no instances (a Scene with instances makes a two-level Tracer)");
}

TraceView Backend::trace_view() const {
  throw Error("this Tracer traces instances (two levels): it has no single structure to hand out (flatten the scene)");
}

namespace {

/// The structures an instanced scene's meshes may use on `device`.
std::string instanced_kinds(DeviceKind device) {
  return device == DeviceKind::Cuda ? "bvh, bvh-stackless, cwbvh" : structure_names();
}

/// Throws cutrace::Error when the options do not fit an instanced scene.
void check_instanced_options(const TraceOptions& opt) {
  const std::string kinds = instanced_kinds(opt.device);
  const std::string name = to_string(opt.accel);
  if ((", " + kinds + ",").find(", " + name + ",") == std::string::npos)
    throw Error("instanced scenes on " + std::string(to_string(opt.device)) + " take --accel " + kinds + ", not '" + name +
                "' (or flatten the scene)");
  if (opt.kernel != TraceKernel::Megakernel)
    throw Error(std::string("instanced scenes run the megakernel organisation only, not --kernel ") + to_string(opt.kernel));
  if (opt.triangle != TriangleAlgo::Watertight)
    throw Error(std::string("instanced scenes use the watertight triangle test, not ") + to_string(opt.triangle));
}

/// The two-level build of a scene with instances: its meshes, then its own geometry (if any) as one
/// more mesh under an identity instance.
BuiltInstances build_scene_instances(const Scene& scene, const TraceOptions& opt) {
  std::vector<std::vector<PackedPrim>> meshes;
  meshes.reserve(scene.meshes.size() + 1);
  for (const Scene& m : scene.meshes) meshes.push_back(m.packed_primitives());
  std::vector<Instance> instances = scene.instances;
  if (scene.num_primitives() > 0) {
    meshes.push_back(scene.packed_primitives());
    Instance own;
    own.mesh = uint32_t(meshes.size() - 1);
    instances.push_back(own);
  }
  return build_instances(opt.accel, std::move(meshes), instances, opt.build);
}

}  // namespace

Tracer::Tracer(const Scene& scene, const TraceOptions& opt) : opt_(opt) {
  check_trace_options(opt);
  if (scene.has_instances()) {
    check_instanced_options(opt);
    check_device(opt.device, opt.device_index);
    instanced_ = true;
    scene.check_instances();
    scene_instances_ = scene.instances.size();
    BuiltInstances built = build_scene_instances(scene, opt);
    placed_ = built.instances;
    backend_ = opt.device == DeviceKind::Cuda ? make_cuda_instances_backend(std::move(built), opt)
                                              : make_cpu_instances_backend(std::move(built), opt);
    backend_->refine_t = opt.refine_t;  // through the instance transforms (refine_instanced_hit_t)
    return;
  }
  faces_ = std::make_unique<const FaceTable>(FaceTable::of(scene));
  check_device(opt.device, opt.device_index);
  geometry_ = std::make_unique<Scene>();
  geometry_->positions = scene.positions;
  geometry_->indices = scene.indices;
  geometry_->spheres = scene.spheres;
  build(scene.packed_primitives());
}

void Tracer::build(std::vector<PackedPrim> prims) {
  std::unique_ptr<Backend> b;
  if (builds_on_device(opt_)) {
    b = make_cuda_backend_built_on_device(std::move(prims), opt_);
  } else {
    BuiltAccel built = build_accel(opt_.accel, std::move(prims), opt_.build);
    b = opt_.device == DeviceKind::Cuda ? make_cuda_backend(std::move(built), opt_) : make_cpu_backend(std::move(built), opt_);
  }
  b->refine_t = opt_.refine_t;
  walker_.reset();  // it holds the backend it walks
  backend_ = std::move(b);
  build_sah_cost_ = backend_->build_stats().sah_cost;
}

Tracer::Tracer(BuiltAccel built, const TraceOptions& opt) : opt_(opt) {
  opt_.accel = built.kind;
  check_trace_options(opt_);
  check_device(opt_.device, opt_.device_index);
  backend_ = opt_.device == DeviceKind::Cuda ? make_cuda_backend(std::move(built), opt_) : make_cpu_backend(std::move(built), opt_);
  backend_->refine_t = opt_.refine_t;
  build_sah_cost_ = backend_->build_stats().sah_cost;
}

const UpdateStats& Tracer::update_vertices(const Vec3f* positions, size_t count) {
  if (instanced_)
    throw Error("update_vertices: this Tracer traces instances; moving instanced meshes is not supported (flatten the "
                "scene: Scene::flattened())");
  if (!geometry_)
    throw Error("update_vertices: this Tracer traces a structure built beforehand (a BuiltAccel or a saved file) and holds "
                "no scene whose vertices could move; make the Tracer from the Scene");
  if (count != geometry_->positions.size())
    throw Error("update_vertices: " + std::to_string(count) + " positions given, but the scene has " +
                std::to_string(geometry_->positions.size()) + " vertices");
  for (size_t i = 0; i < count; ++i)
    if (!is_finite(positions[i]))
      throw Error("update_vertices: position " + std::to_string(i) + " is not finite (" + std::to_string(positions[i].x) +
                  ", " + std::to_string(positions[i].y) + ", " + std::to_string(positions[i].z) + ")");
  std::copy(positions, positions + count, geometry_->positions.begin());
  std::vector<PackedPrim> prims = geometry_->packed_primitives();
  walker_.reset();  // it holds the face table
  faces_ = std::make_unique<const FaceTable>(FaceTable::of(*geometry_));
  UpdateStats u;
  u.sah_cost_build = build_sah_cost_;
  RefitReport r;
  if (backend_->refit(prims, r)) {
    u.refit = true;
    u.sah_cost_refit = r.sah_cost;
    u.refit_ms = r.ms;
  }
  if (!u.refit || (build_sah_cost_ > 0.0 && r.sah_cost > opt_.rebuild_ratio * build_sah_cost_)) {
    const auto t0 = std::chrono::steady_clock::now();
    build(std::move(prims));
    u.rebuilt = true;
    u.rebuild_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  }
  update_ = u;
  return update_;
}

const UpdateStats& Tracer::update_instances(const Transform3x4* transforms, const uint32_t* masks, size_t count) {
  if (!instanced_)
    throw Error("update_instances: this Tracer's scene has no instances (a Scene with instances makes a two-level Tracer)");
  if (!transforms && !masks) throw Error("update_instances: give new transforms, new masks or both (both are null)");
  if (count != scene_instances_)
    throw Error("update_instances: " + std::to_string(count) + " instances given, but the scene has " +
                std::to_string(scene_instances_));
  std::vector<Instance> placed = placed_;  // the scene's own geometry, if any, stays the last, identity
  for (size_t i = 0; i < count; ++i) {
    if (transforms) placed[i].transform = transforms[i];
    if (masks) placed[i].mask = masks[i];
  }
  UpdateStats u;
  u.sah_cost_build = backend_->build_stats().sah_cost;
  const auto t0 = std::chrono::steady_clock::now();
  try {
    backend_->update_instances(placed);
  } catch (const OutOfMemoryError&) {
    throw;
  } catch (const Error& e) {
    throw Error(std::string("update_instances: ") + e.what());
  }
  u.rebuilt = true;
  u.rebuild_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  placed_ = std::move(placed);
  walker_.reset();  // it holds the top level's records
  update_ = u;
  return update_;
}

std::unique_ptr<Tracer> Tracer::load(const std::string& path, const TraceOptions& opt, const Scene* scene) {
  StructureFileInfo info;
  BuiltAccel built = load_structure(path, scene, &info);
  TraceOptions o = opt;
  o.build.bvh_builder = info.builder;
  return std::make_unique<Tracer>(std::move(built), o);
}

Tracer::~Tracer() = default;

void Tracer::closest_hit(const Ray* rays, size_t n, Hit* hits, TraversalStats* stats) {
  backend_->closest_hit(rays, n, hits, stats, timing_);
}
void Tracer::any_hit(const Ray* rays, size_t n, uint8_t* occ, TraversalStats* stats) {
  backend_->any_hit(rays, n, occ, stats, timing_);
}
void Tracer::closest_hit_device(const Ray* d_rays, size_t n, Hit* d_hits, void* stream, TraversalStats* d_stats) {
  backend_->closest_hit_device(d_rays, n, d_hits, d_stats, stream, timing_);
}
void Tracer::any_hit_device(const Ray* d_rays, size_t n, uint8_t* d_occ, void* stream, TraversalStats* d_stats) {
  backend_->any_hit_device(d_rays, n, d_occ, d_stats, stream, timing_);
}

void Tracer::trace_instances(bool any_hit, const Ray* rays, size_t n, Hit* hits, uint8_t* occ, const InstanceArrays& a,
                             TraversalStats* stats, bool on_device, void* stream) {
  backend_->trace_instances({any_hit, rays, n, a.ray_masks, opt_.ray_mask, hits, a.instance_ids, occ, stats, on_device, stream},
                            timing_);
}
void Tracer::closest_hit_instances(const Ray* rays, size_t n, Hit* hits, const InstanceArrays& a, TraversalStats* stats) {
  trace_instances(false, rays, n, hits, nullptr, a, stats, false, nullptr);
}
void Tracer::any_hit_instances(const Ray* rays, size_t n, uint8_t* occ, const InstanceArrays& a) {
  trace_instances(true, rays, n, nullptr, occ, a, nullptr, false, nullptr);
}
void Tracer::closest_hit_instances_device(const Ray* d_rays, size_t n, Hit* d_hits, const InstanceArrays& a, void* stream) {
  trace_instances(false, d_rays, n, d_hits, nullptr, a, nullptr, true, stream);
}
void Tracer::any_hit_instances_device(const Ray* d_rays, size_t n, uint8_t* d_occ, const InstanceArrays& a, void* stream) {
  trace_instances(true, d_rays, n, nullptr, d_occ, a, nullptr, true, stream);
}

Walker& Tracer::walker() {
  if (walker_) return *walker_;
  const bool cuda = opt_.device == DeviceKind::Cuda;
  if (instanced_)
    walker_ = cuda ? make_instanced_device_walker(*backend_) : make_instanced_host_walker(*backend_, opt_.threads);
  else
    walker_ = cuda ? make_device_walker(*backend_, *faces_) : make_host_walker(*backend_, *faces_, opt_.threads);
  return *walker_;
}

// Without culling, closest and any hit are the plain queries; culling walks.
void Tracer::closest_hit(const Ray* rays, size_t n, Hit* hits, const HitFilter& f) {
  if (!f.cull_back_faces) {
    const QueryScope ids(*backend_, backend_->refine_t, true);  // instanced: flattened ids, as the walks give
    return closest_hit(rays, n, hits);
  }
  walker().closest({rays, n, true, false, nullptr}, hits, timing_);
}
void Tracer::any_hit(const Ray* rays, size_t n, uint8_t* occ, const HitFilter& f) {
  if (!f.cull_back_faces) return any_hit(rays, n, occ);
  walker().any({rays, n, true, false, nullptr}, occ, timing_);
}
void Tracer::count_hits(const Ray* rays, size_t n, uint32_t* counts, const HitFilter& f) {
  walker().count({rays, n, f.cull_back_faces, false, nullptr}, counts, timing_);
}
void Tracer::list_hits(const Ray* rays, size_t n, uint32_t* splits, const std::function<ListedHit*(size_t)>& allocate,
                       const HitFilter& f) {
  walker().list({rays, n, f.cull_back_faces, false, nullptr}, splits, allocate, timing_);
}
void Tracer::closest_hit_device(const Ray* d_rays, size_t n, Hit* d_hits, const HitFilter& f, void* stream) {
  if (!f.cull_back_faces) {
    const QueryScope ids(*backend_, backend_->refine_t, true);
    return closest_hit_device(d_rays, n, d_hits, stream);
  }
  walker().closest({d_rays, n, true, true, stream}, d_hits, timing_);
}
void Tracer::any_hit_device(const Ray* d_rays, size_t n, uint8_t* d_occ, const HitFilter& f, void* stream) {
  if (!f.cull_back_faces) return any_hit_device(d_rays, n, d_occ, stream);
  walker().any({d_rays, n, true, true, stream}, d_occ, timing_);
}
void Tracer::count_hits_device(const Ray* d_rays, size_t n, uint32_t* d_counts, const HitFilter& f, void* stream) {
  walker().count({d_rays, n, f.cull_back_faces, true, stream}, d_counts, timing_);
}
void Tracer::list_hits_device(const Ray* d_rays, size_t n, uint32_t* d_splits,
                              const std::function<ListedHit*(size_t)>& allocate, const HitFilter& f, void* stream) {
  walker().list({d_rays, n, f.cull_back_faces, true, stream}, d_splits, allocate, timing_);
}
size_t Tracer::accel_bytes() const { return backend_->accel_bytes(); }
const AccelBuildStats& Tracer::build_stats() const { return backend_->build_stats(); }
KernelInfo Tracer::kernel_info(bool any_hit) const { return backend_->kernel_info(any_hit); }
TraceView Tracer::trace_view() const { return backend_->trace_view(); }
void Tracer::set_image_width(uint32_t width) {
  opt_.image_width = width;
  backend_->set_image_width(width);
}

}  // namespace cutrace
