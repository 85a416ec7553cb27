// The persistent worker pool behind parallel_for (core/parallel.h).
#include "cutrace/core/parallel.h"

#include <unistd.h>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <system_error>
#include <vector>

namespace cutrace {
namespace {

/// True on pool workers and on a caller while its job runs: parallel_for there runs inline.
thread_local bool t_in_parallel = false;

/// One parallel_for call: the chunk counter every participant takes from, and the first error.
struct Job {
  size_t n = 0, grain = 1;
  detail::ChunkFn fn = nullptr;
  void* ctx = nullptr;
  std::atomic<size_t> next{0};
  std::mutex error_mutex;
  std::exception_ptr error;

  void work() {
    try {
      for (size_t b; (b = next.fetch_add(grain, std::memory_order_relaxed)) < n;) fn(ctx, b, std::min(n, b + grain));
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
      next.store(n, std::memory_order_relaxed);  // no more chunks for anyone
    }
  }
};

void run_inline(size_t n, size_t grain, detail::ChunkFn fn, void* ctx) {
  for (size_t b = 0; b < n; b += grain) fn(ctx, b, std::min(n, b + grain));
}

class Pool {
 public:
  ~Pool() {
    {
      std::lock_guard<std::mutex> lock(m_);
      stop_ = true;
    }
    wake_.notify_all();
    for (std::thread& t : workers_) t.join();
  }

  /// Runs `job` on the caller and up to `helpers` workers; false when the pool is busy with
  /// another caller's job (the caller then runs its job inline).
  bool run(Job& job, unsigned helpers) {
    std::unique_lock<std::mutex> busy(submit_, std::try_to_lock);
    if (!busy.owns_lock()) return false;
    grow(helpers);
    helpers = std::min<unsigned>(helpers, unsigned(workers_.size()));
    {
      std::lock_guard<std::mutex> lock(m_);
      job_ = &job;
      helpers_ = helpers;
      left_ = helpers;
      ++generation_;
    }
    if (helpers) wake_.notify_all();
    t_in_parallel = true;
    job.work();
    t_in_parallel = false;
    std::unique_lock<std::mutex> lock(m_);
    done_.wait(lock, [&] { return left_ == 0; });
    job_ = nullptr;
    return true;
  }

  unsigned workers() {
    std::lock_guard<std::mutex> lock(m_);
    return unsigned(workers_.size());
  }

 private:
  /// Adds workers up to `want`; a thread that cannot be created ends the growth (never an error).
  void grow(unsigned want) {
    while (workers_.size() < want) {
      const unsigned index = unsigned(workers_.size());
      const uint64_t seen = generation_;  // stable: only run() changes it, under submit_ as here
      try {
        std::thread t([this, index, seen] { loop(index, seen); });
        std::lock_guard<std::mutex> lock(m_);
        workers_.push_back(std::move(t));
      } catch (const std::system_error&) {
        return;
      }
    }
  }

  /// A worker: sleeps until a job newer than `seen` arrives, joins it when its index is among the
  /// job's helpers. (`seen` is the generation at its creation: a job posted before the thread first
  /// runs is still joined.)
  void loop(unsigned index, uint64_t seen) {
    t_in_parallel = true;
    std::unique_lock<std::mutex> lock(m_);
    for (;;) {
      wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      if (index >= helpers_) continue;
      Job* job = job_;
      lock.unlock();
      job->work();
      lock.lock();
      if (--left_ == 0) done_.notify_one();
    }
  }

  std::mutex submit_;  // held by the caller whose job owns the pool
  std::mutex m_;
  std::condition_variable wake_, done_;
  std::vector<std::thread> workers_;
  Job* job_ = nullptr;
  unsigned helpers_ = 0, left_ = 0;
  uint64_t generation_ = 0;
  bool stop_ = false;
};

std::mutex g_pool_mutex;
std::unique_ptr<Pool> g_pool;
pid_t g_pool_pid = 0;

/// The process's pool. After fork() the parent's workers are gone in the child: the child gets a
/// pool of its own, and the inherited one is abandoned (never joined, never freed).
Pool& pool() {
  std::lock_guard<std::mutex> lock(g_pool_mutex);
  const pid_t pid = getpid();
  if (!g_pool || g_pool_pid != pid) {
    if (g_pool && g_pool_pid != pid) (void)g_pool.release();
    g_pool = std::make_unique<Pool>();
    g_pool_pid = pid;
  }
  return *g_pool;
}

}  // namespace

namespace detail {
void parallel_run(size_t n, size_t grain, unsigned threads, ChunkFn fn, void* ctx) {
  const size_t chunks = (n + grain - 1) / grain;
  const unsigned participants = unsigned(std::min<size_t>(resolve_threads(threads), chunks));
  if (participants <= 1 || t_in_parallel) return run_inline(n, grain, fn, ctx);
  Job job;
  job.n = n;
  job.grain = grain;
  job.fn = fn;
  job.ctx = ctx;
  if (!pool().run(job, participants - 1)) return run_inline(n, grain, fn, ctx);
  if (job.error) std::rethrow_exception(job.error);
}
}  // namespace detail

unsigned parallel_pool_workers() {
  {
    std::lock_guard<std::mutex> lock(g_pool_mutex);
    if (!g_pool || g_pool_pid != getpid()) return 0;
  }
  return pool().workers();
}

}  // namespace cutrace
