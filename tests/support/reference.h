#pragma once
/// \file reference.h
/// The reference every structure, backend and kernel organisation is held to — brute force's
/// answers — and the counting of answers that differ from it, shared by the unit, GPU and verify suites.
#include <gtest/gtest.h>

#include <cstdint>
#include <string>
#include <vector>

#include "cutrace/scene/scene.h"
#include "cutrace/trace/tracer.h"

namespace cutrace::test {

/// Closest hits of `rays` in one call (entries pre-set to a non-answer, so one left unwritten shows).
std::vector<Hit> closest(Tracer& tracer, const std::vector<Ray>& rays);
/// Any-hit answers of `rays` in one call (entries pre-set to 9, neither 0 nor 1).
std::vector<uint8_t> occluded(Tracer& tracer, const std::vector<Ray>& rays);

/// Both answers of one tracer to a ray set.
struct Answers {
  std::vector<Hit> hits;
  std::vector<uint8_t> occluded;
};
/// Closest-hit and any-hit answers of `tracer` to `rays`.
Answers answers(Tracer& tracer, const std::vector<Ray>& rays);
/// Brute force's answers (the default TraceOptions but for `device`): the reference.
Answers brute_force_reference(const Scene& scene, const std::vector<Ray>& rays, DeviceKind device = DeviceKind::Cpu);

/// Closest-hit agreement: misses agree exactly; hits of the same primitive lie within 1e-5
/// relative in t; hits of different primitives are a tie the structures broke differently (a ray
/// through an edge or vertex neighbours share, or grazing a curved surface, meeting two triangles
/// within the traversal's error of each other) when within 1e-4 relative: with
/// TraceOptions::refine_t each carries its own triangle's exact t, and for a grazing ray those
/// differ by up to the traversal's error, which grows as the ray nears the surface's plane.
bool same_closest_hit(const Hit& a, const Hit& ref);

/// How many answers differ from the reference, and the first differing closest hit in words.
struct Mismatches {
  size_t closest = 0;  ///< closest hits that are not same_closest_hit
  size_t any = 0;      ///< any-hit answers that differ
  std::string first;   ///< "ray i (org … dir … tmax …): prim p t t vs reference prim q t s", or empty
  bool none() const { return closest == 0 && any == 0; }
};
/// Compares closest hits only (`any` stays 0).
Mismatches count_mismatches(const std::vector<Hit>& got, const std::vector<Hit>& ref, const std::vector<Ray>& rays);
/// Compares both answers.
Mismatches count_mismatches(const Answers& got, const Answers& ref, const std::vector<Ray>& rays);

/// gtest assertion: success when `got` answers every ray as `ref` does, else the counts and the
/// first difference. EXPECT_TRUE(test::matches(got, ref, rays)) << "bvh on teapot";
::testing::AssertionResult matches(const Answers& got, const Answers& ref, const std::vector<Ray>& rays);
::testing::AssertionResult matches(const std::vector<Hit>& got, const std::vector<Hit>& ref, const std::vector<Ray>& rays);

}  // namespace cutrace::test
