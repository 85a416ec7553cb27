// libFuzzer harness: Wavefront OBJ (+ the MTL files of the scene folder, see fuzz_common.h).
#include "fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string& folder = cutrace::fuzz::scene_folder();
  return cutrace::fuzz::run_one(data, size, [](std::string_view bytes) {
    return cutrace::load_obj_from_memory(bytes, "fuzz.obj", folder);
  });
}
