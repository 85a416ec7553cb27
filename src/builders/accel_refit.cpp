// Host refits (accel_refit.h): the bottom-up passes of builders/refit.h on the worker pool.
#include "builders/accel_refit.h"

#include <atomic>

#include "builders/cwbvh_builder.h"
#include "cutrace/accel/bvh.h"
#include "cutrace/accel/cwbvh.h"
#include "cutrace/builders/refit.h"
#include "cutrace/core/error.h"
#include "cutrace/core/parallel.h"

namespace cutrace {
namespace {

constexpr size_t kGatherGrain = 4096;  // records per work item
constexpr size_t kStartGrain = 256;    // bottom-up threads per work item

/// The structure's nodes, writable (the view's pointer into built's own blob).
template <class View, class Node>
Node* mutable_nodes(BuiltAccel& built, uint32_t* count) {
  const View v = built.view_as<View>(built.blob.mutable_data());
  *count = v.num_nodes;
  return const_cast<Node*>(v.nodes);
}

/// Inner children of wide node n come first, at child_base + (inner slots below s).
uint32_t wide_child(const CwbvhNode& n, uint32_t s) { return n.child_base + cwbvh_popc(n.imask & ((1u << s) - 1u)); }
bool wide_inner(const CwbvhNode& n, uint32_t s) { return (n.imask >> s) & 1u; }

RefitTopology binary_topology(const BuiltAccel& built) {
  const BvhView v = built.view_as<BvhView>(built.blob.data());
  RefitTopology t;
  t.parent.assign(v.num_nodes, kBuildNone);
  uint64_t referenced = 0;
  for (uint32_t k = 0; k < v.num_nodes; ++k) {
    const BvhNode& n = v.nodes[k];
    if (n.is_leaf()) {
      t.starts.push_back(k);
      referenced += n.count();
    } else {
      t.parent[k + 1] = k;
      t.parent[n.a] = k;
    }
  }
  t.complete = referenced == built.prims.size();
  return t;
}

RefitTopology wide_topology(const BuiltAccel& built) {
  const CwbvhView v = built.view_as<CwbvhView>(built.blob.data());
  RefitTopology t;
  t.parent.assign(v.num_nodes, kBuildNone);
  uint64_t referenced = 0;
  for (uint32_t k = 0; k < v.num_nodes; ++k) {
    const CwbvhNode& n = v.nodes[k];
    if (n.imask == 0) t.starts.push_back(k);
    for (uint32_t s = 0; s < kCwbvhWidth; ++s) {
      if (!n.meta[s]) continue;
      if (wide_inner(n, s)) t.parent[wide_child(n, s)] = k;
      else referenced += cwbvh_popc(n.meta[s] >> 5);
    }
  }
  t.complete = v.num_nodes > 0 && referenced == built.prims.size();
  return t;
}

double refit_binary(BuiltAccel& built, const RefitTopology& topo, unsigned threads) {
  uint32_t num_nodes = 0;
  BvhNode* nodes = mutable_nodes<BvhView, BvhNode>(built, &num_nodes);
  if (num_nodes == 0) return 0.0;
  std::vector<std::atomic<uint32_t>> arrivals(num_nodes);
  for (auto& a : arrivals) a.store(0, std::memory_order_relaxed);
  const PackedPrim* prims = built.prims.data();
  const uint32_t* parent = topo.parent.data();
  parallel_for(topo.starts.size(), kStartGrain, threads, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i)
      bvh_refit_from_leaf(topo.starts[i], nodes, prims, parent,
                          [&](uint32_t p) { return arrivals[p].fetch_add(1, std::memory_order_acq_rel) == 1; });
  });
  double sum = 0.0;
  for (uint32_t k = 0; k < num_nodes; ++k) sum += bvh_sah_term(nodes[k]);
  built.rebase = RebaseFrame::around(nodes[0].box());
  const double root = nodes[0].box().area();
  return root > 0.0 ? sum / root : 0.0;
}

