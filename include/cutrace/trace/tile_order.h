#pragma once
/// \file tile_order.h
/// Which ray a GPU thread traces (host and device). By default thread slot i traces ray i. A
/// batch the caller declares to be an image of rays in row-major order (`TraceOptions::image_width`,
/// e.g. camera rays, `j·W + i`) is instead traced in tiles of 8×4 pixels, one tile per warp: the
/// 32 rays of a warp are then neighbours in two dimensions, not a 32×1 strip, so they visit nearly
/// the same nodes and their loads of nodes and triangles coalesce (the coherence packet tracers
/// exploit, Wald et al. 2001, without changing the per-ray traversal). Only the order changes:
/// every ray is traced exactly once, so results are identical.

#include <cstdint>

#include "cutrace/core/platform.h"

namespace cutrace {

constexpr uint32_t kTileW = 8, kTileH = 4;  ///< a warp's tile: kTileW × kTileH = 32 rays

/// The thread slots a batch of `n` rays needs: n in row order, or whole tiles of the image.
CT_HDI uint64_t tile_order_slots(uint32_t n, uint32_t image_width) {
  if (image_width == 0 || n % image_width != 0) return n;
  const uint64_t rows = n / image_width;
  return uint64_t((image_width + kTileW - 1) / kTileW) * ((rows + kTileH - 1) / kTileH) * (kTileW * kTileH);
}

/// The ray slot `slot` traces; false for slots of a partial tile that lie outside the image.
CT_HDI bool tile_order_ray(uint64_t slot, uint32_t n, uint32_t image_width, uint32_t* ray) {
  if (image_width == 0 || n % image_width != 0) {
    *ray = uint32_t(slot);
    return slot < n;
  }
  const uint32_t tiles_x = (image_width + kTileW - 1) / kTileW;
  const uint64_t tile = slot / (kTileW * kTileH);
  const uint32_t lane = uint32_t(slot % (kTileW * kTileH));
  const uint64_t x = (tile % tiles_x) * kTileW + lane % kTileW;
  const uint64_t y = (tile / tiles_x) * kTileH + lane / kTileW;
  if (x >= image_width || y >= n / image_width) return false;
  *ray = uint32_t(y * image_width + x);
  return true;
}

}  // namespace cutrace
