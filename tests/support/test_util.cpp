#include "test_util.h"

#include <cstdlib>
#include <filesystem>

namespace cutrace::test {

std::string scenes_dir() {
  if (const char* env = std::getenv("CUTRACE_SCENES")) return env;
  return CUTRACE_SCENES_DEFAULT;
}
std::string scene_path(const std::string& rel) { return scenes_dir() + "/" + rel; }
bool have_scene(const std::string& rel) { return std::filesystem::exists(scene_path(rel)); }
bool names_shared_scene(const std::string& name) {
  if (name.rfind("data:", 0) == 0) return false;
  const std::string ext = std::filesystem::path(name).extension().string();
  for (const char* e : {".ply", ".obj", ".gltf", ".glb", ".json"})
    if (ext == e) return true;
  return false;
}
std::string data_path(const std::string& rel) { return std::string(CUTRACE_TEST_DATA) + "/" + rel; }

}  // namespace cutrace::test
