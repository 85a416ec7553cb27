"""Type stubs of cutrace's nanobind module (the package `cutrace` re-exports its public names).

Arrays are accepted from NumPy, PyTorch, CuPy or any DLPack / __cuda_array_interface__ producer
(``ArrayLike``). Results of host inputs are NumPy arrays; results of CUDA inputs are arrays of the
input's library on the GPU (PyTorch tensors, CuPy arrays, else DLPack objects).
"""

import os
from collections.abc import Sequence
from typing import Any, Final, Literal, TypedDict, Union, overload

import numpy as np
import numpy.typing as npt

ArrayLike = Any
"""A float32 / integer array from any DLPack or __cuda_array_interface__ producer."""
Result = Any
"""numpy.ndarray for host inputs; torch.Tensor / cupy.ndarray / DLPack object on the GPU."""
StreamLike = Union[int, Any, None]
"""A cudaStream_t as an int, a torch.cuda.Stream or a cupy.cuda.Stream."""
PathLike = Union[str, os.PathLike[str]]

__version__: str

class OutOfMemoryError(MemoryError):
    """Memory could not be had (GPU or host)."""

    needed_bytes: int
    free_bytes: int

class CastRaysResult(TypedDict):
    t_hit: Result
    geometry_ids: Result
    primitive_ids: Result
    primitive_uvs: Result
    primitive_normals: Result

class ClosestPointsResult(TypedDict):
    points: Result
    geometry_ids: Result
    primitive_ids: Result
    primitive_uvs: Result
    primitive_normals: Result

class ListIntersectionsResult(TypedDict):
    ray_splits: Result
    ray_ids: Result
    geometry_ids: Result
    primitive_ids: Result
    t_hit: Result
    primitive_uvs: Result

class Scene:
    """A scene as cutrace's loaders read it: one triangle mesh, spheres, materials, camera, lights."""

    @property
    def num_triangles(self) -> int: ...
    @property
    def num_spheres(self) -> int: ...
    @property
    def num_vertices(self) -> int: ...
    @property
    def num_materials(self) -> int: ...
    @property
    def num_lights(self) -> int: ...
    @property
    def num_meshes(self) -> int:
        """Meshes placed by instances (load(..., keep_instances=True)); 0 for a flat scene."""
    @property
    def num_instances(self) -> int: ...
    @property
    def vertices(self) -> npt.NDArray[np.float32]:
        """Vertex positions, float32 (V, 3) (a copy)."""
    @property
    def triangles(self) -> npt.NDArray[np.uint32]:
        """Vertex indices, uint32 (T, 3) (a copy)."""
    @property
    def sphere_centers(self) -> npt.NDArray[np.float32]:
        """Sphere centres, float32 (S, 3) (a copy)."""
    @property
    def sphere_radii(self) -> npt.NDArray[np.float32]:
        """Sphere radii, float32 (S,) (a copy)."""
    @property
    def bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """((xmin, ymin, zmin), (xmax, ymax, zmax)) of every primitive."""
    @property
    def camera(self) -> dict[str, Any] | None:
        """The scene file's camera as a dict (eye, target, up, fov), or None."""
    def __repr__(self) -> str: ...

