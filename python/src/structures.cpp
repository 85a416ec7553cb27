// cutrace.Structure (structures.h): build, save, load, trace on a device.
#include "structures.h"

#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/unique_ptr.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <vector>

#include "arrays.h"
#include "cutrace/builders/structure_file.h"
#include "cutrace/core/error.h"
#include "cutrace/scene/scene.h"

using namespace nanobind::literals;

namespace cutrace::py {
namespace {

using RaysArray = nb::ndarray<const float, nb::c_contig, nb::device::cpu>;

std::string path_of(nb::handle path) { return nb::cast<std::string>(nb::module_::import_("os").attr("fspath")(path)); }

/// A NumPy array of `shape` that owns a copy of `v`.
template <class T>
nb::object numpy_of(std::vector<T>&& v, std::vector<size_t> shape) {
  auto* owned = new std::vector<T>(std::move(v));
  nb::capsule owner(owned, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return nb::ndarray<nb::numpy, T>(owned->data(), shape.size(), shape.data(), owner).cast();
}

/// The rays of a float32 (..., 8) array (origin xyz, tmin, direction xyz, tmax: docs/raw_rays.md)
/// and its leading shape.
const Ray* rays_of(const RaysArray& a, std::vector<size_t>* lead, size_t* n) {
  if (a.ndim() < 2 || a.shape(a.ndim() - 1) != 8)
    throw nb::value_error("rays must be a float32 array of shape (..., 8): origin xyz, tmin, direction xyz, tmax");
  lead->clear();
  *n = 1;
  for (size_t d = 0; d + 1 < a.ndim(); ++d) {
    lead->push_back(a.shape(d));
    *n *= a.shape(d);
  }
  static_assert(sizeof(Ray) == 8 * sizeof(float), "Ray is float32[8]");
  return reinterpret_cast<const Ray*>(a.data());
}

/// The Tracer of `s` on `device` with `nthreads` CPU threads, made on first use.
Tracer& tracer_for(PyStructure& s, const std::string& device, unsigned nthreads) {
  int index = 0;
  const DeviceKind kind = parse_device_index(device, &index);
  const std::string key = device_string(kind, index);
  std::lock_guard<std::mutex> lock(s.tracers_mutex);
  auto& slot = s.tracers[{key, nthreads}];
  if (!slot) {
    TraceOptions opt;
    opt.device = kind;
    opt.device_index = index;
    opt.threads = nthreads;
    opt.build.bvh_builder = s.builder;
    slot = std::make_unique<Tracer>(BuiltAccel(*s.built), opt);
  }
  return *slot;
}

/// Runs `f`, turning cutrace::Error into ValueError (bad files, mismatched scenes) and a missing
/// file into FileNotFoundError.
template <class F>
auto file_errors(const std::string& path, F f) -> decltype(f()) {
  if (!std::filesystem::exists(path)) {
    PyErr_SetString(PyExc_FileNotFoundError, (path + ": no such file").c_str());
    throw nb::python_error();
  }
  return value_errors(f);
}

/// The rays' leading shape; traced by f(tracer, rays, n) on `device` without the GIL.
template <class F>
std::vector<size_t> trace_rays(PyStructure& s, const RaysArray& rays, const std::string& device, unsigned nthreads, F f) {
  std::vector<size_t> lead;
  size_t n = 0;
  const Ray* r = rays_of(rays, &lead, &n);
  Tracer& t = tracer_for(s, device, nthreads);
  nb::gil_scoped_release release;
  f(t, r, n);
  return lead;
}

nb::dict closest_hit(PyStructure& s, const RaysArray& rays, const std::string& device, unsigned nthreads) {
  std::vector<Hit> hits;
  const std::vector<size_t> lead = trace_rays(s, rays, device, nthreads, [&](Tracer& t, const Ray* r, size_t n) {
    hits.resize(n);
    t.closest_hit(r, n, hits.data());
  });
  const size_t n = hits.size();
  std::vector<float> th(n), uv(2 * n);
  std::vector<uint32_t> ids(n);
  for (size_t i = 0; i < n; ++i) {
    th[i] = hits[i].t;
    ids[i] = hits[i].prim;
    uv[2 * i] = hits[i].u;
    uv[2 * i + 1] = hits[i].v;
  }
  std::vector<size_t> uv_shape = lead;
  uv_shape.push_back(2);
  nb::dict d;
  d["t_hit"] = numpy_of(std::move(th), lead);
  d["primitive_ids"] = numpy_of(std::move(ids), lead);
  d["primitive_uvs"] = numpy_of(std::move(uv), uv_shape);
  return d;
}

nb::object any_hit(PyStructure& s, const RaysArray& rays, const std::string& device, unsigned nthreads) {
  std::vector<uint8_t> occ;
  const std::vector<size_t> lead = trace_rays(s, rays, device, nthreads, [&](Tracer& t, const Ray* r, size_t n) {
    occ.resize(n);
    t.any_hit(r, n, occ.data());
  });
  return numpy_of(std::move(occ), lead);
}

}  // namespace

DeviceKind parse_device_index(const std::string& device, int* index) {
  std::string d = device;
  std::transform(d.begin(), d.end(), d.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  if (d == "auto") {
    *index = 0;
    return cuda_available() ? DeviceKind::Cuda : DeviceKind::Cpu;
  }
  DeviceKind kind;
  try {
    kind = parse_device(d, index);
  } catch (const Error& e) {
    throw nb::value_error(e.what());
  }
  try {
    check_device(kind, *index);
  } catch (const Error& e) {
    throw std::runtime_error(e.what());
  }
  return kind;
}

void register_structures(nb::module_& m) {
  nb::class_<PyStructure>(m, "Structure",
                          "An acceleration structure built once over a Scene's primitives: saved to and loaded from "
                          "files (versioned, checksummed; docs/structure_format.md), traced on a device, and passed "
                          "to render(structure=...) so frames do not rebuild it.")
      .def_static(
          "build",
          [](const Scene& scene, const std::string& accel, const std::string& builder, unsigned nthreads) {
            auto s = std::make_unique<PyStructure>();
            BuildOptions bo;
            try {
              bo.bvh_builder = parse_bvh_builder(builder);
              bo.threads = nthreads;
              const AccelKind kind = parse_accel(accel);
              nb::gil_scoped_release release;
              s->built = std::make_shared<const BuiltAccel>(build_accel(kind, scene.packed_primitives(), bo));
            } catch (const OutOfMemoryError&) {
              throw;
            } catch (const Error& e) {
              throw nb::value_error(e.what());
            }
            s->builder = bo.bvh_builder;
            return s;
          },
          "scene"_a, "accel"_a = "bvh", "builder"_a = "sah", "nthreads"_a = 0,
          "Builds `accel` (brute, grid, hgrid, bvh, bvh-stackless, kdtree, cwbvh; binary BVHs with builder sah, lbvh "
          "or ploc) over the scene's primitives on the host.")
      .def_static(
          "load",
          [](nb::handle path, const Scene* scene) {
            const std::string p = path_of(path);
            auto s = std::make_unique<PyStructure>();
            StructureFileInfo info;
            s->built = file_errors(p, [&] {
              nb::gil_scoped_release release;
              return std::make_shared<const BuiltAccel>(load_structure(p, scene, &info));
            });
            s->builder = info.builder;
            return s;
          },
          "path"_a, "scene"_a = nb::none(),
          "Loads a structure file (`cutrace build`, Structure.save). With `scene`, the file must hold that scene's "
          "primitives. FileNotFoundError for a missing file; ValueError naming the file and the reason for a bad one "
          "(not a structure file, other format version, truncated, checksum mismatch, another scene's).")
      .def(
          "save",
          [](const PyStructure& s, nb::handle path) {
            const std::string p = path_of(path);
            try {
              nb::gil_scoped_release release;
              save_structure(p, *s.built, s.builder);
            } catch (const Error& e) {
              throw nb::value_error(e.what());
            }
          },
          "path"_a, "Writes the structure file atomically (a reader sees the old file or the whole new one).")
      .def("closest_hit", &closest_hit, "rays"_a, "device"_a = "cpu", "nthreads"_a = 0,
           "Nearest hits of float32 rays (..., 8) = origin xyz, tmin, direction xyz, tmax, on `device` (cpu, cuda:N): "
           "a dict of t_hit (...) float32 (inf on a miss), primitive_ids (...) uint32 (0xFFFFFFFF on a miss), "
           "primitive_uvs (..., 2) float32.")
      .def("any_hit", &any_hit, "rays"_a, "device"_a = "cpu", "nthreads"_a = 0,
           "1 where a ray hits anything within [tmin, tmax], else 0: uint8 (...).")
      .def_prop_ro("accel", [](const PyStructure& s) { return std::string(to_string(s.built->kind)); })
      .def_prop_ro("builder", [](const PyStructure& s) { return std::string(to_string(s.builder)); })
      .def_prop_ro("num_primitives", [](const PyStructure& s) { return s.built->prims.size(); })
      .def_prop_ro("nbytes", [](const PyStructure& s) { return s.built->blob.size_bytes() + s.built->prims.size() * sizeof(PackedPrim); },
                   "Bytes of the structure and its primitive records.")
      .def("__repr__", [](const PyStructure& s) {
        return "<cutrace.Structure " + std::string(to_string(s.built->kind)) + ", " + std::to_string(s.built->prims.size()) +
               " primitives>";
      });
}

}  // namespace cutrace::py
