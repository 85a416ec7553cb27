"""Every Open3D-named RaycastingScene query against Open3D itself (PyPI open3d-cpu).

Meshes: generated ones (a box, a torus, an icosphere with a second mesh beside it) and the shared
teapot and bunny (skipped when absent). Ids are compared where the answer is unique (a closest
point on an edge or vertex shared by several triangles, or a ray through an edge, has more than one
right id: there the distances must agree); distances within float rounding; occupancy and sign
equal except at points where the two disagree, which must be few, and where cutrace's answer must
then be the winding number's (Open3D's documentation says its ray counting errs when a ray hits an
edge or vertex exactly).
"""

import numpy as np
import pytest

import cutrace
from conftest import scene_file

o3d = pytest.importorskip("open3d", reason="open3d (PyPI open3d-cpu) is not installed: scripts/install.sh installs it")
o3c = o3d.core


def generated_meshes():
    box = o3d.geometry.TriangleMesh.create_box(1.0, 2.0, 0.5).translate([-0.5, -1.0, -0.25])
    torus = o3d.geometry.TriangleMesh.create_torus(1.0, 0.3, 40, 20)
    ico = o3d.geometry.TriangleMesh.create_icosahedron(0.8).subdivide_loop(2).translate([2.5, 0.0, 0.0])
    return {"box": [box], "torus": [torus], "two": [o3d.geometry.TriangleMesh.create_sphere(1.0, 30), ico]}


def shared_mesh(name):
    mesh = cutrace.load(scene_file(name))
    legacy = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices.astype(np.float64)),
                                       o3d.utility.Vector3iVector(mesh.triangles.astype(np.int32)))
    return [legacy]


def scenes(meshes):
    ours, theirs = cutrace.RaycastingScene(device="cpu"), o3d.t.geometry.RaycastingScene()
    for m in meshes:
        t = o3d.t.geometry.TriangleMesh.from_legacy(m)
        assert ours.add_triangles(t) == theirs.add_triangles(t)
    return ours, theirs


def bounds(meshes):
    v = np.concatenate([np.asarray(m.vertices) for m in meshes])
    return v.min(0), v.max(0)


def query_points(meshes, n, seed):
    lo, hi = bounds(meshes)
    pad = 0.2 * (hi - lo)
    return np.random.default_rng(seed).uniform(lo - pad, hi + pad, (n, 3)).astype(np.float32)


def random_rays(meshes, n, seed):
    rng = np.random.default_rng(seed)
    lo, hi = bounds(meshes)
    c, r = (lo + hi) / 2, np.linalg.norm(hi - lo)
    org = c + rng.normal(size=(n, 3)) / np.sqrt(3) * r
    target = rng.uniform(lo, hi, (n, 3))
    return np.concatenate([org, target - org], axis=1).astype(np.float32)


CASES = ["box", "torus", "two", "teapot.ply", "bunny.ply"]


@pytest.fixture(params=CASES)
def meshes(request):
    return shared_mesh(request.param) if request.param.endswith(".ply") else generated_meshes()[request.param]


def scale(meshes):
    lo, hi = bounds(meshes)
    return float(np.linalg.norm(hi - lo))


def test_ray_queries_match(meshes):
    ours, theirs = scenes(meshes)
    rays = random_rays(meshes, 2000, 1)
    a, b = ours.cast_rays(rays), {k: v.numpy() for k, v in theirs.cast_rays(o3c.Tensor(rays)).items()}
    hit = np.isfinite(b["t_hit"])
    assert np.array_equal(np.isfinite(a["t_hit"]), hit)
    np.testing.assert_allclose(a["t_hit"][hit], b["t_hit"][hit], rtol=1e-5, atol=1e-6 * scale(meshes))
    same = a["primitive_ids"] == b["primitive_ids"]
    assert np.array_equal(a["geometry_ids"], b["geometry_ids"])
    assert same.mean() > 0.995  # the others hit an edge: equal t checked above
    np.testing.assert_allclose(a["primitive_normals"][same], b["primitive_normals"][same], atol=1e-4)  # ours: in double
    np.testing.assert_allclose(a["primitive_uvs"][same & hit], b["primitive_uvs"][same & hit], atol=1e-3)
    assert np.array_equal(ours.test_occlusions(rays), theirs.test_occlusions(o3c.Tensor(rays)).numpy())
    ca, cb = ours.count_intersections(rays), theirs.count_intersections(o3c.Tensor(rays)).numpy()
    assert (ca == cb).mean() > 0.995  # Open3D counts a ray through a shared edge twice, cutrace once
    la = ours.list_intersections(rays)
    lb = {k: v.numpy() for k, v in theirs.list_intersections(o3c.Tensor(rays)).items()}
    rows = np.flatnonzero(ca == cb)
    for i in rows[:500]:
        ta = la["t_hit"][la["ray_splits"][i]:la["ray_splits"][i + 1]]
        tb = np.sort(lb["t_hit"][lb["ray_splits"][i]:lb["ray_splits"][i + 1]])
        np.testing.assert_allclose(ta, tb, rtol=1e-5, atol=1e-6 * scale(meshes))


