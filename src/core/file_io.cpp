// Whole-file reads of regular files only, and atomic writes (temporary file in the target folder +
// rename) whose temporary files are removed on errors and, with install_temp_file_cleanup(), on
// SIGINT/SIGTERM.
#include "cutrace/core/file_io.h"

#include <fcntl.h>
#include <limits.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "cutrace/core/error.h"

namespace cutrace {
namespace {

[[noreturn]] void fail(const std::string& path, const std::string& reason) { throw Error(path + ": " + reason); }

std::string errno_text(int err = errno) { return std::strerror(err); }

/// What a file that is not a regular file is, for messages.
const char* file_kind(mode_t mode) {
  if (S_ISDIR(mode)) return "a folder";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISSOCK(mode)) return "a socket";
  return "of an unknown kind";
}

[[noreturn]] void fail_open(const std::string& path, const std::string& reason) {
  throw Error("cannot open file: " + path + ": " + reason);
}

void require_regular(const std::string& path, const struct stat& st) {
  if (!S_ISREG(st.st_mode)) fail_open(path, std::string("not a regular file (") + file_kind(st.st_mode) + ")");
}

/// Reads the regular file `path` into `out` (a std::string or a byte vector): at most the size
/// fstat reported (a file that grows meanwhile is read up to that size; one that shrinks, to its end).
template <class Buffer>
Buffer read_regular_file(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) fail_open(path, errno_text());
  require_regular(path, st);  // before open: opening a FIFO for reading blocks until a writer comes
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) fail_open(path, errno_text());
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  if (::fstat(fd, &st) != 0) fail_open(path, errno_text());
  require_regular(path, st);  // the path may have been replaced between stat and open
  Buffer data(static_cast<size_t>(st.st_size), 0);
  size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::read(fd, reinterpret_cast<char*>(data.data()) + done, data.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) fail(path, "cannot read: " + errno_text());
    if (n == 0) break;  // the file shrank while we read it
    done += static_cast<size_t>(n);
  }
  data.resize(done);
  return data;
}

/// Writes all of `size` bytes to `fd`; false (errno set) on failure.
bool write_all(int fd, const unsigned char* data, size_t size) {
  while (size > 0) {
    const ssize_t n = ::write(fd, data, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    data += n;
    size -= static_cast<size_t>(n);
  }
  return true;
}

// ---- temporary files removed on SIGINT/SIGTERM. The handler may only use async-signal-safe calls
// (unlink, sigaction, raise) and lock-free atomics: the paths live in fixed slots.

constexpr int kTempSlots = 64;
enum SlotState : int { kFree = 0, kFilling = 1, kRegistered = 2 };
std::atomic<int> g_slot_state[kTempSlots];
char g_slot_path[kTempSlots][PATH_MAX];
constexpr int kSignals[] = {SIGINT, SIGTERM};
struct sigaction g_previous[2];
std::atomic<bool> g_installed{false};

int register_temp(const std::string& path) {
  if (path.size() >= PATH_MAX) return -1;
  for (int s = 0; s < kTempSlots; ++s) {
    int expected = kFree;
    if (!g_slot_state[s].compare_exchange_strong(expected, kFilling)) continue;
    std::memcpy(g_slot_path[s], path.c_str(), path.size() + 1);
    g_slot_state[s].store(kRegistered, std::memory_order_release);
    return s;
  }
  return -1;
}

void unregister_temp(int slot) {
  if (slot >= 0) g_slot_state[slot].store(kFree, std::memory_order_release);
}

extern "C" void remove_temp_files_on_signal(int sig, siginfo_t* info, void* context) {
  const int saved_errno = errno;
  for (int s = 0; s < kTempSlots; ++s)
    if (g_slot_state[s].load(std::memory_order_acquire) == kRegistered) ::unlink(g_slot_path[s]);
  const struct sigaction& prev = g_previous[sig == SIGINT ? 0 : 1];
  if (prev.sa_flags & SA_SIGINFO) {
    prev.sa_sigaction(sig, info, context);
  } else if (prev.sa_handler != SIG_DFL && prev.sa_handler != SIG_IGN) {
    prev.sa_handler(sig);
  } else {  // the default action: end the process by the same signal
    ::sigaction(sig, &prev, nullptr);
    ::raise(sig);
  }
  errno = saved_errno;
}

uint64_t fnv1a(const std::string& s) {  // Fowler–Noll–Vo FNV-1a, 64 bits
  uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char c : s) h = (h ^ c) * 0x100000001b3ull;
  return h;
}

}  // namespace

