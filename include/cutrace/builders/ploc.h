#pragma once
/// \file ploc.h
/// The per-element steps of PLOC (host and device): Meister & Bittner, "Parallel Locally-Ordered
/// Clustering for Bounding Volume Hierarchy Construction" (IEEE TVCG 2018).
///
/// Clusters start as the Morton-sorted primitives (lbvh.h) and stay in that order. One iteration:
///  1. every cluster finds its nearest neighbour among the clusters at most `radius` positions
///     away, distance = surface area of the box enclosing both (ploc_nearest);
///  2. mutual nearest neighbours merge: the one at the lower position becomes a new inner node,
///     the other leaves the array (ploc_flags);
///  3. an exclusive prefix sum over the flags gives each new node its id and each surviving
///     cluster its position in the compacted array (ploc_merge).
/// Repeated until one cluster, the root, is left. Ties in the distance are broken by a hash of the
/// pair, then the pair's positions: the order on pairs is then strict, so the closest pair of all
/// is always mutual (every iteration merges), and equal distances (coincident or gridded
/// primitives) still merge in many disjoint pairs, which keeps such trees balanced.

#include <cstdint>

#include "cutrace/builders/lbvh.h"

namespace cutrace {

constexpr uint32_t kPlocRadius = 16;  ///< the paper's search radius r

/// Tie-break of equal distances: a mix of the pair's positions (lo < hi).
CT_HDI uint32_t ploc_pair_hash(uint32_t lo, uint32_t hi) {
  uint32_t h = lo * 0x9E3779B1u ^ (hi + 0x7F4A7C15u) * 0x85EBCA6Bu;
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  h *= 0x846CA68Bu;
  h ^= h >> 16;
  return h;
}

/// Nearest neighbour of cluster i among clusters [i − radius, i + radius] ∩ [0, n) by the area of
/// the merged box, box_at(j) giving cluster j's box; kBuildNone when n == 1.
template <class BoxAt>
CT_HDI uint32_t ploc_nearest(uint32_t i, uint32_t n, uint32_t radius, const BoxAt& box_at) {
  const Aabb bi = box_at(i);
  uint32_t best = kBuildNone, best_hash = 0;
  float best_area = 0.f;
  const uint32_t begin = i > radius ? i - radius : 0u;
  const uint32_t end = n - i > radius ? i + radius + 1u : n;
  for (uint32_t j = begin; j < end; ++j) {
    if (j == i) continue;
    Aabb u = bi;
    u.extend(box_at(j));
    const float area = u.area();
    const uint32_t lo = i < j ? i : j, hi = i < j ? j : i;
    const uint32_t hash = ploc_pair_hash(lo, hi);
    bool better = best == kBuildNone || area < best_area;
    if (!better && area == best_area) {
      // same distance: smaller hash, then the lower pair (lo, hi); best's pair includes i too
      const uint32_t blo = i < best ? i : best, bhi = i < best ? best : i;
      better = hash < best_hash || (hash == best_hash && (lo < blo || (lo == blo && hi < bhi)));
    }
    if (better) {
      best = j;
      best_area = area;
      best_hash = hash;
    }
  }
  return best;
}

/// Scan input of cluster i: (merges here) << 32 | (survives). i ≥ n (padding of a launch) gives 0.
CT_HDI uint64_t ploc_flags(uint32_t i, uint32_t n, const uint32_t* neighbor) {
  if (i >= n) return 0;
  const uint32_t j = neighbor[i];
  const bool mutual = j != kBuildNone && neighbor[j] == i;
  const uint64_t merge = mutual && i < j ? 1u : 0u;
  const uint64_t keep = mutual && i > j ? 0u : 1u;
  return merge << 32 | keep;
}

/// Cluster i's part of the compaction (i < n): a merging cluster creates node node_base + (its
/// merge rank) over itself (left) and its neighbour (right); survivors move to their rank among
/// the survivors. `scan` is the exclusive prefix sum of the flags.
CT_HDI void ploc_merge(uint32_t i, uint32_t node_base, const uint32_t* neighbor, const uint64_t* flags, const uint64_t* scan,
                       const uint32_t* ids, const Aabb* boxes, uint32_t* ids_out, Aabb* boxes_out, BuildNode* nodes,
                       uint32_t* parent, CollapseRule rule) {
  const uint64_t f = flags[i];
  if (!(f & 1u)) return;  // absorbed by its neighbour at a lower position
  const uint32_t pos = uint32_t(scan[i]);
  if (f >> 32) {
    const uint32_t id = node_base + uint32_t(scan[i] >> 32);
    const uint32_t l = ids[i], r = ids[neighbor[i]];
    const BuildNode node = combine_nodes(l, r, nodes[l], nodes[r], rule);
    nodes[id] = node;
    parent[l] = id;
    parent[r] = id;
    ids_out[pos] = id;
    boxes_out[pos] = node.box();
  } else {
    ids_out[pos] = ids[i];
    boxes_out[pos] = boxes[i];
  }
}

}  // namespace cutrace
