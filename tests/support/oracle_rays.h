#pragma once
/// \file oracle_rays.h
/// Ray sets for the oracle tests: random and adversarial rays for a scene, shared by the CPU
/// oracle (tests/unit), the GPU oracle (tests/gpu) and the verify suite; compare the answers with
/// reference.h (brute force's answers, same_closest_hit, mismatch counts).
#include <vector>

#include "cutrace/core/rng.h"
#include "cutrace/scene/scene.h"
#include "reference.h"

namespace cutrace::test {

/// `n` rays: a third random through the bounds, a third aimed at vertices and edge midpoints
/// (some axis-parallel), a sixth grazing along triangle planes, a sixth from inside the bounds;
/// some with zero direction components and finite tmax.
std::vector<Ray> oracle_rays(const Scene& s, size_t n, uint64_t seed);

}  // namespace cutrace::test
