"""Point queries of RaycastingScene against a NumPy reference (no Open3D needed): closest points,
distances, signed distances and occupancy on a sphere, winding numbers, mesh objects, bad input."""

import numpy as np
import pytest

import cutrace
from conftest import make_scene


def sample_triangle_distance(vertices, triangles, points, k=40):
    """min over a barycentric grid of every triangle: an upper bound of the true distance, within
    the grid spacing of it."""
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    u, v = (i[keep] / k), (j[keep] / k)
    tri = vertices.astype(np.float64)[triangles.astype(np.int64)]
    pts = tri[:, None, 0] + u[None, :, None] * (tri[:, None, 1] - tri[:, None, 0]) + v[None, :, None] * (tri[:, None, 2] - tri[:, None, 0])
    pts = pts.reshape(-1, 3)
    d = np.linalg.norm(points[:, None, :].astype(np.float64) - pts[None], axis=2)
    return d.min(axis=1)


def test_closest_points_against_dense_sampling(soup, rng):
    vertices, triangles = soup
    vertices, triangles = vertices[:150], triangles[:50]
    scene = make_scene(vertices, triangles)
    q = rng.uniform(-1.5, 1.5, (300, 3)).astype(np.float32)
    ans = scene.compute_closest_points(q)
    d = np.linalg.norm(ans["points"] - q, axis=1)
    ref = sample_triangle_distance(vertices, triangles, q)
    assert np.all(d <= ref + 1e-5)
    assert np.all(d >= ref - 0.05)  # the grid's spacing on these triangles
    np.testing.assert_allclose(scene.compute_distance(q), d, rtol=1e-6)
    # the point is where its primitive id and barycentrics say
    tri = vertices[triangles[ans["primitive_ids"]].astype(np.int64)]
    uv = ans["primitive_uvs"]
    at = tri[:, 0] + uv[:, :1] * (tri[:, 1] - tri[:, 0]) + uv[:, 1:] * (tri[:, 2] - tri[:, 0])
    np.testing.assert_allclose(at, ans["points"], atol=1e-5)
    assert ans["points"].dtype == np.float32 and ans["primitive_ids"].dtype == np.uint32


def test_sphere_signed_distance_and_occupancy(rng):
    scene = cutrace.RaycastingScene(device="cpu")
    scene.add_triangles(cutrace.icosphere(radius=1.0, levels=4))
    q = rng.uniform(-2, 2, (2000, 3)).astype(np.float32).reshape(40, 50, 3)
    r = np.linalg.norm(q, axis=2)
    clear = np.abs(r - 1) > 0.01
    for method in ("parity", "winding"):
        occ = scene.compute_occupancy(q, nsamples=3, method=method)
        assert occ.shape == (40, 50) and occ.dtype == np.float32
        assert np.array_equal(occ[clear], (r < 1)[clear].astype(np.float32))
        sd = scene.compute_signed_distance(q, method=method)
        np.testing.assert_allclose(sd[clear], (r - 1)[clear], atol=5e-3)  # the icosphere is inscribed
    w = scene.compute_winding_number(q)
    assert np.all(np.abs(w[clear] - (r < 1)[clear]) < 0.05)
    exact = scene.compute_winding_number(q, beta=np.inf)
    assert np.all(np.abs(exact[clear] - (r < 1)[clear]) < 1e-3)


def test_spheres_and_empty_scenes():
    scene = cutrace.RaycastingScene(device="cpu")
    q = np.array([[0, 0, 0], [3, 0, 0]], np.float32)
    empty = scene.compute_closest_points(q)
    assert np.all(empty["primitive_ids"] == scene.INVALID_ID) and np.all(np.isinf(scene.compute_distance(q)))
    assert np.array_equal(scene.compute_occupancy(q), [0, 0])
    scene.add_spheres(np.array([[0, 0, 0]], np.float32), 1.0)
    np.testing.assert_allclose(scene.compute_signed_distance(q), [-1, 2], atol=1e-6)
    np.testing.assert_allclose(scene.compute_winding_number(q), [1, 0])


def test_mesh_objects():
    mesh = cutrace.icosphere(radius=1.0, levels=1)

    class Trimeshy:  # trimesh.Trimesh's attributes: float64 vertices, int64 faces
        vertices = mesh.vertices.astype(np.float64)
        faces = mesh.triangles.astype(np.int64)

    a, b = cutrace.RaycastingScene(device="cpu"), cutrace.RaycastingScene(device="cpu")
    a.add_triangles(mesh)
    b.add_triangles(Trimeshy())
    q = np.array([[0.1, 0.2, 2.0]], np.float32)
    assert a.compute_distance(q) == b.compute_distance(q)
    with pytest.raises(TypeError, match="trimesh"):
        a.add_triangles(object())


def test_bad_point_queries(rng):
    scene = cutrace.RaycastingScene(device="cpu")
    scene.add_triangles(cutrace.icosphere())
    with pytest.raises(TypeError, match="float32"):
        scene.compute_distance(np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        scene.compute_distance(np.zeros((3, 4), np.float32))
    with pytest.raises(ValueError, match="odd"):
        scene.compute_occupancy(np.zeros((3, 3), np.float32), nsamples=2)
    with pytest.raises(ValueError, match="parity"):
        scene.compute_signed_distance(np.zeros((3, 3), np.float32), method="vote")
    with pytest.raises(ValueError, match="beta"):
        scene.compute_winding_number(np.zeros((3, 3), np.float32), beta=0.5)
    assert scene.compute_distance(np.zeros((0, 3), np.float32)).shape == (0,)


def test_create_rays_pinhole_errors():
    k = np.array([[100.0, 0, 32], [0, 100, 24], [0, 0, 1]])
    with pytest.raises(ValueError, match="intrinsic_matrix"):
        cutrace.RaycastingScene.create_rays_pinhole(np.eye(4), np.eye(4), 64, 48)
    with pytest.raises(ValueError, match="width_px"):
        cutrace.RaycastingScene.create_rays_pinhole(k, np.eye(4), 0, 48)
    with pytest.raises(ValueError, match="fov_deg"):
        cutrace.RaycastingScene.create_rays_pinhole(0.0, [0, 0, 0], [0, 0, 1], [0, 1, 0], 4, 4)
    with pytest.raises(ValueError, match="parallel"):
        cutrace.RaycastingScene.create_rays_pinhole(60.0, [0, 0, 0], [0, 1, 0], [0, 1, 0], 4, 4)
    with pytest.raises(TypeError):
        cutrace.RaycastingScene.create_rays_pinhole(60.0, [0, 0, 0])
    rays = cutrace.RaycastingScene.create_rays_pinhole(k, np.eye(4), 64, 48)
    assert rays.shape == (48, 64, 6) and rays.dtype == np.float32
    np.testing.assert_allclose(rays[24, 32, 3:], [0.005, 0.005, 1.0], atol=1e-7)  # pixel centre (32.5, 24.5)
