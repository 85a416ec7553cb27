// The multi-hit queries on the host: src/trace/walk.h over all cores, the backend's host
// closest-hit query underneath.
#include <unistd.h>

#include <atomic>
#include <new>

#include "cutrace/core/error.h"
#include "cutrace/core/parallel.h"
#include "trace/backend.h"
#include "trace/walk.h"

namespace cutrace {
namespace {

constexpr size_t kGrain = 4096;  // elements per work item of the cheap per-ray steps

/// The executor of walk.h on the host over a flat or a two-level scene (FlatWalk, InstancedWalk).
/// Scratch lives as long as the walker (it only grows).
template <class Walk>
class HostExec {
 public:
  using Faces = typename Walk::Faces;
  using Refine = typename Walk::Refine;
  HostExec(Backend& b, Faces faces, unsigned threads) : backend_(b), faces_(faces), threads_(threads) {}

  /// Where the queries of the next call add their time.
  void time_into(TraceTiming& t) {
    t.trace_ms = 0.0;
    timing_ = &t;
  }

  Ray* rays(size_t n) { return grow(rays_, n); }
  Hit* hits(size_t n) { return grow(hits_, n); }
  Hit* best(size_t n) { return grow(best_, n); }
  uint32_t* counts(size_t n) { return grow(counts_, n); }
  Faces faces() const { return faces_; }
  const Refine* refine() {
    refine_ = Walk::refine(backend_);
    return backend_.refine_t ? &refine_ : nullptr;
  }

  void closest(const Ray* rays, size_t n, Hit* hits) {
    TraceTiming t;
    const QueryScope inner(backend_, false, true);  // unrefined, flattened ids
    backend_.closest_hit(rays, n, hits, nullptr, t);
    timing_->trace_ms += t.trace_ms;
  }
  template <class F>
  void for_each(size_t n, F f) {
    parallel_for(n, kGrain, threads_, [&](size_t b, size_t e) {
      for (size_t i = b; i < e; ++i) f(i);
    });
  }
  template <class F>
  bool any_of(size_t n, F f) {
    std::atomic<bool> any{false};
    parallel_for(n, kGrain, threads_, [&](size_t b, size_t e) {
      bool a = false;
      for (size_t i = b; i < e; ++i) a |= f(i);
      if (a) any.store(true, std::memory_order_relaxed);
    });
    return any.load();
  }
  uint64_t exclusive_scan(const uint32_t* in, size_t m, uint32_t* out) {
    uint64_t sum = 0;
    for (size_t j = 0; j < m; ++j) {
      out[j] = uint32_t(sum);
      sum += in[j];
    }
    return sum;
  }

 private:
  template <class T>
  static T* grow(std::vector<T>& v, size_t n) {
    if (v.size() < n) {
      try {
        v.resize(n);
      } catch (const std::bad_alloc&) {
        const long pages = sysconf(_SC_AVPHYS_PAGES), page = sysconf(_SC_PAGESIZE);
        throw OutOfMemoryError("host out of memory for the scratch of a multi-hit query", n * sizeof(T),
                               pages > 0 && page > 0 ? uint64_t(pages) * uint64_t(page) : 0);
      }
    }
    return v.data();
  }

  Backend& backend_;
  Faces faces_;
  Refine refine_;
  unsigned threads_;
  TraceTiming* timing_ = nullptr;
  std::vector<Ray> rays_;
  std::vector<Hit> hits_, best_;
  std::vector<uint32_t> counts_;
};

template <class Walk>
class HostWalker final : public Walker {
 public:
  HostWalker(Backend& b, typename Walk::Faces faces, unsigned threads) : exec_(b, faces, threads) {}

  void closest(const WalkCall& c, Hit* out, TraceTiming& t) override { walk::closest_culled(exec(c, t), c.rays, c.n, out); }
  void any(const WalkCall& c, uint8_t* out, TraceTiming& t) override { walk::any_culled(exec(c, t), c.rays, c.n, out); }
  void count(const WalkCall& c, uint32_t* out, TraceTiming& t) override { walk::count(exec(c, t), c.rays, c.n, c.cull, out); }
  void list(const WalkCall& c, uint32_t* splits, const std::function<ListedHit*(size_t)>& allocate, TraceTiming& t) override {
    walk::list(exec(c, t), c.rays, c.n, c.cull, splits, allocate);
  }

 private:
  HostExec<Walk>& exec(const WalkCall& c, TraceTiming& t) {
    if (c.on_device) throw Error("the CPU backend takes host arrays; the *_device queries need the CUDA backend");
    exec_.time_into(t);
    return exec_;
  }

  HostExec<Walk> exec_;
};

}  // namespace

std::unique_ptr<Walker> make_host_walker(Backend& backend, const FaceTable& faces, unsigned threads) {
  return std::make_unique<HostWalker<FlatWalk>>(backend, faces.view(), threads);
}
std::unique_ptr<Walker> make_instanced_host_walker(Backend& backend, unsigned threads) {
  return std::make_unique<HostWalker<InstancedWalk>>(backend, backend.instanced_surfaces(), threads);
}

}  // namespace cutrace
