// SAH kd-tree builder in O(N log N): Wald & Havran, "On building fast kd-Trees for Ray Tracing,
// and on doing that in O(N log N)", IEEE Symposium on Interactive Ray Tracing 2006.
//
// Every primitive contributes split-candidate events per axis — start and end of its box, or one
// planar event when the box has no extent on that axis. The events are sorted once per axis; at a
// node a single sweep per axis evaluates the SAH at every candidate plane, and splitting keeps the
// lists sorted: primitives entirely on one side pass their events on unchanged, and a primitive
// straddling the plane keeps its events on the other two axes and gets one new event at the plane
// on the split axis (its box clipped to each child). Only boxes are clipped, never triangles, so a
// triangle whose box overlaps a child is listed there even if the triangle itself misses it.
// Planar primitives lying on the chosen plane go to the side with the lower cost (the paper's
// p_side). Candidate planes lie strictly inside the node, so every split shrinks both children and
// a cut never produces a zero-width side. Subtrees of large nodes are built on separate threads.
#include "builders/kdtree_builder.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <exception>
#include <memory>
#include <mutex>
#include <thread>

#include "cutrace/core/error.h"

namespace cutrace {
namespace {

constexpr uint32_t kParallelMinPrims = 8192;  // smaller subtrees stay on the current thread
constexpr uint32_t kMaxPrims = 1u << 30;      // primitive index bits of an event

enum EventType : uint32_t { kEnd = 0, kPlanar = 1, kStart = 2 };  // order at equal positions

/// A split candidate: position and (type << 30 | primitive index).
struct Event {
  float pos;
  uint32_t word;
  uint32_t prim() const { return word & (kMaxPrims - 1u); }
  uint32_t type() const { return word >> 30; }
};
Event make_event(float pos, EventType type, uint32_t prim) { return Event{pos, (uint32_t(type) << 30) | prim}; }
/// The sweep's order: by position, then end < planar < start.
bool before(const Event& a, const Event& b) { return a.pos < b.pos || (a.pos == b.pos && a.type() < b.type()); }

/// Each axis' events of a node's primitives, sorted by `before`.
struct Events {
  std::vector<Event> axis[3];
  /// Number of primitives (each has exactly one start or planar event per axis).
  uint32_t count() const {
    uint32_t n = 0;
    for (const Event& e : axis[0]) n += e.type() != kEnd;
    return n;
  }
};

enum Side : uint8_t { kBoth = 0, kLeftOnly = 1, kRightOnly = 2 };

struct Split {
  int axis = -1;
  float pos = 0.f;
  bool planar_left = true;  ///< planar primitives on the plane go left (else right)
  double cost = INFINITY;
};

double area(const Aabb& b) {
  const double x = double(b.hi.x) - b.lo.x, y = double(b.hi.y) - b.lo.y, z = double(b.hi.z) - b.lo.z;
  return 2.0 * (x * y + y * z + z * x);
}

/// A tree under construction: nodes with local indices (root at 0) and its primitive list.
struct Subtree {
  std::vector<KdNode> nodes;
  std::vector<uint32_t> ids;
  double sah = 0.0;  // area-weighted, not yet divided by the root area
  uint64_t leaves = 0, empty_leaves = 0;
  uint32_t depth = 0;

  /// Moves `sub` in, its root becoming node `at` (already allocated here).
  void graft(const Subtree& sub, uint32_t at) {
    const uint32_t node_base = uint32_t(nodes.size()) - 1u;  // local j ≥ 1 lands at node_base + j
    const uint32_t id_base = uint32_t(ids.size());
    nodes.resize(nodes.size() + sub.nodes.size() - 1);
    for (size_t j = 0; j < sub.nodes.size(); ++j) {
      const KdNode& n = sub.nodes[j];
      const KdNode m = n.is_leaf() ? KdNode::leaf(n.offset() + id_base, n.count())
                                   : KdNode::inner(n.axis(), n.split, n.offset() + node_base);
      nodes[j == 0 ? at : node_base + j] = m;
    }
    ids.insert(ids.end(), sub.ids.begin(), sub.ids.end());
    sah += sub.sah;
    leaves += sub.leaves;
    empty_leaves += sub.empty_leaves;
    depth = std::max(depth, sub.depth);
  }
};

class Builder {
 public:
  Builder(uint32_t num_prims, uint32_t depth_limit, unsigned threads)
      : num_prims_(num_prims), depth_limit_(depth_limit), spare_threads_(int(threads) - 1) {}

