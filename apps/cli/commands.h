#pragma once
// The subcommands of the `cutrace` tool, one source file each (render.cpp, info.cpp, bench.cpp,
// trace.cpp), and the helpers they share (commands.cpp). main.cpp only dispatches.
#include <CLI/CLI.hpp>
#include <chrono>
#include <functional>
#include <string>
#include <vector>

#include "cutrace/builders/builder.h"
#include "cutrace/trace/tracer.h"

namespace cutrace {

/// A subcommand registered on the tool: its CLI11 app (true once it was given on the command line)
/// and the function that runs it with the parsed options; run returns the exit code.
struct Command {
  CLI::App* app = nullptr;
  std::function<int()> run;
};

/// `cutrace render SCENE -o IMAGE` (render.cpp).
Command add_render_command(CLI::App& app);
/// `cutrace info SCENE` (info.cpp).
Command add_info_command(CLI::App& app);
/// `cutrace bench` (bench.cpp).
Command add_bench_command(CLI::App& app);
/// `cutrace trace SCENE --rays R -o HITS` (trace.cpp).
Command add_trace_command(CLI::App& app);

using Clock = std::chrono::steady_clock;

/// Milliseconds since t0.
double ms_since(Clock::time_point t0);
/// "a,b,c" → numbers; throws Error naming the option when the count or a number is wrong.
std::vector<float> parse_floats(const std::string& s, const char* option, size_t min_n, size_t max_n);
/// cpu, cuda, or auto (cuda when a GPU is usable).
DeviceKind resolve_device(const std::string& s);
/// A CLI11 check that the option's value is a finite number in [lo, hi] (an end excluded when
/// `open_lo` / `open_hi`): refuses NaN, infinities and, for counts, "-3" before CLI11 converts it
/// to an unsigned type (where it would wrap). CLI11 names the option in its message.
CLI::Validator number_in(double lo, double hi, bool open_lo = false, bool open_hi = false);
/// \name Ranges of the options several commands share
/// @{
inline CLI::Validator threads_range() { return number_in(0, 4096); }           ///< --threads (0 = all)
inline CLI::Validator grid_lambda_range() { return number_in(0, 1e4, true); }  ///< --grid-lambda
inline CLI::Validator image_side_range() { return number_in(1, 32768); }       ///< --width, --height
inline CLI::Validator runs_range() { return number_in(1, 1e6); }               ///< --runs
/// @}
/// Whether the structure is built from a binary BVH (so a BVH builder applies).
bool has_binary_bvh(AccelKind k);

}  // namespace cutrace
