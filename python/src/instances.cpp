// cutrace.InstancedScene (instances.h): meshes and their instances, a Tracer over them made on the
// first query, closest and any hit with instance ids and ray masks, update_instances.
#include "instances.h"

#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/unique_ptr.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "arrays.h"
#include "cutrace/accel/structures.h"
#include "cutrace/core/error.h"
#include "cutrace/scene/scene.h"
#include "cutrace/trace/tracer.h"
#include "structures.h"

namespace nb = nanobind;
using namespace nb::literals;

namespace cutrace::py {
namespace {

using FloatArray = nb::ndarray<const float, nb::c_contig, nb::device::cpu>;
using MaskArray = nb::ndarray<const uint32_t, nb::c_contig, nb::device::cpu>;

/// A NumPy array of `shape` that owns a copy of `v`.
template <class T>
nb::object numpy_of(std::vector<T>&& v, std::vector<size_t> shape) {
  auto* owned = new std::vector<T>(std::move(v));
  nb::capsule owner(owned, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return nb::ndarray<nb::numpy, T>(owned->data(), shape.size(), shape.data(), owner).cast();
}

/// A transform from None (the identity), a (3, 4) array or a (4, 4) one whose last row is 0 0 0 1.
Transform3x4 transform_of(nb::handle obj, const std::string& what) {
  Transform3x4 t;
  if (obj.is_none()) return t;
  const nb::object a = nb::module_::import_("numpy").attr("ascontiguousarray")(obj, "dtype"_a = "float64");
  const nb::tuple shape = nb::cast<nb::tuple>(a.attr("shape"));
  const bool three = shape.size() == 2 && nb::cast<size_t>(shape[0]) == 3 && nb::cast<size_t>(shape[1]) == 4;
  const bool four = shape.size() == 2 && nb::cast<size_t>(shape[0]) == 4 && nb::cast<size_t>(shape[1]) == 4;
  if (!three && !four) throw nb::value_error((what + ": a transform is a (3, 4) or (4, 4) array").c_str());
  const auto m = nb::cast<nb::ndarray<const double, nb::c_contig, nb::device::cpu>>(a);
  const double* d = m.data();
  if (four && !(d[12] == 0.0 && d[13] == 0.0 && d[14] == 0.0 && d[15] == 1.0))
    throw nb::value_error((what + ": the last row of a (4, 4) transform must be 0 0 0 1 (an affine map)").c_str());
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) t.m[r][c] = float(d[4 * r + c]);
  return t;
}

/// The rays of a float32 (..., 6) array (origin, direction: Open3D's layout) in [tnear, tfar], and
/// their leading shape.
std::vector<Ray> rays_of(const FloatArray& a, float tnear, float tfar, std::vector<size_t>* lead) {
  if (a.ndim() < 2 || a.shape(a.ndim() - 1) != 6)
    throw nb::value_error("rays must be a float32 array of shape (..., 6): origin xyz, direction xyz");
  if (!(tnear >= 0.f) || !(tfar >= tnear)) throw nb::value_error("need 0 <= tnear <= tfar");
  lead->clear();
  size_t n = 1;
  for (size_t d = 0; d + 1 < a.ndim(); ++d) {
    lead->push_back(a.shape(d));
    n *= a.shape(d);
  }
  std::vector<Ray> rays(n);
  const float* f = a.data();
  for (size_t i = 0; i < n; ++i, f += 6) rays[i] = Ray{Vec3f(f[0], f[1], f[2]), tnear, Vec3f(f[3], f[4], f[5]), tfar};
  return rays;
}

class InstancedScene {
 public:
  InstancedScene(const std::string& device, const std::string& accel, unsigned nthreads) {
    int index = 0;
    opt_.device = parse_device_index(device, &index);
    opt_.device_index = index;
    opt_.accel = value_errors([&] { return parse_accel(accel); });
    opt_.threads = nthreads;
    opt_.build.threads = nthreads;
  }

  static std::unique_ptr<InstancedScene> from_scene(const Scene& s, const std::string& device, const std::string& accel,
                                                    unsigned nthreads) {
    auto out = std::make_unique<InstancedScene>(device, accel, nthreads);
    value_errors([&] {
      s.check_instances();
      return 0;
    });
    out->scene_.meshes = s.meshes;
    out->scene_.instances = s.instances;
    out->scene_.positions = s.positions;
    out->scene_.indices = s.indices;
    out->scene_.spheres = s.spheres;
    return out;
  }

