// libFuzzer harness: cutrace's JSON scene description; its meshes are loaded from the private
// scene folder (mesh.obj, mesh.ply, mesh.gltf, see fuzz_common.h).
#include "fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string& folder = cutrace::fuzz::scene_folder();
  cutrace::fuzz::run_one(data, size, [](std::string_view bytes) {
    return cutrace::load_scene_json_from_memory(bytes, "fuzz.json", folder);
  });
  // the same bytes with instances kept: every stored mesh must hold as a scene does
  return cutrace::fuzz::run_one(data, size, [](std::string_view bytes) {
    cutrace::LoadOptions keep;
    keep.keep_instances = true;
    cutrace::Scene s = cutrace::load_scene_json_from_memory(bytes, "fuzz.json", folder, keep);
    for (const cutrace::Scene& m : s.meshes) cutrace::fuzz::check_scene(m);
    try {
      s.check_instances();
    } catch (const cutrace::Error&) {
      cutrace::fuzz::finding("a loader kept an instance that check_instances refuses");
    }
    return s;
  });
}
