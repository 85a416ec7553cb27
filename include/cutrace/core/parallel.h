#pragma once
// parallel_for over [0, n) on `threads` std::threads (0 = all hardware threads), in chunks of
// `grain` taken from an atomic counter so uneven work balances.
#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace cutrace {

inline unsigned resolve_threads(unsigned threads) {
  return threads ? threads : std::max(1u, std::thread::hardware_concurrency());
}

/// Calls fn(begin, end) for chunks covering [0, n). The first exception thrown by fn is rethrown.
template <class Fn>
void parallel_for(size_t n, size_t grain, unsigned threads, Fn&& fn) {
  if (n == 0) return;
  grain = std::max<size_t>(1, grain);
  const unsigned nt = static_cast<unsigned>(std::min<size_t>(resolve_threads(threads), (n + grain - 1) / grain));
  std::atomic<size_t> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto worker = [&] {
    try {
      for (size_t b; (b = next.fetch_add(grain)) < n;) fn(b, std::min(n, b + grain));
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
      next = n;
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < nt; ++t) pool.emplace_back(worker);
  worker();
  for (auto& th : pool) th.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace cutrace
