#pragma once
/// \file parallel.h
/// parallel_for over [0, n) on a persistent pool of worker threads (host only).
///
/// The pool (src/core/parallel.cpp) is created on first use and kept for the process: a call hands
/// its job to up to `threads - 1` sleeping workers and joins in itself; every participant takes
/// chunks of `grain` indices from one atomic counter until none are left (chunked dynamic
/// scheduling, so uneven work balances), so no thread is created per call. Rules:
/// - threads = 0 means all hardware threads; the pool grows to a larger request when it can.
/// - A thread that cannot be created is not an error: the job runs on the workers there are (at
///   worst on the calling thread alone).
/// - Nested calls (fn calling parallel_for) and calls made while another thread's job holds the
///   pool run inline on the calling thread, chunk by chunk: never a deadlock.
/// - The first exception thrown by fn stops the handing out of chunks and is rethrown to the caller
///   once every participant has left the job.
/// - A forked child process starts a fresh pool (the parent's workers do not exist there).

#include <algorithm>
#include <atomic>  // callers count with std::atomic inside their chunks; kept from the header's first form
#include <cstddef>
#include <mutex>
#include <thread>
#include <vector>
#include <type_traits>

namespace cutrace {

/// `threads`, or all hardware threads for 0.
inline unsigned resolve_threads(unsigned threads) {
  return threads ? threads : std::max(1u, std::thread::hardware_concurrency());
}

namespace detail {
/// One chunk [begin, end) of a job; `ctx` is the caller's functor.
using ChunkFn = void (*)(void* ctx, size_t begin, size_t end);
/// Runs the chunks of [0, n) on the pool and the calling thread (see the file comment).
void parallel_run(size_t n, size_t grain, unsigned threads, ChunkFn fn, void* ctx);
}  // namespace detail

/// Calls fn(begin, end) for chunks of at most `grain` indices covering [0, n), on up to `threads`
/// threads (0 = all hardware threads). The first exception thrown by fn is rethrown.
template <class Fn>
void parallel_for(size_t n, size_t grain, unsigned threads, Fn&& fn) {
  if (n == 0) return;
  grain = std::max<size_t>(1, grain);
  using F = std::remove_reference_t<Fn>;
  detail::parallel_run(n, grain, threads, [](void* ctx, size_t b, size_t e) { (*static_cast<F*>(ctx))(b, e); },
                       const_cast<void*>(static_cast<const void*>(&fn)));
}

/// Worker threads the pool holds now (for tests and reports; 0 before the first parallel call).
unsigned parallel_pool_workers();

}  // namespace cutrace
