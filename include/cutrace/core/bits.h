#pragma once
/// \file bits.h
/// Bit casts between float and int that compile to a register move on host and device, and
/// directed rounding of a double to float.

#include <cmath>
#include <cstdint>
#include <cstring>

#include "cutrace/core/platform.h"

namespace cutrace {

CT_HDI int32_t float_as_int(float f) {
#if CT_DEVICE_CODE
  return __float_as_int(f);
#else
  int32_t i;
  std::memcpy(&i, &f, sizeof(i));
  return i;
#endif
}

CT_HDI float int_as_float(int32_t i) {
#if CT_DEVICE_CODE
  return __int_as_float(i);
#else
  float f;
  std::memcpy(&f, &i, sizeof(f));
  return f;
#endif
}

/// The smallest float ≥ d, and the largest float ≤ d (d finite or ±inf).
CT_HDI float float_at_or_above(double d) {
  const float f = float(d);
  return double(f) < d ? nextafterf(f, INFINITY) : f;
}
CT_HDI float float_at_or_below(double d) {
  const float f = float(d);
  return double(f) > d ? nextafterf(f, -INFINITY) : f;
}

}  // namespace cutrace
