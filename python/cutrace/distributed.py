"""Frames and ray batches spread over a Ray cluster: one cutrace worker (a Ray actor) per GPU, or CPU
workers where there is none, each loading the scene — or a saved structure — once and keeping it.

::

    import ray, cutrace.distributed as cd
    ray.init()                     # a local cluster; ray.init(address="auto") or RAY_ADDRESS joins one
    cd.render_frames("scene.obj", "cameras.json", output="out/frame_%05d.exr")

``WorkerPool`` keeps its workers between calls (``render_frames``, ``iter_frames``, ``render_tiles``,
``iter_tiles``, ``trace_rays``, ``iter_rays``); the module functions of the same names make a pool
for one call. Work is handed out one item at a time (a frame, a tile of one frame, or a shard of
rays) to whichever worker is free, so faster workers take more. A worker that dies is restarted by
Ray (``max_restarts``) and its tasks re-run (``max_task_retries``); a task that still fails with its
worker is submitted again, to any worker, up to ``retries`` times. Results are exactly those of one process: each frame, tile or shard is
computed by the same deterministic code whichever worker runs it, and they are put back in input
order. A tile is a crop window of the frame (``cutrace.render(..., crop=...)``), whose pixels are
bit for bit those of the full render: a pixel's samples depend only on the seed, the pixel and the
sample index.

Frames written to a folder (``output`` pattern) are written atomically by the worker (temporary
file + rename), and frames whose file already exists are skipped, so a rerun after an interruption
renders only what is missing. ``docs/distributed.md`` has the recipes (local, cluster, SLURM,
Kubernetes).
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections import deque
from typing import Any, Callable, Iterator, Sequence

import numpy as np

__all__ = ["WorkerPool", "load_cameras", "render_frames", "iter_frames", "render_tiles", "iter_tiles", "tile_windows",
           "trace_rays", "iter_rays", "frame_path"]

Progress = Callable[[int, int], None]


def _ray():
    try:
        import ray
    except ImportError as e:  # pragma: no cover - ray is installed with the test dependencies
        raise ImportError("cutrace.distributed needs Ray: pip install ray") from e
    return ray


# ---- cameras and output paths


def _vec3(entry: dict, key: str, where: str) -> list[float]:
    v = entry[key]
    if not isinstance(v, (list, tuple)) or len(v) != 3 or not all(isinstance(x, (int, float)) for x in v):
        raise ValueError(f"{where}: '{key}' must be three numbers, got {v!r}")
    return [float(x) for x in v]


def load_cameras(cameras: str | os.PathLike | Sequence[dict]) -> list[dict]:
    """A camera path: a JSON file (or a list) of objects with the keys of a views.json entry —
    ``eye``, ``target``, ``vfov`` (degrees), optional ``up`` (default [0, 1, 0]) and optional
    ``light`` (a point light there, of the default intensity). Returns normalised dicts; ValueError
    naming the file, the entry and the key otherwise."""
    name = "cameras"
    if isinstance(cameras, (str, os.PathLike)):
        name = os.fspath(cameras)
        with open(name, encoding="utf-8") as f:
            try:
                cameras = json.load(f)
            except json.JSONDecodeError as e:
                raise ValueError(f"{name}: malformed JSON: {e}") from None
    if not isinstance(cameras, (list, tuple)):
        raise ValueError(f"{name}: expected a JSON array of camera objects")
    out = []
    for i, c in enumerate(cameras):
        where = f"{name}: camera {i}"
        if not isinstance(c, dict):
            raise ValueError(f"{where}: expected an object with eye, target, vfov")
        for key in ("eye", "target", "vfov"):
            if key not in c:
                raise ValueError(f"{where}: missing '{key}'")
        vfov = c["vfov"]
        if not isinstance(vfov, (int, float)) or not 0 < vfov < 180:
            raise ValueError(f"{where}: 'vfov' must be a number in (0, 180), got {vfov!r}")
        cam = {"eye": _vec3(c, "eye", where), "target": _vec3(c, "target", where), "vfov": float(vfov),
               "up": _vec3(c, "up", where) if "up" in c else [0.0, 1.0, 0.0]}
        if "light" in c:
            cam["light"] = _vec3(c, "light", where)
        out.append(cam)
    return out


def frame_path(pattern: str, index: int) -> str:
    """The file of frame `index`: `pattern` with one printf integer conversion (``%05d``, ``%d``)."""
    try:
        a, b = pattern % 0, pattern % 1
    except (TypeError, ValueError):
        raise ValueError(f"output pattern '{pattern}' must hold one integer conversion such as %05d") from None
    if a == b:
        raise ValueError(f"output pattern '{pattern}' must hold one integer conversion such as %05d")
    return pattern % index


def tile_windows(width: int, height: int, tile: int | tuple[int, int] = 128) -> list[tuple[int, int, int, int]]:
    """The tiles of a width x height image, row by row: crop windows (x0, y0, x1, y1) of `tile`
    pixels square (or (tile width, tile height)); the last column and row are narrower where the
    tile size does not divide the image."""
    tw, th = (tile, tile) if isinstance(tile, int) else tuple(tile)
    if not all(isinstance(v, int) and v >= 1 for v in (width, height, tw, th)):
        raise ValueError(f"image size and tile size must be positive integers, got {width}x{height} and {tile!r}")
    return [(x, y, min(width, x + tw), min(height, y + th)) for y in range(0, height, th) for x in range(0, width, tw)]


def _tile_job(camera: dict | None, width: int, height: int, tile, render_options: dict) -> tuple:
    """The checked camera, render options and tile windows of a tiled frame; ValueError first."""
    cam = None if camera is None else load_cameras([camera])[0]
    if render_options.get("time"):
        raise ValueError("time: a time limit stops each tile after its own passes, so the tiles would not form "
                         "one image; give spp instead")
    if "crop" in render_options:
        raise ValueError("crop: the tiles are the crop windows; render a crop with cutrace.render")
    return cam, dict(render_options, width=width, height=height), tile_windows(width, height, tile)


def _render_kwargs(camera: dict | None, options: dict) -> dict:
    kw = dict(options)
    if camera is None:  # the scene's camera
        return kw
    kw.update(eye=camera["eye"], target=camera["target"], up=camera["up"], fov=camera["vfov"])
    if "light" in camera:
        kw["lights"] = [camera["light"]]
    return kw


# ---- the worker


class _Worker:
    """One cutrace engine in a Ray actor: the scene (and its structure) loaded once."""

    def __init__(self, scene: str, structure: str | None, accel: str, builder: str, device: str, threads: int):
        import cutrace

        self._cutrace = cutrace
        self.scene = cutrace.load(scene)
        if structure:
            self.structure = cutrace.Structure.load(structure, self.scene)
        else:
            self.structure = cutrace.Structure.build(self.scene, accel=accel, builder=builder, nthreads=threads)
        self.device = device
        self.threads = threads

    def info(self) -> dict:
        return {"pid": os.getpid(), "host": socket.gethostname(), "device": self.device}

    def render(self, index: int, camera: dict, path: str | None, options: dict):
        t0 = time.perf_counter()
        img = self._cutrace.render(self.scene, structure=self.structure, device=self.device, nthreads=self.threads,
                                   **_render_kwargs(camera, options))
        if path is not None:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            self._cutrace.write_image(path, img)
            return index, path, time.perf_counter() - t0
        return index, img, time.perf_counter() - t0

    def render_tile(self, window: tuple, camera: dict | None, options: dict):
        t0 = time.perf_counter()
        img = self._cutrace.render(self.scene, structure=self.structure, device=self.device, nthreads=self.threads,
                                   crop=window, **_render_kwargs(camera, options))
        return window, img, time.perf_counter() - t0

    def trace(self, rays, start: int, stop: int, any_hit: bool):
        t0 = time.perf_counter()
        part = np.ascontiguousarray(rays[start:stop], dtype=np.float32)
        if any_hit:
            res = self.structure.any_hit(part, device=self.device, nthreads=self.threads)
        else:
            res = self.structure.closest_hit(part, device=self.device, nthreads=self.threads)
        return start, res, time.perf_counter() - t0


class WorkerPool:
    """Ray actors holding one scene each.

    scene: a scene file every node can read (or ``"demo"``); structure: a structure file
    (``cutrace build``) to load instead of building ``accel`` with ``builder`` in every worker.
    device: ``"auto"`` (one worker per GPU of the cluster when it has GPUs, else CPU workers),
    ``"cuda"`` or ``"cpu"``. workers: how many (default: GPUs / gpus_per_worker, or CPUs /
    threads_per_worker). gpus_per_worker < 1 puts several workers on one GPU. Each CUDA worker sees
    its GPU as cuda:0 (Ray sets CUDA_VISIBLE_DEVICES). max_restarts, max_task_retries: Ray's actor
    fault tolerance; retries: further submissions of an item whose worker died. in_flight: items
    queued per worker (2 hides the round trip).
    """

    def __init__(self, scene: str | os.PathLike, *, structure: str | os.PathLike | None = None, accel: str = "bvh",
                 builder: str = "sah", device: str = "auto", workers: int | None = None, threads_per_worker: int = 1,
                 gpus_per_worker: float = 1.0, max_restarts: int = 3, max_task_retries: int = 3, retries: int = 3,
                 in_flight: int = 2):
        ray = _ray()
        if not ray.is_initialized():
            ray.init()
        self._ray = ray
        resources = ray.cluster_resources()
        gpus = resources.get("GPU", 0.0)
        if device not in ("auto", "cuda", "cpu"):
            raise ValueError(f"device must be auto, cuda or cpu, not {device!r} (a worker's GPU is chosen by Ray)")
        use_gpu = device == "cuda" or (device == "auto" and gpus > 0)
        if use_gpu and gpus <= 0:
            raise RuntimeError("device='cuda' but the Ray cluster has no GPUs")
        if threads_per_worker < 1:
            raise ValueError("threads_per_worker must be at least 1")
        if workers is None:
            workers = int(gpus // gpus_per_worker) if use_gpu else int(resources.get("CPU", 1) // threads_per_worker)
        if workers < 1:
            raise ValueError("workers must be at least 1")
        self.device = "cuda:0" if use_gpu else "cpu"
        #: the last call's timing: tasks, wall-clock seconds, and the seconds the workers spent inside
        #: cutrace for them (the rest of workers x seconds is Ray's round trips and idle workers)
        self.last_run: dict = {"tasks": 0, "seconds": 0.0, "task_seconds": 0.0}
        self.retries = retries
        self.in_flight = max(1, in_flight)
        opts: dict[str, Any] = {"num_cpus": threads_per_worker, "max_restarts": max_restarts,
                                "max_task_retries": max_task_retries}
        if use_gpu:
            opts["num_gpus"] = gpus_per_worker
        actor = ray.remote(_Worker).options(**opts)
        scene = os.fspath(scene)
        args = (scene if scene == "demo" else os.path.abspath(scene),
                os.path.abspath(os.fspath(structure)) if structure else None, accel, builder, self.device,
                threads_per_worker)
        self._actors = [actor.remote(*args) for _ in range(workers)]
        self.workers = ray.get([a.info.remote() for a in self._actors])  # waits for every scene to load

    def close(self) -> None:
        """Ends the workers."""
        for a in self._actors:
            self._ray.kill(a)
        self._actors = []

    def __enter__(self) -> "WorkerPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- scheduling

    def _run(self, items: list, submit: Callable, progress: Progress | None) -> Iterator:
        """Yields the results of `items` (each submitted with submit(actor, item)) as they complete."""
        ray = self._ray
        lost = (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError, ray.exceptions.ObjectLostError)
        pending = deque(items)
        inflight: dict = {}
        load = {i: 0 for i in range(len(self._actors))}
        attempts: dict = {}
        done, total = 0, len(items)
        t0 = time.perf_counter()
        self.last_run = {"tasks": total, "seconds": 0.0, "task_seconds": 0.0}
        if progress:
            progress(0, total)
        while pending or inflight:
            for i in sorted(load, key=load.get):
                while pending and load[i] < self.in_flight:
                    item = pending.popleft()
                    inflight[submit(self._actors[i], item)] = (i, item)
                    load[i] += 1
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                i, item = inflight.pop(ref)
                load[i] -= 1
                try:
                    result = ray.get(ref)
                except lost:
                    key = id(item)
                    attempts[key] = attempts.get(key, 0) + 1
                    if attempts[key] > self.retries:
                        raise
                    pending.appendleft(item)  # again, on whichever worker is free first
                    continue
                except ray.exceptions.RayTaskError as e:  # the engine refused (bad camera, ...): no retry
                    raise e.as_instanceof_cause() from None
                done += 1
                self.last_run["task_seconds"] += result[-1]  # every worker method returns its seconds last
                self.last_run["seconds"] = time.perf_counter() - t0
                if progress:
                    progress(done, total)
                yield result

    # -- frames

    def iter_frames(self, cameras, *, output: str | None = None, width: int = 640, height: int = 480,
                    skip_existing: bool = True, progress: Progress | None = None,
                    **render_options) -> Iterator[tuple[int, Any]]:
        """Renders every camera of `cameras` (load_cameras) and yields (index, image) as frames
        complete — or (index, path) with `output`, a pattern such as ``out/frame_%05d.exr`` the
        workers write to atomically; existing frames are then skipped (not yielded). Other keyword
        arguments go to cutrace.render as they are (max_depth, triangle, the integrator's options)."""
        cams = load_cameras(cameras)
        options = dict(render_options, width=width, height=height)
        items = []
        for i, cam in enumerate(cams):
            path = os.path.abspath(frame_path(output, i)) if output is not None else None
            if path is not None and skip_existing and os.path.exists(path):
                continue
            items.append((i, cam, path))
        submit = lambda actor, it: actor.render.remote(it[0], it[1], it[2], options)  # noqa: E731
        for index, result, _ in self._run(items, submit, progress):
            yield index, result

    def render_frames(self, cameras, *, output: str | None = None, **kwargs) -> list:
        """iter_frames, collected in camera order: the images, or with `output` the paths of all
        frames (rendered now or found already there)."""
        cams = load_cameras(cameras)
        if output is not None:
            for _ in self.iter_frames(cams, output=output, **kwargs):
                pass
            return [frame_path(output, i) for i in range(len(cams))]
        images: list = [None] * len(cams)
        for i, img in self.iter_frames(cams, **kwargs):
            images[i] = img
        return images

    # -- tiles of one frame

    def iter_tiles(self, camera: dict | None = None, *, width: int = 640, height: int = 480,
                   tile: int | tuple[int, int] = 128, progress: Progress | None = None,
                   **render_options) -> Iterator[tuple[tuple[int, int, int, int], Any]]:
        """Renders one frame as tiles (tile_windows) spread over the workers and yields
        ((x0, y0, x1, y1), tile image) as tiles complete; each tile holds exactly the full render's
        pixels there. camera: a camera-path entry (eye, target, vfov, optional up and light), or None
        for the scene's camera. Other keyword arguments go to cutrace.render (integrator, spp, seed,
        max_depth, ...); a time limit is refused, since each tile would stop after its own passes."""
        job = _tile_job(camera, width, height, tile, render_options)  # checked before the first tile
        yield from self._tiles(job, progress)

    def _tiles(self, job: tuple, progress: Progress | None) -> Iterator[tuple[tuple[int, int, int, int], Any]]:
        cam, options, windows = job
        submit = lambda actor, w: actor.render_tile.remote(w, cam, options)  # noqa: E731
        for window, img, _ in self._run(windows, submit, progress):
            yield window, img

    def render_tiles(self, camera: dict | None = None, *, output: str | os.PathLike | None = None, width: int = 640,
                     height: int = 480, tile: int | tuple[int, int] = 128, skip_existing: bool = True,
                     progress: Progress | None = None, **render_options):
        """iter_tiles, merged: the frame (height, width, 3) float32, byte for byte what cutrace.render
        gives in one process — or with `output` (.png or .exr) its path, the frame written
        atomically once every tile is in (and not rendered again when the file exists)."""
        job = _tile_job(camera, width, height, tile, render_options)
        if output is not None:
            output = os.path.abspath(os.fspath(output))
            if not output.lower().endswith((".png", ".exr")):
                raise ValueError(f"output '{output}': the image format follows the extension, .png or .exr")
            if skip_existing and os.path.exists(output):
                return output
            os.makedirs(os.path.dirname(output), exist_ok=True)  # before the work, not after it
        frame = np.empty((height, width, 3), np.float32)
        for (x0, y0, x1, y1), img in self._tiles(job, progress):
            frame[y0:y1, x0:x1] = img
        if output is None:
            return frame
        import cutrace

        cutrace.write_image(output, frame)  # temporary file + rename
        return output

    # -- rays

    def iter_rays(self, rays, *, shard_rays: int = 1 << 18, any_hit: bool = False,
                  progress: Progress | None = None) -> Iterator[tuple[int, Any]]:
        """Traces float32 rays (N, 8) in shards of `shard_rays` and yields (first ray index, result)
        as shards complete: the dict of Structure.closest_hit, or any_hit's uint8 array. The rays go
        to the object store once; each worker reads its shard from there."""
        rays = np.ascontiguousarray(rays, dtype=np.float32)
        if rays.ndim != 2 or rays.shape[1] != 8:
            raise ValueError(f"rays must have shape (N, 8), got {rays.shape}")
        if shard_rays < 1:
            raise ValueError("shard_rays must be at least 1")
        ref = self._ray.put(rays)
        n = rays.shape[0]
        items = [(s, min(n, s + shard_rays)) for s in range(0, n, shard_rays)]
        submit = lambda actor, it: actor.trace.remote(ref, it[0], it[1], any_hit)  # noqa: E731
        for start, result, _ in self._run(items, submit, progress):
            yield start, result

    def trace_rays(self, rays, **kwargs):
        """iter_rays, assembled in ray order: what Structure.closest_hit (or any_hit) returns for
        all the rays at once in one process."""
        parts = sorted(self.iter_rays(rays, **kwargs), key=lambda p: p[0])
        if kwargs.get("any_hit"):
            return np.concatenate([p[1] for p in parts]) if parts else np.zeros(0, np.uint8)
        if not parts:
            return {"t_hit": np.zeros(0, np.float32), "primitive_ids": np.zeros(0, np.uint32),
                    "primitive_uvs": np.zeros((0, 2), np.float32)}
        return {k: np.concatenate([p[1][k] for p in parts]) for k in parts[0][1]}


def _pool_kwargs(kwargs: dict) -> dict:
    keys = ("structure", "accel", "builder", "device", "workers", "threads_per_worker", "gpus_per_worker",
            "max_restarts", "max_task_retries", "retries", "in_flight")
    return {k: kwargs.pop(k) for k in keys if k in kwargs}


def render_frames(scene, cameras, **kwargs) -> list:
    """WorkerPool(scene, ...).render_frames(cameras, ...) for one call (pool options and render
    options as keywords)."""
    with WorkerPool(scene, **_pool_kwargs(kwargs)) as pool:
        return pool.render_frames(cameras, **kwargs)


def iter_frames(scene, cameras, **kwargs) -> Iterator[tuple[int, Any]]:
    """WorkerPool(scene, ...).iter_frames(cameras, ...) for one call, streaming."""
    with WorkerPool(scene, **_pool_kwargs(kwargs)) as pool:
        yield from pool.iter_frames(cameras, **kwargs)


def render_tiles(scene, camera=None, **kwargs):
    """WorkerPool(scene, ...).render_tiles(camera, ...) for one call: one frame rendered as tiles."""
    with WorkerPool(scene, **_pool_kwargs(kwargs)) as pool:
        return pool.render_tiles(camera, **kwargs)


def iter_tiles(scene, camera=None, **kwargs) -> Iterator[tuple[tuple[int, int, int, int], Any]]:
    """WorkerPool(scene, ...).iter_tiles(camera, ...) for one call, streaming."""
    with WorkerPool(scene, **_pool_kwargs(kwargs)) as pool:
        yield from pool.iter_tiles(camera, **kwargs)


def trace_rays(scene, rays, **kwargs):
    """WorkerPool(scene, ...).trace_rays(rays, ...) for one call."""
    with WorkerPool(scene, **_pool_kwargs(kwargs)) as pool:
        return pool.trace_rays(rays, **kwargs)


def iter_rays(scene, rays, **kwargs) -> Iterator[tuple[int, Any]]:
    """WorkerPool(scene, ...).iter_rays(rays, ...) for one call, streaming."""
    with WorkerPool(scene, **_pool_kwargs(kwargs)) as pool:
        yield from pool.iter_rays(rays, **kwargs)
