#pragma once
// Shared by the loader fuzz harnesses (docs/fuzzing.md): a private scene folder for the files that
// inputs may reference, the checks every successfully loaded scene must pass, and the one rule of
// every harness: a loader either returns a consistent Scene or throws cutrace::Error. Anything
// else (another exception, a sanitizer report, a failed check) is a finding.
#include <stdlib.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "cutrace/core/error.h"
#include "cutrace/scene/loaders.h"

namespace cutrace::fuzz {

namespace fs = std::filesystem;

/// Every coordinate of the decoy buffer outside the scene folder: a vertex with it means a file
/// outside the folder was read.
constexpr float kOutsideMarker = -7654.321f;

/// Writes `content` to `path` (binary).
inline void write_file(const fs::path& path, std::string_view content) {
  std::ofstream out(path, std::ios::binary);
  out.write(content.data(), static_cast<std::streamsize>(content.size()));
  if (!out) {
    std::fprintf(stderr, "fuzz: cannot write %s\n", path.c_str());
    std::abort();
  }
}

/// Little-endian bytes of the floats in `v`.
inline std::string float_bytes(std::initializer_list<float> v) {
  std::string s;
  for (float f : v) {
    char b[4];
    std::memcpy(b, &f, 4);
    s.append(b, 4);
  }
  return s;
}

/// The folder inputs are loaded "from": a fresh private temporary folder (removed at exit)
/// holding small files that inputs may reference: fuzz.mtl, mesh.obj, mesh.ply, mesh.gltf,
/// mesh.bin (36 bytes: one triangle), plus every regular file of $CUTRACE_FUZZ_ASSETS (the seed
/// generator puts the MTL and .bin files of the seeds there). Its parent holds decoy.bin, three
/// vertices of kOutsideMarker, which no glTF buffer URI may reach. (JSON scenes may name meshes
/// anywhere, docs/scene_format.md, but no mesh file lies beside the decoy.)
inline const std::string& scene_folder() {
  static const std::string folder = [] {
    std::string tmpl = (fs::temp_directory_path() / "cutrace-fuzz-XXXXXX").string();
    if (!::mkdtemp(tmpl.data())) {
      std::perror("fuzz: mkdtemp");
      std::abort();
    }
    static const fs::path root = tmpl;  // static: removed by the atexit handler below
    std::atexit([] {
      std::error_code ec;
      fs::remove_all(root, ec);
    });
    const fs::path scene = root / "scene";
    fs::create_directory(scene);
    const float m = kOutsideMarker;
    write_file(root / "decoy.bin", float_bytes({m, m, m, m, m, m, m, m, m}));
    write_file(scene / "fuzz.mtl", "newmtl red\nKd 1 0 0\nnewmtl mirror\nKs 0.9\nillum 3\nnewmtl glass\nNi 1.5\nillum 7\n");
    write_file(scene / "mesh.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n");
    write_file(scene / "mesh.ply",
               "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
               "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
    write_file(scene / "mesh.bin", float_bytes({0, 0, 0, 1, 0, 0, 0, 1, 0}));
    write_file(scene / "mesh.gltf",
               R"({"asset":{"version":"2.0"},"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],)"
               R"("meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],)"
               R"("accessors":[{"bufferView":0,"componentType":5126,"type":"VEC3","count":3}],)"
               R"("bufferViews":[{"buffer":0,"byteLength":36}],"buffers":[{"uri":"mesh.bin","byteLength":36}]})");
    if (const char* assets = std::getenv("CUTRACE_FUZZ_ASSETS")) {
      std::error_code ec;
      for (const auto& entry : fs::directory_iterator(assets, ec)) {
        if (entry.is_regular_file(ec) && entry.file_size(ec) <= (1u << 20))
          fs::copy_file(entry.path(), scene / entry.path().filename(), fs::copy_options::overwrite_existing, ec);
      }
    }
    return scene.string();
  }();
  return folder;
}

/// A finding that no sanitizer reports: print it and abort, so libFuzzer saves the input.
[[noreturn]] inline void finding(const char* what) {
  std::fprintf(stderr, "fuzz: %s\n", what);
  std::abort();
}

/// What every scene a loader returns must satisfy.
inline void check_scene(const Scene& s) {
  const size_t tris = s.tri_material.size();
  if (s.indices.size() != 3 * tris) finding("indices.size() != 3 * tri_material.size()");
  if (!s.normals.empty() && s.normals.size() != s.indices.size()) finding("normals.size() != indices.size()");
  if (s.sphere_material.size() != s.spheres.size()) finding("sphere_material.size() != spheres.size()");
  if (s.material_names.size() != s.materials.size()) finding("material_names.size() != materials.size()");
  for (uint32_t i : s.indices)
    if (i >= s.positions.size()) finding("triangle index out of range");
  for (uint32_t m : s.tri_material)
    if (m >= s.materials.size()) finding("triangle material out of range");
  for (uint32_t m : s.sphere_material)
    if (m >= s.materials.size()) finding("sphere material out of range");
  for (const Vec3f& p : s.positions) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) finding("non-finite vertex kept");
    if (p.x == kOutsideMarker && p.y == kOutsideMarker && p.z == kOutsideMarker)
      finding("a file outside the scene folder was read");
  }
}

/// Runs one load: a returned scene must pass check_scene; cutrace::Error is the expected way to
/// reject an input; any other exception escapes to libFuzzer, which reports it as a crash.
/// With $CUTRACE_FUZZ_VERBOSE set, the outcome of every input is printed (for checking seeds).
template <typename Load>
int run_one(const uint8_t* data, size_t size, Load&& load) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  static const bool verbose = std::getenv("CUTRACE_FUZZ_VERBOSE") != nullptr;
  try {
    const Scene scene = load(bytes);
    check_scene(scene);
    if (verbose) std::fprintf(stderr, "fuzz: loaded %u triangles, %u spheres\n", scene.num_triangles(), scene.num_spheres());
  } catch (const Error& e) {
    if (verbose) std::fprintf(stderr, "fuzz: rejected: %s\n", e.what());
  }
  return 0;
}

/// Runs load(bytes, options) twice: flattened (the default), then with instances kept, where
/// every stored mesh must hold as a scene does and the instances must pass check_instances.
template <typename Load>
int run_flat_and_instanced(const uint8_t* data, size_t size, Load&& load) {
  run_one(data, size, [&](std::string_view bytes) { return load(bytes, LoadOptions{}); });
  return run_one(data, size, [&](std::string_view bytes) {
    LoadOptions keep;
    keep.keep_instances = true;
    Scene s = load(bytes, keep);
    for (const Scene& m : s.meshes) check_scene(m);
    try {
      s.check_instances();
    } catch (const Error&) {
      finding("a loader kept an instance that check_instances refuses");
    }
    return s;
  });
}

}  // namespace cutrace::fuzz
