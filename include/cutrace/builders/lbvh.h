#pragma once
/// \file lbvh.h
/// The per-element steps of the linear BVH builders (host and device): the CPU builder
/// (src/builders/lbvh_builder.cpp) runs them in loops over std::threads, the GPU builder
/// (src/builders/cuda/gpu_bvh_builder.cu) one thread per element, so both build the same tree node
/// for node. The quality step on top of the sort, PLOC, is in ploc.h.
///
/// The pipeline (every step is a pass over independent elements):
///  1. boxes of the primitives (empty for non-finite ones), the bounds of their centroids;
///  2. Morton codes of the centroids in those bounds (morton_code), sorted (a radix sort);
///  3. the binary tree over the sorted primitives: Karras's radix tree (lbvh_link, then a bottom-up
///     refit, lbvh_refit_from) or PLOC's clustering (ploc.h). Binary leaves are the sorted
///     primitives, nodes 0..n-1; inner nodes are n..2n-2;
///  4. while going up, each node decides by the SAH whether its subtree becomes one leaf
///     (combine_nodes), so the output has multi-primitive leaves;
///  5. every node finds its place in the depth-first array by walking up to the root
///     (emit_bvh_node): the output of bvh.h, primitives ordered leaf by leaf.
///
/// Karras, "Maximizing Parallelism in the Construction of BVHs, Octrees, and k-d Trees" (HPG 2012).

#include <cstdint>
#include <cstring>

#include "cutrace/accel/bvh.h"
#include "cutrace/core/aabb.h"
#include "cutrace/geometry/primitive.h"

