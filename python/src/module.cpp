// cutrace._cutrace: the nanobind module behind the Python package `cutrace` — Open3D's
// RaycastingScene on cutrace's engine (CPU or CUDA), the loaders, the renderer, errors.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <mutex>

#include "arrays.h"
#include "cutrace/accel/structures.h"
#include "cutrace/core/error.h"
#include "cutrace/render/image.h"
#include "cutrace/render/renderer.h"
#include "cutrace/render/whitted.h"
#include "cutrace/scene/loaders.h"
#include "cutrace/scene/procedural.h"
#include "geometry_scene.h"
#include "instances.h"
#include "structures.h"

namespace nb = nanobind;
using namespace nb::literals;

namespace cutrace::py {
namespace {

// ---- small helpers

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return s;
}

/// "cpu", "cuda", "auto" (CUDA when usable), also Open3D's "CPU:0" / "CUDA:0".
DeviceKind parse_device_arg(nb::handle device) {
  std::string d = lower(nb::cast<std::string>(nb::str(device)));
  if (d == "cuda:0" || d == "gpu:0") d = "cuda";
  if (d == "cpu:0") d = "cpu";
  if (d == "auto") return cuda_available() ? DeviceKind::Cuda : DeviceKind::Cpu;
  const DeviceKind k = value_errors([&] { return parse_device(d); });
  if (k == DeviceKind::Cuda) {
    std::string why;
    if (!cuda_available(&why)) throw std::runtime_error("device='cuda' requested but CUDA is not usable: " + why);
  }
  return k;
}

Vec3f vec3(const std::vector<float>& v, const char* what) {
  if (v.size() != 3) throw nb::value_error((std::string(what) + " must have 3 components").c_str());
  if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]))
    throw nb::value_error((std::string(what) + " must be finite").c_str());
  return Vec3f(v[0], v[1], v[2]);
}

/// ValueError naming the arguments unless `cam` can make an image (camera_problem).
void require_camera(const Camera& cam, const char* args) {
  const std::string problem = camera_problem(cam);
  if (!problem.empty()) throw nb::value_error(("camera (" + std::string(args) + "): " + problem).c_str());
}

std::vector<size_t> lead_shape(const ArrayRef& a) {
  return std::vector<size_t>(a.shape.begin(), a.shape.end() - 1);
}

/// A host copy of `count` records of `inner` values as a NumPy array of shape (count[, inner]).
template <class T>
nb::object numpy_copy(const T* data, size_t count, uint32_t inner, DType dt) {
  const Field f[] = {{"", dt, inner}};
  ResultBlock block(count * inner * sizeof(T), false);
  if (count) std::memcpy(block.data(), data, count * inner * sizeof(T));
  return result_arrays(block, f, {count}, count, Framework::Other)[0];
}

nb::dict as_dict(const Field* fields, const std::vector<nb::object>& arrays) {
  nb::dict d;
  for (size_t k = 0; k < arrays.size(); ++k) d[fields[k].name] = arrays[k];
  return d;
}

void raise_file_not_found(const std::string& path) {
  PyErr_SetString(PyExc_FileNotFoundError, ("no such file: '" + path + "'").c_str());
  throw nb::python_error();
}

std::string fspath(nb::handle path) { return nb::cast<std::string>(nb::module_::import_("os").attr("fspath")(path)); }

Scene load_path(const std::string& path, bool keep_instances = false) {
  if (path != "demo" && !std::filesystem::exists(path)) raise_file_not_found(path);
  nb::gil_scoped_release release;
  try {
    LoadOptions opt;
    opt.keep_instances = keep_instances;
    return load_scene(path, opt);
  } catch (const OutOfMemoryError&) {
    throw;
  } catch (const Error& e) {
    throw nb::value_error(e.what());
  }
}

// ---- RaycastingScene

/// The stream a query runs on: the caller's `stream` (an int cudaStream_t, a torch.cuda.Stream or
/// a cupy.cuda.Stream), else the input's current stream (PyTorch, CuPy) or the stream named by its
/// __cuda_array_interface__, else the legacy default stream.
void* resolve_stream(nb::handle rays, const ArrayRef& a, Framework fw, nb::handle stream) {
  auto as_ptr = [](nb::handle v) { return reinterpret_cast<void*>(nb::cast<uintptr_t>(v)); };
  if (!stream.is_none()) {
    if (nb::isinstance<nb::int_>(stream)) return as_ptr(stream);
    if (nb::hasattr(stream, "cuda_stream")) return as_ptr(stream.attr("cuda_stream"));
    if (nb::hasattr(stream, "ptr")) return as_ptr(stream.attr("ptr"));
    throw nb::type_error("stream must be an int (a cudaStream_t), a torch.cuda.Stream or a cupy.cuda.Stream");
  }
  if (!a.on_device) return nullptr;
  if (fw == Framework::PyTorch)
    return as_ptr(nb::module_::import_("torch").attr("cuda").attr("current_stream")(rays.attr("device")).attr("cuda_stream"));
  if (fw == Framework::CuPy)
    return as_ptr(nb::module_::import_("cupy").attr("cuda").attr("get_current_stream")().attr("ptr"));
  if (nb::hasattr(rays, "__cuda_array_interface__")) {
    const nb::dict cai = nb::cast<nb::dict>(rays.attr("__cuda_array_interface__"));
    if (cai.contains("stream") && !cai["stream"].is_none()) return as_ptr(cai["stream"]);
  }
  return nullptr;
}

/// One query's input: the borrowed rays and how to answer.
struct Query {
  ArrayRef array;
  RaysView rays;
  std::vector<size_t> lead;
  Framework fw;
  QueryOptions opt;
};

constexpr Field kHitFields[] = {{"hits", DType::Float32, 4}};

// ---- point queries: Open3D's result keys and dtypes
constexpr Field kClosestPointFields[] = {{"points", DType::Float32, 3},
                                         {"geometry_ids", DType::UInt32, 1},
                                         {"primitive_ids", DType::UInt32, 1},
                                         {"primitive_uvs", DType::Float32, 2},
                                         {"primitive_normals", DType::Float32, 3}};

/// One point query's input: the points (a host copy, in C order) and where the results go.
struct PointsQuery {
  std::vector<Vec3f> points;
  std::vector<size_t> lead;
  Framework fw;
  bool on_device;
};

PointsQuery read_points(nb::handle obj, DeviceKind device) {
  const ArrayRef a = borrow_array(obj, "query_points");
  if (!a.is_float32())
    throw nb::type_error(("query_points must be float32, got " + a.dtype_str() +
                          " (cutrace does not convert silently; e.g. points.astype(numpy.float32))").c_str());
  if (a.shape.empty() || a.shape.back() != 3)
    throw nb::value_error(("query_points must have shape (..., 3) [x, y, z], got shape " + a.shape_str()).c_str());
  if (a.on_device && device == DeviceKind::Cpu)
    throw nb::value_error(("query_points are on " + a.device_str() +
                           " but the scene is on the CPU: create it with RaycastingScene(device='cuda'), or pass host arrays").c_str());
  if (a.on_device && a.device_id != 0)
    throw nb::value_error(("query_points are on " + a.device_str() + "; cutrace runs on cuda:0").c_str());
  const std::vector<float> f = float32_elements(a, "query_points");
  PointsQuery q{std::vector<Vec3f>(f.size() / 3), lead_shape(a), framework_of(obj), a.on_device};
  for (size_t i = 0; i < q.points.size(); ++i) q.points[i] = Vec3f(f[3 * i], f[3 * i + 1], f[3 * i + 2]);
  return q;
}