  /// Builds node `idx` of `out` over `ev` inside `box`; `side` is this thread's scratch array.
  void build(Subtree& out, uint32_t idx, Events ev, const Aabb& box, uint32_t depth, std::vector<uint8_t>& side) {
    out.depth = std::max(out.depth, depth);
    const uint32_t n = ev.count();
    const double a = area(box);
    Split s;
    if (n > 1 && depth < depth_limit_ && a > 0.0) s = best_split(ev, n, box, a);
    if (s.axis < 0 || s.cost >= kKdIntersectCost * n) return make_leaf(out, idx, ev, n, a);

    Events left, right;
    distribute(ev, s, side, left, right);
    ev = Events{};  // release before recursing
    Aabb lbox = box, rbox = box;
    lbox.hi[s.axis] = s.pos;
    rbox.lo[s.axis] = s.pos;
    const uint32_t pair = uint32_t(out.nodes.size());
    out.nodes.resize(out.nodes.size() + 2);
    out.nodes[idx] = KdNode::inner(s.axis, s.pos, pair);
    out.sah += kKdTraversalCost * a;

    if (n >= kParallelMinPrims && spare_threads_.fetch_sub(1) > 0) {
      Subtree sub;
      sub.nodes.resize(1);
      std::exception_ptr error;
      std::thread t([&] {
        try {
          ScratchLease lease(*this);
          build(sub, 0, std::move(left), lbox, depth + 1, lease.side);
        } catch (...) {
          error = std::current_exception();
        }
      });
      try {
        build(out, pair + 1, std::move(right), rbox, depth + 1, side);
      } catch (...) {
        t.join();
        throw;
      }
      t.join();
      ++spare_threads_;
      if (error) std::rethrow_exception(error);
      out.graft(sub, pair);
    } else {
      if (n >= kParallelMinPrims) ++spare_threads_;
      build(out, pair, std::move(left), lbox, depth + 1, side);
      build(out, pair + 1, std::move(right), rbox, depth + 1, side);
    }
  }

 private:
  /// A per-thread side array (one byte per input primitive), reused across threads.
  struct ScratchLease {
    Builder& b;
    std::vector<uint8_t> side;
    explicit ScratchLease(Builder& builder) : b(builder) {
      std::lock_guard<std::mutex> lock(b.pool_mutex_);
      if (!b.pool_.empty()) {
        side = std::move(b.pool_.back());
        b.pool_.pop_back();
      } else {
        side.resize(b.num_prims_);
      }
    }
    ~ScratchLease() {
      std::lock_guard<std::mutex> lock(b.pool_mutex_);
      b.pool_.push_back(std::move(side));
    }
  };

  /// SAH cost of splitting `box` (area `a`) on `axis` at `pos` with nl / nr primitives per side.
  static double cost(const Aabb& box, double a, int axis, float pos, uint32_t nl, uint32_t nr) {
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    const double eu = double(box.hi[u]) - box.lo[u], ev = double(box.hi[v]) - box.lo[v];
    const double dl = double(pos) - box.lo[axis], dr = double(box.hi[axis]) - pos;
    const double al = 2.0 * (eu * ev + dl * (eu + ev)), ar = 2.0 * (eu * ev + dr * (eu + ev));
    const double lambda = (nl == 0 || nr == 0) ? 1.0 - kKdEmptyBonus : 1.0;
    return lambda * (kKdTraversalCost + kKdIntersectCost * (al * nl + ar * nr) / a);
  }

  /// Wald & Havran's sweep over the sorted events of each axis: at every candidate plane the
  /// counts of primitives left of, right of, and planar on it are known.
  static Split best_split(const Events& ev, uint32_t n, const Aabb& box, double a) {
    Split best;
    for (int k = 0; k < 3; ++k) {
      const std::vector<Event>& e = ev.axis[k];
      uint32_t nl = 0, nr = n;
      for (size_t i = 0; i < e.size();) {
        const float p = e[i].pos;
        uint32_t ends = 0, planars = 0, starts = 0;
        for (; i < e.size() && e[i].pos == p && e[i].type() == kEnd; ++i) ++ends;
        for (; i < e.size() && e[i].pos == p && e[i].type() == kPlanar; ++i) ++planars;
        for (; i < e.size() && e[i].pos == p && e[i].type() == kStart; ++i) ++starts;
        nr -= planars + ends;
        if (box.lo[k] < p && p < box.hi[k]) {
          const double cl = cost(box, a, k, p, nl + planars, nr);
          const double cr = cost(box, a, k, p, nl, nr + planars);
          const bool to_left = cl <= cr;
          const double c = to_left ? cl : cr;
          if (c < best.cost) best = Split{k, p, to_left, c};
        }
        nl += starts + planars;
      }
    }
    return best;
  }

