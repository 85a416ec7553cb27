// cutrace::Tracer: picks the backend; names of the enums for the CLI and reports.
#include "cutrace/trace/tracer.h"

#include <algorithm>
#include <fstream>
#include <thread>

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
  if (s == "cpu") return DeviceKind::Cpu;
  if (s == "cuda" || s == "gpu") return DeviceKind::Cuda;
  throw Error("unknown device '" + s + "' (choose cpu or cuda)");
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
  if (opt.accel != AccelKind::Brute && opt.triangle != TriangleAlgo::Watertight)
    throw Error(std::string("the ") + to_string(opt.triangle) + " triangle test is available with --accel brute only; '" +
                to_string(opt.accel) + "' uses the watertight test");
}

Tracer::Tracer(const Scene& scene, const TraceOptions& opt) : opt_(opt) {
  check_trace_options(opt);
  if (opt.device == DeviceKind::Cuda) {
    std::string why;
    if (!cuda_available(&why)) throw Error("CUDA device requested but none is usable: " + why);
  }
  if (builds_on_device(opt)) {
    backend_ = make_cuda_backend_built_on_device(scene.packed_primitives(), opt);
    return;
  }
  BuiltAccel built = build_accel(opt.accel, scene.packed_primitives(), opt.build);
  backend_ = opt.device == DeviceKind::Cuda ? make_cuda_backend(std::move(built), opt) : make_cpu_backend(std::move(built), opt);
}
Tracer::~Tracer() = default;

void Tracer::closest_hit(const Ray* rays, size_t n, Hit* hits, TraversalStats* stats) {
  backend_->trace(false, rays, n, hits, nullptr, stats, timing_);
}
void Tracer::any_hit(const Ray* rays, size_t n, uint8_t* occ, TraversalStats* stats) {
  backend_->trace(true, rays, n, nullptr, occ, stats, timing_);
}
void Tracer::closest_hit_device(const Ray* d_rays, size_t n, Hit* d_hits, void* stream, TraversalStats* d_stats) {
  backend_->trace_device(false, d_rays, n, d_hits, nullptr, d_stats, stream, timing_);
}
void Tracer::any_hit_device(const Ray* d_rays, size_t n, uint8_t* d_occ, void* stream, TraversalStats* d_stats) {
  backend_->trace_device(true, d_rays, n, nullptr, d_occ, d_stats, stream, timing_);
}
size_t Tracer::accel_bytes() const { return backend_->accel_bytes(); }
const AccelBuildStats& Tracer::build_stats() const { return backend_->build_stats(); }
KernelInfo Tracer::kernel_info(bool any_hit) const { return backend_->kernel_info(any_hit); }

}  // namespace cutrace
