#pragma once
/// \file cwbvh.h
/// 8-wide compressed BVH (Ylitie, Karras, Laine, "Efficient Incoherent Ray Traversal on GPUs
/// Through Compressed Wide BVHs", HPG 2017) and its traversal (host and device).
///
/// The tree is a conversion of the binary BVH (src/builders/cwbvh_builder.cpp). A node (80 bytes, five
/// 16-byte words) holds up to eight children: their boxes quantized to 8 bits per plane on a grid
/// with origin `p` and a power-of-two spacing 2^(e − 127) per axis, and one `meta` byte each:
///   empty:  0
///   inner:  0b001 << 5 | (24 + slot); the child is node child_base + (inner children in lower slots)
///   leaf:   unary primitive count (0b001, 0b011, 0b111 for 1..3) << 5 | offset; the leaf holds
///           primitives tri_base + offset … + count − 1 of the (reordered) primitive array.
/// Because q · 2^k is exact in float, a plane p + q · 2^k rounds once, identically with or without
/// FMA contraction, on host and device; the builder checks every dequantized box contains its child.
///
/// Children sit in slots chosen by their position inside the parent (slot bit a set: the child lies
/// toward +a), so a ray of direction octant `oct` visits slots in the order of slot ^ oct, roughly
/// near to far, with no sorting (the paper's octant-based ordering, §3.2).
///
/// Traversal keeps a current node group (child base, 8-bit hit mask in visiting order, inner mask)
/// and a stack of such groups. At each node all eight child boxes are tested; the hit leaves are
/// intersected at once (a run of adjacent hit leaves is one leaf.range call), the hit inner children
/// become the next node group, and a group with hits left is pushed. A node at wide depth d has at
/// most d − 1 groups below it on the stack, so kCwbvhMaxDepth entries suffice; the builder refuses
/// deeper trees.

#include <cstdint>
#include <cstring>

#include "cutrace/accel/accel.h"
#include "cutrace/geometry/box.h"

namespace cutrace {

constexpr uint32_t kCwbvhWidth = 8;         ///< children per node
constexpr uint32_t kCwbvhMaxLeafSize = 3;   ///< primitives per leaf (the 3-bit unary count)
constexpr uint32_t kCwbvhMaxDepth = 64;     ///< wide-node levels; traversal stack entries
constexpr uint8_t kCwbvhMetaInner = 0b001u << 5;  ///< meta high bits of an inner child

/// One 8-wide node, the paper's 80-byte layout (Fig. 2).
struct alignas(16) CwbvhNode {
  Vec3f p;                 ///< quantization grid origin (the node box's low corner)
  uint8_t e[3];            ///< biased exponents: grid spacing on axis a is 2^(e[a] − 127)
  uint8_t imask;           ///< bit i set: slot i holds an inner child
  uint32_t child_base;     ///< node index of the first inner child
  uint32_t tri_base;       ///< primitive index of the first leaf primitive
  uint8_t meta[8];         ///< per slot: empty / inner / leaf (see the file comment)
  uint8_t q_lo_x[8], q_lo_y[8], q_lo_z[8];  ///< quantized low planes, rounded down
  uint8_t q_hi_x[8], q_hi_y[8], q_hi_z[8];  ///< quantized high planes, rounded up
};
static_assert(sizeof(CwbvhNode) == 80, "the paper's 80-byte compressed wide node");

/// 2^(e − 127) for a biased exponent e in 1..254 (a normal float, built from its bits).
CT_HDI float cwbvh_scale(uint8_t e) {
  const uint32_t bits = uint32_t(e) << 23;
#if CT_DEVICE_CODE
  return __uint_as_float(bits);
#else
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
#endif
}

/// Dequantized plane p + q · scale: the product is exact, so the sum rounds once everywhere.
CT_HDI float cwbvh_plane(float p, float scale, uint8_t q) { return p + float(q) * scale; }

/// Grid spacing of `n` per axis.
CT_HDI Vec3f cwbvh_scales(const CwbvhNode& n) { return Vec3f(cwbvh_scale(n.e[0]), cwbvh_scale(n.e[1]), cwbvh_scale(n.e[2])); }

/// The conservative box of slot `i` of `n` (contains the exact child box); `s` = cwbvh_scales(n).
CT_HDI Aabb cwbvh_child_box(const CwbvhNode& n, Vec3f s, uint32_t i) {
  const float sx = s.x, sy = s.y, sz = s.z;
  Aabb b;
  b.lo = Vec3f(cwbvh_plane(n.p.x, sx, n.q_lo_x[i]), cwbvh_plane(n.p.y, sy, n.q_lo_y[i]), cwbvh_plane(n.p.z, sz, n.q_lo_z[i]));
  b.hi = Vec3f(cwbvh_plane(n.p.x, sx, n.q_hi_x[i]), cwbvh_plane(n.p.y, sy, n.q_hi_y[i]), cwbvh_plane(n.p.z, sz, n.q_hi_z[i]));
  return b;
}

/// Number of set bits.
CT_HDI uint32_t cwbvh_popc(uint32_t x) {
#if CT_DEVICE_CODE
  return uint32_t(__popc(x));
#else
  return uint32_t(__builtin_popcount(x));
#endif
}

/// Index of the lowest set bit; x must not be 0.
CT_HDI uint32_t cwbvh_lowest_bit(uint32_t x) {
#if CT_DEVICE_CODE
  return uint32_t(__ffs(int(x)) - 1);
#else
  return uint32_t(__builtin_ctz(x));
#endif
}

/// Direction octant: bit a set when the ray runs toward −a.
CT_HDI uint32_t cwbvh_octant(Vec3f dir) {
  return (dir.x < 0.f ? 1u : 0u) | (dir.y < 0.f ? 2u : 0u) | (dir.z < 0.f ? 4u : 0u);
}

struct CwbvhView {
  const CwbvhNode* nodes = nullptr;  ///< root first (host or device memory, see accel.h)
  uint32_t num_nodes = 0;
  CT_HDI void relocate(const uint8_t* base) { relocate_pointer(nodes, base); }
};

/// The paper's node-group traversal (Algorithm 1, one thread per ray, no warp-level tricks).
struct Cwbvh {
  using View = CwbvhView;

