#pragma once
// A scene of geometries, as Open3D's RaycastingScene has it: each add_triangles / add_spheres call
// is one geometry with its own id, whose primitives are numbered from 0. Built lazily: the first
// query after a change commits the scene (builds the structure, uploads it on CUDA).
#include <memory>
#include <vector>

#include "cutrace/trace/point_queries.h"
#include "cutrace/trace/tracer.h"
#include "queries.h"

namespace cutrace::py {

class GeometryScene {
 public:
  explicit GeometryScene(const TraceOptions& opt) : opt_(opt) {}

  /// Adds a triangle mesh (indices into `vertices`, 3 per triangle); returns its geometry id.
  /// Throws std::invalid_argument on an index out of range or a non-finite vertex.
  uint32_t add_triangles(const std::vector<Vec3f>& vertices, const std::vector<int64_t>& indices);
  /// Adds spheres; returns their geometry id. Throws std::invalid_argument on a bad sphere.
  uint32_t add_spheres(const std::vector<Sphere>& spheres);

  /// Moves the vertices of triangle geometry `geometry_id` (as many as it was added with). A
  /// committed scene refits or rebuilds its structure (Tracer::update_vertices) and returns what it
  /// did; an uncommitted one just takes the vertices (stats all default). Throws
  /// std::invalid_argument, changing nothing, on a bad id, a sphere geometry, a wrong count or a
  /// non-finite vertex.
  UpdateStats update_vertices(uint32_t geometry_id, const std::vector<Vec3f>& vertices);

  /// The queries of the committed scene (commits first if geometry was added since).
  QueryBackend& queries();
  /// The engine's tracer of the committed scene.
  Tracer& tracer();
  /// The point queries of the committed scene (their BVH is built on the first call).
  PointQueries& points();
  /// The primitive tables of the committed scene (geometry / local ids, normals).
  const HostTables& tables();

  const TraceOptions& options() const { return opt_; }
  uint32_t num_geometries() const { return uint32_t(geometries_.size()); }
  uint32_t num_triangles() const { return uint32_t(indices_.size() / 3); }
  uint32_t num_spheres() const { return uint32_t(spheres_.size()); }
  bool committed() const { return tracer_ != nullptr; }

 private:
  struct Geometry {
    bool spheres;
    uint32_t first;  ///< first triangle / sphere in the scene's arrays
    uint32_t count;
    uint32_t first_vertex = 0;  ///< triangles: their vertices in positions_
    uint32_t num_vertices = 0;
  };
  void commit();
  /// The triangle normals of tables_ from positions_.
  void set_normals();
  /// queries_ over tracer_ and tables_.
  void make_queries();
  Scene as_scene() const;
  uint32_t next_geometry_id(size_t prims) const;

  TraceOptions opt_;
  std::vector<Vec3f> positions_;
  std::vector<uint32_t> indices_;
  std::vector<Sphere> spheres_;
  std::vector<Geometry> geometries_;
  HostTables tables_;
  std::unique_ptr<Tracer> tracer_;
  std::unique_ptr<QueryBackend> queries_;
  std::unique_ptr<PointQueries> points_;
};

}  // namespace cutrace::py
