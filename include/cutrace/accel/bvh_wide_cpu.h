#pragma once
/// \file bvh_wide_cpu.h
/// The CPU's 8-wide BVH: the binary SAH BVH (bvh.h) collapsed into nodes of up to eight children
/// stored as structure-of-arrays, and leaves of 4-triangle blocks, so one ray tests a node's eight
/// child boxes, or four triangles, with one vector instruction per step (as Embree's BVH8 with
/// Triangle4 leaves, Wald et al., "Embree: A Kernel Framework for Efficient CPU Ray Tracing",
/// SIGGRAPH 2014; Dammertz et al., "Shallow Bounding Volume Hierarchies for Fast SIMD Ray Tracing of
/// Incoherent Rays", EGSR 2008). Host only: the traversal kernels are in src/trace/cpu/ (one source
/// compiled for each instruction set, chosen at run time; see cpu_isa below).
///
/// Built by src/builders/bvh_wide_cpu_builder.cpp from the binary BVH ("build once, convert
/// layouts"): a wide node takes its binary node's two children and repeatedly opens the inner child
/// of largest surface area until it has eight or only leaves are left. Child boxes are the binary
/// nodes' boxes as they are, so the slab test's conservative rounding (box.h) carries over.
///
/// Leaves keep the binary leaves' primitive ranges of the reordered primitive array. A leaf of
/// triangles only also has its triangles as TriBlocks: the three vertices per lane, axis by axis,
/// exactly the floats of the PackedPrims (nothing is precomputed from them, so the vector watertight
/// test evaluates the very expressions of geometry/triangle.h lane by lane and returns its results
/// bit for bit). A leaf holding a sphere has no blocks and is tested primitive by primitive.
///
/// A child reference to a leaf of triangles names its blocks itself (first block and count, see
/// wide_leaf_ref), so the traversal goes from the node straight to the blocks without reading a
/// WideLeaf record first (one dependent memory access less per leaf, as Embree's encoded leaf
/// pointers); other leaves' references name their WideLeaf.

#include <cstdint>

#include "cutrace/geometry/primitive.h"

namespace cutrace {

constexpr int kWideWidth = 8;                 ///< children per node
constexpr int kTriBlockWidth = 4;             ///< triangles per block
constexpr uint32_t kWideLeafBit = 1u << 31;   ///< child reference of a leaf: kWideLeafBit | ... (wide_leaf_ref)
constexpr int kWideBlockCountShift = 28;      ///< leaf reference bits 28..30: its block count (0: a WideLeaf index)
constexpr uint32_t kWideMaxRefBlocks = 7;     ///< most blocks a leaf reference names itself
constexpr uint32_t kWideLeafIndexMask = (1u << kWideBlockCountShift) - 1;  ///< bits 0..27: first block or WideLeaf index
constexpr uint32_t kWideNone = 0xFFFFFFFFu;   ///< child reference of an unused slot (empty box)
constexpr uint32_t kWideMaxDepth = 64;        ///< never deeper than the binary tree (≤ kBvhMaxDepth)

/// Boxes are culled against the running hit distance times this (1 + 2^-20): a box entered at
/// the current hit's distance up to the slab test's rounding may hold a tie or a hit rounded a few
/// ulps nearer (a triangle sharing the hit vertex or edge), which brute force would report; the
/// margin keeps such boxes (hits are still accepted in [tmin, hit.t] only).
constexpr float kWideCullMargin = 1.00000095367431640625f;

/// Eight child boxes, axis-major (lo[axis][slot]), and their references. Unused slots have the
/// empty box (lo = +inf, hi = -inf), which no ray hits, and kWideNone.
struct alignas(32) WideNode {
  float lo[3][kWideWidth];
  float hi[3][kWideWidth];
  uint32_t child[kWideWidth];
};
static_assert(sizeof(WideNode) == 224, "seven 32-byte lines");

/// A leaf: primitives [prim_begin, prim_begin + prim_count) of the primitive array, and, for a leaf
/// of triangles, blocks [block_begin, block_begin + block_count) (block_count = 0: test the
/// primitives one by one).
struct WideLeaf {
  uint32_t prim_begin, prim_count;
  uint32_t block_begin, block_count;
};

/// The reference of a leaf: its blocks [first_block, first_block + blocks) when 1 ≤ blocks ≤
/// kWideMaxRefBlocks and first_block fits 28 bits, else (blocks = 0: spheres among its primitives, or
/// a block range too large) the index of its WideLeaf record.
constexpr uint32_t wide_leaf_ref(uint32_t leaf_index, uint32_t first_block, uint32_t blocks) {
  return blocks >= 1 && blocks <= kWideMaxRefBlocks && first_block <= kWideLeafIndexMask
             ? kWideLeafBit | (blocks << kWideBlockCountShift) | first_block
             : kWideLeafBit | leaf_index;
}

/// Four triangles: v[vertex][axis][lane], the PackedPrims' vertices; id[lane] their primitive ids,
/// kInvalidId in unused lanes (whose vertices are 0).
struct alignas(16) TriBlock {
  float v[3][3][kTriBlockWidth];
  uint32_t id[kTriBlockWidth];
};
static_assert(sizeof(TriBlock) == 160, "ten 16-byte words");

/// What the kernels read (host pointers; the arrays are owned by a WideBvhCpu).
struct WideBvhView {
  const WideNode* nodes = nullptr;
  const WideLeaf* leaves = nullptr;
  const TriBlock* blocks = nullptr;
  const PackedPrim* prims = nullptr;  ///< the structure's (reordered) primitive array
  uint32_t root = kWideNone;          ///< a child reference: node 0, a single leaf, or none
};

/// Instruction sets the CPU kernels are compiled for (one binary; chosen at run time).
enum class CpuIsa : uint8_t { Portable = 0, Avx2 = 1, Avx512 = 2 };

}  // namespace cutrace
