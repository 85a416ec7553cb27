// Conversion of the binary SAH BVH into the 8-wide compressed BVH of Ylitie, Karras and Laine,
// "Efficient Incoherent Ray Traversal on GPUs Through Compressed Wide BVHs" (HPG 2017).
//
// The paper picks each wide node's children by an SAH-optimal dynamic program over the binary
// tree; this conversion is the greedy variant: starting from the binary node's two children, the
// inner child with the largest surface area is replaced by its two children until there are eight
// or only binary leaves are left. Children with at most three primitives become wide leaves, the
// others wide nodes. Binary leaves with more than three primitives (the binary builder stops on
// SAH cost up to 15) are first split at the object median along their widest centroid axis.
// Children get slots by a greedy assignment on the paper's cost: slot s wants the child farthest
// along the diagonal (±1, ±1, ±1) whose signs are s's bits (cwbvh.h).
//
// Primitives with non-finite bounds (NaN/Inf vertices; prim_boxes gives them the empty box) are
// never hit, so a child whose box is empty (all its primitives are such) gets no slot: quantizing
// it would need an empty slot box, and its NaN centre would break the slot assignment. Its
// primitives are kept, unreferenced by any node, after all the referenced ones.
#include "builders/cwbvh_builder.h"

#include <algorithm>
#include <cmath>

#include "builders/bvh_builder.h"
#include "cutrace/core/error.h"

namespace cutrace {
namespace {

/// Sign of the exact real p + q·scale − x (−1, 0, 1): q·scale is exact in double, and the sum's
/// rounding error is recovered by Knuth's two-sum, so the comparison is exact.
int exact_plane_cmp(float p, float scale, int q, float x) {
  const double a = double(p), b = double(q) * double(scale);
  const double sum = a + b;
  const double bb = sum - a;
  const double err = (a - (sum - bb)) + (b - bb);
  if (sum != double(x)) return sum > double(x) ? 1 : -1;
  return err > 0.0 ? 1 : (err < 0.0 ? -1 : 0);
}

/// Binary tree node of the conversion: primitive range [first, first + count) of `order` covers
/// the whole subtree (depth-first builds keep subtrees contiguous).
struct BinNode {
  Aabb box;
  uint32_t left = 0, right = 0;
  uint32_t first = 0, count = 0;
  bool leaf = true;
};

struct Converter {
  const std::vector<Aabb>& boxes;
  std::vector<uint32_t>& order;  // binary order, permuted inside oversized leaves
  std::vector<BinNode> bin;
  CwbvhBuildResult& out;
  double root_area = 1.0;
  std::vector<uint32_t> unreachable;  // primitives of empty children, appended to out.order last

  Converter(const std::vector<Aabb>& b, std::vector<uint32_t>& o, CwbvhBuildResult& r) : boxes(b), order(o), out(r) {}

  /// The binary nodes, with subtree ranges, from the depth-first layout of bvh.h.
  void import(const std::vector<BvhNode>& nodes) {
    bin.resize(nodes.size());
    for (size_t k = nodes.size(); k-- > 0;) {  // children follow their parent
      const BvhNode& n = nodes[k];
      BinNode& b = bin[k];
      b.box = n.box();
      if (n.is_leaf()) {
        b.first = n.a;
        b.count = n.count();
      } else {
        b.leaf = false;
        b.left = uint32_t(k + 1);
        b.right = n.a;
        b.first = bin[b.left].first;
        b.count = bin[b.left].count + bin[b.right].count;
      }
    }
    for (size_t k = 0, n = bin.size(); k < n; ++k)
      if (bin[k].leaf && bin[k].count > kCwbvhMaxLeafSize) split_leaf(uint32_t(k));
  }

  uint32_t add_leaf(uint32_t first, uint32_t count) {
    BinNode b;
    b.first = first;
    b.count = count;
    for (uint32_t i = first; i < first + count; ++i) b.box.extend(boxes[order[i]]);
    bin.push_back(b);
    return uint32_t(bin.size() - 1);
  }

  /// Object-median split of an oversized leaf, recursively, until every leaf holds ≤ 3.
  void split_leaf(uint32_t k) {
    const uint32_t first = bin[k].first, count = bin[k].count;
    Aabb cbox;
    for (uint32_t i = first; i < first + count; ++i) cbox.extend(boxes[order[i]].center());
    const int axis = max_abs_axis(cbox.extent());
    const uint32_t half = count / 2;
    std::nth_element(order.begin() + first, order.begin() + first + half, order.begin() + first + count,
                     [&](uint32_t a, uint32_t b) { return boxes[a].center()[axis] < boxes[b].center()[axis]; });
    const uint32_t l = add_leaf(first, half), r = add_leaf(first + half, count - half);
    bin[k].leaf = false;
    bin[k].left = l;
    bin[k].right = r;
    if (bin[l].count > kCwbvhMaxLeafSize) split_leaf(l);
    if (bin[r].count > kCwbvhMaxLeafSize) split_leaf(r);
  }

