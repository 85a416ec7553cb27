// The build without a CUDA compiler: a CUDA render fails with trace's clear error (never a CPU fallback).
#include <string>

#include "cutrace/core/error.h"
#include "render/render_setup.h"

#if !CUTRACE_HAS_CUDA
namespace cutrace {

void render_cuda(const ShadingData&, Tracer&, const PixelParams&, const RenderOptions&, uint32_t, FilmData&, RenderStats&) {
  std::string reason;
  cuda_available(&reason);
  throw Error("CUDA device requested but none is usable: " + reason);
}

}  // namespace cutrace
#endif
