// Camera paths, shards and frame file names (frames.h).
#include "frames.h"

#include <cctype>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cutrace/core/error.h"

namespace cutrace {
namespace {

Vec3f vec3_of(const nlohmann::json& e, const char* key, const std::string& where) {
  const auto& a = e.at(key);
  if (!a.is_array() || a.size() != 3 || !a[0].is_number() || !a[1].is_number() || !a[2].is_number())
    throw Error(where + ": '" + key + "' must be three numbers");
  return Vec3f(a[0].get<float>(), a[1].get<float>(), a[2].get<float>());
}

/// A non-negative decimal integer below 2^31, or nullopt.
std::optional<uint32_t> parse_count(const std::string& s) {
  if (s.empty() || s.size() > 9 || s.find_first_not_of("0123456789") != std::string::npos) return std::nullopt;
  return uint32_t(std::stoul(s));
}

uint32_t env_number(const EnvLookup& env, const char* name) {
  const char* v = env(name);
  const auto n = v ? parse_count(v) : std::nullopt;
  if (!n) throw Error(std::string("--shard auto: ") + name + "='" + (v ? v : "") + "' is not a non-negative integer");
  return *n;
}

}  // namespace

std::vector<FrameCamera> read_cameras(const std::string& file) {
  std::ifstream in(file);
  if (!in) throw Error("cannot open file: " + file);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    throw Error(file, 0, std::string("malformed JSON: ") + e.what());
  }
  if (!j.is_array()) throw Error(file + ": expected a JSON array of camera objects");
  std::vector<FrameCamera> out;
  for (size_t i = 0; i < j.size(); ++i) {
    const std::string where = file + ": camera " + std::to_string(i);
    const auto& e = j[i];
    if (!e.is_object()) throw Error(where + ": expected an object with eye, target, vfov");
    for (const char* key : {"eye", "target", "vfov"})
      if (!e.contains(key)) throw Error(where + ": missing '" + key + "'");
    FrameCamera f;
    f.cam.eye = vec3_of(e, "eye", where);
    f.cam.target = vec3_of(e, "target", where);
    if (e.contains("up")) f.cam.up = vec3_of(e, "up", where);
    const auto& fov = e.at("vfov");
    if (!fov.is_number() || !(fov.get<float>() > 0.f && fov.get<float>() < 180.f))
      throw Error(where + ": 'vfov' must be a number in (0, 180)");
    f.cam.vfov_deg = fov.get<float>();
    if (e.contains("light")) f.light = vec3_of(e, "light", where);
    out.push_back(f);
  }
  return out;
}

Shard parse_shard(const std::string& spec, const EnvLookup& env) {
  const size_t slash = spec.find('/');
  const std::string head = spec.substr(0, slash);
  const bool has_count = slash != std::string::npos;
  uint32_t given = 0;  // the count after '/', when has_count
  if (has_count) {
    const auto n = parse_count(spec.substr(slash + 1));
    if (!n || *n == 0) throw Error("--shard '" + spec + "': the count after '/' must be a positive integer");
    given = *n;
  }
  Shard s;
  if (head != "auto") {
    const auto i = parse_count(head);
    if (!i || !has_count) throw Error("--shard '" + spec + "': expected I/N (e.g. 0/4), auto or auto/N");
    s.index = *i;
    s.count = given;
  } else if (env("SLURM_ARRAY_TASK_ID")) {
    const uint32_t id = env_number(env, "SLURM_ARRAY_TASK_ID");
    const uint32_t min = env("SLURM_ARRAY_TASK_MIN") ? env_number(env, "SLURM_ARRAY_TASK_MIN") : 0;
    if (env("SLURM_ARRAY_TASK_STEP") && env_number(env, "SLURM_ARRAY_TASK_STEP") != 1)
      throw Error("--shard auto: SLURM_ARRAY_TASK_STEP is not 1; use a contiguous array (--array=0-N) or --shard I/N");
    if (id < min) throw Error("--shard auto: SLURM_ARRAY_TASK_ID is below SLURM_ARRAY_TASK_MIN");
    s.index = id - min;
    if (env("SLURM_ARRAY_TASK_COUNT")) {
      s.count = env_number(env, "SLURM_ARRAY_TASK_COUNT");
      if (has_count && given != s.count)
        throw Error("--shard '" + spec + "': SLURM_ARRAY_TASK_COUNT is " + std::to_string(s.count));
    } else if (has_count) {
      s.count = given;
    } else {
      throw Error("--shard auto: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not; use --shard auto/N");
    }
  } else if (env("JOB_COMPLETION_INDEX")) {
    s.index = env_number(env, "JOB_COMPLETION_INDEX");
    if (has_count) s.count = given;
    else if (env("JOB_COMPLETION_COUNT")) s.count = env_number(env, "JOB_COMPLETION_COUNT");
    else if (env("CUTRACE_SHARD_COUNT")) s.count = env_number(env, "CUTRACE_SHARD_COUNT");
    else
      throw Error("--shard auto: JOB_COMPLETION_INDEX is set but not the count: use --shard auto/N (N = the Job's "
                  "completions) or set JOB_COMPLETION_COUNT or CUTRACE_SHARD_COUNT");
  } else {
    throw Error("--shard auto: neither SLURM_ARRAY_TASK_ID (SLURM array job) nor JOB_COMPLETION_INDEX (Kubernetes "
                "Indexed Job) is set; use --shard I/N");
  }
  if (s.count == 0) throw Error("--shard: the shard count is 0");
  if (s.index >= s.count)
    throw Error("--shard: index " + std::to_string(s.index) + " is not below the count " + std::to_string(s.count));
  return s;
}

std::string frame_path(const std::string& pattern, size_t frame) {
  std::string out;
  int conversions = 0;
  for (size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] != '%') {
      out += pattern[i];
      continue;
    }
    if (i + 1 < pattern.size() && pattern[i + 1] == '%') {
      out += '%';
      ++i;
      continue;
    }
    size_t k = i + 1;
    const bool zero = k < pattern.size() && pattern[k] == '0';
    size_t width = 0;
    while (k < pattern.size() && std::isdigit(static_cast<unsigned char>(pattern[k])) && width < 100)
      width = width * 10 + size_t(pattern[k++] - '0');
    if (k >= pattern.size() || pattern[k] != 'd' || width >= 100)
      throw Error("-o '" + pattern + "': only %d, %Nd and %0Nd conversions (and %%) are allowed in a frame pattern");
    std::string digits = std::to_string(frame);
    if (digits.size() < width) digits.insert(0, width - digits.size(), zero ? '0' : ' ');
    out += digits;
    ++conversions;
    i = k;
  }
  if (conversions != 1)
    throw Error("-o '" + pattern + "': a frame pattern needs exactly one %d conversion, e.g. out/frame_%05d.exr");
  return out;
}

}  // namespace cutrace
