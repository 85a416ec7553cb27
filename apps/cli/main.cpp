// cutrace — the command-line front end: render | info | bench | trace. Each command lives in its own
// file (render.cpp, info.cpp, bench.cpp, trace.cpp); this file parses and dispatches, and maps
// errors to exit codes (1 bad input, 2 bad command line, 3 out of memory).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <new>
#include <string>

#include "commands.h"
#include "cutrace/core/error.h"
#include "cutrace/core/file_io.h"

int main(int argc, char** argv) {
  using namespace cutrace;
  CLI::App app{"cutrace — a ray tracing engine for CPUs and CUDA GPUs"};
  app.name("cutrace");
  app.require_subcommand(1);
  app.set_version_flag("--version", "cutrace 0.1.0");
  app.failure_message([](const CLI::App*, const CLI::Error& e) {
    return std::string("cutrace: error: ") + e.what() + "\nRun with --help for more information.\n";
  });
  const Command commands[] = {add_render_command(app), add_info_command(app), add_bench_command(app), add_trace_command(app)};
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }
  install_temp_file_cleanup();  // SIGINT/SIGTERM while an output is written leave no temporary file
  try {
    for (const Command& c : commands)
      if (*c.app) return c.run();
    return 2;  // unreachable: require_subcommand(1)
  } catch (const OutOfMemoryError& e) {
    std::fprintf(stderr, "cutrace: error: %s\n", e.what());
    return 3;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "cutrace: error: out of host memory (an allocation failed; nothing was written)\n");
    return 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cutrace: error: %s\n", e.what());
    return 1;
  }
}
