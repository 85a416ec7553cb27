"""cutrace.distributed on a local Ray cluster of two CPU workers (one cluster and one pool for the
module: Ray starts slowly on two cores). Frames and ray shards must equal a single-process run byte
for byte, also after a worker is killed mid-run; frames written to a folder are skipped when present."""

import os
import signal

import numpy as np
import pytest
import ray

import cutrace
import cutrace.distributed as cd

W, H = 40, 30


def cameras(n):
    """A camera path around the demo scene (the views.json keys; some with a light, some with up)."""
    out = []
    for i in range(n):
        a = 0.35 * i
        cam = {"eye": [0.6 * np.sin(a), 0.04 * i - 0.2, 3.0 + 0.3 * np.cos(a)], "target": [0.0, 0.0, 0.0], "vfov": 45.0}
        if i % 3 == 1:
            cam["light"] = [0.2, 0.7, 0.5]
        if i % 4 == 2:
            cam["up"] = [0.1, 1.0, 0.0]
        out.append(cam)
    return out


def single_process(cams, structure=None):
    """The reference: cutrace.render in this process, camera by camera."""
    scene = cutrace.load("demo")
    imgs = []
    for c in cd.load_cameras(cams):
        kw = dict(eye=c["eye"], target=c["target"], up=c["up"], fov=c["vfov"], device="cpu")
        if "light" in c:
            kw["lights"] = [c["light"]]
        imgs.append(cutrace.render(scene, W, H, structure=structure, **kw))
    return imgs


@pytest.fixture(scope="module")
def structure_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("structure") / "demo.ctstruct"
    cutrace.Structure.build(cutrace.load("demo"), accel="bvh").save(path)
    return path


@pytest.fixture(scope="module")
def pool(structure_file):
    ray.init(num_cpus=2, object_store_memory=96 * 1024 * 1024, include_dashboard=False, log_to_driver=False)
    # the workers load the saved structure: the reference below builds it afresh
    p = cd.WorkerPool("demo", structure=structure_file, device="cpu", workers=2, threads_per_worker=1)
    yield p
    p.close()
    ray.shutdown()


def test_two_cpu_workers_each_with_its_own_process(pool):
    assert len(pool.workers) == 2
    assert len({w["pid"] for w in pool.workers}) == 2
    assert all(w["device"] == "cpu" for w in pool.workers)


def test_frames_equal_a_single_process_byte_for_byte(pool):
    cams = cameras(6)
    seen = []
    got = pool.render_frames(cams, width=W, height=H, progress=lambda d, t: seen.append((d, t)))
    ref = single_process(cams)
    assert len(got) == len(ref) == 6
    for g, r in zip(got, ref):
        assert g.shape == (H, W, 3) and g.dtype == np.float32
        assert g.tobytes() == r.tobytes()
    assert seen[0] == (0, 6) and seen[-1] == (6, 6)
    assert len({g.tobytes() for g in got}) == 6  # the cameras do differ


def test_streamed_frames_come_once_each(pool):
    cams = cameras(5)
    indices = [i for i, _ in pool.iter_frames(cams, width=W, height=H)]
    assert sorted(indices) == list(range(5))


def test_frames_to_a_folder_and_a_rerun_redoes_only_deleted_ones(pool, tmp_path):
    cams = cameras(7)
    pattern = str(tmp_path / "out" / "frame_%05d.exr")
    paths = pool.render_frames(cams, output=pattern, width=W, height=H)
    assert paths == [pattern % i for i in range(7)]
    ref_dir = tmp_path / "ref"
    ref_dir.mkdir()
    for i, img in enumerate(single_process(cams)):
        cutrace.write_image(ref_dir / f"{i}.exr", img)
        assert open(paths[i], "rb").read() == open(ref_dir / f"{i}.exr", "rb").read()
    assert not [f for f in os.listdir(tmp_path / "out") if f.startswith(".")]  # no temporary files left
    kept = {i: os.stat(paths[i]).st_mtime_ns for i in range(7)}
    os.remove(paths[2])
    os.remove(paths[5])
    progress = []
    redone = [i for i, _ in pool.iter_frames(cams, output=pattern, width=W, height=H,
                                             progress=lambda d, t: progress.append(t))]
    assert sorted(redone) == [2, 5]
    assert progress[-1] == 2
    for i in range(7):
        assert open(paths[i], "rb").read() == open(ref_dir / f"{i}.exr", "rb").read()
        if i not in (2, 5):
            assert os.stat(paths[i]).st_mtime_ns == kept[i]  # untouched


