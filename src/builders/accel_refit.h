#pragma once
// Refits of built structures after their primitives moved (host): the binary BVH (bvh,
// bvh-stackless) by builders/refit.h's bottom-up pass on the worker pool; the CWBVH by the same
// pass over its wide nodes, each node's child boxes recomputed exactly (leaves from their
// primitives, inner children from the boxes their own pass left) and requantized with the
// builder's quantization. The other structures are rebuilt (Tracer::update_vertices).
#include <cstdint>
#include <vector>

#include "cutrace/builders/builder.h"

namespace cutrace {

/// Whether structures of `kind` are refit (bvh, bvh-stackless, cwbvh) rather than rebuilt.
bool refits(AccelKind kind);

/// The topology a refit walks, made once per structure.
struct RefitTopology {
  std::vector<uint32_t> parent;  ///< per node (binary or wide): its parent; kBuildNone for the root
  /// Where the bottom-up threads start: the binary leaves; the wide nodes without inner children.
  std::vector<uint32_t> starts;
  /// Every primitive lies in a leaf. A CWBVH leaves out the primitives that could not be hit at
  /// build (non-finite vertices); moved, they could be, so such a structure is rebuilt instead.
  bool complete = true;
};

/// The topology of `built` (refits(built.kind)).
RefitTopology refit_topology(const BuiltAccel& built);

/// Gives every slot of built.prims the record of its primitive in `by_id` (id order, the ids and
/// kinds built has), on `threads` workers (0 = all).
void gather_prims(BuiltAccel& built, const std::vector<PackedPrim>& by_id, unsigned threads);

/// gather_prims, then the refit of the structure's boxes (topo complete) and of built.rebase.
/// Returns the SAH cost, normalised as the build's (AccelBuildStats::sah_cost).
double refit_accel(BuiltAccel& built, const RefitTopology& topo, const std::vector<PackedPrim>& by_id, unsigned threads);

}  // namespace cutrace
