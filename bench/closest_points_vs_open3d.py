"""compute_distance of cutrace and of Open3D (open3d-cpu) on the same points in the Dragon's box,
on the same CPU cores: times and the largest difference. Usage:
PYTHONPATH=<build>/python python3 bench/closest_points_vs_open3d.py <scenes dir> [points] (docs/queries.md)."""

import sys
import time

import numpy as np
import open3d as o3d

import cutrace

scenes = sys.argv[1]
n = int(sys.argv[2]) if len(sys.argv) > 2 else 20000
mesh = cutrace.load(f"{scenes}/dragon.ply")
ours = cutrace.RaycastingScene(device="cpu")
ours.add_triangles(mesh)
theirs = o3d.t.geometry.RaycastingScene()
theirs.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(mesh.triangles))
lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
q = np.random.default_rng(0).uniform(lo, hi, (n, 3)).astype(np.float32)
ours.compute_distance(q[:10])  # builds
theirs.compute_distance(o3d.core.Tensor(q[:10]))
t0 = time.perf_counter()
a = ours.compute_distance(q)
t1 = time.perf_counter()
b = theirs.compute_distance(o3d.core.Tensor(q)).numpy()
t2 = time.perf_counter()
print(f"{n} points, {mesh.num_triangles} triangles: cutrace {t1 - t0:.3f} s, Open3D {t2 - t1:.3f} s, "
      f"max |difference| {np.abs(a - b).max():.3g}")
