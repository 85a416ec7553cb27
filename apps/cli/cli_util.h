#pragma once
// Small helpers shared by the command-line tool and the peers in bench/peers/ (header-only).
#include <algorithm>
#include <ctime>
#include <sstream>
#include <string>
#include <vector>

namespace cutrace {

/// "a,b" → {"a", "b"} (empty items dropped).
inline std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

/// The current time, "2026-12-13T02:30:00Z".
inline std::string utc_now() {
  char buf[32];
  const std::time_t t = std::time(nullptr);
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

/// CPU time this process has used so far, in milliseconds (all its threads). Beside the wall
/// time of a timed run, it shows what the run cost where other programs share the cores: on a
/// loaded machine a single-threaded run's wall time grows with the waiting, its CPU time does not.
inline double process_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) * 1e3 + double(ts.tv_nsec) * 1e-6;
}

/// Median of `v` (mean of the two middle values for an even count); v must not be empty.
inline double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace cutrace