def test_ray_shards_equal_a_single_process_byte_for_byte(pool):
    rng = np.random.default_rng(5)
    n = 5000
    org = rng.uniform(-0.5, 0.5, (n, 3)) + np.array([0.0, 0.0, 3.0])
    tgt = rng.uniform(-0.9, 0.9, (n, 3))
    rays = np.zeros((n, 8), np.float32)
    rays[:, 0:3] = org
    rays[:, 4:7] = tgt - org
    rays[:, 7] = np.inf
    rays[::7, 7] = 1.5  # some short ones for any-hit
    ref = cutrace.Structure.build(cutrace.load("demo"), accel="bvh")
    want = ref.closest_hit(rays)
    got = pool.trace_rays(rays, shard_rays=700)
    for k in ("t_hit", "primitive_ids", "primitive_uvs"):
        assert got[k].dtype == want[k].dtype and got[k].tobytes() == want[k].tobytes(), k
    assert (want["primitive_ids"] != 0xFFFFFFFF).sum() > n // 2
    occ = pool.trace_rays(rays, shard_rays=1234, any_hit=True)
    assert occ.tobytes() == ref.any_hit(rays).tobytes()
    starts = sorted(s for s, _ in pool.iter_rays(rays, shard_rays=2000))
    assert starts == [0, 2000, 4000]


def test_a_worker_killed_mid_run_still_gives_the_whole_identical_output(pool, tmp_path):
    cams = cameras(12)
    victim = pool.workers[0]["pid"]
    killed = []

    def kill_after_first(done, total):
        if done == 1 and not killed:
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    got = pool.render_frames(cams, width=W, height=H, progress=kill_after_first)
    assert killed == [victim]
    ref = single_process(cams)
    assert [g.tobytes() for g in got] == [r.tobytes() for r in ref]
    # the worker was restarted (a new process) and loaded the scene again
    pids = {w["pid"] for w in ray.get([a.info.remote() for a in pool._actors])}
    assert victim not in pids and len(pids) == 2


def test_bad_cameras_and_patterns_are_refused_before_any_work(tmp_path):
    bad = tmp_path / "cams.json"
    bad.write_text('[{"eye": [0, 1, 3], "target": [0, 1, 0], "vfov": 45}, {"eye": [0, 1], "target": [0, 0, 0], "vfov": 45}]')
    with pytest.raises(ValueError, match=r"cams.json: camera 1: 'eye' must be three numbers"):
        cd.load_cameras(bad)
    with pytest.raises(ValueError, match="camera 0: missing 'vfov'"):
        cd.load_cameras([{"eye": [0, 1, 3], "target": [0, 0, 0]}])
    with pytest.raises(ValueError, match="vfov"):
        cd.load_cameras([{"eye": [0, 1, 3], "target": [0, 0, 0], "vfov": 190}])
    bad.write_text("[{")
    with pytest.raises(ValueError, match="malformed JSON"):
        cd.load_cameras(bad)
    with pytest.raises(ValueError, match="integer conversion"):
        cd.frame_path("out/frame.exr", 3)
    assert cd.frame_path("f_%04d.png", 12) == "f_0012.png"


# ---- tiles of one frame


def path_options():
    """A path-traced frame with several samples per pixel and a thin lens: every sampler dimension used."""
    return dict(integrator="path", spp=4, seed=9, max_depth=4, aperture=0.02)


def test_tile_windows_cover_the_image_once():
    for w, h, tile in [(40, 30, (16, 8)), (7, 5, 1), (5, 3, 64), (64, 32, 32)]:
        cover = np.zeros((h, w), np.int32)
        for x0, y0, x1, y1 in cd.tile_windows(w, h, tile):
            assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h
            cover[y0:y1, x0:x1] += 1
        assert (cover == 1).all()
    assert cd.tile_windows(40, 30, (16, 8))[:3] == [(0, 0, 16, 8), (16, 0, 32, 8), (32, 0, 40, 8)]
    assert len(cd.tile_windows(7, 5, 1)) == 35
    for bad in [(0, 5, 4), (5, 5, 0), (5, 5, (4, -1))]:
        with pytest.raises(ValueError, match="positive integers"):
            cd.tile_windows(*bad)


