#pragma once
/// \file structure_file.h
/// Saving a built structure to a file and loading it back (host): a worker or a later run traces
/// or renders with the structure instead of building it again (`cutrace build SCENE -o FILE`,
/// `Tracer::load`). The format — a versioned header, the structure's View, its primitive records
/// and its blob, each part CRC-32 checked — is described in docs/structure_format.md.
///
/// Loading refuses, with a cutrace::Error naming the file and what is wrong, a file that is not a
/// structure file (magic), one of another format version, a truncated or oversized one, one whose
/// header or contents fail their checksum, one whose sizes do not fit together (View size of its
/// structure kind, arrays outside the blob, primitive ids not a permutation), and — when a scene
/// is given — one built from other primitives than that scene's.

#include <cstdint>
#include <string>
#include <vector>

#include "cutrace/builders/builder.h"
#include "cutrace/scene/scene.h"

namespace cutrace {

/// The format version this build writes and the only one it reads.
constexpr uint32_t kStructureFormatVersion = 1;

/// What a structure file holds besides the structure itself.
struct StructureFileInfo {
  uint32_t version = 0;
  AccelKind kind = AccelKind::Brute;
  BvhBuilder builder = BvhBuilder::Sah;  ///< the binary BVH builder it was built with
  uint64_t num_prims = 0;
  uint64_t blob_bytes = 0;
  uint64_t file_bytes = 0;
};

/// The file's bytes for `built` (built with `builder` where the kind has a binary BVH).
std::vector<unsigned char> encode_structure(const BuiltAccel& built, BvhBuilder builder);

/// Decodes and checks `bytes` (`name` labels errors, usually the path). With `scene`, the
/// structure's primitives must be exactly that scene's packed primitives (in some order).
BuiltAccel decode_structure(const std::vector<unsigned char>& bytes, const std::string& name, const Scene* scene = nullptr,
                            StructureFileInfo* info = nullptr);

/// Writes `built` to `path` atomically (core/file_io.h): a reader never sees half a file.
void save_structure(const std::string& path, const BuiltAccel& built, BvhBuilder builder);

/// Reads and checks a structure file (decode_structure). Throws cutrace::Error.
BuiltAccel load_structure(const std::string& path, const Scene* scene = nullptr, StructureFileInfo* info = nullptr);

/// Throws cutrace::Error naming `name` unless `built` holds exactly the packed primitives of
/// `scene` (each id once, every record equal to the scene's).
void check_structure_matches(const BuiltAccel& built, const Scene& scene, const std::string& name);

}  // namespace cutrace