class RaycastingScene:
    """Ray casting queries on cutrace's engine, with Open3D's names and conventions."""

    INVALID_ID: Final[int]
    """0xFFFFFFFF: geometry_ids / primitive_ids of a miss."""

    def __init__(
        self,
        nthreads: int = 0,
        device: Literal["auto", "cpu", "cuda"] | str = "auto",
        accel: Literal["brute", "grid", "hgrid", "bvh", "bvh-stackless", "kdtree", "cwbvh"] = "bvh",
        triangle: Literal["watertight", "moller-trumbore", "lecture"] = "watertight",
        builder: Literal["sah", "lbvh", "ploc"] = "sah",
        kernel: Literal["megakernel", "persistent", "wavefront"] = "megakernel",
    ) -> None: ...
    def add_triangles(self, vertex_positions: ArrayLike | Scene | Any, triangle_indices: ArrayLike | None = None) -> int:
        """Adds a triangle mesh (float32 (N, 3) vertices, integer (M, 3) indices; or a Scene, an
        open3d.t.geometry.TriangleMesh, open3d.geometry.TriangleMesh or trimesh.Trimesh); returns its geometry id."""
    def add_spheres(self, centers: ArrayLike, radii: ArrayLike | float) -> int:
        """Adds spheres (float32 (N, 3) centres, float32 (N,) radii or one number); returns their geometry id."""
    def update_vertices(self, geometry_id: int, vertices: ArrayLike) -> dict[str, bool | float]:
        """Moves a triangle geometry's vertices (float32 (N, 3), N as added): the structure is refit (bvh,
        bvh-stackless, cwbvh) or rebuilt. Returns refit, rebuilt, sah_cost_build, sah_cost_refit, refit_ms,
        rebuild_ms (docs/queries.md, "Moving geometry")."""
    def cast_rays(
        self,
        rays: ArrayLike,
        nthreads: int = 0,
        *,
        cull_back_faces: bool = False,
        tnear: float = 0.0,
        tfar: float = ...,
        stream: StreamLike = None,
    ) -> CastRaysResult:
        """Nearest hit of each float32 (..., 6) ray in [tnear, tfar]."""
    def test_occlusions(
        self,
        rays: ArrayLike,
        tnear: float = 0.0,
        tfar: float = ...,
        nthreads: int = 0,
        *,
        cull_back_faces: bool = False,
        stream: StreamLike = None,
    ) -> Result:
        """Whether each ray hits anything in [tnear, tfar]: bool (...)."""
    def count_intersections(
        self,
        rays: ArrayLike,
        nthreads: int = 0,
        *,
        cull_back_faces: bool = False,
        tnear: float = 0.0,
        tfar: float = ...,
        stream: StreamLike = None,
    ) -> Result:
        """Number of hits along each ray: int32 (...)."""
    def list_intersections(
        self,
        rays: ArrayLike,
        nthreads: int = 0,
        *,
        cull_back_faces: bool = False,
        tnear: float = 0.0,
        tfar: float = ...,
        stream: StreamLike = None,
    ) -> ListIntersectionsResult:
        """Every hit along each ray, in t order, in CSR layout."""
    def _closest_hit_raw(self, rays: ArrayLike, stream: StreamLike = None) -> Result:
        """The engine's closest-hit query on float32 (..., 8) rays: float32 (..., 4) records t, id bits, u, v."""
    def compute_closest_points(self, query_points: ArrayLike, nthreads: int = 0) -> ClosestPointsResult:
        """Closest surface point of each float32 (..., 3) point: points, geometry_ids, primitive_ids, primitive_uvs, primitive_normals."""
    def compute_distance(self, query_points: ArrayLike, nthreads: int = 0) -> Result:
        """Distance to the nearest surface: float32 (...)."""
    def compute_signed_distance(
        self, query_points: ArrayLike, nthreads: int = 0, nsamples: int = 1, *, method: Literal["parity", "winding"] = "parity"
    ) -> Result:
        """Distance to the nearest surface, negative inside (ray parity with nsamples votes, or winding number)."""
    def compute_occupancy(
        self, query_points: ArrayLike, nthreads: int = 0, nsamples: int = 1, *, method: Literal["parity", "winding"] = "parity"
    ) -> Result:
        """1.0 inside, 0.0 outside: float32 (...)."""
    def compute_winding_number(self, query_points: ArrayLike, *, beta: float = 2.0) -> Result:
        """Generalized winding number: float32 (...); beta >= 1 the far-field accuracy (inf: exact)."""
    @overload
    @staticmethod
    def create_rays_pinhole(
        intrinsic_matrix: ArrayLike, extrinsic_matrix: ArrayLike, width_px: int, height_px: int
    ) -> npt.NDArray[np.float32]: ...
    @overload
    @staticmethod
    def create_rays_pinhole(
        fov_deg: float, center: ArrayLike, eye: ArrayLike, up: ArrayLike, width_px: int, height_px: int
    ) -> npt.NDArray[np.float32]:
        """Rays of a pinhole camera, float32 (height_px, width_px, 6), as Open3D's."""
    def commit(self) -> None:
        """Builds the acceleration structure now (queries do it when needed)."""
    @property
    def device(self) -> Literal["cpu", "cuda"]: ...
    @property
    def accel(self) -> str: ...
    @property
    def triangle(self) -> str: ...
    @property
    def num_geometries(self) -> int: ...
    @property
    def num_triangles(self) -> int: ...
    @property
    def num_spheres(self) -> int: ...
    @property
    def accel_bytes(self) -> int: ...
    @property
    def build_ms(self) -> float: ...
    @property
    def last_trace_ms(self) -> float: ...
    @property
    def _last_input_ptr(self) -> int: ...

class StructureHits(TypedDict):
    t_hit: npt.NDArray[np.float32]
    primitive_ids: npt.NDArray[np.uint32]
    primitive_uvs: npt.NDArray[np.float32]

class Structure:
    """An acceleration structure built once over a Scene: saved/loaded (docs/structure_format.md),
    traced on a device, passed to render(structure=...)."""
    @staticmethod
    def build(scene: Scene, accel: str = "bvh", builder: str = "sah", nthreads: int = 0) -> Structure: ...
    @staticmethod
    def load(path: PathLike, scene: Scene | None = None) -> Structure: ...
    def save(self, path: PathLike) -> None: ...
    def closest_hit(self, rays: ArrayLike, device: str = "cpu", nthreads: int = 0) -> StructureHits: ...
    def any_hit(self, rays: ArrayLike, device: str = "cpu", nthreads: int = 0) -> npt.NDArray[np.uint8]: ...
    @property
    def accel(self) -> str: ...
    @property
    def builder(self) -> str: ...
    @property
    def num_primitives(self) -> int: ...
    @property
    def nbytes(self) -> int: ...