/// The arrays of a host result block, moved to the device when the points came from there.
template <size_t K>
std::vector<nb::object> deliver(ResultBlock& host, const Field (&fields)[K], const PointsQuery& q) {
  const size_t n = q.points.size();
  if (!q.on_device) return result_arrays(host, fields, q.lead, n, q.fw);
  const size_t bytes = BlockLayout(fields, n).bytes;
  ResultBlock dev(bytes, true);
  copy_host_to_device(dev.data(), host.data(), bytes);
  return result_arrays(dev, fields, q.lead, n, q.fw);
}

/// "parity" (Open3D's ray counting, nsamples odd) or "winding" (generalized winding number > 1/2).
InsideTest inside_test(const std::string& method, uint32_t nsamples) {
  if (nsamples == 0 || nsamples % 2 == 0)
    throw nb::value_error(("nsamples must be an odd number >= 1, got " + std::to_string(nsamples)).c_str());
  if (method != "parity" && method != "winding")
    throw nb::value_error(("method must be 'parity' or 'winding', got '" + method + "'").c_str());
  return parse_inside_test(method);
}

class RaycastingScene {
 public:
  RaycastingScene(unsigned nthreads, nb::handle device, const std::string& accel, const std::string& triangle,
                  const std::string& builder, const std::string& kernel)
      : scene_(make_options(nthreads, device, accel, triangle, builder, kernel)) {}

  uint32_t add_triangles(nb::handle vertices, nb::handle triangles) {
    if (triangles.is_none()) {
      if (nb::isinstance<Scene>(vertices)) {
        const Scene& s = nb::cast<const Scene&>(vertices);
        if (s.has_instances())
          throw nb::value_error("add_triangles: this Scene has instances; trace it with InstancedScene.from_scene, or "
                                "load it without keep_instances (flattened)");
        std::vector<int64_t> idx(s.indices.begin(), s.indices.end());
        return locked([&] { return scene_.add_triangles(s.positions, idx); });
      }
      return add_mesh_object(vertices);
    }
    const ArrayRef v = borrow_array(vertices, "vertex_positions");
    const ArrayRef t = borrow_array(triangles, "triangle_indices");
    require_shape(v, "vertex_positions", 2, 3, "(N, 3)");
    require_shape(t, "triangle_indices", 2, 3, "(M, 3)");
    const std::vector<float> vf = float32_elements(v, "vertex_positions");
    const std::vector<int64_t> idx = integer_elements(t, "triangle_indices");
    std::vector<Vec3f> pos(vf.size() / 3);
    for (size_t i = 0; i < pos.size(); ++i) pos[i] = Vec3f(vf[3 * i], vf[3 * i + 1], vf[3 * i + 2]);
    return locked([&] { return scene_.add_triangles(pos, idx); });
  }

  /// A mesh object: Open3D's t.geometry.TriangleMesh (vertex.positions, triangle.indices),
  /// legacy geometry.TriangleMesh (vertices, triangles) or a trimesh.Trimesh (vertices, faces).
  /// Its vertices are converted to float32 (Open3D's and trimesh's meshes may hold float64).
  uint32_t add_mesh_object(nb::handle mesh) {
    const nb::module_ np = nb::module_::import_("numpy");
    auto as_numpy = [&](nb::handle t) { return nb::hasattr(t, "numpy") ? t.attr("numpy")() : np.attr("asarray")(t); };
    nb::object v, t;
    if (nb::hasattr(mesh, "vertex") && nb::hasattr(mesh, "triangle")) {
      v = as_numpy(mesh.attr("vertex").attr("positions"));
      t = as_numpy(mesh.attr("triangle").attr("indices"));
    } else if (nb::hasattr(mesh, "vertices") && nb::hasattr(mesh, "faces")) {
      v = as_numpy(mesh.attr("vertices"));
      t = as_numpy(mesh.attr("faces"));
    } else if (nb::hasattr(mesh, "vertices") && nb::hasattr(mesh, "triangles")) {
      v = as_numpy(mesh.attr("vertices"));
      t = as_numpy(mesh.attr("triangles"));
    } else {
      throw nb::type_error(
          "add_triangles(vertex_positions, triangle_indices), or add_triangles(mesh) with a cutrace.Scene, an "
          "open3d.t.geometry.TriangleMesh, an open3d.geometry.TriangleMesh or a trimesh.Trimesh");
    }
    return add_triangles(np.attr("ascontiguousarray")(v, "dtype"_a = np.attr("float32")), t);
  }

  nb::dict update_vertices(uint32_t geometry_id, nb::handle vertices) {
    const ArrayRef v = borrow_array(vertices, "vertices");
    require_shape(v, "vertices", 2, 3, "(N, 3)");
    const std::vector<float> vf = float32_elements(v, "vertices");
    std::vector<Vec3f> pos(vf.size() / 3);
    for (size_t i = 0; i < pos.size(); ++i) pos[i] = Vec3f(vf[3 * i], vf[3 * i + 1], vf[3 * i + 2]);
    const UpdateStats u = locked([&] { return scene_.update_vertices(geometry_id, pos); });
    nb::dict d;
    d["refit"] = u.refit;
    d["rebuilt"] = u.rebuilt;
    d["sah_cost_build"] = u.sah_cost_build;
    d["sah_cost_refit"] = u.sah_cost_refit;
    d["refit_ms"] = u.refit_ms;
    d["rebuild_ms"] = u.rebuild_ms;
    return d;
  }

  uint32_t add_spheres(nb::handle centers, nb::handle radii) {
    const ArrayRef c = borrow_array(centers, "centers");
    require_shape(c, "centers", 2, 3, "(N, 3)");
    const std::vector<float> cf = float32_elements(c, "centers");
    const size_t n = cf.size() / 3;
    std::vector<float> rf;
    if (nb::isinstance<nb::float_>(radii) || nb::isinstance<nb::int_>(radii)) {
      rf.assign(n, nb::cast<float>(radii));
    } else {
      const ArrayRef r = borrow_array(radii, "radii");
      if (r.shape.size() != 1 || size_t(r.shape[0]) != n)
        throw nb::value_error(("radii must be a number or have shape (" + std::to_string(n) + ",), got shape " + r.shape_str()).c_str());
      rf = float32_elements(r, "radii");
    }
    std::vector<Sphere> spheres(n);
    for (size_t k = 0; k < n; ++k) spheres[k] = Sphere{Vec3f(cf[3 * k], cf[3 * k + 1], cf[3 * k + 2]), rf[k]};
    return locked([&] { return scene_.add_spheres(spheres); });
  }

  nb::dict cast_rays(nb::handle rays, unsigned, bool cull, float tnear, float tfar, nb::handle stream) {
    Query q = prepare(rays, tnear, tfar, cull, stream);
    ResultBlock block = run_chunked(q, kClosestFields, [](QueryBackend& b, const RaysView& r, const QueryOptions& o,
                                                          uint8_t* out) { b.cast_rays(r, o, out); });
    return as_dict(kClosestFields, result_arrays(block, kClosestFields, q.lead, q.rays.n, q.fw));
  }

