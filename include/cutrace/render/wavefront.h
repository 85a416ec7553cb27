#pragma once
/// \file wavefront.h
/// The path tracer cut into stages over queues in memory (host and device), after Laine, Karras &
/// Aila, "Megakernels Considered Harmful: Wavefront Path Tracing on GPUs", HPG 2013 — the lecture's
/// kernel architecture applied to shading. A wave is a set of paths (one sample of a range of
/// pixels); each stage is one call per queue entry, a kernel on the GPU and a parallel loop on the
/// CPU (src/render/wavefront_driver.h runs them):
///
///   generate → [extend: closest hits of the extension queue, through the Tracer]
///            → [alpha: re-trace hits that alpha rejects]      (scenes with MASK/BLEND only)
///            → shade: path_shade (emission, NEE sample, BSDF sample, Russian roulette) appends to the
///                     shadow queue and to the next extension queue
///            → [shadow: any hits of the shadow queue, through the Tracer; alpha walk if needed]
///            → shadow_resolve: unoccluded contributions added to their paths
///            → back to extend while the extension queue is not empty, then accumulate.
///
/// Every stage calls the per-bounce functions of render/path.h the megakernel calls, and each path
/// draws its sampler dimensions in the same order, so a wave's image equals the megakernel's bit
/// for bit. Queues are compacted by an atomic counter per queue (queue_push).
///
/// Memory per path of a wave (wavefront_bytes_per_path in src/render/wavefront_driver.h): the
/// WavePath, two extension queue entries, one shadow queue entry, and with alpha testing a hit for
/// the shadow entry and three entry lists.

#include <cstdint>

#include "cutrace/render/path.h"