namespace cutrace {

constexpr uint32_t kBuildNone = 0xFFFFFFFFu;  ///< no node (the root's parent, a leaf's children)
constexpr uint32_t kMortonMaxBitsPerAxis = 16;

/// Box of one primitive (triangle or sphere), not checked for finiteness.
CT_HDI Aabb prim_aabb(const PackedPrim& p) {
  Aabb b;
  if (p.kind == kPrimSphere) {
    b.extend(p.p0 - Vec3f(p.p1.x));
    b.extend(p.p0 + Vec3f(p.p1.x));
  } else {
    b.extend(p.p0);
    b.extend(p.p1);
    b.extend(p.p2);
  }
  return b;
}

/// The box builders see: prim_aabb, or the empty box when it is not finite (NaN/Inf vertices or
/// radius: never hit, and must not stretch the nodes above). Zeros are made +0 (x + 0 is +0 for
/// x = −0): fminf/fmaxf may return either zero of (+0, −0), and host and device libraries differ,
/// so without it a tree built on the GPU could differ from the host's in the sign of a zero plane.
CT_HDI Aabb finite_or_empty(const Aabb& b) {
  if (!(is_finite(b.lo) && is_finite(b.hi))) return Aabb{};
  return Aabb{b.lo + Vec3f(0.f), b.hi + Vec3f(0.f)};
}
CT_HDI Aabb prim_build_box(const PackedPrim& p) { return finite_or_empty(prim_aabb(p)); }

CT_HDI uint32_t clz32(uint32_t x) {
#if CT_DEVICE_CODE
  return uint32_t(__clz(int(x)));
#else
  return x ? uint32_t(__builtin_clz(x)) : 32u;
#endif
}
CT_HDI uint32_t clz64(uint64_t x) {
#if CT_DEVICE_CODE
  return uint32_t(__clzll((long long)x));
#else
  return x ? uint32_t(__builtin_clzll(x)) : 64u;
#endif
}

/// Morton bits per axis for n primitives such that the radix tree stays within `max_depth`: the
/// tree splits once per bit position where the keys (code, index) can differ, so its depth is at
/// most 1 + 3·bits + index bits (the bits of n − 1).
CT_HDI uint32_t morton_bits_per_axis(uint32_t n, uint32_t max_depth) {
  const uint32_t index_bits = n > 1 ? 32u - clz32(n - 1) : 0u;
  const int free_bits = int(max_depth) - 1 - int(index_bits);
  const uint32_t b = free_bits > 0 ? uint32_t(free_bits) / 3u : 0u;
  return b < kMortonMaxBitsPerAxis ? b : kMortonMaxBitsPerAxis;
}

/// Quantization grid of the centroids: code cell = (c − lo) · scale per axis.
struct MortonFrame {
  Vec3f lo;
  Vec3f scale;
  uint32_t bits = 0;  ///< per axis
};

/// The frame over the centroid bounds (empty bounds: every code 0).
CT_HDI MortonFrame morton_frame(const Aabb& centroids, uint32_t bits) {
  MortonFrame f;
  f.bits = bits;
  const float cells = float(1u << bits);
  for (int a = 0; a < 3; ++a) {
    const float ext = centroids.hi[a] - centroids.lo[a];
    const bool ok = ext > 0.f && isfinite(ext);
    f.lo[a] = isfinite(centroids.lo[a]) ? centroids.lo[a] : 0.f;
    f.scale[a] = ok ? cells / ext : 0.f;
  }
  return f;
}

/// Spreads the low 21 bits of v to every third bit (bit k → bit 3k).
CT_HDI uint64_t spread_bits3(uint32_t v) {
  uint64_t x = v & 0x1FFFFFu;
  x = (x | (x << 32)) & 0x001F00000000FFFFull;
  x = (x | (x << 16)) & 0x001F0000FF0000FFull;
  x = (x | (x << 8)) & 0x100F00F00F00F00Full;
  x = (x | (x << 4)) & 0x10C30C30C30C30C3ull;
  x = (x | (x << 2)) & 0x1249249249249249ull;
  return x;
}

/// Morton code (3·bits bits, x in the lowest bit of each triple) of the centroid of `box`; an empty
/// box gets 0.
CT_HDI uint64_t morton_code(const MortonFrame& f, const Aabb& box) {
  if (box.empty()) return 0;
  const Vec3f c = box.center();
  const float top = float((1u << f.bits) - 1u);
  uint64_t code = 0;
  for (int a = 0; a < 3; ++a) {
    const float x = (c[a] - f.lo[a]) * f.scale[a];
    const uint32_t q = x > 0.f ? uint32_t(fminf(x, top)) : 0u;
    code |= spread_bits3(q) << a;
  }
  return code;
}

/// Node of the binary build tree (three 16-byte words). Leaves 0..n-1 are the sorted primitives.
struct alignas(16) BuildNode {
  Vec3f lo;
  uint32_t left;
  Vec3f hi;
  uint32_t right;
  float cost;          ///< SAH cost of the subtree as it will be emitted (areas not normalized)
  uint32_t count;      ///< primitives below
  uint32_t out_nodes;  ///< nodes the subtree emits; 1: it becomes one leaf
  uint32_t out_height; ///< levels the subtree emits (its depth once the root is at 1)
  CT_HDI Aabb box() const { return Aabb{lo, hi}; }
};
static_assert(sizeof(BuildNode) == 48, "three 16-byte words");

/// When a subtree becomes a leaf: always with ≤ leaf_size primitives, with ≤ max_leaf when the SAH
/// says a leaf costs no more than the split (as the host SAH builder decides).
struct CollapseRule {
  uint32_t leaf_size;
  uint32_t max_leaf;
};

/// Unit traversal and intersection costs, as the host SAH builder's.
CT_HDI BuildNode leaf_build_node(const Aabb& box) {
  BuildNode n;
  n.lo = box.lo;
  n.hi = box.hi;
  n.left = n.right = kBuildNone;
  n.cost = box.area();
  n.count = 1;
  n.out_nodes = 1;
  n.out_height = 1;
  return n;
}

/// The inner node over children l, r (their records L, R), with its collapse decision.
CT_HDI BuildNode combine_nodes(uint32_t l, uint32_t r, const BuildNode& L, const BuildNode& R, CollapseRule rule) {
  BuildNode n;
  Aabb box = L.box();
  box.extend(R.box());
  n.lo = box.lo;
  n.hi = box.hi;
  n.left = l;
  n.right = r;
  n.count = L.count + R.count;
  const float area = box.area();
  const float split_cost = area + L.cost + R.cost;
  const float leaf_cost = area * float(n.count);
  const bool leaf = n.count <= rule.leaf_size || (n.count <= rule.max_leaf && leaf_cost <= split_cost);
  n.cost = leaf ? leaf_cost : split_cost;
  n.out_nodes = leaf ? 1u : 1u + L.out_nodes + R.out_nodes;
  n.out_height = leaf ? 1u : 1u + (L.out_height > R.out_height ? L.out_height : R.out_height);
  return n;
}

/// Reads a node another GPU thread may have just written (past the non-coherent L1 there).
CT_HDI BuildNode load_build_node(const BuildNode* p) {
#if CT_DEVICE_CODE
  const uint4* q = reinterpret_cast<const uint4*>(p);
  const uint4 w[3] = {__ldcg(q), __ldcg(q + 1), __ldcg(q + 2)};
  BuildNode n;
  memcpy(&n, w, sizeof(n));
  return n;
#else
  return *p;
#endif
}

// ---- Karras's radix tree

/// Length of the common prefix of keys i and j, the key being (code, index): equal codes compare
/// by index. −1 when j is outside [0, n).
CT_HDI int lbvh_delta(const uint64_t* codes, int n, int i, int j) {
  if (j < 0 || j >= n) return -1;
  const uint64_t a = codes[i], b = codes[j];
  if (a != b) return int(clz64(a ^ b));
  return 64 + int(clz32(uint32_t(i) ^ uint32_t(j)));
}

/// Inner node i (0 ≤ i < n − 1, node id n + i) of the radix tree over the n sorted codes: finds its
/// range and split (Karras 2012, fig. 4), links its children and their parent pointers.
CT_HDI void lbvh_link(uint32_t i, const uint64_t* codes, uint32_t n, BuildNode* nodes, uint32_t* parent) {
  const int ni = int(n), ii = int(i);
  const int d = lbvh_delta(codes, ni, ii, ii + 1) > lbvh_delta(codes, ni, ii, ii - 1) ? 1 : -1;
  const int delta_min = lbvh_delta(codes, ni, ii, ii - d);
  int len_max = 2;
  while (lbvh_delta(codes, ni, ii, ii + len_max * d) > delta_min) len_max *= 2;
  int len = 0;
  for (int t = len_max / 2; t >= 1; t /= 2)
    if (lbvh_delta(codes, ni, ii, ii + (len + t) * d) > delta_min) len += t;
  const int j = ii + len * d;
  const int delta_node = lbvh_delta(codes, ni, ii, j);
  int s = 0;
  for (int t = len;;) {  // the split: the last key sharing more than delta_node bits with key i
    t = (t + 1) / 2;
    if (lbvh_delta(codes, ni, ii, ii + (s + t) * d) > delta_node) s += t;
    if (t == 1) break;
  }
  const int gamma = ii + s * d + (d < 0 ? -1 : 0);
  const int lo = ii < j ? ii : j, hi = ii < j ? j : ii;
  const uint32_t left = lo == gamma ? uint32_t(gamma) : n + uint32_t(gamma);
  const uint32_t right = hi == gamma + 1 ? uint32_t(gamma + 1) : n + uint32_t(gamma + 1);
  nodes[n + i].left = left;
  nodes[n + i].right = right;
  parent[left] = n + i;
  parent[right] = n + i;
}

/// The bottom-up pass of the linear builders and of refits (refit.h): from node `start` up
/// through `parent` (kBuildNone above the root). At each parent p, `arrive(p)` counts the arrivals
/// (an atomic counter per node) and returns true for the last child's, whose thread then calls
/// `combine(p)` and goes on up — so every node is combined exactly once, after all its children,
/// whatever the order of the threads.
template <class Arrive, class Combine>
CT_HDI void propagate_up(uint32_t start, const uint32_t* parent, Arrive&& arrive, Combine&& combine) {
  for (uint32_t cur = start;;) {
    const uint32_t p = parent[cur];
    if (p == kBuildNone || !arrive(p)) return;
    combine(p);
    cur = p;
  }
}

/// Arrival at a binary node on the GPU: makes this thread's writes visible, then counts
/// (counters[p - offset]); true for the second, which then reads its children past L1, after a
/// second fence that also keeps the compiler from moving those reads above the count. (Host
/// passes count with std::atomic instead.)
struct ArriveAtomic {
  uint32_t* counters;
  uint32_t offset;
  CT_HDI bool operator()(uint32_t p) const {
#if CT_DEVICE_CODE
    __threadfence();
    const bool second = atomicAdd(&counters[p - offset], 1u) == 1u;
    __threadfence();
    return second;
#else
    (void)p;
    return false;
#endif
  }
};

/// The builders' bottom-up pass from binary leaf `leaf` (propagate_up): each inner node is
/// combined from its children, with its collapse decision.
template <class Arrive>
CT_HDI void lbvh_refit_from(uint32_t leaf, BuildNode* nodes, const uint32_t* parent, CollapseRule rule, Arrive&& arrive) {
  propagate_up(leaf, parent, arrive, [&](uint32_t p) {
    const uint32_t l = nodes[p].left, r = nodes[p].right;
    nodes[p] = combine_nodes(l, r, load_build_node(nodes + l), load_build_node(nodes + r), rule);
  });
}

// ---- the depth-first output

/// Node k's place in the depth-first array of bvh.h, found by walking up to the root: a right child
/// comes after its parent and its left sibling's emitted subtree, and its primitives after the
/// sibling's. Writes the node (and, for a leaf, its primitives' input indices into `order`, left to
/// right). Returns the node's depth (root 1), or 0 when k lies inside a leaf and is not emitted.
/// `sorted` maps binary leaf (sorted position) → input index.
CT_HDI uint32_t emit_bvh_node(uint32_t k, uint32_t root, uint32_t num_leaves, const BuildNode* nodes, const uint32_t* parent,
                              const uint32_t* sorted, BvhNode* out, uint32_t* order) {
  uint32_t pos = 0, first = 0, depth = 1;
  for (uint32_t cur = k; cur != root; ++depth) {
    const uint32_t p = parent[cur];
    const BuildNode& P = nodes[p];
    if (P.out_nodes == 1) return 0;  // an ancestor is a leaf
    if (P.right == cur) {
      const BuildNode& L = nodes[P.left];
      pos += 1 + L.out_nodes;
      first += L.count;
    } else {
      pos += 1;
    }
    cur = p;
  }
  const BuildNode& n = nodes[k];
  BvhNode o;
  o.lo = n.lo;
  o.hi = n.hi;
  if (n.out_nodes == 1) {
    o.a = first;
    o.b = (pos + 1) | (n.count << 28);
    // the leaf's primitives in left-to-right order (≤ kBvhMaxLeafSize binary leaves below)
    uint32_t stack[kBvhMaxLeafSize + 1];
    uint32_t sp = 0, next = first;
    stack[sp++] = k;
    while (sp) {
      const uint32_t c = stack[--sp];
      if (c < num_leaves) {
        order[next++] = sorted[c];
        continue;
      }
      stack[sp++] = nodes[c].right;
      stack[sp++] = nodes[c].left;
    }
  } else {
    o.a = pos + 1 + nodes[n.left].out_nodes;
    o.b = pos + n.out_nodes;
  }
  out[pos] = o;
  return depth;
}

}  // namespace cutrace
