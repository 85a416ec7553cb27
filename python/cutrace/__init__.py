"""cutrace: ray casting and rendering on cutrace's engine, from NumPy, PyTorch and CuPy.

``RaycastingScene`` follows Open3D's ``open3d.t.geometry.RaycastingScene`` (same method names,
result keys, dtypes and miss sentinels) on the CPU or, zero-copy, on the GPU::

    import numpy as np, cutrace
    scene = cutrace.RaycastingScene(device="auto")          # CUDA when usable, else all CPU cores
    mesh = cutrace.load("teapot.ply")
    scene.add_triangles(mesh.vertices, mesh.triangles)      # -> geometry id 0
    rays = cutrace.camera_rays(640, 480, eye=(0, 2, 8), target=(0, 1, 0))
    ans = scene.cast_rays(rays)                             # dict: t_hit, geometry_ids, ...
    depth = ans["t_hit"]                                    # (480, 640) float32, inf on a miss

``load`` reads meshes and scene files as the command line does, ``render`` renders them (Whitted,
or ``integrator="path"``: path tracing with ``spp``, ``seed``, ``env`` ...), ``Structure`` builds,
saves and loads acceleration structures, ``cutrace.distributed`` spreads frames and ray batches over
a Ray cluster, and ``python -m cutrace`` is the command line itself.
"""

from ._cutrace import (
    InstancedScene,
    OutOfMemoryError,
    RaycastingScene,
    Scene,
    Structure,
    __version__,
    camera_rays,
    cuda_available,
    cuda_device_description,
    icosphere,
    load,
    render,
    structures,
    write_image,
)

from ._pinhole import create_rays_pinhole as _create_rays_pinhole

RaycastingScene.create_rays_pinhole = staticmethod(_create_rays_pinhole)

__all__ = [
    "InstancedScene",
    "OutOfMemoryError",
    "RaycastingScene",
    "Scene",
    "Structure",
    "__version__",
    "camera_rays",
    "cuda_available",
    "cuda_device_description",
    "icosphere",
    "load",
    "render",
    "structures",
    "write_image",
]