  nb::object test_occlusions(nb::handle rays, float tnear, float tfar, unsigned, bool cull, nb::handle stream) {
    Query q = prepare(rays, tnear, tfar, cull, stream);
    ResultBlock block = run_chunked(q, kOcclusionFields, [](QueryBackend& b, const RaysView& r, const QueryOptions& o,
                                                            uint8_t* out) { b.test_occlusions(r, o, out); });
    return result_arrays(block, kOcclusionFields, q.lead, q.rays.n, q.fw)[0];
  }

  nb::object count_intersections(nb::handle rays, unsigned, bool cull, float tnear, float tfar, nb::handle stream) {
    Query q = prepare(rays, tnear, tfar, cull, stream);
    ResultBlock block = run_chunked(q, kCountFields, [](QueryBackend& b, const RaysView& r, const QueryOptions& o,
                                                        uint8_t* out) { b.count_intersections(r, o, out); });
    return result_arrays(block, kCountFields, q.lead, q.rays.n, q.fw)[0];
  }

  nb::dict list_intersections(nb::handle rays, unsigned, bool cull, float tnear, float tfar, nb::handle stream) {
    Query q = prepare(rays, tnear, tfar, cull, stream);
    const size_t n = q.rays.n;
    const bool dev = q.rays.on_device;
    ResultBlock splits(BlockLayout(kSplitFields, n + 1).bytes, dev), hits;
    size_t total = 0;
    if (dev || n <= kFirstChunk) {
      run(q, [&] {
        scene_.queries().list_intersections(q.rays, q.opt, splits.data(), [&](size_t t) {
          total = t;
          hits = ResultBlock(BlockLayout(kListFields, t).bytes, dev);
          return hits.data();
        });
      });
    } else {
      // host rays in chunks (Ctrl-C between them): each chunk's hits appended to growing columns,
      // ray ids and splits shifted by the chunk's start, then one result block of the total
      std::vector<uint32_t> ray, geometry, primitive;
      std::vector<float> t_hit, uv;
      uint32_t* all_splits = reinterpret_cast<uint32_t*>(splits.data());
      std::vector<uint8_t> part_splits, part_hits;
      run(q, [&] {
        for_chunks(q.rays, [&](const RaysView& view, size_t start) {
          part_splits.resize(BlockLayout(kSplitFields, view.n + 1).bytes);
          size_t count = 0;
          scene_.queries().list_intersections(view, q.opt, part_splits.data(), [&](size_t t) {
            count = t;
            // the columns so far, this chunk's block and the final block, together
            const size_t record = 4 * sizeof(uint32_t) + 2 * sizeof(float);
            require_host_memory("list_intersections' hits", 2 * (total + t) * record + BlockLayout(kListFields, t).bytes);
            part_hits.resize(BlockLayout(kListFields, t).bytes);
            return part_hits.data();
          });
          const uint32_t* ps = reinterpret_cast<const uint32_t*>(part_splits.data());
          for (size_t i = 0; i < view.n; ++i) all_splits[start + i] = uint32_t(total + ps[i]);
          const ListOut o = ListOut::at(part_hits.data(), count);
          for (size_t k = 0; k < count; ++k) ray.push_back(uint32_t(start + o.ray[k]));
          geometry.insert(geometry.end(), o.geometry, o.geometry + count);
          primitive.insert(primitive.end(), o.primitive, o.primitive + count);
          t_hit.insert(t_hit.end(), o.t, o.t + count);
          uv.insert(uv.end(), o.uv, o.uv + 2 * count);
          total += count;
        });
        all_splits[n] = uint32_t(total);
      });
      hits = ResultBlock(BlockLayout(kListFields, total).bytes, false);
      const ListOut o = ListOut::at(hits.data(), total);
      std::copy(ray.begin(), ray.end(), o.ray);
      std::copy(geometry.begin(), geometry.end(), o.geometry);
      std::copy(primitive.begin(), primitive.end(), o.primitive);
      std::copy(t_hit.begin(), t_hit.end(), o.t);
      std::copy(uv.begin(), uv.end(), o.uv);
    }
    nb::dict d = as_dict(kSplitFields, result_arrays(splits, kSplitFields, {n + 1}, n + 1, q.fw));
    const std::vector<nb::object> arrays = result_arrays(hits, kListFields, {total}, total, q.fw);
    for (size_t k = 0; k < arrays.size(); ++k) d[kListFields[k].name] = arrays[k];
    return d;
  }

  /// The engine as is: Tracer::closest_hit(_device) on cutrace's (..., 8) rays.
  nb::object closest_hit_raw(nb::handle rays, nb::handle stream) {
    Query q = prepare(rays, 0.f, 0.f, false, stream, 8);
    if (q.rays.comp_stride != 1 || (q.rays.n > 1 && q.rays.ray_stride != 8))
      throw nb::value_error("raw rays must be C-contiguous (..., 8) float32");
    ResultBlock block = run_chunked(q, kHitFields, [](QueryBackend& b, const RaysView& r, const QueryOptions& o,
                                                      uint8_t* out) {
      b.closest_hit_raw(reinterpret_cast<const Ray*>(r.data), r.n, r.on_device, reinterpret_cast<Hit*>(out), o.stream);
    });
    return result_arrays(block, kHitFields, q.lead, q.rays.n, q.fw)[0];
  }

  nb::dict compute_closest_points(nb::handle points, unsigned) {
    const PointsQuery q = read_points(points, scene_.options().device);
    const size_t n = q.points.size();
    ResultBlock block(BlockLayout(kClosestPointFields, n).bytes, false);
    locked([&] {
      std::vector<PointHit> hits(n);
      scene_.points().closest_points(q.points.data(), n, hits.data());
      const PrimTables tb = scene_.tables().view();
      const BlockLayout l(kClosestPointFields, n);
      auto* pt = reinterpret_cast<float*>(block.data() + l.offset[0]);
      auto* geo = reinterpret_cast<uint32_t*>(block.data() + l.offset[1]);
      auto* prim = reinterpret_cast<uint32_t*>(block.data() + l.offset[2]);
      auto* uv = reinterpret_cast<float*>(block.data() + l.offset[3]);
      auto* nrm = reinterpret_cast<float*>(block.data() + l.offset[4]);
      for (size_t i = 0; i < n; ++i) {
        const PointHit& h = hits[i];
        const bool found = h.prim != kInvalidId;
        const Vec3f p = found ? h.point : Vec3f(INFINITY), nv = found ? geometric_normal(tb.faces, h.prim, h.point) : Vec3f();
        for (int c = 0; c < 3; ++c) pt[3 * i + c] = p[c], nrm[3 * i + c] = nv[c];
        geo[i] = found ? tb.geometry_id[h.prim] : kInvalidId;
        prim[i] = found ? tb.local_id[h.prim] : kInvalidId;
        uv[2 * i] = h.u, uv[2 * i + 1] = h.v;
      }
      return 0;
    });
    return as_dict(kClosestPointFields, deliver(block, kClosestPointFields, q));
  }

  nb::object compute_distance(nb::handle points, unsigned) {
    return point_values(points, "distance", [&](const std::vector<Vec3f>& p, float* out) {
      distances(scene_.points(), p.data(), p.size(), out);
    });
  }

  nb::object compute_signed_distance(nb::handle points, unsigned, uint32_t nsamples, const std::string& method) {
    const InsideTest test = inside_test(method, nsamples);
    return point_values(points, "signed_distance", [&](const std::vector<Vec3f>& p, float* out) {
      signed_distances(scene_.points(), scene_.tracer(), p.data(), p.size(), test, nsamples, out);
    });
  }

