"""Bad input raises Python exceptions that name what was expected; nothing is converted silently."""

import os

import numpy as np
import pytest

import cutrace
from conftest import make_scene

TRI_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
TRI_I = np.array([[0, 1, 2]], np.uint32)
RAY = np.array([[0.2, 0.2, 1, 0, 0, -1]], np.float32)


@pytest.fixture
def scene():
    return make_scene(TRI_V, TRI_I)


@pytest.mark.parametrize("query", ["cast_rays", "test_occlusions", "count_intersections", "list_intersections"])
def test_float64_rays_are_a_type_error(scene, query):
    with pytest.raises(TypeError, match="float32"):
        getattr(scene, query)(RAY.astype(np.float64))


@pytest.mark.parametrize("shape", [(4, 3), (4, 7), (6, 4), ()])
def test_wrong_last_dimension_is_a_value_error(scene, shape):
    with pytest.raises(ValueError, match=r"\(\.\.\., 6\)"):
        scene.cast_rays(np.zeros(shape, np.float32))


def test_non_arrays_are_a_type_error(scene):
    with pytest.raises(TypeError, match="must be an array"):
        scene.cast_rays([[0, 0, 1, 0, 0, -1]])
    with pytest.raises(TypeError, match="must be an array"):
        scene.add_triangles("vertices", TRI_I)


def test_unflattenable_strided_rays_are_a_value_error(scene):
    rays = np.zeros((4, 5, 6), np.float32).transpose(1, 0, 2)[:, ::2]
    with pytest.raises(ValueError, match="contiguous"):
        scene.cast_rays(rays)


def test_bad_geometry():
    scene = cutrace.RaycastingScene(device="cpu")
    with pytest.raises(ValueError, match="out of range"):
        scene.add_triangles(TRI_V, np.array([[0, 1, 3]], np.uint32))
    with pytest.raises(ValueError, match="out of range"):
        scene.add_triangles(TRI_V, np.array([[0, -1, 2]], np.int64))
    with pytest.raises(TypeError, match="float32"):
        scene.add_triangles(TRI_V.astype(np.float64), TRI_I)
    with pytest.raises(TypeError, match="integer"):
        scene.add_triangles(TRI_V, TRI_I.astype(np.float32))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        scene.add_triangles(TRI_V[:, :2].copy(), TRI_I)
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        scene.add_triangles(TRI_V, np.array([0, 1, 2], np.uint32))
    with pytest.raises(ValueError, match="not finite"):
        scene.add_triangles(np.array([[0, 0, 0], [1, np.nan, 0], [0, 1, 0]], np.float32), TRI_I)
    with pytest.raises(ValueError, match="radius"):
        scene.add_spheres(np.zeros((1, 3), np.float32), -1.0)
    with pytest.raises(ValueError, match="radii"):
        scene.add_spheres(np.zeros((2, 3), np.float32), np.ones(3, np.float32))
    assert scene.num_geometries == 0, "failed additions add nothing"
    assert scene.add_triangles(TRI_V, TRI_I.astype(np.int32)) == 0


def test_bad_options():
    with pytest.raises(ValueError, match="bvh"):
        cutrace.RaycastingScene(accel="octree")
    with pytest.raises(ValueError, match="cpu or cuda"):
        cutrace.RaycastingScene(device="tpu")
    with pytest.raises(ValueError, match="brute"):
        cutrace.RaycastingScene(device="cpu", accel="bvh", triangle="lecture")
    with pytest.raises(TypeError, match="stream"):
        make_scene(TRI_V, TRI_I).cast_rays(RAY, stream="fast")


@pytest.mark.skipif(cutrace.cuda_available(), reason="a CUDA device is usable here")
def test_cuda_without_a_gpu_is_a_runtime_error():
    with pytest.raises(RuntimeError, match="CUDA"):
        cutrace.RaycastingScene(device="cuda")
    with pytest.raises(RuntimeError, match="CUDA"):
        cutrace.render("demo", 8, 8, device="cuda")
    assert cutrace.RaycastingScene().device == "cpu", "auto picks the CPU without a GPU"
    assert "no usable CUDA device" in cutrace.cuda_device_description()


