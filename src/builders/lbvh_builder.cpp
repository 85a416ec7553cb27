// Host LBVH and PLOC builds: the steps of lbvh.h and ploc.h in loops over std::threads, in the
// same order of steps as the GPU builder, so both produce the same nodes.
#include "builders/lbvh_builder.h"

#include <algorithm>
#include <atomic>
#include <utility>

#include "cutrace/builders/ploc.h"
#include "cutrace/core/error.h"
#include "cutrace/core/parallel.h"

namespace cutrace {
namespace {

constexpr size_t kGrain = 4096;

/// One build: sorted primitives, the binary tree over them, its depth-first output.
struct LinearBuild {
  const BuildOptions& opt;
  uint32_t n;
  CollapseRule rule;
  std::vector<Aabb> boxes;      // input boxes, non-finite ones empty
  std::vector<uint64_t> codes;  // Morton codes, sorted
  std::vector<uint32_t> sorted; // sorted position → input index
  std::vector<BuildNode> nodes; // leaves 0..n-1, inner n..2n-2
  std::vector<uint32_t> parent;

  LinearBuild(const std::vector<Aabb>& input, const BuildOptions& o)
      : opt(o), n(uint32_t(input.size())), rule(collapse_rule(o)), boxes(input.size()) {
    for (size_t i = 0; i < input.size(); ++i) boxes[i] = finite_or_empty(input[i]);
  }

  template <class Fn>
  void for_each(size_t count, Fn&& fn) {
    parallel_for(count, kGrain, opt.threads, [&](size_t b, size_t e) {
      for (size_t i = b; i < e; ++i) fn(uint32_t(i));
    });
  }

  /// Morton codes of the centroids in their bounds, sorted by (code, input index).
  void sort_by_morton() {
    Aabb cb;
    for (const Aabb& b : boxes)
      if (!b.empty()) cb.extend(b.center());
    const MortonFrame frame = morton_frame(cb, lbvh_morton_bits(n, opt));
    std::vector<std::pair<uint64_t, uint32_t>> keyed(n);
    for_each(n, [&](uint32_t i) { keyed[i] = {morton_code(frame, boxes[i]), i}; });
    std::sort(keyed.begin(), keyed.end());
    codes.resize(n);
    sorted.resize(n);
    for (uint32_t i = 0; i < n; ++i) {
      codes[i] = keyed[i].first;
      sorted[i] = keyed[i].second;
    }
  }

  void init_leaves() {
    nodes.assign(2 * size_t(n) - 1, BuildNode{});
    for_each(n, [&](uint32_t i) { nodes[i] = leaf_build_node(boxes[sorted[i]]); });
  }

  /// Karras's radix tree, then the bottom-up pass with one arrival counter per inner node.
  void build_radix_tree() {
    parent.assign(2 * size_t(n) - 1, kBuildNone);
    for_each(n - 1, [&](uint32_t i) { lbvh_link(i, codes.data(), n, nodes.data(), parent.data()); });
    std::vector<std::atomic<uint32_t>> arrivals(n - 1);
    for (auto& a : arrivals) a.store(0, std::memory_order_relaxed);
    for_each(n, [&](uint32_t i) {
      lbvh_refit_from(i, nodes.data(), parent.data(), rule,
                      [&](uint32_t p) { return arrivals[p - n].fetch_add(1, std::memory_order_acq_rel) == 1; });
    });
  }

  /// PLOC clustering; returns the iterations.
  uint32_t cluster() {
    parent.assign(2 * size_t(n) - 1, kBuildNone);
    std::vector<uint32_t> ids(n), ids_out(n), neighbor(n);
    std::vector<Aabb> cboxes(n), cboxes_out(n);
    std::vector<uint64_t> flags(n), scan(n);
    for_each(n, [&](uint32_t i) {
      ids[i] = i;
      cboxes[i] = nodes[i].box();
    });
    uint32_t m = n, next_node = n, iterations = 0;
    while (m > 1) {
      for_each(m, [&](uint32_t i) { neighbor[i] = ploc_nearest(i, m, kPlocRadius, [&](uint32_t j) { return cboxes[j]; }); });
      uint64_t sum = 0;
      for (uint32_t i = 0; i < m; ++i) {
        flags[i] = ploc_flags(i, m, neighbor.data());
        scan[i] = sum;
        sum += flags[i];
      }
      const uint32_t merges = uint32_t(sum >> 32);
      if (merges == 0) throw Error("PLOC: no mutual nearest neighbours (internal error)");
      for_each(m, [&](uint32_t i) {
        ploc_merge(i, next_node, neighbor.data(), flags.data(), scan.data(), ids.data(), cboxes.data(), ids_out.data(),
                   cboxes_out.data(), nodes.data(), parent.data(), rule);
      });
      next_node += merges;
      m = uint32_t(sum);
      ids.swap(ids_out);
      cboxes.swap(cboxes_out);
      ++iterations;
    }
    return iterations;
  }

