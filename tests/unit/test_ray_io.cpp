// The raw ray / hit / occlusion files (docs/raw_rays.md): exact round trips, the byte layout,
// rejection of truncated or foreign files, and no file left behind by a failed write.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <vector>

#include "cutrace/core/bits.h"
#include "cutrace/core/error.h"
#include "cutrace/core/rng.h"
#include "cutrace/trace/ray_io.h"

using namespace cutrace;
namespace fs = std::filesystem;

namespace {

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("cutrace_rayio_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void write_bytes(const fs::path& p, const std::vector<unsigned char>& b) {
  std::ofstream f(p, std::ios::binary);
  f.write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

bool same_bits(float a, float b) { return float_as_int(a) == float_as_int(b); }

std::string error_of(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(RayIo, RoundTripIsBitExact) {
  const fs::path d = temp_dir("roundtrip");
  Pcg32 rng(7);
  std::vector<Ray> rays;
  for (int i = 0; i < 1000; ++i) {
    auto f = [&] { return rng.next_float() * 200.f - 100.f; };
    rays.push_back(Ray{Vec3f(f(), f(), f()), rng.next_float(), Vec3f(f(), f(), f()), i % 3 ? INFINITY : f()});
  }
  rays.push_back(Ray{Vec3f(-0.f, NAN, -INFINITY), 1e-30f, Vec3f(0.f, 0.f, 0.f), -1.f});  // odd values survive as bits
  write_rays((d / "r.rays").string(), rays.data(), rays.size());
  EXPECT_EQ(fs::file_size(d / "r.rays"), rays.size() * kRawRayBytes);
  const std::vector<Ray> back = read_rays((d / "r.rays").string());
  ASSERT_EQ(back.size(), rays.size());
  for (size_t i = 0; i < rays.size(); ++i) {
    const float* a = &rays[i].org.x;
    const float* b = &back[i].org.x;
    for (int k = 0; k < 8; ++k) EXPECT_TRUE(same_bits(a[k], b[k])) << "ray " << i << " field " << k;
  }
  std::vector<Hit> hits = {Hit{1.5f, 7u, 0.25f, 0.5f}, miss_hit(), Hit{3e8f, 0xFFFFFFFEu, 1.f, 0.f}};
  write_hits((d / "h.hits").string(), hits.data(), hits.size());
  EXPECT_EQ(fs::file_size(d / "h.hits"), hits.size() * kRawHitBytes);
  const std::vector<Hit> hb = read_hits((d / "h.hits").string());
  ASSERT_EQ(hb.size(), hits.size());
  for (size_t i = 0; i < hits.size(); ++i) {
    EXPECT_TRUE(same_bits(hb[i].t, hits[i].t));
    EXPECT_EQ(hb[i].prim, hits[i].prim);
    EXPECT_TRUE(same_bits(hb[i].u, hits[i].u));
    EXPECT_TRUE(same_bits(hb[i].v, hits[i].v));
  }
  const std::vector<uint8_t> occ = {0, 1, 1, 0, 7};  // any non-zero is written as 1
  write_occlusion((d / "o.occ").string(), occ.data(), occ.size());
  EXPECT_EQ(read_occlusion((d / "o.occ").string()), (std::vector<uint8_t>{0, 1, 1, 0, 1}));
  EXPECT_EQ(rays_digest(rays.data(), rays.size()), rays_digest(back.data(), back.size()));
  EXPECT_NE(rays_digest(rays.data(), rays.size()), rays_digest(rays.data(), rays.size() - 1));
  fs::remove_all(d);
}

TEST(RayIo, LayoutIsLittleEndianInTheDocumentedOrder) {
  const Ray r{Vec3f(1.f, 2.f, 3.f), 0.5f, Vec3f(0.f, -1.f, 0.f), INFINITY};
  unsigned char b[kRawRayBytes];
  encode_rays(&r, 1, b);
  const uint32_t expect[8] = {0x3f800000u, 0x40000000u, 0x40400000u, 0x3f000000u,
                              0x00000000u, 0xbf800000u, 0x00000000u, 0x7f800000u};
  for (int k = 0; k < 8; ++k)
    for (int byte = 0; byte < 4; ++byte) EXPECT_EQ(b[4 * k + byte], (expect[k] >> (8 * byte)) & 0xffu) << k << "." << byte;
  const Hit h = miss_hit();
  unsigned char hb[kRawHitBytes];
  encode_hits(&h, 1, hb);
  const unsigned char miss[16] = {0, 0, 0x80, 0x7f, 0xff, 0xff, 0xff, 0xff, 0, 0, 0, 0, 0, 0, 0, 0};
  EXPECT_EQ(std::memcmp(hb, miss, 16), 0);
}

TEST(RayIo, EmptyFileIsZeroRays) {
  const fs::path d = temp_dir("empty");
  write_bytes(d / "e.rays", {});
  EXPECT_TRUE(read_rays((d / "e.rays").string()).empty());
  write_hits((d / "e.hits").string(), nullptr, 0);
  EXPECT_EQ(fs::file_size(d / "e.hits"), 0u);
  fs::remove_all(d);
}

TEST(RayIo, TruncatedOrForeignFilesAreRejected) {
  const fs::path d = temp_dir("truncated");
  write_bytes(d / "t.rays", std::vector<unsigned char>(2 * kRawRayBytes + 5, 0));
  const std::string e = error_of([&] { read_rays((d / "t.rays").string()); });
  EXPECT_NE(e.find((d / "t.rays").string()), std::string::npos) << e;
  EXPECT_NE(e.find("69 bytes"), std::string::npos) << e;
  EXPECT_NE(e.find("multiple of 32"), std::string::npos) << e;
  write_bytes(d / "t.hits", std::vector<unsigned char>(20, 0));
  EXPECT_NE(error_of([&] { read_hits((d / "t.hits").string()); }).find("multiple of 16"), std::string::npos);
  write_bytes(d / "t.occ", {0, 1, 2});
  EXPECT_NE(error_of([&] { read_occlusion((d / "t.occ").string()); }).find("byte 2 is 2"), std::string::npos);
  EXPECT_NE(error_of([&] { read_rays((d / "missing.rays").string()); }).find("missing.rays"), std::string::npos);
  fs::remove_all(d);
}

TEST(RayIo, FailedWriteLeavesNothing) {
  const fs::path d = temp_dir("failed");
  const Ray r{Vec3f(0.f), 0.f, Vec3f(0.f, 0.f, 1.f), INFINITY};
  const std::string e = error_of([&] { write_rays((d / "no-such-dir" / "r.rays").string(), &r, 1); });
  EXPECT_NE(e.find("no-such-dir/r.rays"), std::string::npos) << e;
  // a target that cannot be replaced (a non-empty folder): the rename fails, the temporary file goes
  fs::create_directories(d / "busy.rays" / "x");
  EXPECT_FALSE(error_of([&] { write_rays((d / "busy.rays").string(), &r, 1); }).empty());
  size_t files = 0;
  for (const auto& entry : fs::directory_iterator(d)) files += entry.is_regular_file();
  EXPECT_EQ(files, 0u);
  fs::remove_all(d);
}
