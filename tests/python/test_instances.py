"""InstancedScene: two-level scenes from Python (docs/instancing.md) against the flattened scene,
masks, update_instances, load(keep_instances=True) and errors."""

import json

import numpy as np
import pytest

import cutrace
from conftest import INVALID, REPO, random_rays

KNOT = REPO / "tests" / "data" / "meshes" / "knot.ply"


def random_transform(rng, at):
    """A rotation (QR of a random matrix, mirrored or not), a scale per axis in [0.5, 2), a translation."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    m = q @ np.diag(rng.uniform(0.5, 2.0, 3))
    return np.concatenate([m, np.asarray(at, np.float64)[:, None]], axis=1)


def placed(vertices, transform):
    """A mesh's vertices under a float32 3x4 transform, mapped in float64 (as Scene::flattened)."""
    t = np.asarray(transform, np.float32).astype(np.float64)
    return (vertices.astype(np.float64) @ t[:, :3].T + t[:, 3]).astype(np.float32)


@pytest.fixture
def meshes():
    ico = cutrace.icosphere((0, 0, 0), 1.0, 2)
    knot = cutrace.load(KNOT)
    s = 1.5 / max(np.ptp(knot.vertices, axis=0))
    return [(ico.vertices, ico.triangles), ((knot.vertices - knot.vertices.mean(axis=0)) * s, knot.triangles)]


def build(meshes, transforms, masks=None, accel="bvh", mesh_ids=None):
    """The InstancedScene and the flat RaycastingScene of the same instances (one geometry each, so
    its geometry ids are the instance ids); instance i places mesh mesh_ids[i] (default i mod 2)."""
    inst = cutrace.InstancedScene(device="cpu", accel=accel)
    for v, t in meshes:
        inst.add_mesh(v, t)
    flat = cutrace.RaycastingScene(device="cpu", accel="bvh")
    for i, tr in enumerate(transforms):
        m = i % len(meshes) if mesh_ids is None else mesh_ids[i]
        assert inst.add_instance(m, tr, 0xFFFFFFFF if masks is None else int(masks[i])) == i
        assert flat.add_triangles(placed(meshes[m][0], tr), meshes[m][1]) == i
    return inst, flat


def scene_rays(rng, n=3000):
    return random_rays(rng, n, radius=9.0) * np.float32([1, 1, 1, 3, 3, 3]) + np.float32([2, 2, 1, 0, 0, 0])


