// GeometryScene: geometries in, one cutrace Scene + Tracer + primitive tables out on commit.
#include "geometry_scene.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "cutrace/accel/faces.h"
#include "cutrace/scene/scene.h"

namespace cutrace::py {
uint32_t GeometryScene::next_geometry_id(size_t prims) const {
  const uint64_t total = uint64_t(num_triangles()) + num_spheres() + prims;
  if (total >= kInvalidId) throw std::invalid_argument("a scene holds at most 2^32 - 2 primitives");
  return uint32_t(geometries_.size());
}

uint32_t GeometryScene::add_triangles(const std::vector<Vec3f>& vertices, const std::vector<int64_t>& indices) {
  const size_t nt = indices.size() / 3;
  const uint32_t id = next_geometry_id(nt);
  if (positions_.size() + vertices.size() >= kInvalidId) throw std::invalid_argument("a scene holds at most 2^32 - 2 vertices");
  for (size_t v = 0; v < vertices.size(); ++v)
    if (!is_finite(vertices[v]))
      throw std::invalid_argument("vertex " + std::to_string(v) + " is not finite");
  for (size_t k = 0; k < indices.size(); ++k)
    if (indices[k] < 0 || uint64_t(indices[k]) >= vertices.size())
      throw std::invalid_argument("triangle " + std::to_string(k / 3) + " has vertex index " + std::to_string(indices[k]) +
                                  ", out of range for " + std::to_string(vertices.size()) + " vertices");
  const uint32_t base = uint32_t(positions_.size());
  geometries_.push_back({false, num_triangles(), uint32_t(nt), uint32_t(positions_.size()), uint32_t(vertices.size())});
  positions_.insert(positions_.end(), vertices.begin(), vertices.end());
  for (int64_t i : indices) indices_.push_back(base + uint32_t(i));
  queries_.reset();
  tracer_.reset();
  points_.reset();
  return id;
}

uint32_t GeometryScene::add_spheres(const std::vector<Sphere>& spheres) {
  const uint32_t id = next_geometry_id(spheres.size());
  for (size_t k = 0; k < spheres.size(); ++k)
    if (!is_finite(spheres[k].center) || !std::isfinite(spheres[k].radius) || !(spheres[k].radius > 0.f))
      throw std::invalid_argument("sphere " + std::to_string(k) + " needs a finite centre and a finite radius > 0");
  geometries_.push_back({true, num_spheres(), uint32_t(spheres.size())});
  spheres_.insert(spheres_.end(), spheres.begin(), spheres.end());
  queries_.reset();
  tracer_.reset();
  points_.reset();
  return id;
}

void GeometryScene::commit() {
  queries_.reset();
  tracer_.reset();
  points_.reset();
  const uint32_t nt = num_triangles(), np = nt + num_spheres();
  HostTables t;
  t.num_triangles = nt;
  t.geometry_id.resize(np);
  t.local_id.resize(np);
  for (uint32_t g = 0; g < geometries_.size(); ++g) {
    const Geometry& geo = geometries_[g];
    const uint32_t first = geo.spheres ? nt + geo.first : geo.first;
    for (uint32_t k = 0; k < geo.count; ++k) {
      t.geometry_id[first + k] = g;
      t.local_id[first + k] = k;
    }
  }
  t.spheres = spheres_;
  tables_ = std::move(t);
  set_normals();

  const Scene scene = as_scene();
  TraceOptions opt = opt_;
  if (np == 0) opt.accel = AccelKind::Brute;  // nothing to build: every ray misses
  tracer_ = std::make_unique<Tracer>(scene, opt);
  make_queries();
}

void GeometryScene::set_normals() {
  const uint32_t nt = num_triangles();
  tables_.tri_normal.resize(nt);
  for (uint32_t i = 0; i < nt; ++i)
    tables_.tri_normal[i] =
        unit_triangle_normal(positions_[indices_[3 * i]], positions_[indices_[3 * i + 1]], positions_[indices_[3 * i + 2]]);
}

void GeometryScene::make_queries() {
  queries_ = opt_.device == DeviceKind::Cuda ? make_gpu_queries(*tracer_, tables_)
                                             : make_cpu_queries(*tracer_, tables_, opt_.threads);
}

UpdateStats GeometryScene::update_vertices(uint32_t geometry_id, const std::vector<Vec3f>& vertices) {
  if (geometry_id >= geometries_.size())
    throw std::invalid_argument("no geometry " + std::to_string(geometry_id) + ": the scene has " +
                                std::to_string(geometries_.size()));
  const Geometry& g = geometries_[geometry_id];
  if (g.spheres)
    throw std::invalid_argument("geometry " + std::to_string(geometry_id) + " holds spheres; update_vertices moves triangle meshes");
  if (vertices.size() != g.num_vertices)
    throw std::invalid_argument("geometry " + std::to_string(geometry_id) + " has " + std::to_string(g.num_vertices) +
                                " vertices, got " + std::to_string(vertices.size()));
  for (size_t v = 0; v < vertices.size(); ++v)
    if (!is_finite(vertices[v])) throw std::invalid_argument("vertex " + std::to_string(v) + " is not finite");
  std::copy(vertices.begin(), vertices.end(), positions_.begin() + g.first_vertex);
  points_.reset();  // its BVH is built over the old vertices
  if (!tracer_) return UpdateStats{};
  queries_.reset();
  const UpdateStats u = tracer_->update_vertices(positions_.data(), positions_.size());
  set_normals();
  make_queries();
  return u;
}

QueryBackend& GeometryScene::queries() {
  if (!queries_) commit();
  return *queries_;
}

Scene GeometryScene::as_scene() const {
  Scene scene;
  scene.positions = positions_;
  scene.indices = indices_;
  scene.spheres = spheres_;
  return scene;
}

PointQueries& GeometryScene::points() {
  if (!queries_) commit();
  if (!points_) points_ = std::make_unique<PointQueries>(as_scene(), opt_);
  return *points_;
}

const HostTables& GeometryScene::tables() {
  if (!queries_) commit();
  return tables_;
}

Tracer& GeometryScene::tracer() {
  if (!queries_) commit();
  return *tracer_;
}

}  // namespace cutrace::py
