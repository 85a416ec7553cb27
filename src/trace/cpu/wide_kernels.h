#pragma once
// The CPU's wide-BVH kernels (accel/bvh_wide_cpu.h), one set per instruction set, chosen at run time.
#include <cstddef>
#include <cstdint>

#include "cutrace/accel/bvh_wide_cpu.h"
#include "cutrace/accel/leaf.h"
#include "cutrace/trace/tracer.h"

namespace cutrace {

/// Whether this binary has kernels for `isa` and this CPU (and its OS) can run them.
bool cpu_isa_supported(CpuIsa isa);
/// The fastest supported instruction set.
CpuIsa best_cpu_isa();
/// "portable", "avx2", "avx512".
const char* to_string(CpuIsa isa);

/// The instruction set a wide CPU traversal runs (Auto: best_cpu_isa()); throws cutrace::Error when
/// the CPU or the build lacks it. Not for CpuTraversal::Scalar.
CpuIsa resolve_cpu_isa(CpuTraversal t);

/// Traces rays [0, n) one by one through the wide BVH with the kernels of `isa` (supported):
/// closest hits into `hits`, or any-hit flags into `occ`; per-ray statistics into `stats` when it
/// is not null (wide nodes visited, triangle lanes tested). Re-basing and invalid rays as trace_ray.
void wide_trace(CpuIsa isa, const WideBvhView& v, const RebaseFrame& frame, bool any_hit, const Ray* rays, size_t n,
                Hit* hits, uint8_t* occ, TraversalStats* stats);

/// One ray, as wide_trace traces it (for per-ray callers: the renderer); any_hit: a valid Hit
/// when something is hit.
Hit wide_trace_ray(CpuIsa isa, const WideBvhView& v, const RebaseFrame& frame, bool any_hit, const Ray& ray);

}  // namespace cutrace
