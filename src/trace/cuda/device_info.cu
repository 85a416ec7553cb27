// The trace layer's view of the device: availability and description (trace/tracer.h), occupancy
// and kernel resources for the launchers (launch.h).
#include <algorithm>
#include <string>

#include "cutrace/core/cuda/cuda_util.h"
#include "cutrace/trace/tracer.h"
#include "trace/cuda/launch.h"

namespace cutrace {
namespace cuda {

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

bool cuda_available(std::string* reason) { return cuda::device_usable(reason); }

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
