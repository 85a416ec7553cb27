#pragma once
/// \file builder.h
/// Building acceleration structures (host). Builders see only primitive boxes (and centroids) and
/// return their arrays plus, where they reorder primitives, a permutation that build_accel applies.

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "cutrace/accel/accel.h"
#include "cutrace/accel/rebase.h"
#include "cutrace/core/aabb.h"
#include "cutrace/geometry/primitive.h"

namespace cutrace {

/// How the binary BVH is built (accel bvh, bvh-stackless and cwbvh; ignored by the others):
/// - Sah: binned SAH, top down, on the host (bvh_builder.cpp);
/// - Lbvh: Morton codes + Karras's radix tree (lbvh.h), SAH collapse into multi-primitive leaves;
/// - Ploc: Morton codes + PLOC clustering (ploc.h), the same collapse.
/// Lbvh and Ploc run on the GPU when the Tracer's device is CUDA, else on the host; both build the
/// same tree node for node.
enum class BvhBuilder : uint8_t { Sah = 0, Lbvh = 1, Ploc = 2 };

const char* to_string(BvhBuilder b);
/// "sah", "lbvh", "ploc"; throws cutrace::Error otherwise.
BvhBuilder parse_bvh_builder(const std::string& s);

struct BuildOptions {
  BvhBuilder bvh_builder = BvhBuilder::Sah;  ///< binary BVH builder (bvh, bvh-stackless, cwbvh)
  unsigned threads = 0;            ///< host threads for builders that parallelise (0 = all)
  float grid_density = 5.f;        ///< uniform grid: cells ≈ density × primitives (the λ of the heuristic)
  /// Grids: cap on the cells of the uniform grid, the two-level grid's top grid and each of its
  /// sub-grids; 1 ≤ grid_max_cells ≤ 2^30 (1024³, the per-axis cap cubed), else cutrace::Error.
  /// Independently, a grid's resolution is lowered until its (cell, primitive) references fit
  /// max(64·N, 2^20) (src/builders/grid_builder.h, reference_budget), so scene-sized or coincident
  /// primitives cannot make references ≈ N × cells.
  uint32_t grid_max_cells = 1u << 24;
  uint32_t bvh_leaf_size = 4;      ///< BVH: primitives per leaf at which splitting may stop (≤ 15)
  uint32_t max_depth = 64;         ///< trees: depth limit (traversal stacks are sized from it)
};

/// What `cutrace info --accel` prints.
struct AccelBuildStats {
  double build_ms = 0.0;
  uint64_t nodes = 0;        ///< nodes (trees) or cells (grids)
  uint64_t leaves = 0;       ///< leaves, or non-empty cells
  uint32_t depth = 0;        ///< deepest leaf (trees) or levels (grids)
  uint64_t bytes = 0;        ///< structure bytes (without the primitive records)
  uint64_t prim_refs = 0;    ///< primitive references stored in leaves/cells
  double sah_cost = -1.0;    ///< SAH cost where it applies (< 0: not applicable)
  std::string details;       ///< structure-specific, e.g. grid resolution
};

/// Arrays of a structure in one 16-byte-aligned buffer; append() returns each array's offset.
class Blob {
 public:
  struct alignas(16) Word {
    uint8_t b[16];
  };
  template <class T>
  const T* append(const std::vector<T>& v) {
    const size_t off = words_.size() * sizeof(Word);
    const size_t bytes = v.size() * sizeof(T);
    words_.resize(words_.size() + (bytes + sizeof(Word) - 1) / sizeof(Word));
    if (bytes) std::memcpy(reinterpret_cast<uint8_t*>(words_.data()) + off, v.data(), bytes);
    return reinterpret_cast<const T*>(off);  // an offset until View::relocate
  }
  const uint8_t* data() const { return reinterpret_cast<const uint8_t*>(words_.data()); }
  /// Writable, for refits (builders/refit.h), which change boxes in place.
  uint8_t* mutable_data() { return reinterpret_cast<uint8_t*>(words_.data()); }
  size_t size_bytes() const { return words_.size() * sizeof(Word); }

 private:
  std::vector<Word> words_;
};

/// A built structure: primitives in the structure's order, its blob, and its View (type-erased:
/// view_as<X::View>() gives it back, relocated to a base address).
struct BuiltAccel {
  AccelKind kind = AccelKind::Brute;
  std::vector<PackedPrim> prims;
  Blob blob;
  RebaseFrame rebase;  ///< the primitives' box, against which every query re-bases far ray origins
  alignas(16) uint8_t view_bytes[256] = {};
  AccelBuildStats stats;

  template <class View>
  void set_view(const View& v) {
    static_assert(sizeof(View) <= sizeof(view_bytes), "View too large");
    std::memcpy(view_bytes, &v, sizeof(View));
  }
  /// The View with its pointers relative to `base` (blob.data() on the host, the device copy on the GPU).
  template <class View>
  View view_as(const uint8_t* base) const {
    View v;
    std::memcpy(&v, view_bytes, sizeof(View));
    v.relocate(base);
    return v;
  }
};

const char* to_string(AccelKind k);
/// "brute", "grid", "hgrid", "bvh", "bvh-stackless", "kdtree", "cwbvh"; throws cutrace::Error otherwise.
AccelKind parse_accel(const std::string& s);

/// Builds structure `kind` over `prims` (in id order). Throws cutrace::Error on bad options.
BuiltAccel build_accel(AccelKind kind, std::vector<PackedPrim> prims, const BuildOptions& opt = {});

/// The re-basing box of `prims` (rebase.h): the union of their finite boxes.
RebaseFrame make_rebase_frame(const std::vector<PackedPrim>& prims);

/// Box of one primitive (triangle or sphere); lbvh.h's prim_aabb on the host.
Aabb prim_bounds(const PackedPrim& p);

/// prim_bounds of every primitive, in order; a primitive whose bounds are not finite (NaN/Inf
/// vertices or radius, never hit) gets the empty Aabb{}.
std::vector<Aabb> prim_boxes(const std::vector<PackedPrim>& prims);

/// Puts out.prims in a builder's order: position i receives the primitive order[i] (every
/// primitive exactly once), so leaves index the records directly.
void reorder_prims(BuiltAccel& out, const std::vector<uint32_t>& order);

}  // namespace cutrace