  nb::object compute_occupancy(nb::handle points, unsigned, uint32_t nsamples, const std::string& method) {
    const InsideTest test = inside_test(method, nsamples);
    return point_values(points, "occupancy", [&](const std::vector<Vec3f>& p, float* out) {
      std::vector<uint8_t> in(p.size());
      inside(scene_.points(), scene_.tracer(), p.data(), p.size(), test, nsamples, in.data());
      for (size_t i = 0; i < p.size(); ++i) out[i] = in[i] ? 1.f : 0.f;
    });
  }

  nb::object compute_winding_number(nb::handle points, float beta) {
    if (!(beta >= 1.f)) throw nb::value_error("beta must be >= 1 (use inf for the exact sum)");
    return point_values(points, "winding_number", [&](const std::vector<Vec3f>& p, float* out) {
      scene_.points().winding_numbers(p.data(), p.size(), out, beta);
    });
  }

  void commit() {
    locked([&] { return &scene_.queries(); });
  }

  std::string device() const { return to_string(scene_.options().device); }
  std::string accel() const { return to_string(scene_.options().accel); }
  std::string triangle() const { return to_string(scene_.options().triangle); }
  uint32_t num_geometries() { return locked([&] { return scene_.num_geometries(); }); }
  uint32_t num_triangles() { return locked([&] { return scene_.num_triangles(); }); }
  uint32_t num_spheres() { return locked([&] { return scene_.num_spheres(); }); }
  double last_trace_ms() { return locked([&] { return scene_.committed() ? scene_.tracer().last_timing().trace_ms : 0.0; }); }
  size_t accel_bytes() { return locked([&] { return scene_.tracer().accel_bytes(); }); }
  double build_ms() { return locked([&] { return scene_.tracer().build_stats().build_ms; }); }
  uintptr_t last_input_ptr() const { return last_input_; }

 private:
  /// One float32 per point, named `name`, computed by f(points, out) without the GIL.
  template <class F>
  nb::object point_values(nb::handle points, const char* name, F f) {
    const PointsQuery q = read_points(points, scene_.options().device);
    const Field fields[] = {{name, DType::Float32, 1}};
    ResultBlock block(BlockLayout(fields, q.points.size()).bytes, false);
    locked([&] {
      f(q.points, reinterpret_cast<float*>(block.data()));
      return 0;
    });
    return deliver(block, fields, q)[0];
  }

  static TraceOptions make_options(unsigned nthreads, nb::handle device, const std::string& accel,
                                   const std::string& triangle, const std::string& builder, const std::string& kernel) {
    TraceOptions o;
    o.accel = value_errors([&] { return parse_accel(accel); });
    o.kernel = value_errors([&] { return parse_trace_kernel(kernel); });
    o.build.bvh_builder = value_errors([&] { return parse_bvh_builder(builder); });
    o.triangle = value_errors([&] { return parse_triangle_algo(triangle); });
    value_errors([&] { check_trace_options(o); return 0; });
    o.threads = nthreads;
    o.build.threads = nthreads;
    o.device = parse_device_arg(device);
    return o;
  }

  Query prepare(nb::handle rays, float tnear, float tfar, bool cull, nb::handle stream, int64_t width = 6) {
    Query q{borrow_array(rays, "rays"), {}, {}, Framework::Other, {}};
    q.rays = rays_view(q.array, "rays", width, scene_.options().device);
    q.lead = lead_shape(q.array);
    q.fw = framework_of(rays);
    q.opt = QueryOptions{tnear, tfar, cull, resolve_stream(rays, q.array, q.fw, stream)};
    return q;
  }

  /// Runs a query whose results are one record of `fields` per ray: allocates the result block
  /// (after checking that it and the working memory of a chunk fit in memory together), then
  /// traces host rays in chunks (for_chunks) without the GIL, so Ctrl-C stops a long query within a
  /// second (KeyboardInterrupt). Device rays are traced in one call. trace(backend, rays, options,
  /// block) runs one chunk.
  template <size_t K, class F>
  ResultBlock run_chunked(const Query& q, const Field (&fields)[K], F trace) {
    const size_t n = q.rays.n;
    const BlockLayout layout(fields, n);
    size_t record = 0;  // bytes of one ray's results
    for (const Field& f : fields) record += f.inner * dtype_size(f.dtype);
    if (!q.rays.on_device)  // the block, one chunk's copy of it and the backend's scratch, together
      require_host_memory("the query's results and working memory",
                          layout.bytes + std::min(n, kMaxChunk) * (record + kScratchPerRay));
    ResultBlock block(layout.bytes, q.rays.on_device);
    run(q, [&] {
      QueryBackend& backend = scene_.queries();
      if (q.rays.on_device || n <= kFirstChunk) {
        trace(backend, q.rays, q.opt, block.data());
        return;
      }
      std::vector<uint8_t> part;
      for_chunks(q.rays, [&](const RaysView& view, size_t start) {
        const BlockLayout part_layout(fields, view.n);
        part.resize(part_layout.bytes);
        trace(backend, view, q.opt, part.data());
        for (size_t k = 0; k < K; ++k) {
          const size_t bytes = fields[k].inner * dtype_size(fields[k].dtype);
          std::memcpy(block.data() + layout.offset[k] + start * bytes, part.data() + part_layout.offset[k], view.n * bytes);
        }
      });
    });
    return block;
  }

  /// Calls f(view, start) on consecutive chunks of host rays that aim at kChunkSeconds each (the
  /// first kFirstChunk rays, then scaled by the time the last took: at most doubling, within
  /// [kFirstChunk / 4, kMaxChunk]) and checks for signals between them, taking the GIL for that
  /// only: a pending KeyboardInterrupt stops the loop (nb::python_error). Runs without the GIL.
  template <class F>
  static void for_chunks(const RaysView& rays, F f) {
    size_t chunk = kFirstChunk;
    for (size_t start = 0; start < rays.n;) {
      RaysView view = rays;
      view.data += int64_t(start) * rays.ray_stride;
      view.n = std::min(chunk, rays.n - start);
      const auto t0 = std::chrono::steady_clock::now();
      f(view, start);
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      start += view.n;
      const double scaled = s > 0.0 ? double(view.n) * kChunkSeconds / s : double(2 * view.n);
      chunk = size_t(std::clamp(scaled, double(kFirstChunk / 4), double(std::min(2 * view.n, kMaxChunk))));
      nb::gil_scoped_acquire acquire;
      if (PyErr_CheckSignals() != 0) throw nb::python_error();
    }
  }

  /// Runs f without the GIL, one query at a time per scene.
  template <class F>
  void run(const Query& q, F f) {
    {
      nb::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      f();
    }
    last_input_ = reinterpret_cast<uintptr_t>(q.rays.data);
  }
  template <class F>
  auto locked(F f) -> decltype(f()) {
    nb::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(mutex_);
    return f();
  }

  static constexpr size_t kFirstChunk = 1 << 8;   ///< rays of a query's first chunk (a slow query: list on brute force, ~1 ms a ray)
  static constexpr size_t kMaxChunk = 1 << 22;    ///< rays of a chunk at most
  static constexpr double kChunkSeconds = 0.1;    ///< the time a chunk aims at
  /// Working memory of the CPU backend per ray of a chunk (cutrace rays, two hit arrays, counts).
  static constexpr size_t kScratchPerRay = sizeof(Ray) + 2 * sizeof(Hit) + sizeof(uint32_t);

