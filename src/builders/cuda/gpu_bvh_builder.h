#pragma once
// GPU build of the binary BVH by the linear builders (lbvh.h, ploc.h): the steps of the host build
// (lbvh_builder.cpp), one thread per element, giving the same nodes and primitive order.
#include <vector>

#include "builders/bvh_builder.h"
#include "cutrace/builders/builder.h"
#include "cutrace/core/cuda/cuda_util.h"

namespace cutrace::cuda {

/// A binary BVH built on the device, and its host copy.
struct DeviceBvh {
  DeviceBuffer<uint8_t> nodes;   ///< host.nodes.size() BvhNodes (bvh.h), depth-first
  BvhBuildResult host;           ///< nodes, order (leaf slot → input index), SAH cost, depth, …
  double kernel_ms = 0.0;        ///< the build kernels (CUDA events)
  double download_ms = 0.0;      ///< copying nodes and order to the host
};

/// Builds over the n primitives at d_prims (device, id order) with opt.bvh_builder = lbvh or ploc.
/// With `reordered` (device, n records), also writes the primitives in leaf order there (timed
/// with the kernels). Throws cutrace::Error on bad options, OutOfMemoryError when memory is short.
DeviceBvh build_bvh_on_device(const PackedPrim* d_prims, uint32_t n, const BuildOptions& opt, PackedPrim* reordered);

/// A structure built on the device: its arrays there, and a host copy for statistics.
struct DeviceBuiltAccel {
  BuiltAccel host;                 ///< primitives in the structure's order, blob, view, stats
  DeviceBuffer<PackedPrim> prims;  ///< host.prims on the device
  DeviceBuffer<uint8_t> blob;      ///< host.blob on the device
};

/// Uploads `prims` (id order) and builds `kind` (bvh, bvh-stackless or cwbvh) with opt.bvh_builder
/// lbvh or ploc on the GPU; cwbvh collapses the GPU-built binary BVH on the host. stats.build_ms:
/// the build kernels (+ the host collapse for cwbvh); details name the upload and copy times.
DeviceBuiltAccel build_accel_on_device(AccelKind kind, std::vector<PackedPrim> prims, const BuildOptions& opt);

}  // namespace cutrace::cuda
