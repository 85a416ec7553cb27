// Scene bookkeeping and the defaults used when a scene file brings no camera or lights.
#include "cutrace/scene/scene.h"

#include <algorithm>
#include <cmath>

#include "cutrace/core/error.h"
#include "cutrace/geometry/primitive.h"
#include "scene/loader_util.h"

namespace cutrace {

Aabb Scene::bounds() const {
  Aabb b;
  for (uint32_t idx : indices) b.extend(positions[idx]);
  for (const Sphere& s : spheres) {
    b.extend(s.center - Vec3f(s.radius));
    b.extend(s.center + Vec3f(s.radius));
  }
  std::vector<Aabb> mesh_bounds;
  for (const Scene& m : meshes) mesh_bounds.push_back(m.bounds());
  for (const Instance& in : instances) {  // the corners of each mesh's box, placed
    if (in.mesh >= meshes.size()) continue;
    const Aabb& m = mesh_bounds[in.mesh];
    if (m.empty()) continue;
    for (int corner = 0; corner < 8; ++corner)
      b.extend(in.transform.point(Vec3f(corner & 1 ? m.hi.x : m.lo.x, corner & 2 ? m.hi.y : m.lo.y, corner & 4 ? m.hi.z : m.lo.z)));
  }
  return b;
}

uint32_t Scene::add_material(const std::string& name, const Material& m) {
  auto it = std::find(material_names.begin(), material_names.end(), name);
  if (it != material_names.end()) return static_cast<uint32_t>(it - material_names.begin());
  materials.push_back(m);
  material_names.push_back(name);
  return static_cast<uint32_t>(materials.size() - 1);
}

void check_scene_counts(uint64_t vertices, uint64_t triangles, uint64_t spheres) {
  constexpr uint64_t kMax = UINT32_MAX - 1ull;
  if (vertices > kMax)
    throw Error(std::to_string(vertices) + " vertices in one mesh: more than 32-bit indices address (at most " +
                std::to_string(kMax) + ")");
  if (triangles > kMax || spheres > kMax - triangles)
    throw Error(std::to_string(triangles) + " triangles and " + std::to_string(spheres) +
                " spheres: more primitives than 32-bit ids number (at most " + std::to_string(kMax) + ")");
}

std::string camera_problem(const Camera& c) {
  if (!is_finite(c.eye)) return "eye is not finite";
  if (!is_finite(c.target)) return "target is not finite";
  if (!is_finite(c.up)) return "up is not finite";
  if (!(c.vfov_deg > 0.f && c.vfov_deg < 180.f)) return "vfov " + std::to_string(c.vfov_deg) + " is outside (0, 180)";
  const Vec3f view = c.target - c.eye;
  if (!(length(view) > 0.f)) return "eye equals target";
  if (!(length(cross(normalize(view), c.up)) > 1e-6f * length(c.up))) return "up is parallel to the view direction";
  return std::string();
}

namespace {
/// Appends another scene's per-corner values, keeping them aligned with the triangle corners: the
/// scene without any gets zeros ("none") for its `own` (or `added`) corners.
template <class T>
void append_corners(std::vector<T>& mine, const std::vector<T>& theirs, size_t own, size_t added) {
  if (mine.empty() && theirs.empty()) return;
  mine.resize(own, T{});
  if (theirs.empty()) mine.resize(own + added, T{});
  else mine.insert(mine.end(), theirs.begin(), theirs.end());
}
}  // namespace

void Scene::append(const Scene& o) {
  check_scene_counts(uint64_t(positions.size()) + o.positions.size(), uint64_t(indices.size() / 3) + o.indices.size() / 3,
                     uint64_t(spheres.size()) + o.spheres.size());
  const uint32_t vbase = static_cast<uint32_t>(positions.size());
  const uint32_t tbase = textures.append(o.textures);
  std::vector<uint32_t> remap(o.materials.size());
  for (size_t m = 0; m < o.materials.size(); ++m) {
    Material mat = o.materials[m];
    for (TextureSlot* slot : {&mat.base_color_map, &mat.metal_rough_map, &mat.normal_map, &mat.emissive_map, &mat.occlusion_map})
      if (slot->used()) slot->texture += tbase;
    remap[m] = add_material(o.material_names[m], mat);
  }
  positions.insert(positions.end(), o.positions.begin(), o.positions.end());
  append_corners(normals, o.normals, indices.size(), o.indices.size());
  append_corners(uvs, o.uvs, indices.size(), o.indices.size());
  append_corners(tangents, o.tangents, indices.size(), o.indices.size());
  for (uint32_t idx : o.indices) indices.push_back(idx + vbase);
  for (uint32_t m : o.tri_material) tri_material.push_back(remap[m]);
  spheres.insert(spheres.end(), o.spheres.begin(), o.spheres.end());
  for (uint32_t m : o.sphere_material) sphere_material.push_back(remap[m]);
  lights.insert(lights.end(), o.lights.begin(), o.lights.end());
  spot_lights.insert(spot_lights.end(), o.spot_lights.begin(), o.spot_lights.end());
  directional_lights.insert(directional_lights.end(), o.directional_lights.begin(), o.directional_lights.end());
  stats.nonfinite_vertices += o.stats.nonfinite_vertices;
  stats.dropped_triangles += o.stats.dropped_triangles;
  stats.degenerate_triangles += o.stats.degenerate_triangles;
  stats.polygons_triangulated += o.stats.polygons_triangulated;
  const uint32_t mbase = static_cast<uint32_t>(meshes.size());
  meshes.insert(meshes.end(), o.meshes.begin(), o.meshes.end());
  for (Instance in : o.instances) {
    in.mesh += mbase;
    instances.push_back(in);
  }
}

size_t Scene::memory_bytes() const {
  size_t meshes_bytes = 0;
  for (const Scene& m : meshes) meshes_bytes += m.memory_bytes();
  return positions.size() * sizeof(Vec3f) + indices.size() * sizeof(uint32_t) +
         tri_material.size() * sizeof(uint32_t) + normals.size() * sizeof(Vec3f) + spheres.size() * sizeof(Sphere) +
         sphere_material.size() * sizeof(uint32_t) + materials.size() * sizeof(Material) +
         uvs.size() * sizeof(Vec2f) + tangents.size() * sizeof(Vec4f) + textures.memory_bytes() +
         instances.size() * sizeof(Instance) + meshes_bytes;
}

std::vector<PackedTriangle> Scene::packed_triangles() const {
  std::vector<PackedTriangle> out(num_triangles());
  for (uint32_t t = 0; t < num_triangles(); ++t) {
    PackedTriangle& p = out[t];
    p.v0 = positions[indices[3 * t + 0]];
    p.v1 = positions[indices[3 * t + 1]];
    p.v2 = positions[indices[3 * t + 2]];
    p.id = t;
    p.pad1 = p.pad2 = 0;
  }
  return out;
}

std::vector<PackedPrim> Scene::packed_primitives() const {
  std::vector<PackedPrim> out;
  out.reserve(num_primitives());
  for (uint32_t t = 0; t < num_triangles(); ++t) {
    const Vec3f v0 = positions[indices[3 * t]], v1 = positions[indices[3 * t + 1]], v2 = positions[indices[3 * t + 2]];
    // zero-area triangles collapse to a point, which every test rejects exactly (a sheared,
    // rounded projection of three collinear vertices may otherwise yield det != 0 at a vertex)
    const double e1[3] = {double(v1.x) - v0.x, double(v1.y) - v0.y, double(v1.z) - v0.z};
    const double e2[3] = {double(v2.x) - v0.x, double(v2.y) - v0.y, double(v2.z) - v0.z};
    const bool degenerate = e1[1] * e2[2] - e1[2] * e2[1] == 0.0 && e1[2] * e2[0] - e1[0] * e2[2] == 0.0 &&
                            e1[0] * e2[1] - e1[1] * e2[0] == 0.0;
    out.push_back(degenerate ? pack_triangle(v0, v0, v0, t) : pack_triangle(v0, v1, v2, t));
  }
  for (uint32_t k = 0; k < num_spheres(); ++k) out.push_back(pack_sphere(spheres[k], num_triangles() + k));
  return out;
}

Transform3x4 inverse_transform(const Transform3x4& t, const std::string& what) {
  double a[3][4];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) {
      a[r][c] = double(t.m[r][c]);
      if (!std::isfinite(a[r][c])) throw Error(what + ": transform entry (" + std::to_string(r) + ", " + std::to_string(c) + ") is not finite");
    }
  // the inverse of the linear part by cofactors: inv[i][j] = cof[j][i] / det
  double cof[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const int i1 = (i + 1) % 3, i2 = (i + 2) % 3, j1 = (j + 1) % 3, j2 = (j + 2) % 3;
      cof[i][j] = a[i1][j1] * a[i2][j2] - a[i1][j2] * a[i2][j1];
    }
  const double det = a[0][0] * cof[0][0] + a[0][1] * cof[0][1] + a[0][2] * cof[0][2];
  double scale = 1.0;
  for (int c = 0; c < 3; ++c) scale *= std::sqrt(a[0][c] * a[0][c] + a[1][c] * a[1][c] + a[2][c] * a[2][c]);
  if (!(std::fabs(det) > std::ldexp(scale, -40)))
    throw Error(what + ": transform is not invertible (determinant " + std::to_string(det) + ")");
  Transform3x4 inv;
  for (int i = 0; i < 3; ++i) {
    double shift = 0.0;
    for (int j = 0; j < 3; ++j) {
      const double v = cof[j][i] / det;
      inv.m[i][j] = float(v);
      shift -= v * a[j][3];
    }
    inv.m[i][3] = float(shift);
    for (int j = 0; j < 4; ++j)
      if (!std::isfinite(inv.m[i][j])) throw Error(what + ": the inverse transform overflows float");
  }
  return inv;
}

