"""RaycastingScene.update_vertices (moving meshes: refit or rebuild) and the precision of t_hit."""

import numpy as np
import pytest

import cutrace
from conftest import ACCELS, INVALID, brute_force_t, make_scene, random_soup


def moved(vertices, rng, amount=0.15):
    """A twist about z and a little noise."""
    v = vertices.astype(np.float64)
    a = amount * v[:, 2]
    out = np.stack([np.cos(a) * v[:, 0] - np.sin(a) * v[:, 1], np.sin(a) * v[:, 0] + np.cos(a) * v[:, 1], v[:, 2] * 1.1], axis=1)
    return (out + rng.uniform(-0.02, 0.02, out.shape)).astype(np.float32)


@pytest.mark.parametrize("accel", ACCELS)
def test_moved_scene_answers_as_a_fresh_one(soup, rays, rng, accel):
    vertices, triangles = soup
    scene = make_scene(vertices, triangles, accel=accel)
    scene.cast_rays(rays)  # built over the old vertices
    new = moved(vertices, rng)
    info = scene.update_vertices(0, new)
    assert set(info) == {"refit", "rebuilt", "sah_cost_build", "sah_cost_refit", "refit_ms", "rebuild_ms"}
    assert info["refit"] or info["rebuilt"]
    assert info["refit"] == (accel in ("bvh", "bvh-stackless", "cwbvh"))
    got, want = scene.cast_rays(rays), make_scene(new, triangles, accel=accel).cast_rays(rays)
    np.testing.assert_array_equal(got["primitive_ids"], want["primitive_ids"])
    np.testing.assert_allclose(got["t_hit"], want["t_hit"], rtol=1e-6)
    np.testing.assert_allclose(got["primitive_normals"], want["primitive_normals"], atol=1e-6)
    # and NumPy's float64 brute force on the moved soup
    ref = brute_force_t(new, triangles, rays).min(axis=1)
    hit = np.isfinite(ref)
    assert np.mean(np.isfinite(got["t_hit"]) == hit) > 0.99
    np.testing.assert_allclose(got["t_hit"][hit & np.isfinite(got["t_hit"])], ref[hit & np.isfinite(got["t_hit"])], rtol=1e-5)
    np.testing.assert_array_equal(scene.count_intersections(rays), make_scene(new, triangles, accel=accel).count_intersections(rays))


def test_update_before_the_first_query_and_of_one_geometry_among_several(rng):
    a, ta = random_soup(rng, 100)
    b, tb = random_soup(rng, 100)
    scene = cutrace.RaycastingScene(device="cpu")
    scene.add_triangles(a, ta)
    gb = scene.add_triangles(b, tb)
    scene.add_spheres(np.array([[5.0, 0.0, 0.0]], np.float32), 0.5)
    nb = moved(b, rng, 0.5)
    info = scene.update_vertices(gb, nb)  # nothing built yet: the vertices are just taken
    assert not info["refit"] and not info["rebuilt"]
    rays = np.concatenate([rng.uniform(-3, 3, (500, 3)), rng.normal(size=(500, 3))], axis=1).astype(np.float32)
    fresh = cutrace.RaycastingScene(device="cpu")
    fresh.add_triangles(a, ta)
    fresh.add_triangles(nb, tb)
    fresh.add_spheres(np.array([[5.0, 0.0, 0.0]], np.float32), 0.5)
    for key in ("geometry_ids", "primitive_ids"):
        np.testing.assert_array_equal(scene.cast_rays(rays)[key], fresh.cast_rays(rays)[key])
    # moving it back after a query refits
    assert scene.update_vertices(gb, b)["refit"]
    back = cutrace.RaycastingScene(device="cpu")
    back.add_triangles(a, ta)
    back.add_triangles(b, tb)
    back.add_spheres(np.array([[5.0, 0.0, 0.0]], np.float32), 0.5)
    np.testing.assert_array_equal(scene.cast_rays(rays)["primitive_ids"], back.cast_rays(rays)["primitive_ids"])
    # point queries see the moved mesh too
    pts = rng.uniform(-1, 1, (200, 3)).astype(np.float32)
    np.testing.assert_allclose(scene.compute_distance(pts), back.compute_distance(pts), rtol=1e-6)


def test_bad_updates_raise_and_change_nothing(soup, rays):
    vertices, triangles = soup
    scene = make_scene(vertices, triangles)
    before = scene.cast_rays(rays)["t_hit"]
    with pytest.raises(ValueError, match="has 900 vertices, got 899"):
        scene.update_vertices(0, vertices[:-1])
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        scene.update_vertices(0, vertices.reshape(-1))
    bad = vertices.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="vertex 7 is not finite"):
        scene.update_vertices(0, bad)
    with pytest.raises(ValueError, match="no geometry 3"):
        scene.update_vertices(3, vertices)
    g = scene.add_spheres(np.zeros((1, 3), np.float32), 1.0)
    with pytest.raises(ValueError, match="holds spheres"):
        scene.update_vertices(g, vertices)
    only = make_scene(vertices, triangles)
    np.testing.assert_array_equal(before, only.cast_rays(rays)["t_hit"])


def test_hits_near_the_origin_in_a_large_scene_carry_the_error_of_t(rng):
    # an 80-unit scene; each ray starts 1e-3 in front of a random point of a random triangle
    n = 2000
    centers = rng.uniform(-40, 40, (n, 1, 3))
    vertices = (centers + rng.uniform(-1, 1, (n, 3, 3))).reshape(-1, 3).astype(np.float32)
    triangles = np.arange(3 * n, dtype=np.uint32).reshape(-1, 3)
    v = vertices.astype(np.float64)[triangles.astype(np.int64)]
    pick = rng.integers(0, n, 1000)
    bary = rng.dirichlet([1, 1, 1], 1000)
    points = np.einsum("rk,rkc->rc", bary, v[pick])
    d = rng.normal(size=(1000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    normal = np.cross(v[pick, 1] - v[pick, 0], v[pick, 2] - v[pick, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    keep = np.abs(np.einsum("rc,rc->r", normal, d)) > 0.3
    t0 = rng.uniform(5e-4, 2e-3, 1000)
    rays = np.concatenate([points - d * t0[:, None], d], axis=1).astype(np.float32)[keep]
    hits = make_scene(vertices, triangles).cast_rays(rays)
    got = hits["t_hit"]
    assert np.all(np.isfinite(got)) and np.all(got < 0.01)
    exact = brute_force_t(vertices, triangles, rays)[np.arange(len(rays)), hits["primitive_ids"].astype(np.int64)]
    ok = np.isfinite(exact)  # float64 Möller–Trumbore: inside the triangle in float64 as well
    assert ok.mean() > 0.99
    ulps = np.abs(got[ok].astype(np.float64) - exact[ok]) / np.spacing(exact[ok].astype(np.float32)).astype(np.float64)
    assert ulps.max() <= 4, f"t off by up to {ulps.max()} ulps"
