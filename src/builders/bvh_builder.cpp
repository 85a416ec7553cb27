// Binned SAH BVH builder (Wald 2007, "On fast Construction of SAH-based Bounding Volume
// Hierarchies"): at every node the centroids are binned along each axis into kBins bins and the
// cheapest bin boundary by the surface area heuristic is taken (the three axes binned in one pass
// over the primitive records, which are partitioned in place). Subtrees of large nodes are built on separate threads; the bounds and bins
// of large nodes (the top of the tree, where few subtrees exist yet) are computed in chunks on the
// worker pool (core/parallel.h). The result is flattened into depth-first order with escape indices (bvh.h).
#include "builders/bvh_builder.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <system_error>
#include <thread>

#include "cutrace/core/error.h"
#include "cutrace/core/parallel.h"

namespace cutrace {
namespace {

constexpr int kBins = 32;  // bins of a large node; a node of n primitives bins into bins_for(n)
constexpr float kTraversalCost = 1.f, kIntersectCost = 1.f;
constexpr uint32_t kParallelMinPrims = 16384;  // subtrees smaller than this stay on the current thread
constexpr uint32_t kParallelBinPrims = 65536;  // nodes at least this large bin and bound on the pool
constexpr uint32_t kBinChunk = 16384;          // primitives per binning work item (fixed: deterministic trees)

struct TempNode {
  Aabb box;
  uint32_t left = 0, right = 0;  // children (inner)
  uint32_t first = 0, count = 0; // primitive range (leaf, count > 0)
};

/// Four floats in one vector register (the compiler's vector extension: SSE on x86-64, NEON on
/// ARM, scalar code elsewhere); the build's boxes and centroids use lanes 0..2.
typedef float F4 __attribute__((vector_size(16)));

/// A box as two vectors, so growing it is one minimum and one maximum instruction instead of six
/// scalar ones (Wald, "On fast Construction of SAH-based Bounding Volume Hierarchies", RT 2007,
/// bins with SSE the same way). Lane 3 is not part of the box.
struct Box4 {
  F4 lo = {INFINITY, INFINITY, INFINITY, INFINITY};
  F4 hi = {-INFINITY, -INFINITY, -INFINITY, -INFINITY};
};

/// Bounds grown by a box or a point as Aabb::extend: `acc` is never NaN, and a NaN coordinate of the
/// argument (an empty primitive's centroid) leaves it as it is, as fminf/fmaxf do (x86-64: the
/// comparison form is exactly minps/maxps); the result is the same bounds.
inline F4 min_into(F4 acc, F4 x) { return x < acc ? x : acc; }
inline F4 max_into(F4 acc, F4 x) { return x > acc ? x : acc; }
inline void grow(Box4& acc, F4 p) {
  acc.lo = min_into(acc.lo, p);
  acc.hi = max_into(acc.hi, p);
}
inline void grow(Box4& acc, const Box4& b) {
  acc.lo = min_into(acc.lo, b.lo);
  acc.hi = max_into(acc.hi, b.hi);
}
/// Aabb::area of the box (the same expression, so the same costs and trees as with Aabb).
inline float area(const Box4& b) {
  if (!(b.lo[0] <= b.hi[0] && b.lo[1] <= b.hi[1] && b.lo[2] <= b.hi[2])) return 0.f;
  const F4 e = b.hi - b.lo;
  return 2.f * (e[0] * e[1] + e[1] * e[2] + e[2] * e[0]);
}
inline Aabb to_aabb(const Box4& b) {
  Aabb a;
  a.lo = Vec3f(b.lo[0], b.lo[1], b.lo[2]);
  a.hi = Vec3f(b.hi[0], b.hi[1], b.hi[2]);
  return a;
}

/// A primitive as the build reads it, 32 bytes: its box, and its input index in the bits of lane 3
/// of `box.lo` (a positive number below 2^27 reinterpreted: finite, never NaN, so the box
/// arithmetic on that lane is harmless), partitioned in place, so every pass over a node's range
/// reads memory in order (no indirection through order[]).
struct PrimRef {
  Box4 box;
  /// Aabb::center of the box (lanes 0..2).
  F4 centroid() const { return (box.lo + box.hi) * 0.5f; }
  uint32_t index() const {
    uint32_t i;
    const float f = box.lo[3];
    std::memcpy(&i, &f, sizeof i);
    return i;
  }
  static PrimRef of(const Aabb& b, uint32_t index) {
    float f;
    std::memcpy(&f, &index, sizeof f);
    PrimRef r;
    r.box.lo = F4{b.lo.x, b.lo.y, b.lo.z, f};
    r.box.hi = F4{b.hi.x, b.hi.y, b.hi.z, 0.f};
    return r;
  }
};

struct Builder {
  std::vector<PrimRef> refs;
  const BuildOptions& opt;
  std::vector<TempNode> nodes;
  std::atomic<uint32_t> next_node{1};
  std::atomic<uint32_t> max_depth{0};
  std::atomic<int> spare_threads{0};

