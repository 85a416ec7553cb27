#pragma once
/// \file structures.h
/// The one table of the acceleration structures: name (command line, Python, JSON records), kind,
/// whether it is a layout of the binary BVH (built by one of the binary BVH builders: sah, lbvh,
/// ploc) and which kernel organisations run it (trace/tracer.h, TraceKernel). The CLI, the Python
/// package, the benchmark and the tests take their lists from here (host only).
#include <string>
#include <vector>

#include "cutrace/accel/accel.h"

namespace cutrace {

/// One row of the table.
struct StructureInfo {
  AccelKind kind;
  const char* name;
  bool binary_bvh;  ///< a layout of the binary BVH (bvh, bvh-stackless, cwbvh): BuildOptions::bvh_builder applies
  bool persistent;  ///< runs with persistent threads (TraceKernel::Persistent); brute force has its own mappings
  bool wavefront;   ///< runs as a wavefront (TraceKernel::Wavefront); every structure runs as a megakernel
};

/// Every structure, brute force first, in AccelKind order.
inline constexpr StructureInfo kStructureTable[] = {
    {AccelKind::Brute, "brute", false, false, false},
    {AccelKind::Grid, "grid", false, true, false},
    {AccelKind::HGrid, "hgrid", false, true, false},
    {AccelKind::Bvh, "bvh", true, true, true},
    {AccelKind::BvhStackless, "bvh-stackless", true, true, false},
    {AccelKind::KdTree, "kdtree", false, true, false},
    {AccelKind::Cwbvh, "cwbvh", true, true, false},
};

/// Whether row i of the table describes AccelKind i, for every kind (checked at compile time).
constexpr bool structure_table_is_complete() {
  size_t i = 0;
  for (const StructureInfo& s : kStructureTable)
    if (size_t(s.kind) != i++) return false;
  return i == size_t(AccelKind::Cwbvh) + 1;
}
static_assert(structure_table_is_complete(), "every AccelKind has exactly one row, in AccelKind order");

/// The row of `kind`.
inline const StructureInfo& structure_info(AccelKind kind) { return kStructureTable[size_t(kind)]; }

/// Every kind, or with `with_brute` false every kind but brute force, in table order.
inline std::vector<AccelKind> structure_kinds(bool with_brute = true) {
  std::vector<AccelKind> out;
  for (const StructureInfo& s : kStructureTable)
    if (with_brute || s.kind != AccelKind::Brute) out.push_back(s.kind);
  return out;
}

/// The names joined by `sep` ("brute, grid, …"); with `only`, the rows where that flag is set
/// (structure_names(", ", &StructureInfo::binary_bvh) = "bvh, bvh-stackless, cwbvh").
inline std::string structure_names(const char* sep = ", ", bool StructureInfo::*only = nullptr) {
  std::string out;
  for (const StructureInfo& s : kStructureTable)
    if (!only || s.*only) out += (out.empty() ? "" : sep) + std::string(s.name);
  return out;
}

}  // namespace cutrace
