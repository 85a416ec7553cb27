#pragma once
/// \file camera.h
/// Pinhole camera with the project's camera convention (docs/architecture.md), so primary rays
/// are bit-for-bit the same in every engine that follows it:
///   f = normalize(target - eye), r = normalize(f × up), u = r × f;
///   pixel (i, j), j = 0 the top row: sx = (2(i+0.5)/W - 1)·tan(vfov/2)·W/H,
///   sy = (1 - 2(j+0.5)/H)·tan(vfov/2); dir = normalize(f + sx·r + sy·u); origin eye; tmin 0,
///   tmax ∞; computed in double, stored as float32.

#include <cmath>
#include <cstdint>
#include <string>

#include "cutrace/core/ray.h"

namespace cutrace {

struct Camera {
  Vec3f eye{0.f, 0.f, 1.f};
  Vec3f target{0.f, 0.f, 0.f};
  Vec3f up{0.f, 1.f, 0.f};
  float vfov_deg = 45.f;  ///< vertical field of view, degrees
};

/// Why `c` cannot make an image: empty when it can, else what is wrong ("eye equals target", "up
/// is parallel to the view direction", "vfov 0 is outside (0, 180)", "eye is not finite"), for
/// front ends to report with the option or file that set the camera (host only).
std::string camera_problem(const Camera& c);

/// The camera's frame and scale in double, computed once per image.
struct CameraFrame {
  double eye[3], f[3], r[3], u[3];
  double tan_half, aspect;
  uint32_t width, height;
};

CT_HDI CameraFrame make_camera_frame(const Camera& c, uint32_t width, uint32_t height) {
  CameraFrame fr{};
  const double e[3] = {c.eye.x, c.eye.y, c.eye.z};
  double f[3] = {double(c.target.x) - e[0], double(c.target.y) - e[1], double(c.target.z) - e[2]};
  const double up[3] = {c.up.x, c.up.y, c.up.z};
  const double fl = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  for (int k = 0; k < 3; ++k) f[k] /= fl;
  double r[3] = {f[1] * up[2] - f[2] * up[1], f[2] * up[0] - f[0] * up[2], f[0] * up[1] - f[1] * up[0]};
  const double rl = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  for (int k = 0; k < 3; ++k) r[k] /= rl;
  const double u[3] = {r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]};
  for (int k = 0; k < 3; ++k) {
    fr.eye[k] = e[k];
    fr.f[k] = f[k];
    fr.r[k] = r[k];
    fr.u[k] = u[k];
  }
  fr.tan_half = tan(double(c.vfov_deg) * 3.14159265358979323846 / 360.0);
  fr.aspect = double(width) / double(height);
  fr.width = width;
  fr.height = height;
  return fr;
}

/// Primary ray through the centre of pixel (i, j); j = 0 is the top row.
CT_HDI Ray primary_ray(const CameraFrame& fr, uint32_t i, uint32_t j) {
  const double sx = (2.0 * (i + 0.5) / fr.width - 1.0) * fr.tan_half * fr.aspect;
  const double sy = (1.0 - 2.0 * (j + 0.5) / fr.height) * fr.tan_half;
  double d[3];
  for (int k = 0; k < 3; ++k) d[k] = fr.f[k] + sx * fr.r[k] + sy * fr.u[k];
  const double l = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  Ray ray;
  ray.org = Vec3f(float(fr.eye[0]), float(fr.eye[1]), float(fr.eye[2]));
  ray.dir = Vec3f(float(d[0] / l), float(d[1] / l), float(d[2] / l));
  ray.tmin = 0.f;
  ray.tmax = INFINITY;
  return ray;
}

}  // namespace cutrace