  /// Classifies the primitives against the split (left only, right only, both) and passes the events on.
  static void distribute(const Events& ev, const Split& s, std::vector<uint8_t>& side, Events& left, Events& right) {
    const int k = s.axis;
    const float p = s.pos;
    for (const Event& e : ev.axis[k]) side[e.prim()] = kBoth;
    for (const Event& e : ev.axis[k]) {
      if (e.type() == kEnd && e.pos <= p) side[e.prim()] = kLeftOnly;
      else if (e.type() == kStart && e.pos >= p) side[e.prim()] = kRightOnly;
      else if (e.type() == kPlanar)
        side[e.prim()] = (e.pos < p || (e.pos == p && s.planar_left)) ? kLeftOnly : kRightOnly;
    }
    for (int j = 0; j < 3; ++j) {
      if (j == k) continue;
      for (const Event& e : ev.axis[j]) {
        const uint8_t sd = side[e.prim()];
        if (sd != kRightOnly) left.axis[j].push_back(e);
        if (sd != kLeftOnly) right.axis[j].push_back(e);
      }
    }
    // split axis: a straddling primitive keeps its start on the left and its end on the right,
    // and its box clipped to each child ends / starts at the plane
    std::vector<uint32_t> straddling;
    for (const Event& e : ev.axis[k]) {
      const uint8_t sd = side[e.prim()];
      if (sd == kLeftOnly) left.axis[k].push_back(e);
      else if (sd == kRightOnly) right.axis[k].push_back(e);
      else if (e.type() == kStart) {
        left.axis[k].push_back(e);
        straddling.push_back(e.prim());
      } else {
        right.axis[k].push_back(e);
      }
    }
    std::sort(straddling.begin(), straddling.end());
    insert_run(left.axis[k], p, kEnd, straddling);
    insert_run(right.axis[k], p, kStart, straddling);
  }

  /// Inserts events (p, type, prim) for `prims` into the sorted `events`, keeping them sorted.
  static void insert_run(std::vector<Event>& events, float p, EventType type, const std::vector<uint32_t>& prims) {
    if (prims.empty()) return;
    const Event key = make_event(p, type, 0);
    const auto at = std::lower_bound(events.begin(), events.end(), key, before);
    std::vector<Event> run(prims.size());
    for (size_t i = 0; i < prims.size(); ++i) run[i] = make_event(p, type, prims[i]);
    events.insert(at, run.begin(), run.end());
  }

  static void make_leaf(Subtree& out, uint32_t idx, const Events& ev, uint32_t n, double a) {
    const uint32_t first = uint32_t(out.ids.size());
    for (const Event& e : ev.axis[0])
      if (e.type() != kEnd) out.ids.push_back(e.prim());
    out.nodes[idx] = KdNode::leaf(first, n);
    out.sah += kKdIntersectCost * n * a;
    ++out.leaves;
    if (n == 0) ++out.empty_leaves;
  }

