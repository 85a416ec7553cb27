// The order GPU threads take the rays of an image batch in (trace/tile_order.h): every ray exactly
// once, warps on 8×4 tiles, row order for batches that are not images.
#include <gtest/gtest.h>

#include <vector>

#include "cutrace/trace/tile_order.h"

using namespace cutrace;

namespace {

void expect_each_ray_once(uint32_t n, uint32_t width) {
  const uint64_t slots = tile_order_slots(n, width);
  ASSERT_GE(slots, uint64_t(n));
  std::vector<int> seen(n, 0);
  for (uint64_t s = 0; s < slots; ++s) {
    uint32_t r = 0;
    if (tile_order_ray(s, n, width, &r)) {
      ASSERT_LT(r, n) << "slot " << s;
      ++seen[r];
    }
  }
  for (uint32_t r = 0; r < n; ++r) ASSERT_EQ(seen[r], 1) << "ray " << r << " of " << n << " (width " << width << ")";
}

}  // namespace

TEST(TileOrder, EveryRayOnceForImagesOfAnySize) {
  for (uint32_t w : {1u, 7u, 8u, 9u, 33u, 64u})
    for (uint32_t h : {1u, 3u, 4u, 5u, 17u}) expect_each_ray_once(w * h, w);
}

TEST(TileOrder, BatchesThatAreNotImagesKeepRowOrder) {
  expect_each_ray_once(1000, 0);
  expect_each_ray_once(1001, 10);  // not a multiple of the width: not an image
  EXPECT_EQ(tile_order_slots(1001, 10), 1001u);
  uint32_t r = 0;
  ASSERT_TRUE(tile_order_ray(37, 1001, 10, &r));
  EXPECT_EQ(r, 37u);
  EXPECT_FALSE(tile_order_ray(1001, 1001, 10, &r));
}

TEST(TileOrder, AWarpTracesAnEightByFourTile) {
  const uint32_t w = 1920, h = 1080;
  // warp 241: tiles per row 240, so the tile at column 1, row 1: pixels x 8..15, y 4..7
  for (uint32_t lane = 0; lane < 32; ++lane) {
    uint32_t r = 0;
    ASSERT_TRUE(tile_order_ray(241ull * 32 + lane, w * h, w, &r));
    EXPECT_EQ(r % w, 8 + lane % 8);
    EXPECT_EQ(r / w, 4 + lane / 8);
  }
}
