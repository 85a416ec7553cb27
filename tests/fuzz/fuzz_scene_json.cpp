// libFuzzer harness: cutrace's JSON scene description; its meshes are loaded from the private
// scene folder (mesh.obj, mesh.ply, mesh.gltf, see fuzz_common.h).
#include "fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string& folder = cutrace::fuzz::scene_folder();
  return cutrace::fuzz::run_flat_and_instanced(data, size, [](std::string_view bytes, const cutrace::LoadOptions& opt) {
    return cutrace::load_scene_json_from_memory(bytes, "fuzz.json", folder, opt);
  });
}