  /// A node group: the inner children of one node still to visit. `bits`: hit mask indexed by
  /// visiting order (slot ^ octant) in bits 0..7, that node's imask in bits 8..15.
  struct Group {
    uint32_t child_base;
    uint32_t bits;
  };

  template <bool AnyHit, class Leaf>
  CT_HDI static void traverse(const View& v, const Ray& ray, Leaf& leaf, Hit& hit) {
    if (v.num_nodes == 0) return;
    const BoxRay br(ray);
    const uint32_t oct = cwbvh_octant(ray.dir);
    Group stack[kCwbvhMaxDepth];
    uint32_t sp = 0;
    Group g{0u, 1u | (1u << (8 + oct))};  // the root, as the one inner child of a virtual parent
    for (;;) {
      if ((g.bits & 0xffu) == 0) {
        if (sp == 0) return;
        g = stack[--sp];
      }
      // next child of the group in visiting order
      const uint32_t order = cwbvh_lowest_bit(g.bits & 0xffu);
      g.bits &= ~(1u << order);
      const uint32_t slot = order ^ oct;
      const uint32_t index = g.child_base + cwbvh_popc((g.bits >> 8) & ((1u << slot) - 1u));
      if (g.bits & 0xffu) stack[sp++] = g;
      const CwbvhNode n = v.nodes[index];
      leaf.count_node();

      // test the eight child boxes
      uint32_t inner_hits = 0, prim_hits = 0;
      const Vec3f scale = cwbvh_scales(n);
      for (uint32_t i = 0; i < kCwbvhWidth; ++i) {
        const uint32_t meta = n.meta[i];
        if (meta == 0) continue;
        float t0, t1;
        if (!intersect_box(cwbvh_child_box(n, scale, i), br, ray.tmin, hit.t, &t0, &t1)) continue;
        if ((n.imask >> i) & 1u) inner_hits |= 1u << (i ^ oct);
        else prim_hits |= (meta >> 5) << (meta & 31u);
      }

      // hit leaves first (they shrink hit.t for the subtrees), one range per run of set bits
      while (prim_hits) {
        const uint32_t first = cwbvh_lowest_bit(prim_hits);
        const uint32_t run = cwbvh_lowest_bit(~(prim_hits >> first));
        prim_hits &= ~(((1u << run) - 1u) << first);
        if (leaf.range(n.tri_base + first, n.tri_base + first + run, hit) && AnyHit) return;
      }
      g = Group{n.child_base, inner_hits | (uint32_t(n.imask) << 8)};
    }
  }
};

}  // namespace cutrace