def test_host_out_of_memory_is_a_memory_error_with_numbers(scene):
    # 2^32 - 1 rays that all alias one ray: their results alone need 128 GiB
    n = (1 << 32) - 1
    if os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") >= 32 * n:
        pytest.skip("this machine has the memory for the results")
    huge = np.lib.stride_tricks.as_strided(RAY, shape=(n, 6), strides=(0, 4))
    with pytest.raises(MemoryError) as info:
        scene.cast_rays(huge)
    assert isinstance(info.value, cutrace.OutOfMemoryError)
    assert info.value.needed_bytes >= 32 * n
    assert info.value.free_bytes < info.value.needed_bytes
    assert "needed" in str(info.value) and "free" in str(info.value)


def test_memory_is_checked_for_all_allocations_together(scene):
    # results that alone fit in memory, but not with the working memory of a chunk beside them
    memory = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    record = 32  # bytes of one ray's cast_rays results: t, ids, uv, normal
    n = (memory - (64 << 20)) // record
    if n >= 1 << 32:
        pytest.skip("this machine's memory takes more rays than one call may have")
    huge = np.lib.stride_tricks.as_strided(RAY, shape=(n, 6), strides=(0, 4))
    with pytest.raises(MemoryError) as info:
        scene.cast_rays(huge)
    assert record * n < memory < info.value.needed_bytes


def test_too_many_rays_per_call(scene):
    huge = np.lib.stride_tricks.as_strided(RAY, shape=(1 << 32, 6), strides=(0, 4))
    with pytest.raises(ValueError, match="2\\^32"):
        scene.cast_rays(huge)


def test_render_bad_arguments():
    with pytest.raises(ValueError, match="width"):
        cutrace.render("demo", 0, 10, device="cpu")
    with pytest.raises(ValueError, match="max_depth"):
        cutrace.render("demo", 8, 8, device="cpu", max_depth=99)
    with pytest.raises(ValueError, match="3 components"):
        cutrace.render("demo", 8, 8, device="cpu", eye=[1, 2])
    with pytest.raises(ValueError, match=r"crop window 0,0,9,8 \(X0,Y0,X1,Y1\) reaches outside the 8x8 image"):
        cutrace.render("demo", 8, 8, device="cpu", crop=(0, 0, 9, 8))
    with pytest.raises(ValueError, match=r"crop window 2,1,2,5 \(X0,Y0,X1,Y1\) is empty"):
        cutrace.render("demo", 8, 8, device="cpu", crop=(2, 1, 2, 5))
    for bad in [(1, 2, 3), (-1, 0, 4, 4)]:
        with pytest.raises(ValueError, match="crop must be four pixel coordinates"):
            cutrace.render("demo", 8, 8, device="cpu", crop=bad)


# ---- hostile input (issue 12)


def test_read_only_arrays_are_valid_input(scene, tmp_path):
    expected = scene.cast_rays(RAY)["t_hit"]
    frozen = RAY.copy()
    frozen.flags.writeable = False
    np.save(tmp_path / "rays.npy", np.repeat(RAY, 4, axis=0))
    mapped = np.load(tmp_path / "rays.npy", mmap_mode="r")
    for rays in (frozen, np.broadcast_to(RAY, (5, 6)), mapped):
        assert not rays.flags.writeable
        np.testing.assert_array_equal(scene.cast_rays(rays)["t_hit"], np.broadcast_to(expected, rays.shape[:-1]))
        assert scene.test_occlusions(rays).all()
        assert (scene.count_intersections(rays) == 1).all()
        assert len(scene.list_intersections(rays)["t_hit"]) == rays.shape[0]
    v, t = TRI_V.copy(), TRI_I.copy()
    v.flags.writeable = t.flags.writeable = False
    s = cutrace.RaycastingScene(device="cpu")
    assert s.add_triangles(v, t) == 0
    assert s.add_spheres(np.broadcast_to(np.float32(5), (2, 3)), 0.5) == 1


def test_refused_exports_are_type_errors_not_buffer_errors(scene):
    class Refuses:
        def __dlpack__(self, *args, **kwargs):
            raise BufferError("no export today")

        def __dlpack_device__(self):
            return (1, 0)

    with pytest.raises(TypeError, match="no export today"):
        scene.cast_rays(Refuses())


def test_non_regular_files_are_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.obj"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="not a regular file"):
        cutrace.load(fifo)
    (tmp_path / "zero.ply").symlink_to("/dev/zero")
    with pytest.raises(ValueError, match="character device"):
        cutrace.load(tmp_path / "zero.ply")


