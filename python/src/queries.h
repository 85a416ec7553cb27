#pragma once
// Python-facing queries over a cutrace::Tracer (host API): the rays as the caller gave them, the
// tables that turn cutrace's primitive ids into Open3D-style geometry / primitive ids and normals,
// the layouts of the output blocks, and the two query backends (CPU: cpu_queries.cpp; CUDA:
// gpu_queries.cu, or gpu_queries_stub.cpp in a build without CUDA).
//
// Every query is a query of the one Tracer (its multi-hit queries — count, list, back-face
// culling — included); this layer only reads the caller's rays and writes Open3D's layout.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "cutrace/accel/faces.h"
#include "cutrace/core/error.h"
#include "cutrace/core/ray.h"
#include "cutrace/geometry/sphere.h"
#include "cutrace/trace/tracer.h"

namespace cutrace::py {

/// N rays of six float32 (origin xyz, direction xyz), read in place: component c of ray i is
/// data[i * ray_stride + c * comp_stride] (strides in floats). Host or device memory.
struct RaysView {
  const float* data = nullptr;
  size_t n = 0;
  int64_t ray_stride = 6, comp_stride = 1;
  bool on_device = false;
};

struct QueryOptions {
  float tnear = 0.f;              ///< hits with t < tnear are ignored
  float tfar = INFINITY;          ///< hits with t > tfar are ignored
  bool cull_back_faces = false;   ///< ignore hits whose geometric normal faces along the ray
  void* stream = nullptr;         ///< cudaStream_t the CUDA backend runs on (null: legacy default)
};

/// Per-primitive tables, indexed by cutrace's primitive id (triangles first, then spheres);
/// host or device memory, as the backend reads them.
struct PrimTables {
  const uint32_t* geometry_id;  ///< which add_* call added the primitive
  const uint32_t* local_id;     ///< the primitive's index within its geometry
  FaceView faces;               ///< triangle normals and spheres (the hits' normals)
};

/// The host copy of the tables (GeometryScene fills it on commit).
struct HostTables {
  std::vector<uint32_t> geometry_id, local_id;
  std::vector<Vec3f> tri_normal;
  std::vector<Sphere> spheres;
  uint32_t num_triangles = 0;

  PrimTables view() const {
    return {geometry_id.data(), local_id.data(),
            FaceView{tri_normal.data(), spheres.data(), num_triangles, uint32_t(geometry_id.size())}};
  }
};

// ---- output blocks: one allocation per query result, its arrays at 256-byte aligned offsets

enum class DType : uint8_t { Float32, UInt32, Int32, Bool };
inline size_t dtype_size(DType d) { return d == DType::Bool ? 1 : 4; }

/// One array of a result: `inner` values per record (1: shape (…), 2 or 3: shape (…, inner)).
struct Field {
  const char* name;
  DType dtype;
  uint32_t inner;
};

/// The Open3D names and types of each query's results.
inline constexpr Field kClosestFields[] = {{"t_hit", DType::Float32, 1},
                                           {"geometry_ids", DType::UInt32, 1},
                                           {"primitive_ids", DType::UInt32, 1},
                                           {"primitive_uvs", DType::Float32, 2},
                                           {"primitive_normals", DType::Float32, 3}};
inline constexpr Field kOcclusionFields[] = {{"occluded", DType::Bool, 1}};
inline constexpr Field kCountFields[] = {{"intersections", DType::Int32, 1}};
inline constexpr Field kSplitFields[] = {{"ray_splits", DType::UInt32, 1}};
inline constexpr Field kListFields[] = {{"ray_ids", DType::UInt32, 1},
                                        {"geometry_ids", DType::UInt32, 1},
                                        {"primitive_ids", DType::UInt32, 1},
                                        {"t_hit", DType::Float32, 1},
                                        {"primitive_uvs", DType::Float32, 2}};

/// Byte offsets of `fields` for `records` records in one block.
struct BlockLayout {
  static constexpr size_t kAlign = 256;
  static constexpr size_t kMaxFields = 8;
  size_t offset[kMaxFields] = {};
  size_t bytes = 0;

