// Structure files: a built structure (View, primitive records, blob) with a versioned,
// CRC-32-checked header. The layout is in docs/structure_format.md; keep the two in step.
#include "cutrace/builders/structure_file.h"

#include <zlib.h>

#include <algorithm>
#include <cstring>

#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"
#include "cutrace/accel/dispatch.h"

namespace cutrace {
namespace {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "structure files are little-endian; so is this code");

constexpr char kMagic[8] = {'C', 'T', 'S', 'T', 'R', 'U', 'C', 'T'};
constexpr size_t kHeaderBytes = 128;
constexpr size_t kCrcOffset = 120;  ///< payload CRC, then the header CRC over bytes [0, 124)

size_t pad16(size_t n) { return (n + 15) / 16 * 16; }

uint32_t crc32_of(const unsigned char* p, size_t n) {
  uLong crc = crc32(0L, Z_NULL, 0);
  while (n > 0) {  // zlib's length is a uInt: feed it in pieces
    const uInt chunk = uInt(std::min<size_t>(n, size_t(1) << 30));
    crc = crc32(crc, p, chunk);
    p += chunk;
    n -= chunk;
  }
  return uint32_t(crc);
}

/// Fixed-layout little-endian fields.
class Writer {
 public:
  explicit Writer(std::vector<unsigned char>& out) : out_(out) {}
  template <class T>
  void put(const T& v) {
    const size_t at = out_.size();
    out_.resize(at + sizeof(T));
    std::memcpy(out_.data() + at, &v, sizeof(T));
  }
  void put_bytes(const void* p, size_t n, size_t padded) {
    const size_t at = out_.size();
    out_.resize(at + padded, 0);
    if (n) std::memcpy(out_.data() + at, p, n);
  }

 private:
  std::vector<unsigned char>& out_;
};

class Reader {
 public:
  explicit Reader(const unsigned char* p) : p_(p) {}
  template <class T>
  T get() {
    T v;
    std::memcpy(&v, p_ + at_, sizeof(T));
    at_ += sizeof(T);
    return v;
  }

 private:
  const unsigned char* p_;
  size_t at_ = 0;
};

/// The arrays a View points at, as (offset in the blob, bytes the View says it needs).
struct ArrayRef {
  const char* what;
  uintptr_t offset;
  uint64_t bytes;
};
std::vector<ArrayRef> view_arrays(const BruteForceAccel::View&) { return {}; }
std::vector<ArrayRef> view_arrays(const BvhView& v) {
  return {{"BVH nodes", uintptr_t(v.nodes), uint64_t(v.num_nodes) * sizeof(BvhNode)}};
}
std::vector<ArrayRef> view_arrays(const CwbvhView& v) {
  return {{"CWBVH nodes", uintptr_t(v.nodes), uint64_t(v.num_nodes) * sizeof(CwbvhNode)}};
}
std::vector<ArrayRef> view_arrays(const KdTreeView& v) {
  return {{"k-d tree nodes", uintptr_t(v.nodes), uint64_t(v.num_nodes) * sizeof(KdNode)},
          {"k-d tree primitive lists", uintptr_t(v.prim_ids), 0}};
}
std::vector<ArrayRef> view_arrays(const UniformGridView& v) {
  return {{"grid cell ranges", uintptr_t(v.cell_begin), (uint64_t(v.grid.num_cells()) + (v.grid.res[0] ? 1 : 0)) * 4},
          {"grid primitive lists", uintptr_t(v.prim_ids), 0}};
}
std::vector<ArrayRef> view_arrays(const HierarchicalGridView& v) {
  return {{"top grid cells", uintptr_t(v.top), uint64_t(v.top_grid.num_cells()) * sizeof(HGridTopCell)},
          {"leaf cell ranges", uintptr_t(v.leaf_begin), 0},
          {"grid primitive lists", uintptr_t(v.prim_ids), 0}};
}

uint32_t view_size(AccelKind kind) {
  return dispatch_accel(kind, [](auto tag) { return uint32_t(sizeof(typename decltype(tag)::type::View)); });
}

/// Every View array lies inside the blob, at a 16-byte boundary (Blob::append's offsets).
void check_view(const BuiltAccel& b, const std::string& name) {
  const uint64_t blob = b.blob.size_bytes();
  dispatch_accel(b.kind, [&](auto tag) {
    using View = typename decltype(tag)::type::View;
    View v;
    std::memcpy(&v, b.view_bytes, sizeof(View));
    if constexpr (std::is_same<View, BruteForceAccel::View>::value)
      if (v.num_prims != b.prims.size())
        throw Error(name + ": brute-force view covers " + std::to_string(v.num_prims) + " primitives, the file holds " +
                    std::to_string(b.prims.size()));
    for (const ArrayRef& a : view_arrays(v))
      if (a.offset % 16 != 0 || a.offset > blob || a.bytes > blob - a.offset)
        throw Error(name + ": " + a.what + " (" + std::to_string(a.bytes) + " bytes at offset " + std::to_string(a.offset) +
                    ") lie outside the " + std::to_string(blob) + "-byte structure blob");
  });
}

[[noreturn]] void refuse(const std::string& name, const std::string& why) { throw Error(name + ": " + why); }

}  // namespace