class InstanceHits(TypedDict):
    t_hit: npt.NDArray[np.float32]
    geometry_ids: npt.NDArray[np.uint32]
    primitive_ids: npt.NDArray[np.uint32]
    primitive_uvs: npt.NDArray[np.float32]
    primitive_normals: npt.NDArray[np.float32]

class InstancedScene:
    """A two-level scene (docs/instancing.md): meshes stored once, placed by instances (3x4
    transform, visibility mask); ``geometry_ids`` in the results are instance ids. Host arrays."""
    def __init__(self, device: str = "cpu", accel: str = "bvh", nthreads: int = 0) -> None: ...
    @staticmethod
    def from_scene(scene: Scene, device: str = "cpu", accel: str = "bvh", nthreads: int = 0) -> InstancedScene: ...
    def add_mesh(self, vertex_positions: ArrayLike | Scene, triangle_indices: ArrayLike | None = None) -> int: ...
    def add_instance(self, mesh_id: int, transform: ArrayLike | None = None, mask: int = 0xFFFFFFFF) -> int: ...
    def cast_rays(
        self, rays: ArrayLike, *, ray_masks: ArrayLike | None = None, tnear: float = 0.0, tfar: float = ...
    ) -> InstanceHits: ...
    def test_occlusions(
        self, rays: ArrayLike, *, ray_masks: ArrayLike | None = None, tnear: float = 0.0, tfar: float = ...
    ) -> npt.NDArray[np.bool_]: ...
    def count_intersections(
        self, rays: ArrayLike, *, tnear: float = 0.0, tfar: float = ..., cull_back_faces: bool = False
    ) -> npt.NDArray[np.int32]: ...
    def list_intersections(
        self, rays: ArrayLike, *, tnear: float = 0.0, tfar: float = ..., cull_back_faces: bool = False
    ) -> ListIntersectionsResult: ...
    def update_instances(
        self, transforms: ArrayLike | None = None, masks: ArrayLike | None = None
    ) -> dict[str, bool | float]: ...
    def commit(self) -> None: ...
    @property
    def num_meshes(self) -> int: ...
    @property
    def num_instances(self) -> int: ...
    @property
    def device(self) -> str: ...
    @property
    def accel(self) -> str: ...
    @property
    def accel_bytes(self) -> int: ...

def load(path: PathLike, *, keep_instances: bool = False) -> Scene:
    """Loads OBJ (+MTL), PLY, glTF/GLB, a cutrace JSON scene, or 'demo', as the CLI does;
    keep_instances keeps glTF/JSON instances (InstancedScene.from_scene)."""

def icosphere(center: Sequence[float] = ..., radius: float = 1.0, levels: int = 2) -> Scene:
    """A closed icosphere (triangles counter-clockwise seen from outside)."""

def render(
    scene: Scene | PathLike,
    width: int = 640,
    height: int = 480,
    *,
    device: Literal["auto", "cpu", "cuda"] | str = "auto",
    accel: str = "bvh",
    max_depth: int = 5,
    eye: Sequence[float] | None = None,
    target: Sequence[float] | None = None,
    up: Sequence[float] | None = None,
    fov: float | None = None,
    lights: Sequence[Sequence[float]] | None = None,
    triangle: str = "watertight",
    nthreads: int = 0,
    structure: Structure | None = None,
    integrator: Literal["whitted", "path"] | str = "whitted",
    spp: int = 0,
    time: float = 0.0,
    seed: int = 0,
    aperture: float = 0.0,
    focus_distance: float = 0.0,
    env: PathLike | None = None,
    env_intensity: float = 1.0,
    crop: Sequence[int] | None = None,
    pipeline: Literal["megakernel", "wavefront"] | str = "megakernel",
    mipmaps: bool = True,
) -> npt.NDArray[np.float32]:
    """Renders with the Whitted integrator or the path tracer: linear-RGB float32 (height, width, 3), or
    with crop (x0, y0, x1, y1) that window of the image, (y1 - y0, x1 - x0, 3)."""

def write_image(path: PathLike, image: ArrayLike) -> None:
    """Writes a float32 (H, W, 3) linear-RGB image to .png (8-bit sRGB) or .exr, atomically."""

def camera_rays(
    width: int,
    height: int,
    eye: Sequence[float],
    target: Sequence[float],
    up: Sequence[float] = ...,
    fov: float = 45.0,
) -> npt.NDArray[np.float32]:
    """Primary rays of a pinhole camera (vertical fov, degrees): float32 (height, width, 6)."""

def cuda_available() -> bool: ...
def structures() -> list[dict[str, Any]]: ...
def cuda_device_description() -> str: ...
def _to_device(array: ArrayLike) -> Any: ...
def _to_host(array: ArrayLike) -> npt.NDArray[Any]: ...
def _array_info(array: ArrayLike) -> tuple[int, str]: ...