  uint32_t num_prims_;
  uint32_t depth_limit_;
  std::atomic<int> spare_threads_;
  std::mutex pool_mutex_;
  std::vector<std::vector<uint8_t>> pool_;
};

bool box_is_usable(const Aabb& b) { return !b.empty() && is_finite(b.lo) && is_finite(b.hi); }

}  // namespace

KdTreeBuildResult build_kdtree(const std::vector<Aabb>& boxes, const BuildOptions& opt) {
  if (opt.max_depth < 1 || opt.max_depth > kKdMaxDepth)
    throw Error("kd-tree depth limit " + std::to_string(opt.max_depth) + " is out of range (1.." +
                std::to_string(kKdMaxDepth) + ")");
  if (boxes.size() >= kMaxPrims) throw Error("kd-tree: at most 2^30 primitives");
  KdTreeBuildResult r;
  Events ev;
  uint32_t n = 0;
  for (uint32_t i = 0; i < boxes.size(); ++i) {
    const Aabb& b = boxes[i];
    if (!box_is_usable(b)) continue;
    ++n;
    r.bounds.extend(b);
    for (int k = 0; k < 3; ++k) {
      if (b.lo[k] == b.hi[k]) {
        ev.axis[k].push_back(make_event(b.lo[k], kPlanar, i));
      } else {
        ev.axis[k].push_back(make_event(b.lo[k], kStart, i));
        ev.axis[k].push_back(make_event(b.hi[k], kEnd, i));
      }
    }
  }
  const double by_size = std::floor(8.0 + 1.3 * std::log2(std::max(1.0, double(n))));
  r.depth_limit = uint32_t(std::min<double>(opt.max_depth, by_size));
  if (n == 0) return r;

  // the one sort per axis: by position, end < planar < start, then primitive (deterministic)
  const auto by_key = [](const Event& a, const Event& b) {
    return a.pos < b.pos || (a.pos == b.pos && a.word < b.word);
  };
  const unsigned hw = opt.threads ? opt.threads : std::max(1u, std::thread::hardware_concurrency());
  if (hw >= 3 && n >= kParallelMinPrims) {
    std::thread t1([&] { std::sort(ev.axis[1].begin(), ev.axis[1].end(), by_key); });
    std::thread t2([&] { std::sort(ev.axis[2].begin(), ev.axis[2].end(), by_key); });
    std::sort(ev.axis[0].begin(), ev.axis[0].end(), by_key);
    t1.join();
    t2.join();
  } else {
    for (auto& axis : ev.axis) std::sort(axis.begin(), axis.end(), by_key);
  }

  Builder builder(uint32_t(boxes.size()), r.depth_limit, hw);
  Subtree tree;
  tree.nodes.resize(1);
  std::vector<uint8_t> side(boxes.size());
  builder.build(tree, 0, std::move(ev), r.bounds, 1, side);
  if (tree.nodes.size() > size_t(kKdOffsetMask) + 1 || tree.ids.size() > size_t(kKdOffsetMask) + 1)
    throw Error("kd-tree: " + std::to_string(tree.nodes.size()) + " nodes / " + std::to_string(tree.ids.size()) +
                " primitive references exceed the 29-bit offsets");
  const double root_area = area(r.bounds);
  r.sah_cost = root_area > 0.0 ? tree.sah / root_area : kKdIntersectCost * n;
  r.nodes = std::move(tree.nodes);
  r.prim_ids = std::move(tree.ids);
  r.leaves = tree.leaves;
  r.empty_leaves = tree.empty_leaves;
  r.depth = tree.depth;
  return r;
}

void build_kdtree_accel(BuiltAccel& out, const BuildOptions& opt) {
  std::vector<Aabb> boxes(out.prims.size());
  for (size_t i = 0; i < boxes.size(); ++i) boxes[i] = prim_bounds(out.prims[i]);
  const KdTreeBuildResult r = build_kdtree(boxes, opt);
  KdTreeView v;
  v.nodes = out.blob.append(r.nodes);
  v.prim_ids = out.blob.append(r.prim_ids);
  v.num_nodes = uint32_t(r.nodes.size());
  v.bounds = r.bounds;
  out.set_view(v);
  out.stats.nodes = r.nodes.size();
  out.stats.leaves = r.leaves;
  out.stats.depth = r.depth;
  out.stats.bytes = r.nodes.size() * sizeof(KdNode) + r.prim_ids.size() * sizeof(uint32_t);
  out.stats.prim_refs = r.prim_ids.size();
  out.stats.sah_cost = r.sah_cost;
  const double refs_per_prim = out.prims.empty() ? 0.0 : double(r.prim_ids.size()) / double(out.prims.size());
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "SAH event sweep O(N log N) (K_T %.1f, K_I %.1f, empty bonus %.1f), depth limit %u, "
                "%llu empty leaves, %.2f references per primitive, 8-byte nodes",
                kKdTraversalCost, kKdIntersectCost, kKdEmptyBonus, r.depth_limit,
                static_cast<unsigned long long>(r.empty_leaves), refs_per_prim);
  out.stats.details = buf;
}

}  // namespace cutrace
