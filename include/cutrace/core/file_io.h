#pragma once
/// \file file_io.h
/// Whole-file reads and atomic whole-file writes (host only), the one place every reader and
/// writer of cutrace goes through.
///
/// Reads accept regular files only: a FIFO, a device (/dev/zero), a socket or a folder is refused
/// before it is opened (stat) and again after (fstat on a descriptor opened non-blocking, in case
/// the path changed in between), so a read never blocks on a pipe nor runs without end; and a read
/// takes at most the size the file reported when it was opened.
///
/// Writers go through a temporary file in the target folder and a rename, so a reader sees either
/// the old file or the complete new one, and a failed write leaves nothing behind — also when the
/// process is stopped by SIGINT or SIGTERM meanwhile, once install_temp_file_cleanup() was called.
/// Errors throw cutrace::Error naming the file.

#include <cstddef>
#include <string>
#include <vector>

namespace cutrace {

/// Every byte of the regular file `path`. Throws Error("cannot open file: <path>: <reason>"),
/// where the reason may be "not a regular file (a FIFO)" and the like.
std::string read_file_string(const std::string& path);
/// As read_file_string, as unsigned bytes.
std::vector<unsigned char> read_file_bytes(const std::string& path);

/// Throws Error("<path>: cannot write: ...") when a file `path` could not be created: its folder
/// does not exist, is not a folder, or is not writable, or `path` names a folder. For checking the
/// destination before long work whose result goes there.
void check_output_path(const std::string& path);

/// Writes `size` bytes to `path` through a temporary file in the same folder (temp_file_name) +
/// fsync + rename; the temporary file is removed on any failure.
void write_file_atomic(const std::string& path, const void* data, size_t size);
inline void write_file_atomic(const std::string& path, const std::vector<unsigned char>& bytes) {
  write_file_atomic(path, bytes.data(), bytes.size());
}

/// The name (without folder) of a temporary file for writing `file_name` in a folder whose names
/// may be `name_max` bytes long: `.<file_name>.tmp.<pid>.<counter>` when that fits, else
/// `.cutrace-<64-bit hash of file_name>.tmp.<pid>.<counter>`, so that any legal name can be written.
std::string temp_file_name(const std::string& file_name, size_t name_max);

/// Installs SIGINT and SIGTERM handlers that remove the temporary files of writes in progress,
/// then let the signal take its previous course (the default action — the process ends by the
/// signal — or the handler installed before). A signal that was ignored stays ignored. Meant for
/// programs (the CLI); idempotent.
void install_temp_file_cleanup();

/// A temporary file being written, registered for removal by the signal handlers of
/// install_temp_file_cleanup() until it is committed (renamed onto its target) or destroyed
/// (removed). At most 64 can be registered at once; further ones are still removed on errors but
/// not on signals.
class TempFile {
 public:
  /// Creates (O_EXCL) the temporary file for `target` in target's folder.
  explicit TempFile(const std::string& target);
  ~TempFile();
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;

  /// The temporary file's path.
  const std::string& path() const { return path_; }
  /// Writes all of `size` bytes; throws Error naming the target.
  void write(const void* data, size_t size);
  /// fsync, close and rename onto the target; throws Error naming the target.
  void commit();

 private:
  void discard();

  std::string target_, path_;
  int fd_ = -1;
  int slot_ = -1;         // registration for the signal handlers, -1 when none
  bool pending_ = false;  // the temporary file exists and is ours to remove
};

}  // namespace cutrace