Transform3x4 make_transform(const double (&rows)[12], const std::string& what) {
  Transform3x4 t;
  for (int k = 0; k < 12; ++k) {
    const double v = rows[k];
    if (!(std::fabs(v) <= 3.4028234663852886e38)) throw Error(what + ": transform entry " + std::to_string(k) + " is not a finite float");
    t.m[k / 4][k % 4] = float(v);
  }
  inverse_transform(t, what);
  return t;
}

void Scene::check_instances() const {
  for (size_t m = 0; m < meshes.size(); ++m)
    if (!meshes[m].spheres.empty() || meshes[m].has_instances())
      throw Error("mesh " + std::to_string(m) + " of the instances: meshes hold triangles only (no spheres, no instances of their own)");
  for (size_t i = 0; i < instances.size(); ++i) {
    const std::string what = "instance " + std::to_string(i);
    if (instances[i].mesh >= meshes.size())
      throw Error(what + ": mesh " + std::to_string(instances[i].mesh) + " does not exist (" + std::to_string(meshes.size()) + " meshes)");
    inverse_transform(instances[i].transform, what);
  }
}

Scene Scene::flattened() const {
  check_instances();
  Scene out;
  out.materials = materials;
  out.material_names = material_names;
  for (const Instance& in : instances) {
    Scene copy = meshes[in.mesh];
    detail::Affine xf;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) xf.m[r][c] = double(in.transform.m[r][c]);
    detail::transform_scene(&copy, xf);
    copy.lights.clear();
    copy.spot_lights.clear();
    copy.directional_lights.clear();
    out.append(copy);
  }
  Scene own = *this;  // its materials are out's first ones, by name: append keeps their indices
  own.meshes.clear();
  own.instances.clear();
  out.append(own);
  out.camera = camera;
  out.ambient = ambient;
  out.background = background;
  out.stats = stats;
  return out;
}