  /// The depth-first nodes and the primitive order below `root`.
  BvhBuildResult emit(uint32_t root) {
    BvhBuildResult r;
    const uint32_t num_out = nodes[root].out_nodes;
    r.nodes.resize(num_out);
    r.order.resize(n);
    std::atomic<uint32_t> depth{0};
    parallel_for(nodes.size(), kGrain, opt.threads, [&](size_t b, size_t e) {
      uint32_t d = 0;
      for (size_t k = b; k < e; ++k)
        d = std::max(d, emit_bvh_node(uint32_t(k), root, n, nodes.data(), parent.data(), sorted.data(), r.nodes.data(),
                                      r.order.data()));
      uint32_t cur = depth.load();
      while (d > cur && !depth.compare_exchange_weak(cur, d)) {}
    });
    r.depth = depth.load();
    r.leaves = (uint64_t(num_out) + 1) / 2;
    r.sah_cost = bvh_sah_cost(r.nodes);
    return r;
  }

  uint32_t root() const { return n == 1 ? 0u : 2 * n - 2; }
  uint32_t radix_root() const { return n == 1 ? 0u : n; }
};

BvhBuildResult build_linear(const std::vector<Aabb>& boxes, const BuildOptions& opt, bool ploc) {
  check_bvh_options(opt, boxes.size());
  if (boxes.empty()) return {};
  LinearBuild b(boxes, opt);
  b.sort_by_morton();
  b.init_leaves();
  if (b.n == 1) return b.emit(0);
  uint32_t iterations = 0;
  bool fallback = false;
  if (ploc) {
    iterations = b.cluster();
    fallback = b.nodes[b.root()].out_height > opt.max_depth;  // the leaves are kept; inner nodes are rebuilt
  }
  if (!ploc || fallback) b.build_radix_tree();
  const uint32_t root = ploc && !fallback ? b.root() : b.radix_root();
  if (b.nodes[root].out_height > opt.max_depth)  // the Morton bits bound the radix tree's depth
    throw Error("LBVH: tree depth " + std::to_string(b.nodes[root].out_height) + " exceeds the limit " +
                std::to_string(opt.max_depth) + " (internal error)");
  BvhBuildResult r = b.emit(root);
  r.iterations = iterations;
  r.depth_fallback = fallback;
  return r;
}

}  // namespace

CollapseRule collapse_rule(const BuildOptions& opt) { return CollapseRule{opt.bvh_leaf_size, kBvhMaxLeafSize}; }

uint32_t lbvh_morton_bits(size_t n, const BuildOptions& opt) { return morton_bits_per_axis(uint32_t(n), opt.max_depth); }

BvhBuildResult build_lbvh(const std::vector<Aabb>& boxes, const BuildOptions& opt) { return build_linear(boxes, opt, false); }
BvhBuildResult build_ploc(const std::vector<Aabb>& boxes, const BuildOptions& opt) { return build_linear(boxes, opt, true); }

BvhBuildResult build_binary_bvh(const std::vector<Aabb>& boxes, const BuildOptions& opt) {
  switch (opt.bvh_builder) {
    case BvhBuilder::Lbvh: return build_lbvh(boxes, opt);
    case BvhBuilder::Ploc: return build_ploc(boxes, opt);
    case BvhBuilder::Sah: break;
  }
  return build_bvh(boxes, opt);
}

std::string bvh_build_details(const BvhBuildResult& r, const BuildOptions& opt) {
  const std::string leaves = "leaf size " + std::to_string(opt.bvh_leaf_size) + "..15, 32-byte nodes";
  if (opt.bvh_builder == BvhBuilder::Sah) return "binned SAH (4..32 bins), " + leaves;
  const std::string morton = std::to_string(3 * lbvh_morton_bits(r.order.size(), opt)) + "-bit Morton codes";
  std::string s = opt.bvh_builder == BvhBuilder::Lbvh ? "LBVH (Karras radix tree, " + morton + ")"
                                                      : "PLOC (radius " + std::to_string(kPlocRadius) + ", " +
                                                            std::to_string(r.iterations) + " iterations, " + morton + ")";
  if (r.depth_fallback) s += ", clustered tree too deep: LBVH tree used";
  return s + ", SAH collapse, " + leaves;
}

const char* to_string(BvhBuilder b) {
  switch (b) {
    case BvhBuilder::Lbvh: return "lbvh";
    case BvhBuilder::Ploc: return "ploc";
    case BvhBuilder::Sah: break;
  }
  return "sah";
}

BvhBuilder parse_bvh_builder(const std::string& s) {
  for (BvhBuilder b : {BvhBuilder::Sah, BvhBuilder::Lbvh, BvhBuilder::Ploc})
    if (s == to_string(b)) return b;
  throw Error("unknown BVH builder '" + s + "' (choose sah, lbvh or ploc)");
}

}  // namespace cutrace