/// Requantizes wide node `w` from its children's exact boxes (box[] of the inner ones, the
/// primitives of the leaves); writes its own exact box to box[w] and its SAH terms to cost[w].
/// An empty child (only never-hit primitives now) keeps its slot with inverted planes (lo 255,
/// hi 0), which no ray enters.
void requantize(CwbvhNode& node, uint32_t w, const PackedPrim* prims, Aabb* box, double* cost) {
  Aabb kid[kCwbvhWidth], all;
  double leaf_terms = 0.0;
  for (uint32_t s = 0; s < kCwbvhWidth; ++s) {
    if (!node.meta[s]) continue;
    if (wide_inner(node, s)) {
      kid[s] = box[wide_child(node, s)];
    } else {
      const uint32_t first = node.tri_base + (node.meta[s] & 31u), count = cwbvh_popc(node.meta[s] >> 5);
      for (uint32_t i = first; i < first + count; ++i) kid[s].extend(prim_build_box(prims[i]));
      leaf_terms += double(kid[s].area()) * count;
    }
    all.extend(kid[s]);
  }
  box[w] = all;
  cost[w] = double(all.area()) + leaf_terms;
  if (all.empty()) {
    node.p = Vec3f(0.f);
    node.e[0] = node.e[1] = node.e[2] = 127;
  } else {
    cwbvh_set_grid(node, all);
  }
  for (uint32_t s = 0; s < kCwbvhWidth; ++s) {
    if (!node.meta[s]) continue;
    if (!kid[s].empty() && !all.empty()) {
      cwbvh_quantize(node, s, kid[s]);
      continue;
    }
    node.q_lo_x[s] = node.q_lo_y[s] = node.q_lo_z[s] = 255;
    node.q_hi_x[s] = node.q_hi_y[s] = node.q_hi_z[s] = 0;
  }
}

double refit_wide(BuiltAccel& built, const RefitTopology& topo, unsigned threads) {
  uint32_t num_nodes = 0;
  CwbvhNode* nodes = mutable_nodes<CwbvhView, CwbvhNode>(built, &num_nodes);
  std::vector<Aabb> box(num_nodes);
  std::vector<double> cost(num_nodes, 0.0);
  std::vector<std::atomic<uint32_t>> pending(num_nodes);  // inner children not yet done
  for (uint32_t k = 0; k < num_nodes; ++k) pending[k].store(cwbvh_popc(nodes[k].imask), std::memory_order_relaxed);
  const PackedPrim* prims = built.prims.data();
  auto combine = [&](uint32_t w) { requantize(nodes[w], w, prims, box.data(), cost.data()); };
  parallel_for(topo.starts.size(), kStartGrain, threads, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      combine(topo.starts[i]);
      propagate_up(topo.starts[i], topo.parent.data(),
                   [&](uint32_t p) { return pending[p].fetch_sub(1, std::memory_order_acq_rel) == 1; }, combine);
    }
  });
  double sum = 0.0;
  for (double c : cost) sum += c;
  built.rebase = RebaseFrame::around(box[0]);
  const double root = box[0].area();
  return sum / (root > 0.0 ? root : 1.0);
}

}  // namespace

bool refits(AccelKind kind) { return kind == AccelKind::Bvh || kind == AccelKind::BvhStackless || kind == AccelKind::Cwbvh; }

RefitTopology refit_topology(const BuiltAccel& built) {
  if (!refits(built.kind)) throw Error(std::string("internal error: '") + to_string(built.kind) + "' is not refit");
  return built.kind == AccelKind::Cwbvh ? wide_topology(built) : binary_topology(built);
}

void gather_prims(BuiltAccel& built, const std::vector<PackedPrim>& by_id, unsigned threads) {
  if (by_id.size() != built.prims.size())
    throw Error("internal error: a refit over " + std::to_string(by_id.size()) + " primitives of a structure of " +
                std::to_string(built.prims.size()));
  PackedPrim* prims = built.prims.data();
  parallel_for(built.prims.size(), kGatherGrain, threads, [&](size_t b, size_t e) {
    for (size_t s = b; s < e; ++s) refit_gather(uint32_t(s), prims, by_id.data());
  });
}

double refit_accel(BuiltAccel& built, const RefitTopology& topo, const std::vector<PackedPrim>& by_id, unsigned threads) {
  if (!topo.complete) throw Error("internal error: refit of a structure that leaves primitives out");
  gather_prims(built, by_id, threads);
  return built.kind == AccelKind::Cwbvh ? refit_wide(built, topo, threads) : refit_binary(built, topo, threads);
}

}  // namespace cutrace
