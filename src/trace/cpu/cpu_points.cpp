// The point-query engine on the host: point_query.h / winding_number.h over all cores.
#include <chrono>

#include "cutrace/core/error.h"
#include "cutrace/core/parallel.h"
#include "trace/point_engine.h"

namespace cutrace {
namespace {

constexpr size_t kPointGrain = 256;

class CpuPointEngine final : public PointEngine {
 public:
  CpuPointEngine(PointData d, unsigned threads) : d_(std::move(d)), threads_(threads) {}

  void closest(const Vec3f* p, size_t n, PointHit* out, bool on_device, void*, TraceTiming& t) override {
    const BvhView view = d_.bvh.view_as<BvhView>(d_.bvh.blob.data());
    const PackedPrim* prims = d_.bvh.prims.data();
    run(on_device, n, t, [&](size_t i) {
      PointHit h;
      bvh_closest_point(view, prims, p[i], h);
      out[i] = h;
    });
  }
  void winding(const Vec3f* p, size_t n, float* out, float beta, bool on_device, void*, TraceTiming& t) override {
    const BvhView view = d_.bvh.view_as<BvhView>(d_.bvh.blob.data());
    const PackedPrim* prims = d_.bvh.prims.data();
    const WindingNode* wn = d_.winding.data();
    run(on_device, n, t, [&](size_t i) { out[i] = bvh_winding_number(view, wn, prims, p[i], beta); });
  }
  size_t bytes() const override {
    return d_.bvh.blob.size_bytes() + d_.bvh.prims.size() * sizeof(PackedPrim) + d_.winding.size() * sizeof(WindingNode);
  }

 private:
  template <class F>
  void run(bool on_device, size_t n, TraceTiming& t, F f) {
    if (on_device) throw Error("the CPU backend takes host arrays; the *_device queries need the CUDA backend");
    const auto t0 = std::chrono::steady_clock::now();
    parallel_for(n, kPointGrain, threads_, [&](size_t b, size_t e) {
      for (size_t i = b; i < e; ++i) f(i);
    });
    t.trace_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  }

  PointData d_;
  unsigned threads_;
};

}  // namespace

std::unique_ptr<PointEngine> make_cpu_point_engine(PointData data, unsigned threads) {
  return std::make_unique<CpuPointEngine>(std::move(data), threads);
}

}  // namespace cutrace