def test_tiles_merged_equal_a_single_process_png_and_exr(pool, tmp_path):
    cam = cameras(3)[1]  # with a light
    opts = path_options()
    seen = []
    got = pool.render_tiles(cam, width=W, height=H, tile=(16, 8), progress=lambda d, t: seen.append((d, t)), **opts)
    c = cd.load_cameras([cam])[0]
    ref = cutrace.render(cutrace.load("demo"), W, H, device="cpu", eye=c["eye"], target=c["target"], up=c["up"],
                         fov=c["vfov"], lights=[c["light"]], **opts)
    assert got.shape == (H, W, 3) and got.tobytes() == ref.tobytes()
    n = len(cd.tile_windows(W, H, (16, 8)))  # 3 x 4, the last column and row narrower
    assert n == 12 and seen[0] == (0, n) and seen[-1] == (n, n)
    for ext in ("png", "exr"):
        path = pool.render_tiles(cam, output=tmp_path / "out" / f"frame.{ext}", width=W, height=H, tile=(16, 8), **opts)
        cutrace.write_image(tmp_path / f"ref.{ext}", ref)
        assert open(path, "rb").read() == (tmp_path / f"ref.{ext}").read_bytes()
    assert sorted(os.listdir(tmp_path / "out")) == ["frame.exr", "frame.png"]  # no temporary files left
    before = os.stat(path).st_mtime_ns
    calls = []
    assert pool.render_tiles(cam, output=path, width=W, height=H, progress=lambda d, t: calls.append(d), **opts) == path
    assert os.stat(path).st_mtime_ns == before and calls == []  # there already: nothing rendered


def test_one_pixel_tiles_and_the_scenes_camera(pool):
    w, h = 7, 5
    got = dict(pool.iter_tiles(None, width=w, height=h, tile=1))
    assert len(got) == w * h and all(t.shape == (1, 1, 3) for t in got.values())
    ref = cutrace.render(cutrace.load("demo"), w, h, device="cpu")
    merged = pool.render_tiles(width=w, height=h, tile=(1, 1))
    assert merged.tobytes() == ref.tobytes()
    for (x0, y0, _, _), t in got.items():
        assert t.tobytes() == ref[y0, x0].tobytes()


def test_tiles_with_a_worker_killed_mid_run_complete_identically(pool):
    victim = ray.get(pool._actors[1].info.remote())["pid"]
    killed = []

    def kill_after_first(done, total):
        if done == 1 and not killed:
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    opts = path_options()
    got = pool.render_tiles(width=W, height=H, tile=(8, 6), progress=kill_after_first, **opts)
    assert killed == [victim]
    ref = cutrace.render(cutrace.load("demo"), W, H, device="cpu", **opts)
    assert got.tobytes() == ref.tobytes()
    pids = {w["pid"] for w in ray.get([a.info.remote() for a in pool._actors])}
    assert victim not in pids and len(pids) == 2


def test_tiles_refuse_a_time_limit_a_crop_and_unknown_formats(pool, tmp_path):
    out = tmp_path / "out" / "frame.exr"
    with pytest.raises(ValueError, match="time limit"):
        pool.render_tiles(width=W, height=H, integrator="path", spp=4, time=1.0, output=out)
    with pytest.raises(ValueError, match="the tiles are the crop windows"):
        pool.render_tiles(width=W, height=H, crop=(0, 0, 4, 4), output=out)
    with pytest.raises(ValueError, match="positive integers"):
        pool.render_tiles(width=-4, height=H, output=out)
    with pytest.raises(ValueError, match=r"\.png or \.exr"):
        pool.render_tiles(width=W, height=H, output=tmp_path / "frame.bmp")
    with pytest.raises(ValueError, match="missing 'vfov'"):
        pool.render_tiles({"eye": [0, 0, 3], "target": [0, 0, 0]}, width=W, height=H)
    assert not os.listdir(tmp_path)