  std::mutex mutex_;
  GeometryScene scene_;
  uintptr_t last_input_ = 0;
};

// ---- rendering and images

nb::object image_to_numpy(Image&& img) {
  auto* px = new std::vector<Vec3f>(std::move(img.pixels));
  nb::capsule owner(px, [](void* p) noexcept { delete static_cast<std::vector<Vec3f>*>(p); });
  const size_t shape[3] = {img.height, img.width, 3};
  return nb::ndarray<nb::numpy, float>(reinterpret_cast<float*>(px->data()), 3, shape, owner).cast();
}

nb::object render_scene(nb::handle scene_or_path, uint32_t width, uint32_t height, nb::handle device,
                        const std::string& accel, int max_depth, std::optional<std::vector<float>> eye,
                        std::optional<std::vector<float>> target, std::optional<std::vector<float>> up,
                        std::optional<float> fov, std::optional<std::vector<std::vector<float>>> lights,
                        const std::string& triangle, unsigned nthreads, const PyStructure* structure,
                        const std::string& integrator, uint32_t spp, double time_limit, uint32_t seed, float aperture,
                        float focus_distance, std::optional<nb::handle> env, float env_intensity,
                        std::optional<std::vector<int64_t>> crop, const std::string& pipeline, bool mipmaps) {
  if (width == 0 || height == 0) throw nb::value_error("width and height must be at least 1");
  if (fov && !(std::isfinite(*fov) && *fov > 0.f && *fov < 180.f))
    throw nb::value_error("fov must be in (0, 180) degrees");
  Scene loaded;
  const Scene* scene;
  if (nb::isinstance<Scene>(scene_or_path)) {
    scene = &nb::cast<const Scene&>(scene_or_path);
  } else {
    loaded = load_path(fspath(scene_or_path));
    scene = &loaded;
  }
  RenderOptions opt;
  opt.width = width;
  opt.height = height;
  opt.max_depth = max_depth;
  opt.integrator = value_errors([&] { return parse_integrator(integrator); });
  opt.pipeline = value_errors([&] { return parse_pipeline(pipeline); });
  opt.spp = spp;
  opt.time_limit_s = time_limit;
  opt.seed = seed;
  opt.mipmaps = mipmaps;
  opt.aperture = aperture;
  opt.focus_distance = focus_distance;
  if (env && !env->is_none()) opt.env_map = fspath(*env);
  opt.env_intensity = env_intensity;
  opt.trace.accel = value_errors([&] { return parse_accel(accel); });
  opt.trace.triangle = value_errors([&] { return parse_triangle_algo(triangle); });
  opt.trace.threads = nthreads;
  opt.trace.build.threads = nthreads;
  opt.trace.device = parse_device_index(nb::cast<std::string>(nb::str(device)), &opt.trace.device_index);
  if (structure) opt.structure = structure->built;
  if (crop) {
    const std::vector<int64_t>& c = *crop;
    if (c.size() != 4 || std::any_of(c.begin(), c.end(), [](int64_t v) { return v < 0 || v > int64_t(UINT32_MAX); }))
      throw nb::value_error("crop must be four pixel coordinates (x0, y0, x1, y1) >= 0");
    opt.crop = CropWindow{uint32_t(c[0]), uint32_t(c[1]), uint32_t(c[2]), uint32_t(c[3])};
  }
  value_errors([&] { check_render_options(opt); return 0; });
  Camera cam = scene->camera ? *scene->camera : default_camera(*scene);
  if (eye) cam.eye = vec3(*eye, "eye");
  if (target) cam.target = vec3(*target, "target");
  if (up) cam.up = vec3(*up, "up");
  if (fov) cam.vfov_deg = *fov;
  require_camera(cam, "eye, target, up, fov");
  opt.camera = cam;
  if (lights) {
    for (const auto& l : *lights) {
      if (l.size() != 3 && l.size() != 4) throw nb::value_error("each light is (x, y, z) or (x, y, z, intensity)");
      if (std::any_of(l.begin(), l.end(), [](float x) { return !std::isfinite(x); }))
        throw nb::value_error("lights: position and intensity must be finite");
      if (l.size() == 4 && l[3] < 0.f) throw nb::value_error("lights: intensity must not be negative");
      opt.lights.push_back({Vec3f(l[0], l[1], l[2]), Vec3f(l.size() == 4 ? l[3] : default_light_intensity(*scene))});
    }
  }
  Image img;
  {
    nb::gil_scoped_release release;
    img = render(*scene, opt);
  }
  return image_to_numpy(std::move(img));
}

void write_image_array(nb::handle path, nb::handle image) {
  const std::string p = fspath(path);
  if (!is_supported_image_path(p)) throw nb::value_error(("'" + p + "': the image format follows the extension, .png or .exr").c_str());
  const ArrayRef a = borrow_array(image, "image");
  require_shape(a, "image", 3, 3, "(H, W, 3)");
  const std::vector<float> px = float32_elements(a, "image");
  Image img(uint32_t(a.shape[1]), uint32_t(a.shape[0]));
  for (size_t i = 0; i < img.pixels.size(); ++i) img.pixels[i] = Vec3f(px[3 * i], px[3 * i + 1], px[3 * i + 2]);
  nb::gil_scoped_release release;
  write_image(p, img);
}

nb::object camera_rays(uint32_t width, uint32_t height, const std::vector<float>& eye, const std::vector<float>& target,
                       const std::vector<float>& up, float fov) {
  if (width == 0 || height == 0) throw nb::value_error("width and height must be at least 1");
  if (uint64_t(width) * height > 0xFFFFFFFFull) throw nb::value_error("width * height: at most 2^32 - 1 rays");
  Camera cam;
  cam.eye = vec3(eye, "eye");
  cam.target = vec3(target, "target");
  cam.up = vec3(up, "up");
  cam.vfov_deg = fov;
  require_camera(cam, "eye, target, up, fov");
  const CameraFrame fr = make_camera_frame(cam, width, height);
  const Field f[] = {{"rays", DType::Float32, 6}};
  ResultBlock block(size_t(width) * height * 6 * sizeof(float), false);
  float* rays = reinterpret_cast<float*>(block.data());
  for (uint32_t j = 0; j < height; ++j)
    for (uint32_t i = 0; i < width; ++i) {
      const Ray r = primary_ray(fr, i, j);
      float* o = &rays[(size_t(j) * width + i) * 6];
      o[0] = r.org.x, o[1] = r.org.y, o[2] = r.org.z, o[3] = r.dir.x, o[4] = r.dir.y, o[5] = r.dir.z;
    }
  return result_arrays(block, f, {height, width}, size_t(width) * height, Framework::Other)[0];
}

// ---- helpers for tests and benchmarks without PyTorch / CuPy

nb::object to_device(nb::handle array) {
  const ArrayRef a = borrow_array(array, "array");
  if (a.on_device) throw nb::value_error("the array is already on the device");
  if (a.strides != std::vector<int64_t>() && a.size() > 1) {
    int64_t s = 1;
    for (size_t d = a.shape.size(); d-- > 0;) {
      if (a.shape[d] != 1 && a.strides[d] != s) throw nb::value_error("_to_device takes C-contiguous arrays");
      s *= a.shape[d];
    }
  }
  const size_t bytes = a.size() * (a.bits / 8);
  ResultBlock block(bytes, true);
  copy_host_to_device(block.data(), a.data, bytes);
  std::vector<size_t> shape(a.shape.begin(), a.shape.end());
  void* p = block.data();
  const nb::capsule owner = block.release_to_capsule();
  return nb::ndarray<nb::array_api>(p, shape.size(), shape.data(), owner, nullptr, nb::dlpack::dtype{a.code, a.bits, 1},
                                    nb::device::cuda::value)
      .cast();
}

