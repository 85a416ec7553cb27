#pragma once
// The wavefront path tracer's driver: the stages of render/wavefront.h, one wave after another, on
// an executor — the host's (renderer.cpp: parallel loops, the Tracer's host queries) or the
// device's (render_cuda.cu: one kernel per stage, the Tracer's device-pointer queries). An executor
// provides
//   template <class T> using Buffer = ...;   ex.alloc<T>(n) → Buffer<T>;  Exec::ptr(buffer) → T*
//   ex.run(n, stage)                         stage(i) for i < n
//   ex.closest(rays, n, hits), ex.any(rays, n, occluded)   the Tracer's queries
//   ex.read(counter) → value, ex.write(counter, value)
#include <cstdint>
#include <utility>

#include "cutrace/render/renderer.h"
#include "cutrace/render/wavefront.h"

namespace cutrace {

/// Bytes of memory one path of a wave takes: its state and its entries in every queue — two
/// extension queues (ray, path index, hit), the shadow queue (ray, path index, contribution,
/// occlusion flag; a hit too and three entry lists of index, ray and hit with alpha testing).
constexpr size_t wavefront_bytes_per_path(bool alpha_tested) {
  const size_t ext = sizeof(Ray) + sizeof(uint32_t) + sizeof(Hit);
  const size_t shadow = sizeof(Ray) + sizeof(uint32_t) + sizeof(Vec3f) + 1;
  const size_t list = sizeof(uint32_t) + sizeof(Ray) + sizeof(Hit);
  return sizeof(WavePath) + 2 * ext + shadow + (alpha_tested ? sizeof(Hit) + 3 * list : 0);
}

template <class Exec>
class WavefrontTracer {
 public:
  /// Queues for waves of up to `capacity` paths over the pixels of window `win`.
  WavefrontTracer(Exec& ex, const PixelParams& P, const CropWindow& win, bool aov, uint32_t capacity)
      : ex_(ex), P_(P), win_(win), aov_(aov), alpha_(P.shade.alpha_tested != 0), counters_(ex.template alloc<uint32_t>(kCounters)) {
    paths_ = ex.template alloc<WavePath>(capacity);
    for (int q = 0; q < 3; ++q) {
      rays_[q] = ex.template alloc<Ray>(capacity);
      ids_[q] = ex.template alloc<uint32_t>(capacity);
      hits_[q] = ex.template alloc<Hit>(alpha_ || q < 2 ? capacity : 0);
    }
    occluded_ = ex.template alloc<uint8_t>(capacity);
    li_ = ex.template alloc<Vec3f>(capacity);
    for (int l = 0; l < 3; ++l) {
      list_entries_[l] = ex.template alloc<uint32_t>(alpha_ ? capacity : 0);
      list_rays_[l] = ex.template alloc<Ray>(alpha_ ? capacity : 0);
      list_hits_[l] = ex.template alloc<Hit>(alpha_ ? capacity : 0);
    }
  }

  /// One wave: sample `sample` of the n pixels of the window from first_pixel on (film order: rows
  /// of the window), traced to the end of every path and added to the film.
  void run_wave(uint32_t first_pixel, uint32_t n, uint32_t sample, const FilmView& film) {
    WavePath* paths = Exec::ptr(paths_);
    int cur = 0;
    RayQueue ext = extension_queue(cur);
    ex_.write(ext.count, n);
    ex_.run(n, GenerateStage{P_, paths, ext, first_pixel, sample, win_.x0, win_.y0, win_.width()});
    uint32_t n_ext = n;
    while (n_ext > 0) {
      ext = extension_queue(cur);
      const RayQueue next = extension_queue(1 - cur);
      const RayQueue shadow = shadow_queue();
      ex_.closest(ext.rays, n_ext, ext.hits);  // extend
      if (alpha_) alpha_walk(ext, nullptr, n_ext);
      ex_.write(next.count, 0);
      ex_.write(shadow.count, 0);
      ex_.run(n_ext, ShadeStage{P_, paths, ext, next, shadow, aov_});
      const uint32_t n_shadow = ex_.read(shadow.count);
      if (n_shadow > 0) {
        ex_.any(shadow.rays, n_shadow, shadow.occluded);  // shadow
        if (alpha_) {
          const EntryList occ = entry_list(2);
          ex_.write(occ.count, 0);
          ex_.run(n_shadow, CollectOccludedStage{paths, shadow, occ});
          const uint32_t m = ex_.read(occ.count);
          if (m > 0) {
            ex_.closest(occ.rays, m, occ.hits);
            ex_.run(m, ScatterHitsStage{occ, shadow.hits});
            alpha_walk(shadow, occ.entries, m);
            ex_.run(m, OccludedFromHitsStage{shadow, occ.entries});
          }
        }
        ex_.run(n_shadow, ShadowResolveStage{paths, shadow});
      }
      n_ext = ex_.read(next.count);
      cur = 1 - cur;
    }
    ex_.run(n, AccumulateStage{film, paths});  // accumulate
  }