std::string read_file_string(const std::string& path) { return read_regular_file<std::string>(path); }
std::vector<unsigned char> read_file_bytes(const std::string& path) {
  return read_regular_file<std::vector<unsigned char>>(path);
}

void check_output_path(const std::string& path) {
  const std::filesystem::path target(path);
  const std::filesystem::path dir = target.has_parent_path() ? target.parent_path() : ".";
  struct stat st {};
  if (::stat(dir.c_str(), &st) != 0) fail(path, "cannot write: folder " + dir.string() + ": " + errno_text());
  if (!S_ISDIR(st.st_mode)) fail(path, "cannot write: " + dir.string() + " is not a folder");
  if (::access(dir.c_str(), W_OK | X_OK) != 0) fail(path, "cannot write in folder " + dir.string() + ": " + errno_text());
  if (::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) fail(path, "cannot write: it is a folder");
  if (target.filename().empty()) fail(path, "cannot write: no file name");
}

std::string temp_file_name(const std::string& file_name, size_t name_max) {
  static std::atomic<uint64_t> counter{0};
  const std::string tail = ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
  if (1 + file_name.size() + tail.size() <= name_max) return "." + file_name + tail;
  char hash[17];
  std::snprintf(hash, sizeof hash, "%016llx", static_cast<unsigned long long>(fnv1a(file_name)));
  return ".cutrace-" + std::string(hash) + tail;
}

void install_temp_file_cleanup() {
  if (g_installed.exchange(true)) return;
  for (int k = 0; k < 2; ++k) {
    struct sigaction prev {};
    ::sigaction(kSignals[k], nullptr, &prev);
    g_previous[k] = prev;
    if (!(prev.sa_flags & SA_SIGINFO) && prev.sa_handler == SIG_IGN) continue;  // e.g. under nohup
    struct sigaction sa {};
    sa.sa_sigaction = &remove_temp_files_on_signal;
    sa.sa_flags = SA_SIGINFO | SA_RESTART;
    sigemptyset(&sa.sa_mask);
    ::sigaction(kSignals[k], &sa, nullptr);
  }
}

TempFile::TempFile(const std::string& target) : target_(target) {
  const std::filesystem::path t(target);
  const std::filesystem::path dir = t.has_parent_path() ? t.parent_path() : ".";
  const long name_max = ::pathconf(dir.c_str(), _PC_NAME_MAX);
  path_ = (dir / temp_file_name(t.filename().string(), name_max > 0 ? size_t(name_max) : size_t(NAME_MAX))).string();
  slot_ = register_temp(path_);  // before the file exists: a signal right after open still removes it
  fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
  if (fd_ < 0) {
    const std::string reason = errno_text();
    unregister_temp(slot_);
    fail(target_, "cannot create temporary file " + path_ + ": " + reason);
  }
  pending_ = true;
}

TempFile::~TempFile() { discard(); }

void TempFile::discard() {
  if (fd_ >= 0) ::close(fd_);
  if (pending_) ::unlink(path_.c_str());
  unregister_temp(slot_);
  fd_ = -1;
  slot_ = -1;
  pending_ = false;
}

void TempFile::write(const void* data, size_t size) {
  if (!write_all(fd_, static_cast<const unsigned char*>(data), size)) {
    const std::string reason = errno_text();
    discard();
    fail(target_, "cannot write " + path_ + ": " + reason);
  }
}

void TempFile::commit() {
  const bool synced = ::fsync(fd_) == 0;
  const std::string sync_error = synced ? std::string() : errno_text();
  const bool closed = ::close(fd_) == 0;
  const std::string close_error = closed ? std::string() : errno_text();
  fd_ = -1;
  if (!synced || !closed) {
    discard();
    fail(target_, "cannot write " + path_ + ": " + (synced ? close_error : sync_error));
  }
  if (std::rename(path_.c_str(), target_.c_str()) != 0) {
    const std::string reason = errno_text();
    discard();
    fail(target_, "cannot rename " + path_ + " to it: " + reason);
  }
  pending_ = false;
  unregister_temp(slot_);
  slot_ = -1;
}

void write_file_atomic(const std::string& path, const void* data, size_t size) {
  TempFile tmp(path);
  tmp.write(data, size);
  tmp.commit();
}

}  // namespace cutrace