@pytest.mark.parametrize("bad", [
    dict(eye=[0, 0, 0], target=[0, 0, 0]),                    # eye == target
    dict(eye=[0, 0, 3], target=[0, 0, 0], up=[0, 0, 1]),      # up along the view direction
    dict(eye=[0, 0, 3], target=[0, 0, 0], fov=float("nan")),
    dict(eye=[0, 0, 3], target=[0, 0, 0], fov=0.0),
    dict(eye=[0, float("inf"), 3], target=[0, 0, 0]),
])
def test_degenerate_cameras_are_value_errors(bad):
    args = dict(up=[0, 1, 0], fov=45.0) | bad
    with pytest.raises(ValueError, match="camera|finite"):
        cutrace.camera_rays(8, 8, args["eye"], args["target"], args["up"], args["fov"])
    with pytest.raises(ValueError, match="camera|finite|fov"):
        cutrace.render("demo", 8, 8, device="cpu", **args)


def test_non_finite_lights_are_value_errors():
    for light in ([0, float("nan"), 0], [0, 1, 0, float("inf")], [0, 1, 0, -2]):
        with pytest.raises(ValueError, match="lights"):
            cutrace.render("demo", 8, 8, device="cpu", lights=[light])


@pytest.mark.parametrize("query", ["cast_rays", "list_intersections", "_closest_hit_raw"])
def test_ctrl_c_interrupts_a_long_query(query):
    import signal
    import threading
    import time

    ball = cutrace.icosphere([0, 0, 0], 1.0, 4)  # 5120 triangles, traced by brute force
    s = cutrace.RaycastingScene(device="cpu", accel="brute")
    s.add_triangles(ball)
    ray = [0, 0, 3, 0, 0, 0, -1, 1e30] if query == "_closest_hit_raw" else [0, 0, 3, 0, 0, -1]  # raw: o, tmin, d, tmax
    rays = np.broadcast_to(np.array(ray, np.float32), (2_000_000, len(ray)))  # minutes of work
    if query == "_closest_hit_raw":
        rays = np.ascontiguousarray(rays)
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    t0 = time.monotonic()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        getattr(s, query)(rays)
    elapsed = time.monotonic() - t0
    timer.join()
    assert elapsed < 0.5 + 1.0, f"{query} stopped {elapsed - 0.5:.2f} s after Ctrl-C"


def test_chunked_queries_answer_as_unchunked_ones():
    # more than 256 host rays are traced in chunks; the answers equal those of smaller calls
    ball = cutrace.icosphere([0, 0, 0], 1.0, 4)
    rng = np.random.default_rng(7)
    origins = rng.normal(size=(10000, 3)).astype(np.float32)
    origins *= 3 / np.linalg.norm(origins, axis=1, keepdims=True)
    few = np.concatenate([origins, rng.uniform(-1, 1, (10000, 3)).astype(np.float32) - origins], axis=1)
    s = cutrace.RaycastingScene(device="cpu")
    s.add_triangles(ball)
    ranges = range(0, 10000, 2500)
    whole = s.cast_rays(few)
    parts = [s.cast_rays(few[k:k + 2500]) for k in ranges]
    for key, value in whole.items():
        np.testing.assert_array_equal(value, np.concatenate([p[key] for p in parts]), err_msg=key)
    np.testing.assert_array_equal(s.count_intersections(few), np.concatenate([s.count_intersections(few[k:k + 2500]) for k in ranges]))
    whole = s.list_intersections(few)
    parts = [s.list_intersections(few[k:k + 2500]) for k in ranges]
    assert whole["ray_splits"][-1] == len(whole["t_hit"]) > 10000  # most rays cross the ball twice
    splits = [whole["ray_splits"][:1]] + [p["ray_splits"][1:] + whole["ray_splits"][k] for p, k in zip(parts, ranges)]
    np.testing.assert_array_equal(whole["ray_splits"], np.concatenate(splits))
    np.testing.assert_array_equal(whole["ray_ids"], np.concatenate([p["ray_ids"] + k for p, k in zip(parts, ranges)]))
    for key in ("geometry_ids", "primitive_ids", "t_hit", "primitive_uvs"):
        np.testing.assert_array_equal(whole[key], np.concatenate([p[key] for p in parts]), err_msg=key)
    column = np.ones((10000, 1), np.float32)
    raw = np.concatenate([few[:, :3], 0 * column, few[:, 3:], 1e30 * column], axis=1)
    np.testing.assert_array_equal(s._closest_hit_raw(raw), np.concatenate([s._closest_hit_raw(raw[k:k + 2500]) for k in ranges]))

