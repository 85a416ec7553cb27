#pragma once
/// \file file_io.h
/// Whole-file reads and atomic whole-file writes (host only). Writers go through a temporary file
/// in the target folder and a rename, so a reader sees either the old file or the complete new
/// one, and a failed write leaves nothing behind. Errors throw cutrace::Error naming the file.

#include <cstddef>
#include <string>
#include <vector>

namespace cutrace {

/// Writes `size` bytes to `path` through `<dir>/.<name>.tmp.<pid>.<counter>` + fsync + rename; the
/// temporary file is removed on any failure.
void write_file_atomic(const std::string& path, const void* data, size_t size);
inline void write_file_atomic(const std::string& path, const std::vector<unsigned char>& bytes) {
  write_file_atomic(path, bytes.data(), bytes.size());
}

/// Every byte of `path`.
std::vector<unsigned char> read_file_bytes(const std::string& path);

}  // namespace cutrace