def test_closest_points_match(meshes):
    ours, theirs = scenes(meshes)
    q = query_points(meshes, 2000, 2)
    a = ours.compute_closest_points(q)
    b = {k: v.numpy() for k, v in theirs.compute_closest_points(o3c.Tensor(q)).items()}
    for k in b:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
    da, db = np.linalg.norm(a["points"] - q, axis=1), np.linalg.norm(b["points"] - q, axis=1)
    np.testing.assert_allclose(da, db, rtol=1e-5, atol=1e-6 * scale(meshes))
    np.testing.assert_allclose(ours.compute_distance(q), theirs.compute_distance(o3c.Tensor(q)).numpy(),
                               rtol=1e-5, atol=1e-6 * scale(meshes))
    same = (a["primitive_ids"] == b["primitive_ids"]) & (a["geometry_ids"] == b["geometry_ids"])
    # the distance is unique (checked above); the triangle is where Open3D's point lies inside its
    # triangle, not on an edge or vertex several triangles share (nor on the medial axis, where
    # two parts of the surface are equally near: a few points of the non-convex meshes)
    uv = b["primitive_uvs"]
    inside = (uv.min(axis=1) > 1e-4) & (uv.sum(axis=1) < 1 - 1e-4)
    assert inside.sum() > 100
    assert same[inside].mean() > 0.995
    np.testing.assert_allclose(a["primitive_uvs"][same], b["primitive_uvs"][same], atol=1e-3)
    np.testing.assert_allclose(a["primitive_normals"][same], b["primitive_normals"][same], atol=1e-4)  # ours: in double


@pytest.mark.parametrize("nsamples", [1, 3])
def test_occupancy_and_sign_match(meshes, nsamples):
    ours, theirs = scenes(meshes)
    q = query_points(meshes, 2000, 3)
    a = ours.compute_occupancy(q, nsamples=nsamples)
    b = theirs.compute_occupancy(o3c.Tensor(q), nsamples=nsamples).numpy()
    assert a.dtype == b.dtype == np.float32
    w = ours.compute_occupancy(q, method="winding")
    differ = a != b
    if not all(m.is_watertight() for m in meshes):
        # ray parity is unreliable on an open mesh (Open3D's documentation: meshes must be
        # watertight), and differs between ray directions: both are compared with the winding number
        assert (a == w).mean() > 0.97 and (b == w).mean() > 0.97
        return
    assert differ.mean() < 0.01
    # where the two ray counts differ, cutrace's agrees with the winding number
    assert np.array_equal(a[differ], w[differ])
    sa = ours.compute_signed_distance(q, nsamples=nsamples)
    sb = theirs.compute_signed_distance(o3c.Tensor(q), nsamples=nsamples).numpy()
    agree = ~differ
    np.testing.assert_allclose(sa[agree], sb[agree], rtol=1e-5, atol=1e-6 * scale(meshes))


def test_winding_number_inside_test_on_closed_meshes(meshes):
    ours, _ = scenes(meshes)
    q = query_points(meshes, 3000, 4)
    parity = ours.compute_occupancy(q, nsamples=5)
    winding = ours.compute_occupancy(q, method="winding")
    assert (parity == winding).mean() > 0.99


def test_create_rays_pinhole_matches():
    k = np.array([[500.0, 0, 320], [0, 480, 240], [0, 0, 1]])
    e = np.eye(4)
    e[:3, :3] = o3d.geometry.get_rotation_matrix_from_xyz([0.1, 0.2, 0.3])
    e[:3, 3] = [0.1, 0.2, 3.0]
    a = cutrace.RaycastingScene.create_rays_pinhole(k, e, 64, 48)
    b = o3d.t.geometry.RaycastingScene.create_rays_pinhole(o3c.Tensor(k), o3c.Tensor(e), 64, 48).numpy()
    np.testing.assert_allclose(a, b, atol=1e-6)
    a = cutrace.RaycastingScene.create_rays_pinhole(fov_deg=70.0, center=[0, 0, 0], eye=[1, 2, 3], up=[0, 1, 0],
                                                    width_px=40, height_px=30)
    b = o3d.t.geometry.RaycastingScene.create_rays_pinhole(fov_deg=70.0, center=[0, 0, 0], eye=[1, 2, 3],
                                                           up=[0, 1, 0], width_px=40, height_px=30).numpy()
    np.testing.assert_allclose(a, b, atol=1e-6)
    assert cutrace.RaycastingScene.INVALID_ID == o3d.t.geometry.RaycastingScene.INVALID_ID
