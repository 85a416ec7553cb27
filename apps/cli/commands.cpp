// Helpers shared by the subcommands of the `cutrace` tool.
#include "commands.h"
#include "cutrace/accel/structures.h"

#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

#include "cutrace/core/error.h"

namespace cutrace {

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

std::vector<float> parse_floats(const std::string& s, const char* option, size_t min_n, size_t max_n) {
  std::vector<float> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      size_t used = 0;
      out.push_back(std::stof(item, &used));
      if (used != item.size() || !std::isfinite(out.back())) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw Error(std::string(option) + ": '" + item + "' is not a finite number");
    }
  }
  if (out.size() < min_n || out.size() > max_n)
    throw Error(std::string(option) + ": expected " + std::to_string(min_n) +
                (max_n != min_n ? " to " + std::to_string(max_n) : std::string()) + " comma-separated numbers, got '" + s + "'");
  return out;
}

CLI::Validator number_in(double lo, double hi, bool open_lo, bool open_hi) {
  char range[96];
  std::snprintf(range, sizeof range, "%c%.9g, %.9g%c", open_lo ? '(' : '[', lo, hi, open_hi ? ')' : ']');
  const std::string text = range;
  return CLI::Validator(
      [=](std::string& value) -> std::string {
        double v = 0.0;
        try {
          size_t used = 0;
          v = std::stod(value, &used);
          if (used != value.size()) return "'" + value + "' is not a number";
        } catch (const std::exception&) {
          return "'" + value + "' is not a number";
        }
        if (!std::isfinite(v) || v < lo || v > hi || (open_lo && v == lo) || (open_hi && v == hi))
          return "'" + value + "' is outside " + text;
        return std::string();
      },
      "in " + text);
}

DeviceKind resolve_device(const std::string& s) {
  if (s == "auto") return cuda_available() ? DeviceKind::Cuda : DeviceKind::Cpu;
  return parse_device(s);
}

DeviceKind resolve_device(const std::string& s, int* index) {
  *index = 0;
  const DeviceKind d = s == "auto" ? resolve_device(s) : parse_device(s, index);
  check_device(d, *index);
  return d;
}

bool has_binary_bvh(AccelKind k) { return structure_info(k).binary_bvh; }

}  // namespace cutrace
