"""cast_rays on the CPU: Open3D's names and sentinels, equality with the C++ engine and brute force."""

import gc

import numpy as np
import pytest

import cutrace
from conftest import ACCELS, INVALID, brute_force_t, make_scene, random_rays, random_soup


def raw_rays(rays6, tmin=0.0, tmax=np.inf):
    """cutrace's own ray layout, float32 (..., 8): origin, tmin, direction, tmax."""
    out = np.empty(rays6.shape[:-1] + (8,), np.float32)
    out[..., 0:3], out[..., 3], out[..., 4:7], out[..., 7] = rays6[..., :3], tmin, rays6[..., 3:], tmax
    return out


def test_open3d_keys_dtypes_and_sentinels(soup, rays):
    ans = make_scene(*soup).cast_rays(rays)
    assert set(ans) == {"t_hit", "geometry_ids", "primitive_ids", "primitive_uvs", "primitive_normals"}
    n = len(rays)
    assert ans["t_hit"].dtype == np.float32 and ans["t_hit"].shape == (n,)
    assert ans["geometry_ids"].dtype == np.uint32 and ans["geometry_ids"].shape == (n,)
    assert ans["primitive_ids"].dtype == np.uint32 and ans["primitive_ids"].shape == (n,)
    assert ans["primitive_uvs"].dtype == np.float32 and ans["primitive_uvs"].shape == (n, 2)
    assert ans["primitive_normals"].dtype == np.float32 and ans["primitive_normals"].shape == (n, 3)
    miss = ~np.isfinite(ans["t_hit"])
    assert 0 < miss.sum() < n, "the random rays should both hit and miss"
    assert np.all(ans["t_hit"][miss] == np.inf)
    assert np.all(ans["geometry_ids"][miss] == INVALID) and np.all(ans["primitive_ids"][miss] == INVALID)
    assert np.all(ans["geometry_ids"][~miss] == 0)
    assert np.all(ans["primitive_uvs"][miss] == 0) and np.all(ans["primitive_normals"][miss] == 0)
    assert cutrace.RaycastingScene.INVALID_ID == INVALID


@pytest.mark.parametrize("accel", ACCELS)
def test_every_structure_equals_brute_force(soup, rays, accel):
    ref = make_scene(*soup, accel="brute").cast_rays(rays)
    ans = make_scene(*soup, accel=accel).cast_rays(rays)
    for key in ref:
        np.testing.assert_array_equal(ans[key], ref[key], err_msg=f"{accel}: {key}")


@pytest.mark.parametrize("accel", ["brute", "bvh", "kdtree"])
def test_equals_the_cpp_engine(soup, rays, accel):
    scene = make_scene(*soup, accel=accel)
    ans = scene.cast_rays(rays)
    hits = scene._closest_hit_raw(raw_rays(rays))
    assert hits.shape == (len(rays), 4) and hits.dtype == np.float32
    np.testing.assert_array_equal(ans["t_hit"], hits[:, 0])
    np.testing.assert_array_equal(ans["primitive_ids"], hits[:, 1].view(np.uint32))
    hit = ans["primitive_ids"] != INVALID
    np.testing.assert_array_equal(ans["primitive_uvs"][hit], hits[hit, 2:4])


def test_agrees_with_numpy_brute_force(soup, rays):
    vertices, triangles = soup
    ans = make_scene(vertices, triangles).cast_rays(rays)
    tmat = brute_force_t(vertices, triangles, rays)
    ref_t, ref_prim = tmat.min(axis=1), tmat.argmin(axis=1)
    ref_hit = np.isfinite(ref_t)
    hit = np.isfinite(ans["t_hit"])
    # float32 watertight vs float64 Möller–Trumbore: only rays grazing an edge may disagree
    assert np.mean(hit == ref_hit) > 0.995
    both = hit & ref_hit
    np.testing.assert_allclose(ans["t_hit"][both], ref_t[both], rtol=1e-4, atol=1e-5)
    assert np.mean(ans["primitive_ids"][both] == ref_prim[both]) > 0.995