namespace cutrace {

/// Appends to a queue: the next free slot. On the GPU the threads of a warp that append together
/// take their slots with one atomic add (the lowest active lane adds their number and hands the base
/// out by a shuffle); on the CPU each append is one relaxed atomic add. The order of slots is not
/// deterministic, and nothing depends on it: every path's numbers are its own.
CT_HDI uint32_t queue_push(uint32_t* counter) {
#if CT_DEVICE_CODE
  const unsigned active = __activemask();
  unsigned lane;
  asm("mov.u32 %0, %%laneid;" : "=r"(lane));
  const int leader = __ffs(active) - 1;
  uint32_t base = 0;
  if (int(lane) == leader) base = atomicAdd(counter, uint32_t(__popc(active)));
  base = __shfl_sync(active, base, leader);
  return base + uint32_t(__popc(active & ((1u << lane) - 1u)));
#else
  return __atomic_fetch_add(counter, 1u, __ATOMIC_RELAXED);
#endif
}

/// One path of a wave.
struct WavePath {
  PathState st;
  PixelSampler smp{0, 0, 0};
  PathAov aov;
  uint32_t pixel = 0;  ///< film index: (y − y0) · window width + (x − x0) (the whole image: y · width + x)
};

/// A queue of rays, each for a path of the wave: rays, hits (extension queue; shadow queue of
/// alpha-tested scenes) or occlusion flags (shadow queue), the contribution of shadow rays.
struct RayQueue {
  Ray* rays = nullptr;
  uint32_t* paths = nullptr;  ///< index of each ray's path in the wave
  Hit* hits = nullptr;
  uint8_t* occluded = nullptr;
  Vec3f* li = nullptr;        ///< shadow queue: what the ray adds when not occluded
  uint32_t* count = nullptr;  ///< entries (the append counter)
};

/// A list of entries of a queue (alpha re-traces): their indices, and a contiguous batch of their
/// rays and hits for the Tracer.
struct EntryList {
  uint32_t* entries = nullptr;
  Ray* rays = nullptr;
  Hit* hits = nullptr;
  uint32_t* count = nullptr;
};

/// generate: path i of the wave is sample `sample` of film pixel first_pixel + i of the window
/// whose corner is (x0, y0) and width win_width (the whole image: 0, 0, its width); its sampler is
/// that of the pixel's index in the whole image, as the megakernel's, so a window renders its
/// pixels bit for bit as the whole image does. Its camera ray is entry i of the extension queue
/// (the queue's count is set by the caller).
struct GenerateStage {
  PixelParams P;
  WavePath* paths;
  RayQueue ext;
  uint32_t first_pixel, sample;
  uint32_t x0, y0, win_width;
  CT_HD void operator()(uint32_t i) const {
    const uint32_t w = first_pixel + i;
    const uint32_t x = x0 + w % win_width, y = y0 + w / win_width;
    WavePath& p = paths[i];
    p.st = PathState{};
    p.aov = PathAov{};
    p.pixel = w;
    p.smp = PixelSampler(P.seed, y * P.frame.width + x, sample);
    ext.rays[i] = camera_sample(P, x, y, p.smp);
    ext.paths[i] = i;
  }
};

/// alpha (scenes with alpha MASK/BLEND materials): entry `e` of `q` (entry i of `in`, or i itself
/// when `in` is null) whose hit alpha rejects at re-trace `layer` goes to `out` with its ray moved
/// past the hit (alpha_skip); the caller traces out's batch and scatters the hits back.
struct AlphaStage {
  ShadingView shade;
  WavePath* paths;
  RayQueue q;
  const uint32_t* in;
  EntryList out;
  int layer;
  CT_HD void operator()(uint32_t i) const {
    const uint32_t e = in ? in[i] : i;
    Ray r = q.rays[e];
    if (!alpha_skip(shade, r, q.hits[e], layer)) return;
    q.rays[e] = r;
    ++paths[q.paths[e]].st.rays;
    const uint32_t k = queue_push(out.count);
    out.entries[k] = e;
    out.rays[k] = r;
  }
};

/// The hits of an entry list's batch back to their queue entries.
struct ScatterHitsStage {
  EntryList list;
  Hit* hits;
  CT_HD void operator()(uint32_t i) const { hits[list.entries[i]] = list.hits[i]; }
};

/// shadow, alpha-tested scenes: the occluded entries of the shadow queue go to `out`, where their
/// closest hits are walked through the alpha test (AlphaTestedTrace::occluded does the same).
struct CollectOccludedStage {
  WavePath* paths;
  RayQueue q;
  EntryList out;
  CT_HD void operator()(uint32_t i) const {
    if (!q.occluded[i]) return;
    ++paths[q.paths[i]].st.rays;
    const uint32_t k = queue_push(out.count);
    out.entries[k] = i;
    out.rays[k] = q.rays[i];
  }
};

/// After the alpha walk of the occluded shadow entries: occluded when an opaque hit remains.
struct OccludedFromHitsStage {
  RayQueue q;
  const uint32_t* entries;
  CT_HD void operator()(uint32_t i) const {
    const uint32_t e = entries[i];
    q.occluded[e] = q.hits[e].valid() ? 1 : 0;
  }
};

/// shade: entry i of the extension queue with its closest hit — the environment on a miss, else one
/// bounce (path_shade), appending its shadow ray and its next extension ray.
struct ShadeStage {
  PixelParams P;
  WavePath* paths;
  RayQueue ext, next, shadow;
  bool aov;
  CT_HD void operator()(uint32_t i) const {
    WavePath& p = paths[ext.paths[i]];
    const Ray ray = ext.rays[i];
    const Hit hit = ext.hits[i];
    ++p.st.rays;
    if (!hit.valid()) {
      path_miss(P.lights, p.st, ray);
      return;
    }
    const PathBounce b = path_shade(P.shade, P.lights, p.st, ray, hit, p.smp, P.max_depth, aov ? &p.aov : nullptr);
    if (b.has_shadow) {
      ++p.st.rays;
      const uint32_t k = queue_push(shadow.count);
      shadow.rays[k] = b.shadow;
      shadow.paths[k] = ext.paths[i];
      shadow.li[k] = b.shadow_li;
    }
    if (b.extend) {
      const uint32_t k = queue_push(next.count);
      next.rays[k] = b.next;
      next.paths[k] = ext.paths[i];
    }
  }
};

/// shadow_resolve: an unoccluded shadow ray adds its contribution to its path (each path has at most
/// one shadow ray per bounce, so no two entries touch one path).
struct ShadowResolveStage {
  WavePath* paths;
  RayQueue shadow;
  CT_HD void operator()(uint32_t i) const {
    if (!shadow.occluded[i]) paths[shadow.paths[i]].st.radiance += shadow.li[i];
  }
};

/// accumulate: path i's radiance, AOVs and ray count into its pixel (one path per pixel in a wave).
struct AccumulateStage {
  FilmView film;
  const WavePath* paths;
  CT_HD void operator()(uint32_t i) const {
    const WavePath& p = paths[i];
    film_add(film, p.pixel, p.st.radiance, p.aov, p.st.rays);
  }
};

}  // namespace cutrace
