#pragma once
/// \file sampler.h
/// Low-discrepancy samples for the renderers (host and device): Owen-scrambled, shuffled Sobol
/// points, one independent 2D (0,2)-sequence per pair of dimensions (Burley, "Practical Hash-based
/// Owen Scrambling", JCGT 9(4), 2020). The first two Sobol dimensions form a (0,2)-sequence, so
/// every power-of-two prefix of a pixel's samples is stratified in each 2D projection; the
/// hash-based nested uniform scramble decorrelates pixels and dimensions. Everything is a pure
/// function of (seed, pixel, sample index, dimension): images do not depend on thread order.

#include <cstdint>

#include "cutrace/core/platform.h"
#include "cutrace/core/vec.h"

namespace cutrace {

/// Bits of x in reverse order.
CT_HDI uint32_t reverse_bits32(uint32_t x) {
#if CT_DEVICE_CODE
  return __brev(x);
#else
  x = ((x >> 1) & 0x55555555u) | ((x & 0x55555555u) << 1);
  x = ((x >> 2) & 0x33333333u) | ((x & 0x33333333u) << 2);
  x = ((x >> 4) & 0x0f0f0f0fu) | ((x & 0x0f0f0f0fu) << 4);
  x = ((x >> 8) & 0x00ff00ffu) | ((x & 0x00ff00ffu) << 8);
  return (x >> 16) | (x << 16);
#endif
}

/// A 32-bit integer hash (the finaliser of MurmurHash3), used to derive seeds.
CT_HDI uint32_t hash_u32(uint32_t x) {
  x ^= x >> 16;
  x *= 0x85ebca6bu;
  x ^= x >> 13;
  x *= 0xc2b2ae35u;
  x ^= x >> 16;
  return x;
}
CT_HDI uint32_t hash_combine(uint32_t seed, uint32_t v) { return hash_u32(seed ^ (v + 0x9e3779b9u + (seed << 6) + (seed >> 2))); }

/// Nested uniform (Owen) scramble of a 32-bit fixed-point number: a bit-reversed Laine–Karras
/// style permutation, in which every output bit depends only on the input bits above it
/// (Burley 2020, section 3; the multiply constants are the ones that paper tuned).
CT_HDI uint32_t owen_scramble(uint32_t x, uint32_t seed) {
  x = reverse_bits32(x);
  x += seed;
  x ^= x * 0x6c50b47cu;
  x ^= x * 0xb82f1e52u;
  x ^= x * 0xc7afe638u;
  x ^= x * 0x8d22f6e6u;
  return reverse_bits32(x);
}

/// Sobol dimension 0 (the van der Corput sequence in base 2) of point i, as 0.32 fixed point.
CT_HDI uint32_t sobol_dim0(uint32_t i) { return reverse_bits32(i); }
/// Sobol dimension 1 (primitive polynomial x + 1: direction numbers v_k = v_{k-1} ^ (v_{k-1} >> 1)).
CT_HDI uint32_t sobol_dim1(uint32_t i) {
  uint32_t r = 0, v = 1u << 31;
  for (; i; i >>= 1, v ^= v >> 1)
    if (i & 1u) r ^= v;
  return r;
}

/// 0.32 fixed point → float in [0, 1) (24 bits, never rounds up to 1).
CT_HDI float fixed_to_unit(uint32_t x) { return float(x >> 8) * (1.f / 16777216.f); }

/// The samples of one pixel sample: dimension pairs are drawn in order (next_1d / next_2d), each
/// from its own shuffled, scrambled (0,2)-sequence.
struct PixelSampler {
  uint32_t pixel_seed = 0;  ///< hash of (render seed, pixel)
  uint32_t index = 0;       ///< sample number within the pixel
  uint32_t dim = 0;         ///< next dimension pair

  CT_HDI PixelSampler(uint32_t seed, uint32_t pixel, uint32_t sample_index)
      : pixel_seed(hash_combine(hash_u32(seed), pixel)), index(sample_index) {}

  CT_HDI Vec2f next_2d() {
    const uint32_t s = hash_combine(pixel_seed, dim++);
    const uint32_t i = owen_scramble(index, hash_combine(s, 0x5bd1e995u));  // shuffled order
    return {fixed_to_unit(owen_scramble(sobol_dim0(i), hash_combine(s, 1u))),
            fixed_to_unit(owen_scramble(sobol_dim1(i), hash_combine(s, 2u)))};
  }
  CT_HDI float next_1d() { return next_2d().x; }
};

/// Offset from the pixel centre, in pixels, distributed as the tent filter of radius 1
/// (filter importance sampling: Ernst, Stamminger, Greiner, "Filter Importance Sampling", 2006).
CT_HDI float sample_tent(float u) {
  return u < 0.5f ? sqrtf(2.f * u) - 1.f : 1.f - sqrtf(2.f - 2.f * u);
}

/// Uniform point on the unit disk, concentric mapping (Shirley & Chiu 1997).
CT_HDI Vec2f sample_concentric_disk(Vec2f u) {
  const float a = 2.f * u.x - 1.f, b = 2.f * u.y - 1.f;
  if (a == 0.f && b == 0.f) return {0.f, 0.f};
  constexpr float kPiOver4 = 0.78539816339744831f;
  float r, phi;
  if (fabsf(a) > fabsf(b)) {
    r = a;
    phi = kPiOver4 * (b / a);
  } else {
    r = b;
    phi = 2.f * kPiOver4 - kPiOver4 * (a / b);
  }
  return {r * cosf(phi), r * sinf(phi)};
}

}  // namespace cutrace
