// The CPU query backend: query_pipeline.h over all cores, the Tracer's host API underneath.
#include <unistd.h>

#include <new>

#include "cutrace/core/error.h"
#include "query_pipeline.h"
#include "cutrace/core/parallel.h"

namespace cutrace::py {
namespace {

constexpr size_t kGrain = 4096;  // elements per work item of the cheap per-ray steps

/// Scratch lives for one query (nothing is kept between calls on the host).
class CpuExec {
 public:
  CpuExec(Tracer& tracer, const PrimTables& tables, unsigned threads)
      : tracer_(tracer), tables_(tables), threads_(threads) {}

  Ray* rays(size_t n) { return grow(rays_, n, "rays"); }
  Hit* hits(size_t n) { return grow(hits_, n, "hits"); }
  ListedHit* listed(size_t n) { return grow(listed_, n, "listed hits"); }
  const PrimTables& tables() const { return tables_; }
  Tracer& tracer() { return tracer_; }
  static bool on_device() { return false; }
  static void* stream() { return nullptr; }

  template <class F>
  void for_each(size_t n, F f) {
    parallel_for(n, kGrain, threads_, [&](size_t b, size_t e) {
      for (size_t i = b; i < e; ++i) f(i);
    });
  }
 private:
  template <class T>
  static T* grow(std::vector<T>& v, size_t n, const char* what) {
    if (v.size() < n) {
      require_host_memory(what, n * sizeof(T));
      try {
        v.resize(n);
      } catch (const std::bad_alloc&) {
        throw host_out_of_memory(what, n * sizeof(T));
      }
    }
    return v.data();
  }

  Tracer& tracer_;
  PrimTables tables_;
  unsigned threads_;
  std::vector<Ray> rays_;
  std::vector<Hit> hits_;
  std::vector<ListedHit> listed_;
};

class CpuQueries final : public QueryBackend {
 public:
  CpuQueries(Tracer& tracer, const HostTables& tables, unsigned threads)
      : tracer_(tracer), tables_(tables.view()), threads_(threads) {}

  void cast_rays(const RaysView& r, const QueryOptions& o, uint8_t* out) override {
    CpuExec ex = exec(r);
    py::cast_rays(ex, r, o, ClosestOut::at(out, r.n));
  }
  void test_occlusions(const RaysView& r, const QueryOptions& o, uint8_t* out) override {
    CpuExec ex = exec(r);
    py::test_occlusions(ex, r, o, out);
  }
  void count_intersections(const RaysView& r, const QueryOptions& o, uint8_t* out) override {
    CpuExec ex = exec(r);
    py::count_intersections(ex, r, o, reinterpret_cast<int32_t*>(out));
  }
  void list_intersections(const RaysView& r, const QueryOptions& o, uint8_t* splits,
                          const std::function<uint8_t*(size_t)>& allocate) override {
    CpuExec ex = exec(r);
    py::list_intersections(ex, r, o, reinterpret_cast<uint32_t*>(splits), allocate);
  }
  void closest_hit_raw(const Ray* rays, size_t n, bool on_device, Hit* hits, void*) override {
    if (on_device) throw Error("the scene is on the CPU; device rays need RaycastingScene(device='cuda')");
    tracer_.closest_hit(rays, n, hits);
  }

 private:
  CpuExec exec(const RaysView& r) {
    if (r.on_device) throw Error("the scene is on the CPU; device rays need RaycastingScene(device='cuda')");
    return CpuExec(tracer_, tables_, threads_);
  }

  Tracer& tracer_;
  PrimTables tables_;
  unsigned threads_;
};

}  // namespace

OutOfMemoryError host_out_of_memory(const char* what, size_t bytes) {
  const long pages = sysconf(_SC_AVPHYS_PAGES), page = sysconf(_SC_PAGESIZE);
  const uint64_t free_bytes = pages > 0 && page > 0 ? uint64_t(pages) * uint64_t(page) : 0;
  return OutOfMemoryError(std::string("host out of memory allocating ") + what, bytes, free_bytes);
}

void require_host_memory(const char* what, size_t bytes) {
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
  if (pages > 0 && page > 0 && bytes > uint64_t(pages) * uint64_t(page)) throw host_out_of_memory(what, bytes);
}

std::unique_ptr<QueryBackend> make_cpu_queries(Tracer& tracer, const HostTables& tables, unsigned threads) {
  return std::make_unique<CpuQueries>(tracer, tables, threads);
}

}  // namespace cutrace::py