  uint32_t add_mesh(nb::handle vertices, nb::handle triangles) {
    Scene mesh;
    if (triangles.is_none()) {
      if (!nb::isinstance<Scene>(vertices))
        throw nb::type_error("add_mesh(vertex_positions, triangle_indices), or add_mesh(scene) with a cutrace.Scene");
      const Scene& s = nb::cast<const Scene&>(vertices);
      if (s.has_instances() || !s.spheres.empty())
        throw nb::value_error("add_mesh: a mesh holds triangles only (this Scene has instances or spheres)");
      mesh.positions = s.positions;
      mesh.indices = s.indices;
    } else {
      const auto v = nb::cast<FloatArray>(vertices);
      const auto t = nb::cast<nb::ndarray<const uint32_t, nb::c_contig, nb::device::cpu>>(
          nb::module_::import_("numpy").attr("ascontiguousarray")(triangles, "dtype"_a = "uint32"));
      if (v.ndim() != 2 || v.shape(1) != 3) throw nb::value_error("vertex_positions must have shape (N, 3)");
      if (t.ndim() != 2 || t.shape(1) != 3) throw nb::value_error("triangle_indices must have shape (M, 3)");
      const float* f = v.data();
      for (size_t i = 0; i < v.shape(0); ++i) mesh.positions.push_back(Vec3f(f[3 * i], f[3 * i + 1], f[3 * i + 2]));
      for (size_t i = 0; i < 3 * t.shape(0); ++i) {
        if (t.data()[i] >= v.shape(0))
          throw nb::value_error(("triangle_indices: index " + std::to_string(t.data()[i]) + " of triangle " +
                                 std::to_string(i / 3) + " is not below the " + std::to_string(v.shape(0)) + " vertices").c_str());
        mesh.indices.push_back(t.data()[i]);
      }
    }
    std::lock_guard<std::mutex> lock(mutex_);
    scene_.meshes.push_back(std::move(mesh));
    tracer_.reset();
    return uint32_t(scene_.meshes.size() - 1);
  }

  uint32_t add_instance(uint32_t mesh_id, nb::handle transform, uint32_t mask) {
    std::lock_guard<std::mutex> lock(mutex_);
    const std::string what = "instance " + std::to_string(scene_.instances.size());
    if (mesh_id >= scene_.meshes.size())
      throw nb::value_error((what + ": mesh " + std::to_string(mesh_id) + " does not exist (" +
                             std::to_string(scene_.meshes.size()) + " meshes)").c_str());
    Instance in;
    in.mesh = mesh_id;
    in.transform = transform_of(transform, what);
    in.mask = mask;
    value_errors([&] { return inverse_transform(in.transform, what); });
    scene_.instances.push_back(in);
    tracer_.reset();
    return uint32_t(scene_.instances.size() - 1);
  }

  nb::dict cast_rays(const FloatArray& rays, nb::handle ray_masks, float tnear, float tfar) {
    std::vector<size_t> lead;
    const std::vector<Ray> r = rays_of(rays, tnear, tfar, &lead);
    const std::vector<uint32_t> masks = masks_of(ray_masks, r.size());
    const size_t n = r.size();
    std::vector<Hit> hits(n);
    std::vector<uint32_t> ids(n);
    std::vector<float> th(n), uv(2 * n), normals(3 * n);
    std::vector<uint32_t> prim(n);
    {
      nb::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      value_errors([&] {
        tracer().closest_hit_instances(r.data(), n, hits.data(), InstanceArrays{masks.empty() ? nullptr : masks.data(), ids.data()});
        return 0;
      });
      for (size_t i = 0; i < n; ++i) {
        th[i] = hits[i].t;
        prim[i] = hits[i].prim;
        uv[2 * i] = hits[i].u;
        uv[2 * i + 1] = hits[i].v;
        const Vec3f nv = hits[i].valid() ? world_normal(ids[i], hits[i], r[i]) : Vec3f(0.f);
        for (int c = 0; c < 3; ++c) normals[3 * i + c] = nv[c];
      }
    }
    std::vector<size_t> uv_shape = lead, n_shape = lead;
    uv_shape.push_back(2);
    n_shape.push_back(3);
    nb::dict d;
    d["t_hit"] = numpy_of(std::move(th), lead);
    d["geometry_ids"] = numpy_of(std::move(ids), lead);
    d["primitive_ids"] = numpy_of(std::move(prim), lead);
    d["primitive_uvs"] = numpy_of(std::move(uv), uv_shape);
    d["primitive_normals"] = numpy_of(std::move(normals), n_shape);
    return d;
  }

