// The worker pool behind parallel_for: coverage, balance, nesting, exceptions, concurrency.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <stdexcept>
#include <thread>
#include <vector>

#include "cutrace/core/parallel.h"

namespace cutrace {
namespace {

/// Every index of [0, n) is visited exactly once, in chunks of at most `grain`.
void expect_covers(size_t n, size_t grain, unsigned threads) {
  std::vector<std::atomic<int>> seen(n);
  std::atomic<size_t> chunks{0};
  parallel_for(n, grain, threads, [&](size_t b, size_t e) {
    ASSERT_LT(b, e);
    ASSERT_LE(e - b, std::max<size_t>(grain, 1));
    for (size_t i = b; i < e; ++i) ++seen[i];
    ++chunks;
  });
  for (size_t i = 0; i < n; ++i) ASSERT_EQ(seen[i].load(), 1) << "index " << i << " of " << n;
  EXPECT_EQ(chunks.load(), n ? (n + std::max<size_t>(grain, 1) - 1) / std::max<size_t>(grain, 1) : 0);
}

TEST(Parallel, CoversEveryIndexOnce) {
  for (unsigned threads : {0u, 1u, 2u, 3u, 8u})
    for (size_t n : {size_t(0), size_t(1), size_t(7), size_t(64), size_t(1000), size_t(100003)})
      for (size_t grain : {size_t(0), size_t(1), size_t(13), size_t(4096)}) expect_covers(n, grain, threads);
}

TEST(Parallel, WorkersPersistAcrossCalls) {
  parallel_for(1000, 1, 4, [](size_t, size_t) {});
  const unsigned workers = parallel_pool_workers();
  EXPECT_GE(workers, 1u);  // three asked for; fewer only where threads cannot be created
  EXPECT_LE(workers, 8u);  // earlier tests asked for at most 8 threads
  for (int k = 0; k < 200; ++k) parallel_for(100, 1, 4, [](size_t, size_t) {});
  EXPECT_EQ(parallel_pool_workers(), workers);
}

TEST(Parallel, UsesSeveralThreads) {
  // each chunk waits until a second thread has joined (bounded), so one thread alone cannot pass
  std::atomic<int> inside{0}, max_inside{0};
  parallel_for(4, 1, 2, [&](size_t, size_t) {
    const int now = ++inside;
    int m = max_inside.load();
    while (now > m && !max_inside.compare_exchange_weak(m, now)) {}
    for (int spin = 0; spin < 2000 && max_inside.load() < 2; ++spin) std::this_thread::sleep_for(std::chrono::microseconds(100));
    --inside;
  });
  if (parallel_pool_workers() == 0) GTEST_SKIP() << "no worker thread could be created";
  EXPECT_EQ(max_inside.load(), 2);
}

TEST(Parallel, NestedCallsRunInline) {
  std::atomic<size_t> total{0};
  parallel_for(16, 1, 0, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      const auto outer = std::this_thread::get_id();
      parallel_for(100, 7, 0, [&](size_t ib, size_t ie) {
        EXPECT_EQ(std::this_thread::get_id(), outer);
        total += ie - ib;
      });
    }
  });
  EXPECT_EQ(total.load(), 1600u);
}

TEST(Parallel, FirstExceptionIsRethrownAndPoolStaysUsable) {
  for (unsigned threads : {1u, 2u, 4u}) {
    std::atomic<size_t> after{0};
    EXPECT_THROW(parallel_for(10000, 1, threads,
                              [&](size_t b, size_t) {
                                if (b == 17) throw std::runtime_error("chunk 17");
                                if (b > 5000) ++after;
                              }),
                 std::runtime_error);
    EXPECT_LT(after.load(), 4999u);  // the error stopped the handing out of chunks
    expect_covers(5000, 3, threads);
  }
}

TEST(Parallel, ConcurrentCallersAllFinish) {
  // callers on separate threads: one owns the pool, the others run inline; all complete
  std::vector<std::thread> callers;
  std::atomic<size_t> total{0};
  for (int c = 0; c < 4; ++c)
    callers.emplace_back([&] {
      for (int k = 0; k < 50; ++k)
        parallel_for(1000, 10, 0, [&](size_t b, size_t e) { total += e - b; });
    });
  for (std::thread& t : callers) t.join();
  EXPECT_EQ(total.load(), 4u * 50u * 1000u);
}

}  // namespace
}  // namespace cutrace
