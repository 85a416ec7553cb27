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

/// A quantized plane as a float: exact (q < 2^24). On the device one byte permute builds the bits
/// of 2^23 + q (0x4B0000qq), then one subtraction; on the host a conversion.
CT_HDI float cwbvh_byte(uint64_t word, uint32_t i) {
#if CT_DEVICE_CODE
  const uint32_t half = i < 4 ? uint32_t(word) : uint32_t(word >> 32);
  return __uint_as_float(__byte_perm(half, 0x4B00u, 0x5440u | (i & 3u))) - 8388608.f;
#else
  return float(uint32_t(word >> (8u * i)) & 0xffu);
#endif
}

/// The per-node part of the child box tests in the FMA form the paper uses (§3.3): the distance to
/// plane p + q·s along axis a is q·(s·inv) + (p − o)·inv, so each of a child's six planes costs one
/// multiply-add (and a byte permute), instead of dequantizing the plane and then subtracting and
/// multiplying. The two terms are rounded, so each distance carries an error of a few ulps of
/// 255·|s·inv| + |(p − o)·inv| (the node's own extent and distance in t, not the ray's): near
/// distances are lowered and far ones raised by 2^-20 of that (16 unit roundoffs, over twice the
/// error bound of the five roundings involved), so the test only ever accepts more than the exact
/// boxes. The builder quantizes so the exact planes p + q·s enclose each child (as well as their
/// float dequantization, which the exact path below uses). Rays with a zero or denormal direction
/// component (inv not finite) and nodes whose terms overflow take the exact path instead.
struct CwbvhNodeRay {
  Vec3f scale_inv;                    ///< s·inv per axis
  Vec3f near_off, far_off;            ///< (p − o)·inv ∓ pad
  uint64_t near_x, near_y, near_z;    ///< the eight near-plane bytes per axis (lo or hi by ray sign)
  uint64_t far_x, far_y, far_z;

  /// False when the fast form cannot be used for this node (non-finite terms).
  CT_HDI bool setup(const CwbvhNode& n, Vec3f scale, const BoxRay& r) {
    uint64_t lo[3], hi[3];
    std::memcpy(&lo[0], n.q_lo_x, 8); std::memcpy(&lo[1], n.q_lo_y, 8); std::memcpy(&lo[2], n.q_lo_z, 8);
    std::memcpy(&hi[0], n.q_hi_x, 8); std::memcpy(&hi[1], n.q_hi_y, 8); std::memcpy(&hi[2], n.q_hi_z, 8);
    bool ok = true;
    float si[3], no[3], fo[3];
    uint64_t nq[3], fq[3];
#if defined(__CUDACC__)
#pragma unroll
#endif
    for (int a = 0; a < 3; ++a) {
      const float inv = r.inv[a];
      const float A = scale[a] * inv;
      const float B = (n.p[a] - r.org[a]) * inv;
      const float pad = (255.f * fabsf(A) + fabsf(B)) * 9.5367431640625e-07f;  // 2^-20
      ok = ok && pad <= 1e30f;  // false for inf and NaN; below it every distance stays finite
      si[a] = A;
      no[a] = B - pad;
      fo[a] = B + pad;
      const bool neg = inv < 0.f;
      nq[a] = neg ? hi[a] : lo[a];
      fq[a] = neg ? lo[a] : hi[a];
    }
    scale_inv = Vec3f(si[0], si[1], si[2]);
    near_off = Vec3f(no[0], no[1], no[2]);
    far_off = Vec3f(fo[0], fo[1], fo[2]);
    near_x = nq[0]; near_y = nq[1]; near_z = nq[2];
    far_x = fq[0]; far_y = fq[1]; far_z = fq[2];
    return ok;
  }

  /// Whether child slot i's box overlaps [tmin, tmax] along the ray (conservatively).
  CT_HDI bool hit(uint32_t i, float tmin, float tmax) const {
    const float nx = box_madd(cwbvh_byte(near_x, i), scale_inv.x, near_off.x);
    const float ny = box_madd(cwbvh_byte(near_y, i), scale_inv.y, near_off.y);
    const float nz = box_madd(cwbvh_byte(near_z, i), scale_inv.z, near_off.z);
    const float fx = box_madd(cwbvh_byte(far_x, i), scale_inv.x, far_off.x);
    const float fy = box_madd(cwbvh_byte(far_y, i), scale_inv.y, far_off.y);
    const float fz = box_madd(cwbvh_byte(far_z, i), scale_inv.z, far_off.z);
    const float t0 = slab_max(slab_max(nx, ny), slab_max(nz, tmin));
    const float t1 = slab_min(slab_min(fx, fy), slab_min(fz, tmax));
    return t0 <= t1;
  }
};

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

      // test the eight child boxes: the FMA form where it applies (unrolled, no other path in the
      // loop, so the exact test's registers do not count against it), else the exact dequantized boxes
      uint32_t box_hits = 0;  // bit i: child slot i's box is hit (empty slots are masked below)
      const Vec3f scale = cwbvh_scales(n);
      CwbvhNodeRay nr;
      if (nr.setup(n, scale, br)) {
#if defined(__CUDACC__)
#pragma unroll
#endif
        for (uint32_t i = 0; i < kCwbvhWidth; ++i) box_hits |= uint32_t(nr.hit(i, ray.tmin, hit.t)) << i;
      } else {
        for (uint32_t i = 0; i < kCwbvhWidth; ++i) {
          float t0, t1;
          box_hits |= uint32_t(intersect_box(cwbvh_child_box(n, scale, i), br, ray.tmin, hit.t, &t0, &t1)) << i;
        }
      }
      uint32_t inner_hits = 0, prim_hits = 0;
#if defined(__CUDACC__)
#pragma unroll
#endif
      for (uint32_t i = 0; i < kCwbvhWidth; ++i) {
        const uint32_t meta = n.meta[i];
        if (meta == 0 || !((box_hits >> i) & 1u)) continue;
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