nb::object to_host(nb::handle array) {
  const ArrayRef a = borrow_array(array, "array");
  const size_t bytes = a.size() * (a.bits / 8);
  ResultBlock block(bytes, false);
  if (a.on_device) copy_device_to_host(block.data(), a.data, bytes);
  else std::memcpy(block.data(), a.data, bytes);
  std::vector<size_t> shape(a.shape.begin(), a.shape.end());
  void* p = block.data();
  const nb::capsule owner = block.release_to_capsule();
  return nb::ndarray<nb::numpy>(p, shape.size(), shape.data(), owner, nullptr, nb::dlpack::dtype{a.code, a.bits, 1}).cast();
}

nb::tuple array_info(nb::handle array) {
  const ArrayRef a = borrow_array(array, "array");
  return nb::make_tuple(reinterpret_cast<uintptr_t>(a.data), a.device_str());
}

// ---- docstrings

const char* kSceneDoc = R"(A scene as cutrace's loaders read it: one triangle mesh, spheres, materials, camera, lights.

Returned by :func:`load` and :func:`icosphere`; pass it to :func:`render`, or its geometry to
:meth:`RaycastingScene.add_triangles`. The array properties are NumPy copies.)";

const char* kRaycastingSceneDoc = R"(Ray casting queries on cutrace's engine, with Open3D's names and conventions.

``RaycastingScene(nthreads=0, device="auto", accel="bvh")`` — ``device`` is "cpu", "cuda" or
"auto" (CUDA when usable; Open3D's "CPU:0" / "CUDA:0" are accepted); ``accel`` one of brute,
grid, hgrid, bvh, bvh-stackless, kdtree, cwbvh; ``builder`` how bvh, bvh-stackless and cwbvh build their
binary BVH: "sah" (host), "lbvh" or "ploc" (on the GPU with device="cuda"); ``kernel`` how a query is organised
on the GPU: "megakernel" (one thread per ray), "persistent" (warps fetch rays from a counter) or "wavefront"
(bvh only: traversal and intersection kernels with ray queues); ``nthreads`` the CPU threads (0 = all). ``device="cuda"``
without a usable GPU raises RuntimeError (never a silent CPU fallback).

Each ``add_triangles`` / ``add_spheres`` call adds one geometry and returns its id. The scene is
built on the first query (and rebuilt on the next query after more geometry is added).

Rays are float32 arrays of shape (..., 6): origin xyz, direction xyz (t is measured in units of
the direction's length). They are read where they are, never copied or converted: NumPy, PyTorch,
CuPy or any DLPack / __cuda_array_interface__ array, read-only ones included (np.broadcast_to, a
memory-mapped .npy); wrong dtype or shape raises TypeError / ValueError, an array whose producer
refuses to export it TypeError, results that cannot fit in memory MemoryError (before anything is
allocated). cast_rays, test_occlusions, count_intersections and list_intersections trace host rays in chunks without
the GIL: Ctrl-C stops them within a second (KeyboardInterrupt). Results have the rays' leading shape. Host rays give NumPy results (traced on the
scene's device); CUDA rays (scene on "cuda") give results on the GPU, as PyTorch tensors for
PyTorch input, CuPy arrays for CuPy input, else DLPack arrays, computed on the input's current
stream (or ``stream=``) and finished when the call returns. Results own their memory and outlive
the scene. On the GPU, the kernel that reads the (..., 6) rays writes cutrace's 8-float rays into
a scratch buffer the scene keeps (32 bytes per ray) between queries.

count_intersections, list_intersections and back-face culling (``cull_back_faces=True``: hits
whose geometric normal points along the ray are skipped) are the engine's walks of closest-hit
queries along each ray (Tracer::count_hits, list_hits), one query per hit; hits at exactly the
same t (a ray through a shared edge) count once.

Point queries (compute_closest_points, compute_distance, compute_signed_distance,
compute_occupancy, compute_winding_number) take float32 query points of shape (..., 3) and return
results of their leading shape; they traverse a BVH of their own, built on the first point query,
on the scene's device. Points on the GPU are copied to the host and results back (the queries run
on the GPU either way).)";

const char* kClosestPointsDoc = R"(Closest surface point of each query point (Open3D's keys).

Returns a dict: ``points`` float32 (..., 3), ``geometry_ids`` and ``primitive_ids`` uint32 (...),
``primitive_uvs`` float32 (..., 2) (barycentric weights of vertices 1 and 2), ``primitive_normals``
float32 (..., 3) (the unit geometric normal of the closest triangle, outward on spheres). An empty
scene gives INVALID_ID and inf points.)";
const char* kDistanceDoc = R"(Distance of each query point to the nearest surface: float32 (...).)";
const char* kSignedDistanceDoc = R"(Distance to the nearest surface, negative inside: float32 (...).

The inside test is ``method``: "parity" (Open3D's: nsamples rays from the point, odd, each
counting its crossings; most odd counts = inside; needs closed, non-intersecting meshes) or
"winding" (the generalized winding number > 1/2, also right for meshes with holes or overlaps).)";
const char* kOccupancyDoc = R"(1.0 where a query point is inside, else 0.0: float32 (...). ``method`` as in compute_signed_distance.)";
const char* kWindingDoc = R"(Generalized winding number of each query point: float32 (...), 1 inside and 0 outside a closed,
outward-oriented mesh. ``beta`` (>= 1) is the far-field accuracy of the hierarchical evaluation
(Barill et al. 2018, first order): 2 is within about 0.05 of the exact sum; inf sums every triangle
exactly.)";

const char* kCastRaysDoc = R"(Nearest hit of each ray in [tnear, tfar].

Returns a dict (Open3D's keys): ``t_hit`` float32 (...) (inf on a miss), ``geometry_ids`` uint32
(...), ``primitive_ids`` uint32 (...) (the triangle's or sphere's index within its geometry;
both 0xFFFFFFFF on a miss), ``primitive_uvs`` float32 (..., 2) (barycentric weights of vertices
1 and 2; sphere surface parameters), ``primitive_normals`` float32 (..., 3) (unit geometric
normal, (v1 - v0) × (v2 - v0) normalized; outward on spheres; 0 on a miss). ``nthreads`` is
accepted for Open3D compatibility and ignored (threads are set by the constructor).)";

const char* kOcclusionsDoc = R"(Whether each ray hits anything with tnear <= t <= tfar: a bool array of the rays' leading shape.)";
const char* kCountDoc = R"(Number of hits along each ray (t >= tnear, t <= tfar): an int32 array of the rays' leading shape.)";
const char* kListDoc = R"(Every hit along each ray, in t order, in CSR layout (Open3D's keys).

``ray_splits`` uint32 (N + 1,): the hits of ray i (rays flattened in C order) are entries
ray_splits[i] to ray_splits[i + 1]; per hit ``ray_ids``, ``geometry_ids``, ``primitive_ids``
(uint32), ``t_hit`` (float32) and ``primitive_uvs`` (float32, (K, 2)).)";

}  // namespace

