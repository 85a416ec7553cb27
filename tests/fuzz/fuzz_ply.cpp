// libFuzzer harness: PLY, ASCII and binary.
#include "fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return cutrace::fuzz::run_one(data, size,
                                [](std::string_view bytes) { return cutrace::load_ply_from_memory(bytes, "fuzz.ply"); });
}
