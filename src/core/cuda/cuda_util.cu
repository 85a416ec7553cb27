// CUDA helpers: error checks, device discovery, allocation with out-of-memory reports.
#include <string>

#include "cutrace/core/cuda/cuda_util.h"
#include "cutrace/core/error.h"

namespace cutrace::cuda {

void check(cudaError_t e, const char* what) {
  if (e != cudaSuccess)
    throw Error(std::string(what) + ": " + cudaGetErrorName(e) + ": " + cudaGetErrorString(e));
}

void check_launch(const char* what) {
  check(cudaGetLastError(), (std::string("launch of ") + what).c_str());
}

bool device_usable(std::string* reason) {
  int n = 0;
  const cudaError_t e = cudaGetDeviceCount(&n);
  if (e != cudaSuccess) {
    cudaGetLastError();
    if (reason) *reason = std::string(cudaGetErrorName(e)) + ": " + cudaGetErrorString(e);
    return false;
  }
  if (n == 0) {
    if (reason) *reason = "no CUDA device found";
    return false;
  }
  return true;
}

void require_device(int index) {
  std::string reason;
  if (!device_usable(&reason)) throw Error("CUDA device requested but none is usable: " + reason);
  int n = 0;
  check(cudaGetDeviceCount(&n), "cudaGetDeviceCount");
  if (index < 0 || index >= n)
    throw Error("CUDA device cuda:" + std::to_string(index) + " does not exist (" + std::to_string(n) +
                " device" + (n == 1 ? "" : "s") + ": cuda:0" + (n > 1 ? "..cuda:" + std::to_string(n - 1) : std::string()) + ")");
}

int current_device() {
  int d = 0;
  check(cudaGetDevice(&d), "cudaGetDevice");
  return d;
}

DeviceScope::DeviceScope(int index) {
  require_device(index);
  previous_ = current_device();
  if (previous_ != index) check(cudaSetDevice(index), "cudaSetDevice");
}
DeviceScope::~DeviceScope() {
  int now = -1;
  if (cudaGetDevice(&now) == cudaSuccess && now != previous_) cudaSetDevice(previous_);
}

QuietDeviceScope::QuietDeviceScope(int index) noexcept {
  switched_ = cudaGetDevice(&previous_) == cudaSuccess && previous_ != index && cudaSetDevice(index) == cudaSuccess;
}
QuietDeviceScope::~QuietDeviceScope() {
  if (switched_) cudaSetDevice(previous_);
}

void* device_malloc(size_t bytes, const char* what) {
  void* p = nullptr;
  const cudaError_t e = cudaMalloc(&p, bytes);
  if (e == cudaErrorMemoryAllocation) {
    cudaGetLastError();  // clear the sticky-free error state
    size_t free_b = 0, total_b = 0;
    cudaMemGetInfo(&free_b, &total_b);
    throw OutOfMemoryError(std::string("GPU out of memory allocating ") + what, bytes, free_b);
  }
  check(e, (std::string("cudaMalloc for ") + what).c_str());
  return p;
}

EventTimer::EventTimer() {
  check(cudaEventCreate(&begin_), "cudaEventCreate");
  check(cudaEventCreate(&end_), "cudaEventCreate");
}
EventTimer::~EventTimer() {
  cudaEventDestroy(begin_);
  cudaEventDestroy(end_);
}
void EventTimer::start(cudaStream_t s) { check(cudaEventRecord(begin_, s), "cudaEventRecord"); }
double EventTimer::stop(cudaStream_t s) {
  check(cudaEventRecord(end_, s), "cudaEventRecord");
  check(cudaEventSynchronize(end_), "cudaEventSynchronize");
  float ms = 0.f;
  check(cudaEventElapsedTime(&ms, begin_, end_), "cudaEventElapsedTime");
  return ms;
}

}  // namespace cutrace::cuda