  Builder(const std::vector<Aabb>& b, const BuildOptions& op) : opt(op) {
    refs.resize(b.size());
    for (size_t i = 0; i < b.size(); ++i) refs[i] = PrimRef::of(b[i], uint32_t(i));
    nodes.resize(std::max<size_t>(1, 2 * b.size()));
    const unsigned hw = op.threads ? op.threads : std::max(1u, std::thread::hardware_concurrency());
    spare_threads = int(hw) - 1;
  }

  uint32_t alloc_pair() { return next_node.fetch_add(2); }

  /// Bins for a node of n primitives: 4 + n/20, at most kBins, as Embree's binning (Wald et al.,
  /// "Embree: A Kernel Framework for Efficient CPU Ray Tracing", SIGGRAPH 2014). Small nodes, the
  /// great majority, then spend their time on their primitives rather than on clearing and sweeping
  /// 32 bins per axis; their few centroids take few bins to separate.
  static int bins_for(uint32_t n) { return int(std::min<uint32_t>(kBins, 4 + n / 20)); }

  /// Bin (of nb) of centroid coordinate `c`; a NaN centroid (an empty primitive box) goes to bin 0.
  static int bin_of(float c, float lo, float scale, int nb) {
    const float x = (c - lo) * scale;
    return x > 0.f ? std::min(nb - 1, int(std::min(x, float(nb)))) : 0;
  }

  struct Split {
    int axis = -1, bin = -1;
    float cost = INFINITY;  ///< area-weighted primitive count of the two sides
  };

  /// Centroid bins of [begin, end) on the three axes at once (one pass over the primitives); bins
  /// [0, nb) are in use, set by clear().
  struct Bins {
    int nb = 0;
    Box4 box[3][kBins];
    uint32_t count[3][kBins];
    void clear(int bins) {
      nb = bins;
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < nb; ++b) {
          box[a][b] = Box4();
          count[a][b] = 0;
        }
    }
    void merge(const Bins& o) {
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < nb; ++b) {
          grow(box[a][b], o.box[a][b]);
          count[a][b] += o.count[a][b];
        }
    }
  };
  void bin_range(uint32_t begin, uint32_t end, const Aabb& cbox, const float* scale, int nb, Bins& out) const {
    out.clear(nb);
    bool on[3];
    for (int axis = 0; axis < 3; ++axis) on[axis] = scale[axis] > 0.f;
    for (uint32_t i = begin; i < end; ++i) {
      const PrimRef& p = refs[i];
      const F4 c = p.centroid();
      for (int axis = 0; axis < 3; ++axis) {
        if (!on[axis]) continue;
        const int b = bin_of(c[axis], cbox.lo[axis], scale[axis], nb);
        grow(out.box[axis][b], p.box);
        ++out.count[axis][b];
      }
    }
  }

  /// Runs fn(b, e, partial) over fixed chunks of [begin, end) on the pool when the range is large
  /// (inline otherwise, or inside another parallel job), then merges the partials in chunk order:
  /// min/max and counts do not depend on the order, so the tree does not depend on the threads.
  /// The result goes to `out` (fn writes it directly for a small range: no copy of the partial).
  template <class Partial, class Fn>
  void reduce_range(uint32_t begin, uint32_t end, Partial& out, Fn fn) const {
    const uint32_t n = end - begin;
    if (n < kParallelBinPrims) return fn(begin, end, out);
    const size_t chunks = (n + kBinChunk - 1) / kBinChunk;
    std::vector<Partial> parts(chunks);
    parallel_for(chunks, 1, opt.threads, [&](size_t c0, size_t c1) {
      for (size_t c = c0; c < c1; ++c)
        fn(begin + uint32_t(c * kBinChunk), begin + uint32_t(std::min<size_t>(n, (c + 1) * kBinChunk)), parts[c]);
    });
    for (size_t c = 1; c < chunks; ++c) parts[0].merge(parts[c]);
    out = parts[0];
  }