std::vector<unsigned char> encode_structure(const BuiltAccel& b, BvhBuilder builder) {
  const uint32_t vsize = view_size(b.kind);
  const std::string& details = b.stats.details;
  std::vector<unsigned char> out(kMagic, kMagic + sizeof(kMagic));
  out.reserve(kHeaderBytes + pad16(vsize) + b.prims.size() * sizeof(PackedPrim) + b.blob.size_bytes() + details.size());
  Writer w(out);
  w.put(kStructureFormatVersion);
  w.put(uint32_t(kHeaderBytes));
  w.put(uint8_t(b.kind));
  w.put(uint8_t(builder));
  w.put(uint16_t(0));
  w.put(vsize);
  w.put(uint64_t(b.prims.size()));
  w.put(uint64_t(b.blob.size_bytes()));
  w.put(uint32_t(details.size()));
  w.put(uint32_t(sizeof(PackedPrim)));
  w.put(uint64_t(b.stats.nodes));
  w.put(uint64_t(b.stats.leaves));
  w.put(uint64_t(b.stats.bytes));
  w.put(uint64_t(b.stats.prim_refs));
  w.put(b.stats.sah_cost);
  w.put(b.stats.build_ms);
  w.put(uint32_t(b.stats.depth));
  w.put(uint32_t(0));
  const size_t total_at = out.size();
  w.put(uint64_t(0));  // file bytes, set below
  w.put(uint64_t(0));  // reserved
  w.put(uint32_t(0));  // payload CRC, set below
  w.put(uint32_t(0));  // header CRC, set below
  if (out.size() != kHeaderBytes) throw Error("internal: the structure header is not " + std::to_string(kHeaderBytes) + " bytes");
  w.put_bytes(b.view_bytes, vsize, pad16(vsize));
  w.put_bytes(b.prims.data(), b.prims.size() * sizeof(PackedPrim), b.prims.size() * sizeof(PackedPrim));
  w.put_bytes(b.blob.data(), b.blob.size_bytes(), b.blob.size_bytes());
  w.put_bytes(details.data(), details.size(), details.size());
  const uint64_t total = out.size();
  std::memcpy(out.data() + total_at, &total, sizeof(total));
  const uint32_t payload_crc = crc32_of(out.data() + kHeaderBytes, out.size() - kHeaderBytes);
  std::memcpy(out.data() + kCrcOffset, &payload_crc, 4);
  const uint32_t header_crc = crc32_of(out.data(), kCrcOffset + 4);
  std::memcpy(out.data() + kCrcOffset + 4, &header_crc, 4);
  return out;
}

