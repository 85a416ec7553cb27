// The wide-BVH kernels of wide_kernels.inl, compiled once per instruction set in this one file:
// the portable set with the baseline flags, the AVX2 set (x86-64) under a target pragma, so one
// binary carries both and picks at run time (__builtin_cpu_supports). All headers are read before
// the pragma: their inline functions are compiled for the baseline only.
#include "trace/cpu/wide_kernels.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <new>
#include <string>

#include "cutrace/core/error.h"

#if defined(__x86_64__)
#include <immintrin.h>
#define CT_WIDE_X86 1
#else
#define CT_WIDE_X86 0
#endif

// 32-byte vectors in the baseline set never cross this file's interface (the ABI note is moot)
#pragma GCC diagnostic ignored "-Wpsabi"

namespace cutrace {
namespace wide_portable {
#define CT_WIDE_AVX2 0
#include "trace/cpu/wide_kernels.inl"
#undef CT_WIDE_AVX2
}  // namespace wide_portable
}  // namespace cutrace

#if CT_WIDE_X86
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2,popcnt,bmi,bmi2,lzcnt"))), apply_to = function)
#else
#pragma GCC push_options
#pragma GCC target("avx2,popcnt,bmi,bmi2,lzcnt")  // no "fma": products are rounded as in the scalar tests
#endif
namespace cutrace {
namespace wide_avx2 {
#define CT_WIDE_AVX2 1
#include "trace/cpu/wide_kernels.inl"
#undef CT_WIDE_AVX2
}  // namespace wide_avx2
}  // namespace cutrace
#if defined(__clang__)
#pragma clang attribute pop
#else
#pragma GCC pop_options
#endif
#endif

namespace cutrace {

bool cpu_isa_supported(CpuIsa isa) {
  switch (isa) {
    case CpuIsa::Portable: return true;
    case CpuIsa::Avx2:
#if CT_WIDE_X86
      __builtin_cpu_init();
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("bmi2") && __builtin_cpu_supports("popcnt");
#else
      return false;
#endif
    case CpuIsa::Avx512: return false;  // no AVX-512 kernels are built (see docs/architecture.md)
  }
  return false;
}

CpuIsa best_cpu_isa() {
  static const CpuIsa best = cpu_isa_supported(CpuIsa::Avx2) ? CpuIsa::Avx2 : CpuIsa::Portable;
  return best;
}

const char* to_string(CpuIsa isa) {
  switch (isa) {
    case CpuIsa::Avx2: return "avx2";
    case CpuIsa::Avx512: return "avx512";
    case CpuIsa::Portable: break;
  }
  return "portable";
}

CpuIsa resolve_cpu_isa(CpuTraversal t) {
  const CpuIsa isa = t == CpuTraversal::Avx2 ? CpuIsa::Avx2 : t == CpuTraversal::Portable ? CpuIsa::Portable : best_cpu_isa();
  if (!cpu_isa_supported(isa))
    throw Error(std::string("the CPU traversal '") + to_string(isa) + "' is not supported by this CPU or build");
  return isa;
}

void wide_trace(CpuIsa isa, const WideBvhView& v, const RebaseFrame& frame, bool any_hit, const Ray* rays, size_t n,
                Hit* hits, uint8_t* occ, TraversalStats* stats) {
#if CT_WIDE_X86
  if (isa == CpuIsa::Avx2) return wide_avx2::trace(v, frame, any_hit, rays, n, hits, occ, stats);
#endif
  (void)isa;
  wide_portable::trace(v, frame, any_hit, rays, n, hits, occ, stats);
}

Hit wide_trace_ray(CpuIsa isa, const WideBvhView& v, const RebaseFrame& frame, bool any_hit, const Ray& ray) {
#if CT_WIDE_X86
  if (isa == CpuIsa::Avx2) return wide_avx2::trace_ray(v, frame, any_hit, ray);
#endif
  (void)isa;
  return wide_portable::trace_ray(v, frame, any_hit, ray);
}

}  // namespace cutrace