  struct Bounds {
    Box4 box, cbox;
    void merge(const Bounds& o) {
      grow(box, o.box);
      grow(cbox, o.cbox);
    }
  };

  /// The cheapest bin boundary over the three axes by the surface area heuristic.
  Split best_split(uint32_t begin, uint32_t end, const Aabb& cbox) const {
    Split best;
    const Vec3f ext = cbox.extent();
    const int nb = bins_for(end - begin);
    float scale[3];
    for (int axis = 0; axis < 3; ++axis) scale[axis] = ext[axis] > 0.f ? nb / ext[axis] : 0.f;
    Bins bins;
    reduce_range(begin, end, bins, [&](uint32_t b, uint32_t e, Bins& out) { bin_range(b, e, cbox, scale, nb, out); });
    for (int axis = 0; axis < 3; ++axis) {
      if (!(ext[axis] > 0.f)) continue;
      const Box4* bin_box = bins.box[axis];
      const uint32_t* bin_count = bins.count[axis];
      float right_area[kBins];
      uint32_t right_count[kBins];
      Box4 acc;
      uint32_t cnt = 0;
      for (int b = nb - 1; b > 0; --b) {  // sweep from the right
        grow(acc, bin_box[b]);
        cnt += bin_count[b];
        right_area[b] = area(acc);
        right_count[b] = cnt;
      }
      acc = Box4();
      cnt = 0;
      for (int b = 0; b < nb - 1; ++b) {  // and from the left
        grow(acc, bin_box[b]);
        cnt += bin_count[b];
        if (cnt == 0 || right_count[b + 1] == 0) continue;
        const float cost = area(acc) * cnt + right_area[b + 1] * right_count[b + 1];
        if (cost < best.cost) best = Split{axis, b, cost};
      }
    }
    return best;
  }

  void make_leaf(uint32_t idx, uint32_t begin, uint32_t end) {
    nodes[idx].first = begin;
    nodes[idx].count = end - begin;
  }

  void build(uint32_t idx, uint32_t begin, uint32_t end, uint32_t depth) {
    uint32_t d = max_depth.load();
    while (depth > d && !max_depth.compare_exchange_weak(d, depth)) {}
    Bounds bounds;
    reduce_range(begin, end, bounds, [&](uint32_t b, uint32_t e, Bounds& out) {
      for (uint32_t i = b; i < e; ++i) {
        grow(out.box, refs[i].box);
        grow(out.cbox, refs[i].centroid());
      }
    });
    const Aabb box = to_aabb(bounds.box), cbox = to_aabb(bounds.cbox);
    nodes[idx].box = box;
    const uint32_t n = end - begin;
    if (n == 1) return make_leaf(idx, begin, end);

    if (n <= opt.bvh_leaf_size) return make_leaf(idx, begin, end);
    // near the depth limit, object-median splits finish within log2(n) more levels
    const bool median_only = depth + 33 >= opt.max_depth;
    uint32_t mid = begin;
    const Vec3f ext = cbox.extent();
    if (!median_only && max_component(ext) > 0.f) {
      const Split s = best_split(begin, end, cbox);
      const float parent_area = box.area();
      const float split_cost = kTraversalCost + kIntersectCost * s.cost / (parent_area > 0.f ? parent_area : 1.f);
      if (s.axis >= 0 && n <= kBvhMaxLeafSize && split_cost >= kIntersectCost * n) return make_leaf(idx, begin, end);
      if (s.axis >= 0) {
        const int nb = bins_for(n);
        const float scale = nb / ext[s.axis];
        const auto it = std::partition(refs.begin() + begin, refs.begin() + end, [&](const PrimRef& p) {
          return bin_of(p.centroid()[s.axis], cbox.lo[s.axis], scale, nb) <= s.bin;
        });
        mid = uint32_t(it - refs.begin());
      }
    }
    if (mid == begin || mid == end) {
      if (n <= kBvhMaxLeafSize && !median_only) return make_leaf(idx, begin, end);
      // coincident centroids or the depth limit: split the range in half along the widest axis
      const int axis = max_abs_axis(ext);
      mid = begin + n / 2;
      std::nth_element(refs.begin() + begin, refs.begin() + mid, refs.begin() + end,
                       [&](const PrimRef& a, const PrimRef& b) { return a.centroid()[axis] < b.centroid()[axis]; });
    }
    const uint32_t l = alloc_pair();
    nodes[idx].left = l;
    nodes[idx].right = l + 1;
    std::thread t;
    if (n >= kParallelMinPrims && spare_threads.fetch_sub(1) > 0) {
      try {
        t = std::thread([&, l, begin, mid, depth] { build(l, begin, mid, depth + 1); });
      } catch (const std::system_error&) {  // no thread to be had: both subtrees here
      }
    }
    if (n >= kParallelMinPrims && !t.joinable()) ++spare_threads;
    if (t.joinable()) {
      build(l + 1, mid, end, depth + 1);
      t.join();
      ++spare_threads;
    } else {
      build(l, begin, mid, depth + 1);
      build(l + 1, mid, end, depth + 1);
    }
  }
};

