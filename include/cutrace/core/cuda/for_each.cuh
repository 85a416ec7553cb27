#pragma once
/// \file for_each.cuh
/// One thread per element: `for_each_kernel<<<blocks_for(n), kBlock, 0, stream>>>(n, f)` calls the
/// device lambda f(i) for i in [0, n) (nvcc --extended-lambda). CUDA sources only.
#include <cstddef>

namespace cutrace::cuda {

constexpr unsigned kBlock = 256;  ///< threads per block of the element-wise kernels
inline unsigned blocks_for(size_t n) { return unsigned((n + kBlock - 1) / kBlock); }

template <class F>
__global__ void for_each_kernel(size_t n, F f) {
  const size_t i = size_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < n) f(i);
}

}  // namespace cutrace::cuda
