#pragma once
/// \file vec.h
/// 3-component float vector and the small set of operations ray tracing needs (host and device).
/// The lecture's "Грабли" slide warns against unions of named fields and arrays: Vec3f is three
/// plain floats, and indexed access goes through operator[] with a switch-free select.

#include <cmath>
#include <cstdint>

#include "cutrace/core/platform.h"

namespace cutrace {

using std::isfinite;
using std::isinf;
using std::isnan;

struct Vec3f {
  float x, y, z;

  CT_HDI Vec3f() : x(0.f), y(0.f), z(0.f) {}
  CT_HDI Vec3f(float a, float b, float c) : x(a), y(b), z(c) {}
  CT_HDI explicit Vec3f(float s) : x(s), y(s), z(s) {}

  /// Component i (0, 1 or 2).
  CT_HDI float operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  CT_HDI float& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
};

CT_HDI Vec3f operator+(Vec3f a, Vec3f b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
CT_HDI Vec3f operator-(Vec3f a, Vec3f b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
CT_HDI Vec3f operator-(Vec3f a) { return {-a.x, -a.y, -a.z}; }
CT_HDI Vec3f operator*(Vec3f a, Vec3f b) { return {a.x * b.x, a.y * b.y, a.z * b.z}; }
CT_HDI Vec3f operator*(Vec3f a, float s) { return {a.x * s, a.y * s, a.z * s}; }
CT_HDI Vec3f operator*(float s, Vec3f a) { return {a.x * s, a.y * s, a.z * s}; }
CT_HDI Vec3f operator/(Vec3f a, float s) { return a * (1.f / s); }
CT_HDI Vec3f& operator+=(Vec3f& a, Vec3f b) { a = a + b; return a; }
CT_HDI Vec3f& operator*=(Vec3f& a, Vec3f b) { a = a * b; return a; }
CT_HDI Vec3f& operator*=(Vec3f& a, float s) { a = a * s; return a; }

CT_HDI float dot(Vec3f a, Vec3f b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
CT_HDI Vec3f cross(Vec3f a, Vec3f b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
CT_HDI float length(Vec3f a) { return sqrtf(dot(a, a)); }
CT_HDI Vec3f normalize(Vec3f a) { return a * (1.f / length(a)); }
/// fminf(a, b): the other operand where one is NaN. fminf itself on the GPU (one instruction); on
/// the host, where GCC leaves fminf a libm call, the same rule as comparisons it inlines.
CT_HDI float min_nan(float a, float b) {
#if CT_DEVICE_CODE
  return fminf(a, b);
#else
  return a < b || b != b ? a : b;
#endif
}
/// fmaxf(a, b), as min_nan.
CT_HDI float max_nan(float a, float b) {
#if CT_DEVICE_CODE
  return fmaxf(a, b);
#else
  return a > b || b != b ? a : b;
#endif
}
CT_HDI Vec3f vmin(Vec3f a, Vec3f b) { return {min_nan(a.x, b.x), min_nan(a.y, b.y), min_nan(a.z, b.z)}; }
CT_HDI Vec3f vmax(Vec3f a, Vec3f b) { return {max_nan(a.x, b.x), max_nan(a.y, b.y), max_nan(a.z, b.z)}; }
CT_HDI Vec3f vabs(Vec3f a) { return {fabsf(a.x), fabsf(a.y), fabsf(a.z)}; }
CT_HDI float max_component(Vec3f a) { return fmaxf(a.x, fmaxf(a.y, a.z)); }
CT_HDI float min_component(Vec3f a) { return fminf(a.x, fminf(a.y, a.z)); }
/// Index (0..2) of the component with the largest absolute value.
CT_HDI int max_abs_axis(Vec3f a) {
  const Vec3f b = vabs(a);
  return (b.x >= b.y && b.x >= b.z) ? 0 : (b.y >= b.z ? 1 : 2);
}
CT_HDI bool is_finite(Vec3f a) { return isfinite(a.x) && isfinite(a.y) && isfinite(a.z); }
CT_HDI Vec3f lerp(Vec3f a, Vec3f b, float t) { return a * (1.f - t) + b * t; }

/// Mirror reflection of incident direction `d` about unit normal `n`.
CT_HDI Vec3f reflect(Vec3f d, Vec3f n) { return d - n * (2.f * dot(d, n)); }

/// A pair of floats: sample points, texture coordinates.
struct Vec2f {
  float x = 0.f, y = 0.f;
};

/// Four floats: a tangent (xyz) with the handedness of its bitangent (w = ±1), or RGBA.
struct Vec4f {
  float x = 0.f, y = 0.f, z = 0.f, w = 0.f;
};

}  // namespace cutrace
