#pragma once
// Camera paths and batch-scheduler shards for `cutrace render --frames CAMERAS.json --shard I/N
// -o 'out/frame_%05d.exr'` (docs/distributed.md).
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "cutrace/scene/camera.h"

namespace cutrace {

/// One frame of a camera path: a views.json entry's camera (eye, target, vfov; up defaults to
/// +y) and its optional point light.
struct FrameCamera {
  Camera cam;
  std::optional<Vec3f> light;
};

/// CAMERAS.json: a JSON array of objects with keys eye, target, vfov, optional up, optional light.
/// Throws cutrace::Error naming the file, the entry and the key.
std::vector<FrameCamera> read_cameras(const std::string& file);

/// Which frames a process renders: those with index % count == index_in_shard.
struct Shard {
  uint32_t index = 0;
  uint32_t count = 1;
  bool owns(size_t frame) const { return frame % count == index; }
};

/// Environment lookup (getenv, or a map in tests): null when unset.
using EnvLookup = std::function<const char*(const char*)>;

/// "--shard" values: "I/N" (0 ≤ I < N); "auto" — SLURM_ARRAY_TASK_ID minus SLURM_ARRAY_TASK_MIN
/// (0 when unset) of SLURM_ARRAY_TASK_COUNT, else JOB_COMPLETION_INDEX (Kubernetes Indexed Job) of
/// JOB_COMPLETION_COUNT or CUTRACE_SHARD_COUNT; "auto/N" — the same index, N given (and checked
/// against SLURM's count where there is one). Throws cutrace::Error saying what is missing or wrong.
Shard parse_shard(const std::string& spec, const EnvLookup& env);

/// `pattern` with its one printf integer conversion (%d, %5d, %05d; %% for a '%') replaced by
/// `frame`. Throws cutrace::Error for a pattern without exactly one such conversion.
std::string frame_path(const std::string& pattern, size_t frame);

}  // namespace cutrace