  nb::object test_occlusions(const FloatArray& rays, nb::handle ray_masks, float tnear, float tfar) {
    std::vector<size_t> lead;
    const std::vector<Ray> r = rays_of(rays, tnear, tfar, &lead);
    const std::vector<uint32_t> masks = masks_of(ray_masks, r.size());
    std::vector<uint8_t> occ(r.size());
    {
      nb::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      value_errors([&] {
        tracer().any_hit_instances(r.data(), r.size(), occ.data(), InstanceArrays{masks.empty() ? nullptr : masks.data(), nullptr});
        return 0;
      });
    }
    return numpy_of(std::move(occ), lead).attr("astype")("bool");
  }

  nb::object count_intersections(const FloatArray& rays, float tnear, float tfar, bool cull) {
    std::vector<size_t> lead;
    const std::vector<Ray> r = rays_of(rays, tnear, tfar, &lead);
    std::vector<uint32_t> counts(r.size());
    {
      nb::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      value_errors([&] {
        tracer().count_hits(r.data(), r.size(), counts.data(), HitFilter{cull});
        return 0;
      });
    }
    return numpy_of(std::move(counts), lead).attr("astype")("int32");
  }

  nb::dict list_intersections(const FloatArray& rays, float tnear, float tfar, bool cull) {
    std::vector<size_t> lead;
    const std::vector<Ray> r = rays_of(rays, tnear, tfar, &lead);
    std::vector<uint32_t> splits(r.size() + 1), ray_ids, geometry, primitive;
    std::vector<float> th, uv;
    {
      nb::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      std::vector<ListedHit> listed;
      value_errors([&] {
        tracer().list_hits(r.data(), r.size(), splits.data(), [&](size_t m) {
          listed.resize(m);
          return listed.data();
        }, HitFilter{cull});
        return 0;
      });
      // the walks number primitives as the flattened scene does: back to (instance, id in its mesh)
      const std::vector<uint32_t> first = first_prims();
      for (const ListedHit& l : listed) {
        const uint32_t inst = uint32_t(std::upper_bound(first.begin(), first.end(), l.hit.prim) - first.begin() - 1);
        ray_ids.push_back(l.ray);
        geometry.push_back(inst);
        primitive.push_back(l.hit.prim - first[inst]);
        th.push_back(l.hit.t);
        uv.push_back(l.hit.u);
        uv.push_back(l.hit.v);
      }
    }
    const size_t total = th.size();
    nb::dict d;
    d["ray_splits"] = numpy_of(std::move(splits), {r.size() + 1});
    d["ray_ids"] = numpy_of(std::move(ray_ids), {total});
    d["geometry_ids"] = numpy_of(std::move(geometry), {total});
    d["primitive_ids"] = numpy_of(std::move(primitive), {total});
    d["t_hit"] = numpy_of(std::move(th), {total});
    d["primitive_uvs"] = numpy_of(std::move(uv), {total, 2});
    return d;
  }

  nb::dict update_instances(nb::handle transforms, nb::handle masks) {
    const size_t count = num_added();
    std::vector<Transform3x4> t;
    std::vector<uint32_t> m;
    if (!transforms.is_none()) {
      const nb::object a = nb::module_::import_("numpy").attr("asarray")(transforms, "dtype"_a = "float64");
      const size_t given = nb::len(a);
      if (given != count)
        throw nb::value_error(("update_instances: " + std::to_string(given) + " transforms given, but the scene has " +
                               std::to_string(count) + " instances").c_str());
      for (size_t i = 0; i < count; ++i) t.push_back(transform_of(a.attr("__getitem__")(i), "instance " + std::to_string(i)));
    }
    if (!masks.is_none()) m = masks_of(masks, count, "masks");
    UpdateStats u;
    double cost = -1.0;
    {
      // never wait for the GIL while holding the mutex: the other calls take it with the GIL held
      nb::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      value_errors([&] {
        if (scene_.instances.size() != count) throw Error("update_instances: instances were added meanwhile");
        u = tracer().update_instances(t.empty() ? nullptr : t.data(), m.empty() ? nullptr : m.data(), count);
        return 0;
      });
      for (size_t i = 0; i < count; ++i) {
        if (!t.empty()) scene_.instances[i].transform = t[i];
        if (!m.empty()) scene_.instances[i].mask = m[i];
      }
      cost = tracer_->build_stats().sah_cost;
    }
    nb::dict d;
    d["rebuilt"] = u.rebuilt;
    d["rebuild_ms"] = u.rebuild_ms;
    d["sah_cost_build"] = u.sah_cost_build;
    d["sah_cost"] = cost;
    return d;
  }