  /// Greedy collapse: the children of the wide node rooted at binary node `k`.
  void collect_children(uint32_t k, uint32_t* kids, uint32_t* n) const {
    *n = 0;
    if (bin[k].leaf) {  // a tree of one leaf: the root holds it
      kids[(*n)++] = k;
      return;
    }
    kids[(*n)++] = bin[k].left;
    kids[(*n)++] = bin[k].right;
    while (*n < kCwbvhWidth) {
      int best = -1;
      float best_area = -1.f;
      for (uint32_t i = 0; i < *n; ++i) {
        const BinNode& c = bin[kids[i]];
        if (!c.leaf && !c.box.empty() && c.box.area() > best_area) {
          best = int(i);
          best_area = c.box.area();
        }
      }
      if (best < 0) break;
      const BinNode& c = bin[kids[best]];
      kids[best] = c.left;
      kids[(*n)++] = c.right;
    }
  }

  /// Greedy slot assignment: the cheapest (child, slot) pair first, cost −(c − c_parent)·diag(s).
  static void assign_slots(const Aabb* kid_box, uint32_t n, const Aabb& parent, int* slot_of) {
    const Vec3f pc = parent.center();
    bool slot_used[kCwbvhWidth] = {};
    for (uint32_t i = 0; i < n; ++i) slot_of[i] = -1;
    for (uint32_t done = 0; done < n; ++done) {
      float best = INFINITY;
      uint32_t bi = 0, bs = 0;
      for (uint32_t i = 0; i < n; ++i) {
        if (slot_of[i] >= 0) continue;
        const Vec3f d = kid_box[i].center() - pc;
        for (uint32_t s = 0; s < kCwbvhWidth; ++s) {
          if (slot_used[s]) continue;
          const float cost = -((s & 1 ? d.x : -d.x) + (s & 2 ? d.y : -d.y) + (s & 4 ? d.z : -d.z));
          if (cost < best) {
            best = cost;
            bi = i;
            bs = s;
          }
        }
      }
      slot_of[bi] = int(bs);
      slot_used[bs] = true;
    }
  }

