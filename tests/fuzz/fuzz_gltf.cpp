// libFuzzer harness: glTF 2.0, JSON (.gltf) and binary (.glb, chosen by the magic "glTF"). Buffer
// URIs resolve in the private scene folder; a decoy buffer sits just outside it (fuzz_common.h).
#include "fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string& folder = cutrace::fuzz::scene_folder();
  cutrace::fuzz::run_one(data, size, [](std::string_view bytes) {
    return cutrace::load_gltf_from_memory(bytes, "fuzz.gltf", folder);
  });
  // the same bytes with instances kept: every stored mesh must hold as a scene does
  return cutrace::fuzz::run_one(data, size, [](std::string_view bytes) {
    cutrace::LoadOptions keep;
    keep.keep_instances = true;
    cutrace::Scene s = cutrace::load_gltf_from_memory(bytes, "fuzz.gltf", folder, keep);
    for (const cutrace::Scene& m : s.meshes) cutrace::fuzz::check_scene(m);
    try {
      s.check_instances();
    } catch (const cutrace::Error&) {
      cutrace::fuzz::finding("a loader kept an instance that check_instances refuses");
    }
    return s;
  });
}
