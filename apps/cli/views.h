#pragma once
// The standard benchmark views (views.json beside the shared scenes): camera, light, AO radius.
#include <string>
#include <vector>

#include "cutrace/scene/camera.h"

namespace cutrace {

struct View {
  std::string name, mesh;
  Camera cam;
  Vec3f light;
  float ao_radius = 1.f;
};

/// Every view in `file` (keys starting with '_' are comments); throws cutrace::Error naming the file.
std::vector<View> read_views(const std::string& file);
/// The view called `name`; throws cutrace::Error when there is none.
View find_view(const std::string& file, const std::string& name);

}  // namespace cutrace
