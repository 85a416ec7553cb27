#pragma once
/// \file platform.h
/// The one host/device macro. Every header under include/cutrace/ that holds ray tracing logic marks
/// its functions CT_HD; under nvcc that is `__host__ __device__`, under a host compiler nothing.
/// These headers never include a CUDA header, so the CPU backend and the CPU tests compile them with
/// g++ alone and run the very same code the kernels run.

#if defined(__CUDACC__)
#define CT_HD __host__ __device__
#define CT_INLINE __forceinline__
#define CT_NOINLINE __noinline__
#else
#define CT_HD
#define CT_INLINE inline
#define CT_NOINLINE __attribute__((noinline))
#endif

/// CT_HDI: an inline function callable on host and device.
#define CT_HDI CT_HD CT_INLINE

#if defined(__CUDA_ARCH__)
#define CT_DEVICE_CODE 1
#else
#define CT_DEVICE_CODE 0
#endif
