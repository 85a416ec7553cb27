// CUDA helpers: error checks, device discovery, allocation with out-of-memory reports.
#include <algorithm>
#include <string>

#include "cutrace/trace/tracer.h"
#include "core/cuda/cuda_util.h"
#include "trace/cuda/launch.h"

namespace cutrace {
namespace cuda {

void check(cudaError_t e, const char* what) {
  if (e != cudaSuccess)
    throw Error(std::string(what) + ": " + cudaGetErrorName(e) + ": " + cudaGetErrorString(e));
}

void check_launch(const char* what) {
  check(cudaGetLastError(), (std::string("launch of ") + what).c_str());
}

void require_device(int index) { check_device(DeviceKind::Cuda, index); }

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

uint32_t resident_blocks(const void* kernel, int block) {
  int blocks_per_sm = 0, sms = 0;
  check(cudaOccupancyMaxActiveBlocksPerMultiprocessor(&blocks_per_sm, kernel, block, 0), "cudaOccupancyMaxActiveBlocksPerMultiprocessor");
  check(cudaDeviceGetAttribute(&sms, cudaDevAttrMultiProcessorCount, current_device()), "cudaDeviceGetAttribute");
  return uint32_t(std::max(1, blocks_per_sm) * std::max(1, sms));
}

void describe_kernel(const void* kernel, int block, const char* name, KernelInfo* info) {
  cudaFuncAttributes attr{};
  check(cudaFuncGetAttributes(&attr, kernel), "cudaFuncGetAttributes");
  int blocks_per_sm = 0;
  check(cudaOccupancyMaxActiveBlocksPerMultiprocessor(&blocks_per_sm, kernel, block, 0), "cudaOccupancyMaxActiveBlocksPerMultiprocessor");
  int max_threads_sm = 0;
  check(cudaDeviceGetAttribute(&max_threads_sm, cudaDevAttrMaxThreadsPerMultiProcessor, current_device()), "cudaDeviceGetAttribute");
  info->name = name;
  info->registers = attr.numRegs;
  info->local_bytes = attr.localSizeBytes;
  info->shared_bytes = attr.sharedSizeBytes;
  info->block_threads = block;
  info->active_blocks_per_sm = blocks_per_sm;
  info->active_warps_per_sm = blocks_per_sm * ((block + 31) / 32);
  info->max_warps_per_sm = max_threads_sm / 32;
}

}  // namespace cuda

bool cuda_available(std::string* reason) {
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

int cuda_device_count() {
  int n = 0;
  if (cudaGetDeviceCount(&n) != cudaSuccess) {
    cudaGetLastError();
    return 0;
  }
  return n;
}

std::string cuda_device_description() {
  std::string reason;
  if (!cuda_available(&reason)) return "no usable CUDA device (" + reason + ")";
  cudaDeviceProp p{};
  if (cudaGetDeviceProperties(&p, 0) != cudaSuccess) return "unknown CUDA device";
  int driver = 0;
  cudaDriverGetVersion(&driver);
  return std::string(p.name) + ", " + std::to_string(p.multiProcessorCount) + " SMs, CC " +
         std::to_string(p.major) + "." + std::to_string(p.minor) + ", " +
         std::to_string(p.totalGlobalMem >> 20) + " MiB, driver " + std::to_string(driver / 1000) + "." +
         std::to_string((driver % 1000) / 10);
}

}  // namespace cutrace
