#pragma once
/// \file test_util.h
/// Where the tests find their inputs: the small meshes of tests/data (always there) and the team's
/// shared scenes (../shared/scenes beside the checkout, or $CUTRACE_SCENES), which a fresh clone may
/// not have. A test that needs a shared scene starts with CUTRACE_REQUIRE_SCENE(rel) and is skipped,
/// with the path it looked for, when the scene is missing — never failed with "cannot open file".
#include <gtest/gtest.h>

#include <string>

namespace cutrace::test {

/// Folder with the team's shared scenes: $CUTRACE_SCENES, else ../shared/scenes beside the checkout.
std::string scenes_dir();
/// `rel` inside scenes_dir().
std::string scene_path(const std::string& rel);
/// Whether the shared scene `rel` (a file or a folder) exists.
bool have_scene(const std::string& rel);
/// Whether a test case name is a shared scene file ("teapot.ply", "cornell_box/x.obj": a scene file
/// extension) rather than a made-up case ("sphere-far") or a file of tests/data ("data:…").
bool names_shared_scene(const std::string& name);
/// `rel` inside tests/data (the small meshes, loader and render references kept in the repository).
std::string data_path(const std::string& rel);

}  // namespace cutrace::test

/// Skips the current test, naming the missing path, unless the shared scene `rel` exists.
#define CUTRACE_REQUIRE_SCENE(rel)                                                                   \
  do {                                                                                               \
    if (!::cutrace::test::have_scene(rel))                                                           \
      GTEST_SKIP() << "shared scene not found: " << ::cutrace::test::scene_path(rel)                 \
                   << " (set CUTRACE_SCENES to the scenes folder)";                                  \
  } while (0)

/// CUTRACE_REQUIRE_SCENE(name) when `name` names a shared scene file (names_shared_scene); nothing
/// for made-up cases. For parameterised tests over both kinds.
#define CUTRACE_REQUIRE_SCENE_IF_SHARED(name)                                                        \
  do {                                                                                               \
    if (::cutrace::test::names_shared_scene(name)) CUTRACE_REQUIRE_SCENE(name);                      \
  } while (0)