 private:
  // append counters: extension queues 0 and 1, the shadow queue, the alpha rounds' lists (0 and 1
  // in turn: one counter), the occluded shadow entries' list
  static constexpr int kCounters = 5;

  RayQueue extension_queue(int q) {
    RayQueue r;
    r.rays = Exec::ptr(rays_[q]);
    r.paths = Exec::ptr(ids_[q]);
    r.hits = Exec::ptr(hits_[q]);
    r.count = Exec::ptr(counters_) + q;
    return r;
  }
  RayQueue shadow_queue() {
    RayQueue r;
    r.rays = Exec::ptr(rays_[2]);
    r.paths = Exec::ptr(ids_[2]);
    r.hits = alpha_ ? Exec::ptr(hits_[2]) : nullptr;
    r.occluded = Exec::ptr(occluded_);
    r.li = Exec::ptr(li_);
    r.count = Exec::ptr(counters_) + 2;
    return r;
  }
  EntryList entry_list(int l) {
    EntryList e;
    e.entries = Exec::ptr(list_entries_[l]);
    e.rays = Exec::ptr(list_rays_[l]);
    e.hits = Exec::ptr(list_hits_[l]);
    e.count = Exec::ptr(counters_) + (l == 2 ? 4 : 3);
    return e;
  }

  /// The alpha continuation over `m` entries of q (those of `in`, or the first m when null): each
  /// round re-traces the entries whose hit alpha rejects, until none is left (alpha_skip stops at
  /// kMaxAlphaLayers).
  void alpha_walk(const RayQueue& q, const uint32_t* in, uint32_t m) {
    WavePath* paths = Exec::ptr(paths_);
    for (int layer = 0; m > 0; ++layer) {
      const EntryList out = entry_list(layer % 2);
      ex_.write(out.count, 0);
      ex_.run(m, AlphaStage{P_.shade, paths, q, in, out, layer});
      m = ex_.read(out.count);
      if (m == 0) break;
      ex_.closest(out.rays, m, out.hits);
      ex_.run(m, ScatterHitsStage{out, q.hits});
      in = out.entries;
    }
  }

  Exec& ex_;
  PixelParams P_;
  CropWindow win_;
  bool aov_, alpha_;
  typename Exec::template Buffer<uint32_t> counters_;
  typename Exec::template Buffer<WavePath> paths_;
  typename Exec::template Buffer<Ray> rays_[3];       // extension queues 0, 1; shadow queue 2
  typename Exec::template Buffer<uint32_t> ids_[3];
  typename Exec::template Buffer<Hit> hits_[3];
  typename Exec::template Buffer<uint8_t> occluded_;
  typename Exec::template Buffer<Vec3f> li_;
  typename Exec::template Buffer<uint32_t> list_entries_[3];  // alpha rounds 0/1, occluded shadow rays 2
  typename Exec::template Buffer<Ray> list_rays_[3];
  typename Exec::template Buffer<Hit> list_hits_[3];
};

}  // namespace cutrace