/// Depth-first flattening: writes node `t` and its subtree from position `pos`, returns the next free position.
uint32_t flatten(const std::vector<TempNode>& tmp, uint32_t t, std::vector<BvhNode>& out, uint32_t pos, double* sah,
                 double root_area, uint64_t* leaves) {
  const TempNode& n = tmp[t];
  BvhNode& o = out[pos];
  o.lo = n.box.lo;
  o.hi = n.box.hi;
  const double rel = root_area > 0.0 ? n.box.area() / root_area : 1.0;
  if (n.count) {
    o.a = n.first;
    o.b = (pos + 1) | (n.count << 28);
    *sah += rel * kIntersectCost * n.count;
    ++*leaves;
    return pos + 1;
  }
  *sah += rel * kTraversalCost;
  const uint32_t after_left = flatten(tmp, n.left, out, pos + 1, sah, root_area, leaves);
  out[pos].a = after_left;  // right child follows the left subtree
  const uint32_t after = flatten(tmp, n.right, out, after_left, sah, root_area, leaves);
  out[pos].b = after;  // escape: first node after this subtree
  return after;
}

}  // namespace

void check_bvh_options(const BuildOptions& opt, size_t n) {
  if (opt.bvh_leaf_size < 1 || opt.bvh_leaf_size > kBvhMaxLeafSize)
    throw Error("BVH leaf size " + std::to_string(opt.bvh_leaf_size) + " is out of range (1.." +
                std::to_string(kBvhMaxLeafSize) + ")");
  if (opt.max_depth < 34 || opt.max_depth > kBvhMaxDepth)
    throw Error("BVH depth limit " + std::to_string(opt.max_depth) + " is out of range (34.." +
                std::to_string(kBvhMaxDepth) + ")");
  if (n >= (size_t(1) << 27)) throw Error("BVH: at most 2^27 primitives");
}

double bvh_sah_cost(const std::vector<BvhNode>& nodes) {
  if (nodes.empty()) return 0.0;
  const double root_area = nodes[0].box().area();
  double sah = 0.0;
  for (const BvhNode& n : nodes) {
    const double rel = root_area > 0.0 ? n.box().area() / root_area : 1.0;
    sah += n.is_leaf() ? rel * kIntersectCost * n.count() : rel * kTraversalCost;
  }
  return sah;
}

BvhBuildResult build_bvh(const std::vector<Aabb>& boxes, const BuildOptions& opt) {
  check_bvh_options(opt, boxes.size());
  BvhBuildResult r;
  r.order.resize(boxes.size());
  for (uint32_t i = 0; i < boxes.size(); ++i) r.order[i] = i;
  if (boxes.empty()) return r;
  Builder b(boxes, opt);
  b.build(0, 0, uint32_t(boxes.size()), 1);
  for (size_t i = 0; i < boxes.size(); ++i) r.order[i] = b.refs[i].index();
  const uint32_t used = b.next_node.load();
  r.nodes.resize(used);
  const double root_area = b.nodes[0].box.area();
  flatten(b.nodes, 0, r.nodes, 0, &r.sah_cost, root_area, &r.leaves);
  r.depth = b.max_depth.load();
  return r;
}

}  // namespace cutrace