void register_module(nb::module_& m) {
  m.doc() = "cutrace's nanobind module: see the package `cutrace`.";
  m.attr("__version__") = CUTRACE_VERSION;

  // cutrace::OutOfMemoryError → cutrace.OutOfMemoryError (a MemoryError) with needed_bytes / free_bytes
  static PyObject* oom = PyErr_NewExceptionWithDoc(
      "cutrace.OutOfMemoryError",
      "Memory could not be had (GPU or host). Attributes: needed_bytes, free_bytes.", PyExc_MemoryError, nullptr);
  m.attr("OutOfMemoryError") = nb::handle(oom);
  nb::register_exception_translator(
      [](const std::exception_ptr& p, void* type) {
        try {
          std::rethrow_exception(p);
        } catch (const OutOfMemoryError& e) {
          nb::object exc = nb::handle(static_cast<PyObject*>(type))(e.what());
          exc.attr("needed_bytes") = e.needed_bytes;
          exc.attr("free_bytes") = e.free_bytes;
          PyErr_SetObject(static_cast<PyObject*>(type), exc.ptr());
        } catch (const Error& e) {
          PyErr_SetString(PyExc_RuntimeError, e.what());
        }
      },
      oom);

  nb::class_<Scene>(m, "Scene", kSceneDoc)
      .def_prop_ro("num_triangles", &Scene::num_triangles)
      .def_prop_ro("num_spheres", &Scene::num_spheres)
      .def_prop_ro("num_vertices", [](const Scene& s) { return s.positions.size(); })
      .def_prop_ro("num_materials", [](const Scene& s) { return s.materials.size(); })
      .def_prop_ro("num_lights", [](const Scene& s) { return s.lights.size(); })
      .def_prop_ro("num_meshes", [](const Scene& s) { return s.meshes.size(); },
                   "Meshes placed by instances (load(..., keep_instances=True)); 0 for a flat scene.")
      .def_prop_ro("num_instances", [](const Scene& s) { return s.instances.size(); })
      .def_prop_ro("vertices", [](const Scene& s) {
        return numpy_copy(reinterpret_cast<const float*>(s.positions.data()), s.positions.size(), 3, DType::Float32);
      }, "Vertex positions, float32 (V, 3) (a copy).")
      .def_prop_ro("triangles", [](const Scene& s) {
        return numpy_copy(s.indices.data(), s.num_triangles(), 3, DType::UInt32);
      }, "Vertex indices, uint32 (T, 3) (a copy).")
      .def_prop_ro("sphere_centers", [](const Scene& s) {
        std::vector<float> c;
        for (const Sphere& sp : s.spheres) c.insert(c.end(), {sp.center.x, sp.center.y, sp.center.z});
        return numpy_copy(c.data(), s.spheres.size(), 3, DType::Float32);
      }, "Sphere centres, float32 (S, 3) (a copy).")
      .def_prop_ro("sphere_radii", [](const Scene& s) {
        std::vector<float> r;
        for (const Sphere& sp : s.spheres) r.push_back(sp.radius);
        return numpy_copy(r.data(), r.size(), 1, DType::Float32);
      }, "Sphere radii, float32 (S,) (a copy).")
      .def_prop_ro("bounds", [](const Scene& s) {
        const Aabb b = s.bounds();
        return nb::make_tuple(nb::make_tuple(b.lo.x, b.lo.y, b.lo.z), nb::make_tuple(b.hi.x, b.hi.y, b.hi.z));
      }, "((xmin, ymin, zmin), (xmax, ymax, zmax)) of every primitive.")
      .def_prop_ro("camera", [](const Scene& s) -> nb::object {
        if (!s.camera) return nb::none();
        const Camera& c = *s.camera;
        nb::dict d;
        d["eye"] = nb::make_tuple(c.eye.x, c.eye.y, c.eye.z);
        d["target"] = nb::make_tuple(c.target.x, c.target.y, c.target.z);
        d["up"] = nb::make_tuple(c.up.x, c.up.y, c.up.z);
        d["fov"] = c.vfov_deg;
        return d;
      }, "The scene file's camera as a dict (eye, target, up, fov), or None.")
      .def("__repr__", [](const Scene& s) {
        return "<cutrace.Scene: " + std::to_string(s.num_triangles()) + " triangles, " + std::to_string(s.num_spheres()) +
               " spheres, " + std::to_string(s.materials.size()) + " materials>";
      });
  register_structures(m);
  register_instances(m);

  const float inf = INFINITY;
  nb::class_<RaycastingScene>(m, "RaycastingScene", kRaycastingSceneDoc)
      .def(nb::init<unsigned, nb::handle, const std::string&, const std::string&, const std::string&, const std::string&>(),
           "nthreads"_a = 0, "device"_a = "auto", "accel"_a = "bvh", "triangle"_a = "watertight", "builder"_a = "sah",
           "kernel"_a = "megakernel")
      .def_ro_static("INVALID_ID", &kInvalidId)
      .def("add_triangles", &RaycastingScene::add_triangles, "vertex_positions"_a, "triangle_indices"_a = nb::none(),
           "Adds a triangle mesh: vertex_positions float32 (N, 3), triangle_indices integer (M, 3) "
           "(uint32 as in Open3D; int32 / int64 too). Or add_triangles(mesh) with a cutrace.Scene. Returns the "
           "geometry id. Indices out of range or non-finite vertices raise ValueError.")
      .def("update_vertices", &RaycastingScene::update_vertices, "geometry_id"_a, "vertices"_a,
           "Moves the vertices of triangle geometry geometry_id: vertices float32 (N, 3), N as added. The "
           "structure is refit (bvh, bvh-stackless, cwbvh; on the GPU for bvh and bvh-stackless) and rebuilt when its "
           "SAH cost grew past the rebuild ratio, other structures are rebuilt. Returns a dict: refit, rebuilt, "
           "sah_cost_build, sah_cost_refit, refit_ms, rebuild_ms (defaults before the first query, when nothing "
           "is built yet). A bad id, a sphere geometry, a wrong count or non-finite vertices raise ValueError.")
      .def("add_spheres", &RaycastingScene::add_spheres, "centers"_a, "radii"_a,
           "Adds spheres: centers float32 (N, 3), radii float32 (N,) or one number. Returns the geometry id.")
      .def("cast_rays", &RaycastingScene::cast_rays, "rays"_a, "nthreads"_a = 0, nb::kw_only(),
           "cull_back_faces"_a = false, "tnear"_a = 0.f, "tfar"_a = inf, "stream"_a = nb::none(), kCastRaysDoc)
      .def("test_occlusions", &RaycastingScene::test_occlusions, "rays"_a, "tnear"_a = 0.f, "tfar"_a = inf,
           "nthreads"_a = 0, nb::kw_only(), "cull_back_faces"_a = false, "stream"_a = nb::none(), kOcclusionsDoc)
      .def("count_intersections", &RaycastingScene::count_intersections, "rays"_a, "nthreads"_a = 0, nb::kw_only(),
           "cull_back_faces"_a = false, "tnear"_a = 0.f, "tfar"_a = inf, "stream"_a = nb::none(), kCountDoc)
      .def("list_intersections", &RaycastingScene::list_intersections, "rays"_a, "nthreads"_a = 0, nb::kw_only(),
           "cull_back_faces"_a = false, "tnear"_a = 0.f, "tfar"_a = inf, "stream"_a = nb::none(), kListDoc)
      .def("_closest_hit_raw", &RaycastingScene::closest_hit_raw, "rays"_a, "stream"_a = nb::none(),
           "The engine's closest-hit query (Tracer) on cutrace's raw rays, float32 (..., 8) = origin, tmin, "
           "direction, tmax: float32 (..., 4) hit records t, primitive id (uint32 bits), u, v.")
      .def("compute_closest_points", &RaycastingScene::compute_closest_points, "query_points"_a, "nthreads"_a = 0,
           kClosestPointsDoc)
      .def("compute_distance", &RaycastingScene::compute_distance, "query_points"_a, "nthreads"_a = 0, kDistanceDoc)
      .def("compute_signed_distance", &RaycastingScene::compute_signed_distance, "query_points"_a, "nthreads"_a = 0,
           "nsamples"_a = 1, nb::kw_only(), "method"_a = "parity", kSignedDistanceDoc)
      .def("compute_occupancy", &RaycastingScene::compute_occupancy, "query_points"_a, "nthreads"_a = 0,
           "nsamples"_a = 1, nb::kw_only(), "method"_a = "parity", kOccupancyDoc)
      .def("compute_winding_number", &RaycastingScene::compute_winding_number, "query_points"_a, nb::kw_only(),
           "beta"_a = PointQueries::kDefaultBeta, kWindingDoc)
      .def("commit", &RaycastingScene::commit, "Builds the acceleration structure now (queries do it when needed).")
      .def_prop_ro("device", &RaycastingScene::device, "'cpu' or 'cuda'.")
      .def_prop_ro("accel", &RaycastingScene::accel)
      .def_prop_ro("triangle", &RaycastingScene::triangle)
      .def_prop_ro("num_geometries", &RaycastingScene::num_geometries)
      .def_prop_ro("num_triangles", &RaycastingScene::num_triangles)
      .def_prop_ro("num_spheres", &RaycastingScene::num_spheres)
      .def_prop_ro("accel_bytes", &RaycastingScene::accel_bytes, "Bytes of the structure and primitive records (commits).")
      .def_prop_ro("build_ms", &RaycastingScene::build_ms, "Build time of the structure, ms (commits).")
      .def_prop_ro("last_trace_ms", &RaycastingScene::last_trace_ms,
                   "Time of the engine's last trace call, ms (CUDA events on the GPU).")
      .def_prop_ro("_last_input_ptr", &RaycastingScene::last_input_ptr, "Address the last query read its rays from.");

  m.def("load", [](nb::handle path, bool keep_instances) { return load_path(fspath(path), keep_instances); }, "path"_a,
        nb::kw_only(), "keep_instances"_a = false,
        "Loads a mesh or scene file as the CLI reads it: OBJ (+MTL), PLY, glTF/GLB, cutrace JSON, or 'demo'. "
        "keep_instances: glTF meshes used by several nodes and JSON mesh instances stay instances (trace them "
        "with InstancedScene.from_scene) instead of being copied into one mesh. "
        "FileNotFoundError for a missing file, ValueError (naming file and line) for a bad one.");
  m.def("icosphere", [](const std::vector<float>& c, float r, uint32_t levels) {
    return make_icosphere(vec3(c, "center"), r, levels);
  }, "center"_a = std::vector<float>{0.f, 0.f, 0.f}, "radius"_a = 1.f, "levels"_a = 2,
        "A closed icosphere (triangles counter-clockwise seen from outside).");
  m.def("render", &render_scene, "scene"_a, "width"_a = 640, "height"_a = 480, nb::kw_only(), "device"_a = "auto",
        "accel"_a = "bvh", "max_depth"_a = 5, "eye"_a = nb::none(), "target"_a = nb::none(), "up"_a = nb::none(),
        "fov"_a = nb::none(), "lights"_a = nb::none(), "triangle"_a = "watertight", "nthreads"_a = 0,
        "structure"_a = nb::none(), "integrator"_a = "whitted", "spp"_a = 0, "time"_a = 0.0, "seed"_a = 0,
        "aperture"_a = 0.f, "focus_distance"_a = 0.f, "env"_a = nb::none(), "env_intensity"_a = 1.f,
        "crop"_a = nb::none(),
        "pipeline"_a = "megakernel", "mipmaps"_a = true,
        "Renders a Scene (or a file path) as `cutrace render` does: a linear-RGB float32 NumPy array (height, "
        "width, 3). integrator 'whitted' or 'path' (path tracing with next-event estimation and MIS); spp samples "
        "per pixel (0: 1 for whitted, 64 for path); time: stop starting passes after this many seconds (0: none); "
        "seed: the sampler's seed; aperture, focus_distance: thin-lens depth of field; env: an equirectangular "
        ".hdr/.exr environment map (path) scaled by env_intensity; pipeline: 'megakernel' or 'wavefront' (path "
        "tracer stages over ray queues; the same image); mipmaps: False reads every texture at full resolution "
        "(no mip-mapping). The camera is the scene's (or one framing it), "
        "with eye, target, up, fov (vertical, degrees) overriding; lights [(x, y, z[, intensity]), ...] replace "
        "the scene's. device: cpu, cuda:N or auto. structure: a Structure over this scene's primitives, used "
        "instead of building `accel`. crop (x0, y0, x1, y1): only the pixels x0 <= x < x1, y0 <= y < y1 of the "
        "width x height image, an array (y1 - y0, x1 - x0, 3) equal bit for bit to that part of the full render. "
        "ValueError for bad options.");
  m.def("write_image", &write_image_array, "path"_a, "image"_a,
        "Writes a float32 (H, W, 3) linear-RGB image: .png (8-bit sRGB) or .exr (float), atomically.");
  m.def("camera_rays", &camera_rays, "width"_a, "height"_a, "eye"_a, "target"_a,
        "up"_a = std::vector<float>{0.f, 1.f, 0.f}, "fov"_a = 45.f,
        "Primary rays of a pinhole camera (cutrace's convention, vertical fov in degrees): float32 (height, width, 6).");
  m.def("cuda_available", [] { return cuda_available(); }, "Whether a CUDA device can be used.");
  m.def("structures", [] {
    nb::list out;
    for (const StructureInfo& row : kStructureTable) {
      nb::list kernels;
      kernels.append(to_string(TraceKernel::Megakernel));
      if (row.persistent) kernels.append(to_string(TraceKernel::Persistent));
      if (row.wavefront) kernels.append(to_string(TraceKernel::Wavefront));
      nb::dict d;
      d["name"] = row.name;
      d["binary_bvh"] = row.binary_bvh;
      d["kernels"] = kernels;
      out.append(d);
    }
    return out;
  }, "The acceleration structures, brute force first: for each a dict of its ``name`` (the ``accel`` argument), "
     "``binary_bvh`` (a layout of the binary BVH: ``builder`` applies) and the ``kernels`` it runs with.");
  m.def("cuda_device_description", &cuda_device_description, "The CUDA device, or why there is none.");
  m.def("_to_device", &to_device, "array"_a, "A device copy of a C-contiguous host array (DLPack, cuda:0).");
  m.def("_to_host", &to_host, "array"_a, "A NumPy copy of a contiguous array.");
  m.def("_array_info", &array_info, "array"_a, "(data address, device) of an array as cutrace reads it.");
}

}  // namespace cutrace::py

NB_MODULE(_cutrace, m) { cutrace::py::register_module(m); }