  /// Fills wide node `w` from binary node `k` and recurses into its inner children.
  void emit(uint32_t w, uint32_t k, uint32_t depth) {
    if (depth > kCwbvhMaxDepth)
      throw Error("CWBVH: the wide tree is deeper than " + std::to_string(kCwbvhMaxDepth) + " levels");
    out.depth = std::max(out.depth, depth);
    uint32_t kids[kCwbvhWidth], n = 0, all[kCwbvhWidth], num_all = 0;
    collect_children(k, all, &num_all);
    Aabb kid_box[kCwbvhWidth], parent;
    for (uint32_t i = 0; i < num_all; ++i) {
      const BinNode& c = bin[all[i]];
      if (c.box.empty()) {  // only never-hit primitives: no slot (see the file comment)
        for (uint32_t j = c.first; j < c.first + c.count; ++j) unreachable.push_back(order[j]);
        continue;
      }
      kid_box[n] = c.box;
      kids[n++] = all[i];
      parent.extend(c.box);
    }
    int slot_of[kCwbvhWidth];
    assign_slots(kid_box, n, parent, slot_of);
    int kid_in_slot[kCwbvhWidth];
    std::fill(kid_in_slot, kid_in_slot + kCwbvhWidth, -1);
    for (uint32_t i = 0; i < n; ++i) kid_in_slot[slot_of[i]] = int(i);

    CwbvhNode node{};
    cwbvh_set_grid(node, parent);
    node.child_base = uint32_t(out.nodes.size());
    node.tri_base = uint32_t(out.order.size());
    uint32_t inner[kCwbvhWidth], num_inner = 0;
    for (uint32_t s = 0; s < kCwbvhWidth; ++s) {
      if (kid_in_slot[s] < 0) continue;
      const BinNode& c = bin[kids[kid_in_slot[s]]];
      cwbvh_quantize(node, s, c.box);
      const double rel = c.box.area() / root_area;
      if (c.count > kCwbvhMaxLeafSize) {
        node.imask |= uint8_t(1u << s);
        node.meta[s] = uint8_t(kCwbvhMetaInner | (24 + s));
        inner[num_inner++] = kids[kid_in_slot[s]];
      } else {
        const uint32_t offset = uint32_t(out.order.size()) - node.tri_base;
        node.meta[s] = uint8_t((((1u << c.count) - 1u) << 5) | offset);
        for (uint32_t i = c.first; i < c.first + c.count; ++i) out.order.push_back(order[i]);
        out.sah_cost += rel * c.count;
        ++out.leaves;
      }
    }
    out.sah_cost += (bin[k].box.area() / root_area);
    out.nodes.resize(out.nodes.size() + num_inner);  // the inner children, contiguous in slot order
    out.nodes[w] = node;
    for (uint32_t i = 0; i < num_inner; ++i) emit(node.child_base + i, inner[i], depth + 1);
  }
};

}  // namespace

void cwbvh_set_grid(CwbvhNode& node, const Aabb& box) {
  node.p = box.lo;
  for (int a = 0; a < 3; ++a) {
    const double ext = double(box.hi[a]) - double(box.lo[a]);
    int e = ext > 0.0 ? int(std::ceil(std::log2(ext / 255.0))) : -126;
    e = std::min(127, std::max(-126, e));
    while (e < 127 && (cwbvh_plane(box.lo[a], cwbvh_scale(uint8_t(e + 127)), 255) < box.hi[a] ||
                       exact_plane_cmp(box.lo[a], cwbvh_scale(uint8_t(e + 127)), 255, box.hi[a]) < 0))
      ++e;
    node.e[a] = uint8_t(e + 127);
  }
}

void cwbvh_quantize(CwbvhNode& node, uint32_t s, const Aabb& b) {
  uint8_t* qlo[3] = {node.q_lo_x, node.q_lo_y, node.q_lo_z};
  uint8_t* qhi[3] = {node.q_hi_x, node.q_hi_y, node.q_hi_z};
  for (int a = 0; a < 3; ++a) {
    const float p = node.p[a], scale = cwbvh_scale(node.e[a]);
    int lo = int(std::floor((double(b.lo[a]) - p) / scale));
    int hi = int(std::ceil((double(b.hi[a]) - p) / scale));
    lo = std::min(255, std::max(0, lo));
    hi = std::min(255, std::max(0, hi));
    // both the float dequantization (the exact path of traversal) and the exact planes (its
    // FMA form, CwbvhNodeRay) must enclose the box
    while (lo > 0 && (cwbvh_plane(p, scale, uint8_t(lo)) > b.lo[a] || exact_plane_cmp(p, scale, lo, b.lo[a]) > 0)) --lo;
    while (hi < 255 && (cwbvh_plane(p, scale, uint8_t(hi)) < b.hi[a] || exact_plane_cmp(p, scale, hi, b.hi[a]) < 0)) ++hi;
    qlo[a][s] = uint8_t(lo);
    qhi[a][s] = uint8_t(hi);
  }
}

BuildOptions cwbvh_binary_options(const BuildOptions& opt) {
  BuildOptions bopt = opt;
  bopt.bvh_leaf_size = std::min(opt.bvh_leaf_size, kCwbvhMaxLeafSize);
  return bopt;
}

CwbvhBuildResult build_cwbvh(const std::vector<Aabb>& input, const BuildOptions& opt) {
  std::vector<Aabb> boxes(input.size());  // non-finite boxes made empty (as prim_boxes does)
  for (size_t i = 0; i < input.size(); ++i)
    if (is_finite(input[i].lo) && is_finite(input[i].hi)) boxes[i] = input[i];
  return cwbvh_from_binary(boxes, build_binary_bvh(boxes, cwbvh_binary_options(opt)));
}

CwbvhBuildResult cwbvh_from_binary(const std::vector<Aabb>& boxes, BvhBuildResult bvh) {
  CwbvhBuildResult r;
  if (bvh.nodes.empty()) return r;
  Converter c(boxes, bvh.order, r);
  c.import(bvh.nodes);
  r.order.reserve(boxes.size());
  if (c.bin[0].box.empty()) {  // nothing can be hit: no nodes, every primitive unreferenced
    r.order = bvh.order;
    return r;
  }
  const double area = c.bin[0].box.area();
  c.root_area = area > 0.0 ? area : 1.0;
  r.nodes.resize(1);
  c.emit(0, 0, 1);
  r.order.insert(r.order.end(), c.unreachable.begin(), c.unreachable.end());
  return r;
}

void build_cwbvh_accel(BuiltAccel& out, const BuildOptions& opt) {
  const CwbvhBuildResult r = build_cwbvh(prim_boxes(out.prims), opt);
  reorder_prims(out, r.order);
  set_cwbvh_accel(out, r, opt);
}

void set_cwbvh_accel(BuiltAccel& out, const CwbvhBuildResult& r, const BuildOptions& opt) {
  set_tree_accel<CwbvhView>(out, r.nodes, r.leaves, r.depth, r.sah_cost,
                            std::string("8-wide compressed, 80-byte nodes, from binary ") + to_string(opt.bvh_builder) +
                                " (greedy collapse, leaves of 1..3)");
}

}  // namespace cutrace