  void commit() {
    nb::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(mutex_);
    value_errors([&] { return &tracer(); });
  }

  /// Instances added (or taken from a Scene), without the scene's own geometry.
  size_t num_added() {
    std::lock_guard<std::mutex> lock(mutex_);
    return scene_.instances.size();
  }
  uint32_t num_meshes() {
    std::lock_guard<std::mutex> lock(mutex_);
    return uint32_t(scene_.meshes.size());
  }
  uint32_t num_instances() {
    std::lock_guard<std::mutex> lock(mutex_);
    return uint32_t(scene_.instances.size() + (scene_.num_primitives() > 0 ? 1 : 0));
  }
  std::string device() const { return to_string(opt_.device); }
  std::string accel() const { return to_string(opt_.accel); }
  size_t accel_bytes() {
    std::lock_guard<std::mutex> lock(mutex_);
    return value_errors([&] { return tracer().accel_bytes(); });
  }

 private:
  /// n ray masks from None (none: every ray sees every instance) or a uint32 array of n entries.
  static std::vector<uint32_t> masks_of(nb::handle obj, size_t n, const char* what = "ray_masks") {
    if (obj.is_none()) return {};
    const auto a = nb::cast<MaskArray>(nb::module_::import_("numpy").attr("ascontiguousarray")(obj, "dtype"_a = "uint32"));
    if (a.size() != n)
      throw nb::value_error((std::string(what) + " must have " + std::to_string(n) + " entries, got " + std::to_string(a.size())).c_str());
    return std::vector<uint32_t>(a.data(), a.data() + n);
  }

  /// Where each traced instance's primitives start in the flattened numbering (mutex_ held): the
  /// instances in id order, then the scene's own geometry.
  std::vector<uint32_t> first_prims() const {
    std::vector<uint32_t> first;
    uint32_t next = 0;
    for (const Instance& in : scene_.instances) {
      first.push_back(next);
      next += scene_.meshes[in.mesh].num_primitives();
    }
    if (scene_.num_primitives() > 0) first.push_back(next);
    return first;
  }

  /// The Tracer over the scene, made on first use (mutex_ held).
  Tracer& tracer() {
    if (!tracer_) {
      if (scene_.instances.empty()) throw Error("this InstancedScene has no instances yet (add_instance)");
      tracer_ = std::make_unique<Tracer>(scene_, opt_);
    }
    return *tracer_;
  }