def test_equals_the_flattened_scene(rng, meshes):
    transforms = [random_transform(rng, (2.5 * (i % 3), 2.5 * (i // 3 % 3), 2.0 * (i // 9))) for i in range(18)]
    rays = scene_rays(rng)
    inst, flat = build(meshes, transforms)
    got, want = inst.cast_rays(rays), flat.cast_rays(rays)
    hit = np.isfinite(want["t_hit"])
    assert hit.mean() > 0.3
    # both within rounding of the exact answer (world triangles vs transformed rays): rays grazing
    # an edge may differ, nothing else
    same = (got["geometry_ids"] == want["geometry_ids"]) & (got["primitive_ids"] == want["primitive_ids"])
    assert same.mean() > 0.995
    np.testing.assert_array_equal(np.isfinite(got["t_hit"]), got["geometry_ids"] != INVALID)
    both = same & hit
    np.testing.assert_allclose(got["t_hit"][both], want["t_hit"][both], rtol=1e-4)
    np.testing.assert_allclose(got["primitive_uvs"][both], want["primitive_uvs"][both], atol=1e-3)
    np.testing.assert_allclose(got["primitive_normals"][both], want["primitive_normals"][both], atol=1e-4)
    assert np.mean(inst.test_occlusions(rays) == flat.test_occlusions(rays)) > 0.995
    assert inst.test_occlusions(rays).dtype == np.bool_
    assert got["t_hit"].dtype == np.float32 and got["geometry_ids"].dtype == np.uint32
    assert got["primitive_normals"].shape == (len(rays), 3)
    assert inst.num_meshes == 2 and inst.num_instances == 18 and inst.accel_bytes > 0
    # the multi-hit queries, with and without culling
    for cull in (False, True):
        counts = inst.count_intersections(rays, cull_back_faces=cull)
        want_counts = flat.count_intersections(rays, cull_back_faces=cull)
        assert counts.dtype == np.int32
        assert np.mean(counts == want_counts) > 0.995
        lists = inst.list_intersections(rays, cull_back_faces=cull)
        want_lists = flat.list_intersections(rays, cull_back_faces=cull)
        np.testing.assert_array_equal(np.diff(lists["ray_splits"]), counts)
        same_rays = np.flatnonzero(counts == want_counts)
        for key in ("geometry_ids", "primitive_ids"):
            got_k = np.concatenate([lists[key][lists["ray_splits"][i]:lists["ray_splits"][i + 1]] for i in same_rays])
            want_k = np.concatenate([want_lists[key][want_lists["ray_splits"][i]:want_lists["ray_splits"][i + 1]] for i in same_rays])
            assert np.mean(got_k == want_k) > 0.995, key
    assert inst.count_intersections(rays, cull_back_faces=True).sum() < 0.75 * inst.count_intersections(rays).sum()
    # a leading shape is kept
    grid = inst.cast_rays(rays[:600].reshape(20, 30, 6))
    assert grid["t_hit"].shape == (20, 30) and grid["primitive_uvs"].shape == (20, 30, 2)
    np.testing.assert_array_equal(grid["t_hit"].ravel(), got["t_hit"][:600])


def test_ray_masks_select_instances(rng, meshes):
    transforms = [random_transform(rng, (2.5 * (i % 3), 2.5 * (i // 3), 0)) for i in range(9)]
    masks = [1 << (i % 3) for i in range(9)]
    rays = scene_rays(rng, 2000)
    inst, _ = build(meshes, transforms, masks)
    ray_masks = (np.arange(len(rays)) % 8).astype(np.uint32)
    got = inst.cast_rays(rays, ray_masks=ray_masks)
    occ = inst.test_occlusions(rays, ray_masks=ray_masks)
    for m in range(8):
        rows = ray_masks == m
        seen = [i for i in range(9) if masks[i] & m]
        if not seen:
            assert np.all(got["geometry_ids"][rows] == INVALID) and not occ[rows].any()
            continue
        sub, _ = build(meshes, [transforms[i] for i in seen], mesh_ids=[i % len(meshes) for i in seen])
        want = sub.cast_rays(rays[rows])
        ids = np.where(want["geometry_ids"] == INVALID, INVALID, np.asarray(seen + [0], np.uint32)[np.minimum(want["geometry_ids"], len(seen))])
        # another top level (other world boxes, other re-basing of far rays): equal up to rounding
        same = got["geometry_ids"][rows] == ids
        assert same.mean() > 0.995
        np.testing.assert_allclose(got["t_hit"][rows][same], want["t_hit"][same], rtol=1e-6)
        assert np.mean(occ[rows] == sub.test_occlusions(rays[rows])) > 0.995


@pytest.mark.parametrize("accel", [s["name"] for s in cutrace.structures()])
def test_update_instances_equals_a_fresh_scene(rng, meshes, accel):
    first = [random_transform(rng, (2.5 * (i % 3), 2.5 * (i // 3), 0)) for i in range(9)]
    second = np.stack([random_transform(rng, (2.5 * (i // 3), 2.5 * (i % 3), 0.5)) for i in range(9)])
    rays = scene_rays(rng, 1500)
    inst, _ = build(meshes, first, accel=accel)
    before = inst.cast_rays(rays)
    info = inst.update_instances(second)
    assert info["rebuilt"] and info["rebuild_ms"] >= 0 and info["sah_cost"] > 0
    fresh, _ = build(meshes, list(second), accel=accel)
    got, want = inst.cast_rays(rays), fresh.cast_rays(rays)
    for key in want:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)
    assert np.mean(got["geometry_ids"] != before["geometry_ids"]) > 0.1
    # masks alone, as (4, 4) transforms, and back
    inst.update_instances(masks=np.zeros(9, np.uint32))
    assert not inst.test_occlusions(rays).any()
    square = np.concatenate([np.asarray(first), np.tile([[[0, 0, 0, 1]]], (9, 1, 1))], axis=1)
    inst.update_instances(square, np.full(9, 0xFFFFFFFF, np.uint32))
    again = inst.cast_rays(rays)
    for key in before:
        np.testing.assert_array_equal(again[key], before[key], err_msg=key)


def test_bad_input_is_a_clear_error_that_changes_nothing(rng, meshes):
    transforms = [random_transform(rng, (3.0 * i, 0, 0)) for i in range(4)]
    inst, _ = build(meshes, transforms)
    rays = scene_rays(rng, 500)
    before = inst.cast_rays(rays)
    bad = np.stack(transforms)
    bad[2, 1, 1] = np.nan
    with pytest.raises(ValueError, match="instance 2.*not finite"):
        inst.update_instances(bad)
    singular = np.stack(transforms)
    singular[3, 2, :3] = 0
    with pytest.raises(ValueError, match="instance 3.*not invertible"):
        inst.update_instances(singular)
    with pytest.raises(ValueError, match="3 transforms given.*4 instances"):
        inst.update_instances(np.stack(transforms[:3]))
    with pytest.raises(ValueError, match="masks must have 4 entries"):
        inst.update_instances(masks=np.ones(5, np.uint32))
    with pytest.raises(ValueError, match="both are null"):
        inst.update_instances()
    after = inst.cast_rays(rays)
    for key in before:
        np.testing.assert_array_equal(after[key], before[key], err_msg=key)
    with pytest.raises(ValueError, match="mesh 7 does not exist"):
        inst.add_instance(7)
    with pytest.raises(ValueError, match="instance 4.*not invertible"):
        inst.add_instance(0, np.zeros((3, 4)))
    with pytest.raises(ValueError, match="last row"):
        inst.add_instance(0, np.ones((4, 4)))
    with pytest.raises(ValueError, match=r"\(3, 4\) or \(4, 4\)"):
        inst.add_instance(0, np.eye(3))
    with pytest.raises(ValueError, match="shape \\(\\.\\.\\., 6\\)"):
        inst.cast_rays(np.zeros((4, 8), np.float32))
    with pytest.raises(ValueError, match="ray_masks must have 500 entries"):
        inst.cast_rays(rays, ray_masks=np.ones(3, np.uint32))
    with pytest.raises(ValueError, match="no instances yet"):
        cutrace.InstancedScene().cast_rays(rays)
    with pytest.raises(ValueError, match="triangle 0"):
        cutrace.InstancedScene().add_mesh(np.zeros((3, 3), np.float32), np.array([[0, 1, 5]]))
    with pytest.raises(ValueError, match="octree"):
        cutrace.InstancedScene(device="cpu", accel="octree")


def test_load_keep_instances(tmp_path, rng):
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(json.dumps({
        "meshes": [{"path": str(KNOT), "instances": [
            {},
            {"transform": {"translate": [3, 0, 0], "rotate": [30, 0, 1, 0], "scale": [1, 2, 1]}, "mask": 2},
            {"matrix": [1, 0, 0, 0, 0, 1, 0, 4, 0, 0, 1, 0, 0, 0, 0, 1]}]}],
        "spheres": [{"center": [0, -3, 0], "radius": 0.5}]}))
    kept = cutrace.load(scene_file, keep_instances=True)
    assert kept.num_meshes == 1 and kept.num_instances == 3 and kept.num_spheres == 1
    inst = cutrace.InstancedScene.from_scene(kept)
    assert inst.num_instances == 4  # and the scene's own sphere, the last
    rays = random_rays(rng, 3000, radius=8.0) * np.float32([1, 1, 1, 2, 2, 2])
    got = inst.cast_rays(rays)
    ids = got["geometry_ids"][got["geometry_ids"] != INVALID]
    assert set(np.unique(ids)) == {0, 1, 2, 3}
    sphere = got["geometry_ids"] == 3
    p = rays[sphere, :3] + rays[sphere, 3:] * got["t_hit"][sphere, None]
    np.testing.assert_allclose(got["primitive_normals"][sphere], (p - [0, -3, 0]) / 0.5, atol=1e-3)
    # mask 2 is instance 1's: rays of mask 1 see the others
    seen = inst.cast_rays(rays, ray_masks=np.ones(len(rays), np.uint32))["geometry_ids"]
    assert 1 not in set(np.unique(seen)) and 0 in set(np.unique(seen))
    # a RaycastingScene refuses a scene that has instances (it would drop them)
    with pytest.raises(ValueError, match="has instances"):
        cutrace.RaycastingScene(device="cpu").add_triangles(kept)
    # the scene's own geometry is not updated: three transforms, not four
    info = inst.update_instances(np.tile(np.eye(4)[:3], (3, 1, 1)))
    assert info["rebuilt"]
