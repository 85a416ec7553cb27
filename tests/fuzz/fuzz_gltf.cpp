// libFuzzer harness: glTF 2.0, JSON (.gltf) and binary (.glb, chosen by the magic "glTF"). Buffer
// URIs resolve in the private scene folder; a decoy buffer sits just outside it (fuzz_common.h).
#include "fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string& folder = cutrace::fuzz::scene_folder();
  return cutrace::fuzz::run_flat_and_instanced(data, size, [](std::string_view bytes, const cutrace::LoadOptions& opt) {
    return cutrace::load_gltf_from_memory(bytes, "fuzz.gltf", folder, opt);
  });
}