  /// The unit geometric normal in world space of hit h of instance `id`: the mesh's triangle with
  /// its vertices placed by the transform (as Scene::flattened places them), or a sphere's outward
  /// normal, for the scene's own geometry (the last instance).
  Vec3f world_normal(uint32_t id, const Hit& h, const Ray& r) const {
    const bool own = id == scene_.instances.size();
    const Scene& mesh = own ? scene_ : scene_.meshes[scene_.instances[id].mesh];
    if (h.prim >= mesh.num_triangles()) {
      const Sphere& s = mesh.spheres[h.prim - mesh.num_triangles()];
      return normalize(r.org + r.dir * h.t - s.center);
    }
    double p[3][3];
    for (int k = 0; k < 3; ++k) {
      const Vec3f v = mesh.positions[mesh.indices[3 * h.prim + k]];
      for (int c = 0; c < 3; ++c) {
        if (own) {
          p[k][c] = v[c];
          continue;
        }
        const float(*m)[4] = scene_.instances[id].transform.m;
        p[k][c] = double(m[c][0]) * v.x + double(m[c][1]) * v.y + double(m[c][2]) * v.z + double(m[c][3]);
      }
    }
    const double e1[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
    const double e2[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
    const double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    const double l = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    return l > 0.0 ? Vec3f(float(n[0] / l), float(n[1] / l), float(n[2] / l)) : Vec3f(0.f);
  }

  TraceOptions opt_;
  Scene scene_;  ///< meshes, instances and (from_scene) the scene's own geometry
  std::unique_ptr<Tracer> tracer_;
  std::mutex mutex_;
};

}  // namespace

void register_instances(nb::module_& m) {
  const float inf = INFINITY;
  nb::class_<InstancedScene>(m, "InstancedScene",
                             "A two-level scene (docs/instancing.md): meshes stored once, placed by instances (a 3x4 "
                             "object-to-world transform and a visibility mask each), traced over one structure per "
                             "mesh and a BVH over the instances. ``geometry_ids`` in the results are instance ids.")
      .def(nb::init<const std::string&, const std::string&, unsigned>(), "device"_a = "cpu", "accel"_a = "bvh",
           "nthreads"_a = 0, "An empty scene traced on `device` (cpu, cuda:N) with `accel` over every mesh.")
      .def_static("from_scene", &InstancedScene::from_scene, "scene"_a, "device"_a = "cpu", "accel"_a = "bvh",
                  "nthreads"_a = 0,
                  "The meshes and instances of a Scene (cutrace.load(path, keep_instances=True)); its own geometry, "
                  "if any, is one more instance (id num_instances - 1, identity transform, every mask bit).")
      .def("add_mesh", &InstancedScene::add_mesh, "vertex_positions"_a, "triangle_indices"_a = nb::none(),
           "Adds a triangle mesh (float32 (N, 3) vertices, integer (M, 3) indices, or a cutrace.Scene of triangles); "
           "returns its mesh id.")
      .def("add_instance", &InstancedScene::add_instance, "mesh_id"_a, "transform"_a = nb::none(), "mask"_a = 0xFFFFFFFFu,
           "Places mesh `mesh_id` by `transform` ((3, 4) or (4, 4) object-to-world, None: identity) with visibility "
           "`mask` (a ray sees it when ray mask & mask != 0); returns the instance id. ValueError for a missing mesh or "
           "a non-finite or singular transform.")
      .def("cast_rays", &InstancedScene::cast_rays, "rays"_a, nb::kw_only(), "ray_masks"_a = nb::none(), "tnear"_a = 0.f,
           "tfar"_a = inf,
           "Nearest hits of float32 rays (..., 6): t_hit, geometry_ids (the instance id; 0xFFFFFFFF on a miss), "
           "primitive_ids (within the instance's mesh), primitive_uvs, primitive_normals (unit, world space). "
           "ray_masks: uint32 per ray (None: every instance).")
      .def("test_occlusions", &InstancedScene::test_occlusions, "rays"_a, nb::kw_only(), "ray_masks"_a = nb::none(),
           "tnear"_a = 0.f, "tfar"_a = inf, "True where a ray hits an instance it sees within [tnear, tfar].")
      .def("count_intersections", &InstancedScene::count_intersections, "rays"_a, nb::kw_only(), "tnear"_a = 0.f,
           "tfar"_a = inf, "cull_back_faces"_a = false,
           "Hits of each ray within [tnear, tfar] (int32), every instance seen (RaycastingScene's semantics: hits at "
           "the very same t count once).")
      .def("list_intersections", &InstancedScene::list_intersections, "rays"_a, nb::kw_only(), "tnear"_a = 0.f,
           "tfar"_a = inf, "cull_back_faces"_a = false,
           "Every hit of every ray in t order: ray_splits, ray_ids, geometry_ids (instance ids), primitive_ids, t_hit, "
           "primitive_uvs (Open3D's list_intersections keys).")
      .def("update_instances", &InstancedScene::update_instances, "transforms"_a = nb::none(), "masks"_a = nb::none(),
           "New transforms ((K, 3, 4) or (K, 4, 4)) and/or masks (K uint32) for the K instances added (not the scene's "
           "own geometry): the meshes' structures stay, the top level is rebuilt (Tracer::update_instances). Returns "
           "rebuilt, rebuild_ms, sah_cost_build (the top level's before) and sah_cost (after). ValueError, changing "
           "nothing, for a wrong count or a bad transform (naming the instance).")
      .def("commit", &InstancedScene::commit, "Builds the structures now (queries do it when needed).")
      .def_prop_ro("num_meshes", &InstancedScene::num_meshes)
      .def_prop_ro("num_instances", &InstancedScene::num_instances,
                   "Instances traced: those added, and one more for a Scene's own geometry (from_scene).")
      .def_prop_ro("device", &InstancedScene::device)
      .def_prop_ro("accel", &InstancedScene::accel)
      .def_prop_ro("accel_bytes", &InstancedScene::accel_bytes, "Bytes of both levels (commits).");
}

}  // namespace cutrace::py