BuiltAccel decode_structure(const std::vector<unsigned char>& bytes, const std::string& name, const Scene* scene,
                            StructureFileInfo* info_out) {
  if (bytes.size() < sizeof(kMagic) || std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)
    refuse(name, "not a cutrace structure file (no CTSTRUCT magic at its start; write one with `cutrace build`)");
  if (bytes.size() < kHeaderBytes)
    refuse(name, "truncated: " + std::to_string(bytes.size()) + " bytes, shorter than the " + std::to_string(kHeaderBytes) +
                     "-byte header");
  Reader r(bytes.data() + sizeof(kMagic));
  StructureFileInfo info;
  info.version = r.get<uint32_t>();
  if (info.version != kStructureFormatVersion)
    refuse(name, "structure format version " + std::to_string(info.version) + ", this cutrace reads version " +
                     std::to_string(kStructureFormatVersion) + " only (build the structure again with `cutrace build`)");
  uint32_t header_crc;
  std::memcpy(&header_crc, bytes.data() + kCrcOffset + 4, 4);
  if (crc32_of(bytes.data(), kCrcOffset + 4) != header_crc) refuse(name, "header checksum mismatch (the file is corrupt)");
  const uint32_t header_bytes = r.get<uint32_t>();
  const uint8_t kind = r.get<uint8_t>(), builder = r.get<uint8_t>();
  r.get<uint16_t>();
  const uint32_t vsize = r.get<uint32_t>();
  info.num_prims = r.get<uint64_t>();
  info.blob_bytes = r.get<uint64_t>();
  const uint32_t details_bytes = r.get<uint32_t>();
  const uint32_t prim_bytes = r.get<uint32_t>();
  if (header_bytes != kHeaderBytes) refuse(name, "header of " + std::to_string(header_bytes) + " bytes, expected " + std::to_string(kHeaderBytes));
  if (kind > uint8_t(AccelKind::Cwbvh)) refuse(name, "unknown structure kind " + std::to_string(kind));
  if (builder > uint8_t(BvhBuilder::Ploc)) refuse(name, "unknown BVH builder " + std::to_string(builder));
  info.kind = AccelKind(kind);
  info.builder = BvhBuilder(builder);
  if (vsize != view_size(info.kind))
    refuse(name, std::string("view of ") + std::to_string(vsize) + " bytes for a " + to_string(info.kind) + ", expected " +
                     std::to_string(view_size(info.kind)));
  if (prim_bytes != sizeof(PackedPrim))
    refuse(name, "primitive records of " + std::to_string(prim_bytes) + " bytes, expected " + std::to_string(sizeof(PackedPrim)));
  if (info.num_prims > 0xFFFFFFFFull) refuse(name, "more than 2^32 - 1 primitives (" + std::to_string(info.num_prims) + ")");
  if (info.blob_bytes % 16 != 0 || info.blob_bytes > bytes.size())
    refuse(name, "structure blob of " + std::to_string(info.blob_bytes) + " bytes does not fit the file");
  BuiltAccel b;
  b.kind = info.kind;
  b.stats.nodes = r.get<uint64_t>();
  b.stats.leaves = r.get<uint64_t>();
  b.stats.bytes = r.get<uint64_t>();
  b.stats.prim_refs = r.get<uint64_t>();
  b.stats.sah_cost = r.get<double>();
  b.stats.build_ms = r.get<double>();
  b.stats.depth = r.get<uint32_t>();
  r.get<uint32_t>();
  info.file_bytes = r.get<uint64_t>();
  const uint64_t expected = kHeaderBytes + pad16(vsize) + info.num_prims * sizeof(PackedPrim) + info.blob_bytes + details_bytes;
  if (info.file_bytes != expected) refuse(name, "header sizes add up to " + std::to_string(expected) + " bytes, it records " + std::to_string(info.file_bytes));
  if (bytes.size() < expected)
    refuse(name, "truncated: " + std::to_string(bytes.size()) + " bytes, the header says " + std::to_string(expected));
  if (bytes.size() > expected)
    refuse(name, std::to_string(bytes.size() - expected) + " bytes past the end the header gives (" + std::to_string(expected) + ")");
  uint32_t payload_crc;
  std::memcpy(&payload_crc, bytes.data() + kCrcOffset, 4);
  if (crc32_of(bytes.data() + kHeaderBytes, expected - kHeaderBytes) != payload_crc)
    refuse(name, "contents checksum mismatch (the file is corrupt)");

  const unsigned char* p = bytes.data() + kHeaderBytes;
  std::memcpy(b.view_bytes, p, vsize);
  p += pad16(vsize);
  b.prims.resize(info.num_prims);
  if (info.num_prims) std::memcpy(b.prims.data(), p, info.num_prims * sizeof(PackedPrim));
  p += info.num_prims * sizeof(PackedPrim);
  std::vector<Blob::Word> words(info.blob_bytes / 16);
  if (!words.empty()) std::memcpy(words.data(), p, info.blob_bytes);
  b.blob.append(words);
  p += info.blob_bytes;
  b.stats.details.assign(reinterpret_cast<const char*>(p), details_bytes);

  std::vector<uint8_t> seen(b.prims.size(), 0);
  for (size_t i = 0; i < b.prims.size(); ++i) {
    const PackedPrim& q = b.prims[i];
    if (q.id >= b.prims.size() || seen[q.id] || (q.kind != kPrimTriangle && q.kind != kPrimSphere))
      refuse(name, "primitive record " + std::to_string(i) + " (id " + std::to_string(q.id) +
                       ") is not one of a set of distinct ids below the primitive count");
    seen[q.id] = 1;
  }
  check_view(b, name);
  b.rebase = make_rebase_frame(b.prims);
  if (scene) check_structure_matches(b, *scene, name);
  if (info_out) *info_out = info;
  return b;
}

void check_structure_matches(const BuiltAccel& b, const Scene& scene, const std::string& name) {
  const std::vector<PackedPrim> mine = scene.packed_primitives();
  if (mine.size() != b.prims.size())
    refuse(name, "built for " + std::to_string(b.prims.size()) + " primitives, the scene has " + std::to_string(mine.size()) +
                     " (not this scene's structure)");
  for (const PackedPrim& q : b.prims)
    if (q.id >= mine.size() || std::memcmp(&q, &mine[q.id], sizeof(PackedPrim)) != 0)
      refuse(name, "primitive " + std::to_string(q.id) + " differs from the scene's (not this scene's structure)");
}

void save_structure(const std::string& path, const BuiltAccel& built, BvhBuilder builder) {
  write_file_atomic(path, encode_structure(built, builder));
}

BuiltAccel load_structure(const std::string& path, const Scene* scene, StructureFileInfo* info) {
  return decode_structure(read_file_bytes(path), path, scene, info);
}

}  // namespace cutrace