Camera default_camera(const Scene& scene) {
  Camera cam;
  const Aabb b = scene.bounds();
  if (b.empty()) return cam;
  const Vec3f c = b.center(), e = b.extent();
  cam.vfov_deg = 45.f;
  const float half = 0.5f * std::max(e.x, e.y);
  const float dist = half / std::tan(0.5f * cam.vfov_deg * 3.14159265f / 180.f);
  cam.target = c;
  cam.eye = Vec3f(c.x, c.y, b.hi.z + 1.1f * dist);
  cam.up = Vec3f(0.f, 1.f, 0.f);
  return cam;
}

float default_light_intensity(const Scene& scene) {
  const float d = 0.18f * length(scene.bounds().extent());
  return d * d;
}

std::vector<PointLight> default_lights(const Scene& scene, const Camera& cam) {
  std::vector<PointLight> lights;
  const Aabb b = scene.bounds();
  if (b.empty()) return lights;
  const float diag = length(b.extent());
  // one light per emissive material, at the centroid of its triangles, nudged along their normal
  for (uint32_t m = 0; m < scene.materials.size(); ++m) {
    const Vec3f ke = scene.materials[m].emission;
    // an emissive map makes the emission vary over the surface: no point light stands for it
    if (max_component(ke) <= 0.f || scene.materials[m].emissive_map.used()) continue;
    Vec3f sum, nsum;
    float area = 0.f;
    for (uint32_t t = 0; t < scene.num_triangles(); ++t) {
      if (scene.tri_material[t] != m) continue;
      const Vec3f v0 = scene.positions[scene.indices[3 * t]], v1 = scene.positions[scene.indices[3 * t + 1]],
                  v2 = scene.positions[scene.indices[3 * t + 2]];
      const Vec3f n = cross(v1 - v0, v2 - v0);
      const float a = 0.5f * length(n);
      sum += (v0 + v1 + v2) * (a / 3.f);
      nsum += n;
      area += a;
    }
    if (area <= 0.f) continue;
    const Vec3f n = length(nsum) > 0.f ? normalize(nsum) : Vec3f(0.f, -1.f, 0.f);
    // radiance × area ≈ intensity seen from the front
    lights.push_back({sum / area + n * (1e-3f * diag), ke * area});
  }
  if (!lights.empty()) return lights;
  const float i = default_light_intensity(scene);
  const Vec3f c = b.center();
  lights.push_back({Vec3f(c.x, b.hi.y - 0.05f * (b.hi.y - b.lo.y), c.z), Vec3f(i)});
  lights.push_back({cam.eye, Vec3f(0.5f * i)});
  return lights;
}

}  // namespace cutrace