  template <size_t K>
  BlockLayout(const Field (&fields)[K], size_t records) {
    static_assert(K <= kMaxFields, "too many fields");
    for (size_t k = 0; k < K; ++k) {
      offset[k] = (bytes + kAlign - 1) / kAlign * kAlign;
      bytes = offset[k] + records * fields[k].inner * dtype_size(fields[k].dtype);
    }
  }
};

/// cast_rays' results for n rays, in the block at `base`.
struct ClosestOut {
  float* t;
  uint32_t* geometry;
  uint32_t* primitive;
  float* uv;
  float* normal;

  static ClosestOut at(uint8_t* base, size_t n) {
    const BlockLayout l(kClosestFields, n);
    return {reinterpret_cast<float*>(base + l.offset[0]), reinterpret_cast<uint32_t*>(base + l.offset[1]),
            reinterpret_cast<uint32_t*>(base + l.offset[2]), reinterpret_cast<float*>(base + l.offset[3]),
            reinterpret_cast<float*>(base + l.offset[4])};
  }
};

/// list_intersections' results for `total` hits, in the block at `base`.
struct ListOut {
  uint32_t* ray;
  uint32_t* geometry;
  uint32_t* primitive;
  float* t;
  float* uv;

  static ListOut at(uint8_t* base, size_t total) {
    const BlockLayout l(kListFields, total);
    return {reinterpret_cast<uint32_t*>(base + l.offset[0]), reinterpret_cast<uint32_t*>(base + l.offset[1]),
            reinterpret_cast<uint32_t*>(base + l.offset[2]), reinterpret_cast<float*>(base + l.offset[3]),
            reinterpret_cast<float*>(base + l.offset[4])};
  }
};

// ---- the backends

/// Queries of one committed scene. Output blocks are laid out as above and live in the memory
/// space of the rays (host or device); the CUDA backend stages host rays and results itself.
class QueryBackend {
 public:
  virtual ~QueryBackend() = default;
  virtual void cast_rays(const RaysView& rays, const QueryOptions& opt, uint8_t* out) = 0;
  virtual void test_occlusions(const RaysView& rays, const QueryOptions& opt, uint8_t* out) = 0;
  virtual void count_intersections(const RaysView& rays, const QueryOptions& opt, uint8_t* out) = 0;
  /// Fills `splits` (n + 1 uint32), then calls allocate(total hits) for the block of the hits.
  virtual void list_intersections(const RaysView& rays, const QueryOptions& opt, uint8_t* splits,
                                  const std::function<uint8_t*(size_t)>& allocate) = 0;
  /// The engine's closest-hit query on cutrace's 8-float rays, as Tracer runs it.
  virtual void closest_hit_raw(const Ray* rays, size_t n, bool on_device, Hit* hits, void* stream) = 0;
};

std::unique_ptr<QueryBackend> make_cpu_queries(Tracer& tracer, const HostTables& tables, unsigned threads);
/// Uploads the tables; throws cutrace::Error in a build without CUDA.
std::unique_ptr<QueryBackend> make_gpu_queries(Tracer& tracer, const HostTables& tables);

/// OutOfMemoryError for a failed host allocation of `bytes`, with the memory available now.
OutOfMemoryError host_out_of_memory(const char* what, size_t bytes);
/// Throws host_out_of_memory when `bytes` exceed the machine's physical memory (with overcommit,
/// malloc would succeed and the process be killed when the memory is touched).
void require_host_memory(const char* what, size_t bytes);

// ---- device memory for the Python layer (CUDA runtime calls live in gpu_queries.cu)

/// cudaMalloc; OutOfMemoryError with needed and free bytes on failure.
void* device_alloc(size_t bytes, const char* what);
void device_free(void* p) noexcept;
/// Synchronous copies (after the stream's pending work when `stream` is given).
void copy_device_to_host(void* dst, const void* src, size_t bytes, void* stream = nullptr);
void copy_host_to_device(void* dst, const void* src, size_t bytes);

}  // namespace cutrace::py