def test_normals_and_uvs_are_the_triangles(soup, rays):
    vertices, triangles = soup
    ans = make_scene(vertices, triangles).cast_rays(rays)
    hit = np.isfinite(ans["t_hit"])
    tri = vertices[triangles[ans["primitive_ids"][hit]]].astype(np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(ans["primitive_normals"][hit], n, atol=1e-5)
    u, v = ans["primitive_uvs"][hit].T.astype(np.float64)
    p = tri[:, 0] * (1 - u - v)[:, None] + tri[:, 1] * u[:, None] + tri[:, 2] * v[:, None]
    q = rays[hit, :3] + rays[hit, 3:] * ans["t_hit"][hit, None]
    np.testing.assert_allclose(p, q, atol=1e-4)


def test_leading_shape_is_kept(soup, rays):
    scene = make_scene(*soup)
    flat = scene.cast_rays(rays[:20])
    ans = scene.cast_rays(rays[:20].reshape(4, 5, 6))
    assert ans["t_hit"].shape == (4, 5)
    assert ans["primitive_ids"].shape == (4, 5) and ans["geometry_ids"].shape == (4, 5)
    assert ans["primitive_uvs"].shape == (4, 5, 2) and ans["primitive_normals"].shape == (4, 5, 3)
    for key in flat:
        np.testing.assert_array_equal(ans[key].reshape(flat[key].shape), flat[key])
    assert scene.test_occlusions(rays[:20].reshape(4, 5, 6)).shape == (4, 5)
    assert scene.count_intersections(rays[:20].reshape(2, 10, 6)).shape == (2, 10)
    assert scene.cast_rays(rays[0])["t_hit"].shape == ()


def test_strided_rays_are_read_in_place(soup, rays):
    scene = make_scene(*soup)
    ref = scene.cast_rays(rays)
    transposed = np.ascontiguousarray(rays.T).T  # shape (N, 6), strides (4, 4N)
    every_other = np.repeat(rays, 2, axis=0)[::2]
    for view in (transposed, every_other):
        ans = scene.cast_rays(view)
        assert scene._last_input_ptr == view.__array_interface__["data"][0]
        np.testing.assert_array_equal(ans["t_hit"], ref["t_hit"])
        np.testing.assert_array_equal(ans["primitive_ids"], ref["primitive_ids"])


def test_empty_and_invalid_rays(soup):
    scene = make_scene(*soup)
    empty = scene.cast_rays(np.zeros((0, 6), np.float32))
    assert empty["t_hit"].shape == (0,) and empty["primitive_normals"].shape == (0, 3)
    bad = np.array([[np.nan, 0, 0, 1, 0, 0], [0, 0, 5, 0, 0, 0], [0, 0, np.inf, 0, 0, -1]], np.float32)
    ans = scene.cast_rays(bad)
    assert np.all(ans["t_hit"] == np.inf) and np.all(ans["primitive_ids"] == INVALID)
    assert scene.list_intersections(np.zeros((0, 6), np.float32))["ray_splits"].tolist() == [0]


def test_tnear_tfar(soup, rays):
    scene = make_scene(*soup)
    full = scene.list_intersections(rays)
    ans = scene.cast_rays(rays, tnear=0.5, tfar=0.9)
    t, splits = full["t_hit"], full["ray_splits"]
    for i in range(0, len(rays), 7):
        inside = t[splits[i]:splits[i + 1]]
        inside = inside[(inside >= 0.5) & (inside <= 0.9)]
        assert ans["t_hit"][i] == (inside.min() if inside.size else np.inf)


def test_geometry_ids_and_per_geometry_primitive_ids(rng):
    v1, t1 = random_soup(rng, 100)
    v2, t2 = random_soup(rng, 150)
    scene = cutrace.RaycastingScene(device="cpu")
    assert scene.add_triangles(v1, t1) == 0
    assert scene.add_spheres(np.array([[0, 0, 0], [0.5, 0.5, 0.5]], np.float32), 0.25) == 1
    assert scene.add_triangles(v2, t2.astype(np.int64)) == 2
    assert (scene.num_geometries, scene.num_triangles, scene.num_spheres) == (3, 250, 2)
    rays = random_rays(rng, 3000)
    ans = scene.cast_rays(rays)
    geom, prim = ans["geometry_ids"], ans["primitive_ids"]
    assert set(np.unique(geom)) == {0, 1, 2, INVALID}
    assert prim[geom == 0].max() < 100 and prim[geom == 1].max() < 2 and prim[geom == 2].max() < 150
    # each geometry's hits agree with a scene holding that geometry alone, where it is the nearest
    alone = make_scene(v2, t2).cast_rays(rays)
    mine = geom == 2
    np.testing.assert_array_equal(alone["primitive_ids"][mine], prim[mine])
    np.testing.assert_array_equal(alone["t_hit"][mine], ans["t_hit"][mine])


def test_scene_rebuilt_after_more_geometry(rng):
    v1, t1 = random_soup(rng, 50)
    v2, t2 = random_soup(rng, 50)
    rays = random_rays(rng, 1000)
    scene = make_scene(v1, t1)
    before = scene.cast_rays(rays)["t_hit"]
    scene.add_triangles(v2, t2)
    after = scene.cast_rays(rays)
    both = make_scene(np.concatenate([v1, v2]), np.concatenate([t1, t2 + len(v1)])).cast_rays(rays)
    np.testing.assert_array_equal(after["t_hit"], both["t_hit"])
    assert np.all(after["t_hit"] <= before)
    assert np.any(after["t_hit"] < before)


def test_results_outlive_the_scene(soup, rays):
    scene = make_scene(*soup)
    ans = scene.cast_rays(rays)
    lst = scene.list_intersections(rays)
    expected = ans["t_hit"].copy()
    del scene
    gc.collect()
    np.testing.assert_array_equal(ans["t_hit"], expected)
    assert lst["t_hit"].sum() > 0


def test_empty_scene_misses_everything(rays):
    for accel in ACCELS:
        ans = cutrace.RaycastingScene(device="cpu", accel=accel).cast_rays(rays)
        assert np.all(ans["t_hit"] == np.inf)


def test_torch_cpu_tensors_give_numpy(soup, rays):
    torch = pytest.importorskip("torch")
    scene = make_scene(*soup)
    ans = scene.cast_rays(torch.from_numpy(rays))
    assert isinstance(ans["t_hit"], np.ndarray)
    np.testing.assert_array_equal(ans["t_hit"], scene.cast_rays(rays)["t_hit"])


def test_every_bvh_builder_gives_the_same_hits(soup, rays):
    ref = make_scene(*soup).cast_rays(rays)
    for accel in ("bvh", "bvh-stackless", "cwbvh"):
        for builder in ("lbvh", "ploc"):
            scene = cutrace.RaycastingScene(device="cpu", accel=accel, builder=builder)
            scene.add_triangles(*soup)
            ans = scene.cast_rays(rays)
            np.testing.assert_array_equal(ans["primitive_ids"], ref["primitive_ids"])
            np.testing.assert_allclose(ans["t_hit"], ref["t_hit"], rtol=1e-6)
    with pytest.raises(ValueError):
        cutrace.RaycastingScene(device="cpu", builder="median")


def test_every_kernel_organisation_gives_the_same_hits(soup, rays):
    ref = make_scene(*soup).cast_rays(rays)
    ref_occ = make_scene(*soup).test_occlusions(rays)
    for accel, kernel in (("bvh", "persistent"), ("bvh", "wavefront"), ("kdtree", "persistent")):
        scene = cutrace.RaycastingScene(device="cpu", accel=accel, kernel=kernel)
        scene.add_triangles(*soup)
        ans = scene.cast_rays(rays)
        np.testing.assert_array_equal(ans["primitive_ids"], ref["primitive_ids"])
        np.testing.assert_array_equal(ans["t_hit"], ref["t_hit"])
        np.testing.assert_array_equal(scene.test_occlusions(rays), ref_occ)
    with pytest.raises(ValueError):
        cutrace.RaycastingScene(device="cpu", accel="grid", kernel="wavefront")
    with pytest.raises(ValueError):
        cutrace.RaycastingScene(device="cpu", kernel="fastest")
