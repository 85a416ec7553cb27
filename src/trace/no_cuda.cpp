// The build without a CUDA compiler: CUDA requests fail with a clear error (never a CPU fallback).
#include "cutrace/core/error.h"
#include "trace/backend.h"
#include "trace/point_engine.h"

#if !CUTRACE_HAS_CUDA
namespace cutrace {

static const char* kNoCuda = "this cutrace was built without CUDA (no nvcc found at configure time)";

bool cuda_available(std::string* reason) {
  if (reason) *reason = kNoCuda;
  return false;
}
int cuda_device_count() { return 0; }
std::string cuda_device_description() { return std::string("no usable CUDA device (") + kNoCuda + ")"; }
std::unique_ptr<Backend> make_cuda_backend(BuiltAccel, const TraceOptions&) {
  throw Error(std::string("CUDA device requested but none is usable: ") + kNoCuda);
}
std::unique_ptr<Backend> make_cuda_backend_built_on_device(std::vector<PackedPrim>, const TraceOptions&) {
  throw Error(std::string("CUDA device requested but none is usable: ") + kNoCuda);
}
std::unique_ptr<Backend> make_cuda_instances_backend(BuiltInstances, const TraceOptions&) {
  throw Error(std::string("CUDA device requested but none is usable: ") + kNoCuda);
}
std::unique_ptr<Walker> make_device_walker(Backend&, const FaceTable&) {
  throw Error(std::string("CUDA device requested but none is usable: ") + kNoCuda);
}
std::unique_ptr<Walker> make_instanced_device_walker(Backend&) {
  throw Error(std::string("CUDA device requested but none is usable: ") + kNoCuda);
}
std::unique_ptr<PointEngine> make_cuda_point_engine(PointData, int) {
  throw Error(std::string("CUDA device requested but none is usable: ") + kNoCuda);
}

}  // namespace cutrace
#endif
