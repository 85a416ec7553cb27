#!/usr/bin/env python3
"""Frames/s, tiles and rays/s of cutrace.distributed against the number of Ray workers, and the cost
of a task: a local Ray cluster (no network needed), CPU workers of one thread each (or workers sharing
the GPUs with --device cuda).

    PYTHONPATH=build/python python3 bench/distributed_scaling.py --workers 1,2 \\
        --out bench/results/distributed/<machine>-<commit>-cpu-<cores>core.jsonl
    # a 16-core host: 1 to 16 workers, one command (about a minute; --budget-s stops it early)
    PYTHONPATH=build/python python3 bench/distributed_scaling.py --workers 1,2,4,8,16 --out ...

The scene: the shared bunny when it is found ($CUTRACE_SCENES or ../shared/scenes beside the
checkout), else the repository's tests/data/meshes/knot.ply; the cameras orbit its bounds.

Each record (one JSON line, appended to --out as soon as it is measured): kind, workers, items,
seconds, rate (items/s), the worker-side seconds inside cutrace (task_seconds) where Ray ran the
items, the 1-minute load average when it was taken, and the settings. Kinds:
  single_process_frames, single_process_rays   the same work in this process without Ray, one thread
  single_process_frame, single_process_tiles   the tiled frame rendered whole, and tile by tile, in
                                               this process (their difference: the per-call setup)
  startup                                      starting the pool: every worker loads and builds
  frames, tiles, rays                          the work spread over the workers
  task_overhead                                one-ray tasks: ms_per_task is Ray's round trip plus
                                               cutrace's call
Timings follow one untimed warm-up round per pool.
"""

import argparse
import datetime
import json
import math
import os
import platform
import socket
import subprocess
import time

import numpy as np
import ray

import cutrace
import cutrace.distributed as cd

HERE = os.path.dirname(os.path.abspath(__file__))


def default_scene():
    for folder in (os.environ.get("CUTRACE_SCENES"), os.path.join(HERE, "..", "..", "shared", "scenes")):
        if folder and os.path.exists(os.path.join(folder, "bunny.ply")):
            return os.path.join(folder, "bunny.ply")
    return os.path.join(HERE, "..", "tests", "data", "meshes", "knot.ply")


def orbit(n, scene):
    """n cameras around the scene's bounds, each with a point light above the camera."""
    lo, hi = (np.array(b, np.float64) for b in scene.bounds)
    center, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    cams = []
    for i in range(n):
        a = 2 * math.pi * i / n
        eye = center + radius * np.array([math.sin(a), 0.25, math.cos(a)])
        cams.append({"eye": eye.tolist(), "target": center.tolist(), "vfov": 40.0,
                     "light": (eye + np.array([0.0, 0.5 * radius, 0.0])).tolist()})
    return cams


def camera_rays8(width, height, cam):
    r6 = cutrace.camera_rays(width, height, eye=cam["eye"], target=cam["target"], fov=cam["vfov"]).reshape(-1, 6)
    rays = np.zeros((r6.shape[0], 8), np.float32)
    rays[:, 0:3] = r6[:, 0:3]
    rays[:, 4:7] = r6[:, 3:6]
    rays[:, 7] = np.inf
    return rays


def render_kwargs(cam):
    return dict(eye=cam["eye"], target=cam["target"], fov=cam["vfov"], lights=[cam["light"]])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default=default_scene())
    ap.add_argument("--workers", default="1,2", help="worker counts, e.g. 1,2,4,8,16")
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--frames", type=int, default=64, help="frames of the camera path")
    ap.add_argument("--size", default="160x120", help="size of a camera-path frame")
    ap.add_argument("--tile-frame", default="640x480", help="size of the frame rendered as tiles")
    ap.add_argument("--tile", type=int, default=128, help="tile side in pixels")
    ap.add_argument("--tile-spp", type=int, default=4, help="samples per pixel of the tiled frame (path tracer)")
    ap.add_argument("--rays", type=int, default=1 << 22)
    ap.add_argument("--shard-rays", type=int, default=1 << 16)
    ap.add_argument("--tasks", type=int, default=200, help="one-ray tasks timed for the per-task overhead")
    ap.add_argument("--budget-s", type=float, default=200.0,
                    help="start no further worker count after this many seconds (records so far are kept)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    t_start = time.perf_counter()
    width, height = (int(x) for x in a.size.split("x"))
    tw, th = (int(x) for x in a.tile_frame.split("x"))
    scene_path = os.path.abspath(a.scene)
    sc = cutrace.load(scene_path)
    cams = orbit(a.frames, sc)
    rays = camera_rays8(1024, max(1, a.rays // 1024), cams[0])
    tile_opts = dict(integrator="path", spp=a.tile_spp, max_depth=4, seed=1)
    windows = cd.tile_windows(tw, th, a.tile)
    tile_cam = cams[len(cams) // 8]
    tile_settings = {"tile_frame": a.tile_frame, "tile": a.tile, "tiles": len(windows), **tile_opts}
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=HERE).stdout.strip() or "unknown"
    base = {"date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), "commit": commit,
            "host": socket.gethostname(), "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "scene": os.path.basename(scene_path), "triangles": sc.num_triangles, "device": a.device,
            "width": width, "height": height}
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    out = open(a.out, "a", encoding="utf-8")

    def record(**kw):
        r = dict(base, **kw)
        r["loadavg_1min"] = round(os.getloadavg()[0], 2)  # the machine may be shared: how busy it was
        line = json.dumps(r)
        print(line, flush=True)
        out.write(line + "\n")
        out.flush()

    # single process, no Ray: the baseline (one thread, as one worker has)
    st = cutrace.Structure.build(sc, accel="bvh", nthreads=1)
    dev = "cuda" if a.device == "cuda" else "cpu"
    cutrace.render(sc, width, height, structure=st, device=dev, nthreads=1, **render_kwargs(cams[0]))  # warm-up
    t0 = time.perf_counter()
    for c in cams:
        cutrace.render(sc, width, height, structure=st, device=dev, nthreads=1, **render_kwargs(c))
    dt = time.perf_counter() - t0
    record(kind="single_process_frames", workers=0, items=len(cams), seconds=dt, rate=len(cams) / dt)
    t0 = time.perf_counter()
    cutrace.render(sc, tw, th, structure=st, device=dev, nthreads=1, **render_kwargs(tile_cam), **tile_opts)
    dt = time.perf_counter() - t0
    record(kind="single_process_frame", workers=0, items=1, seconds=dt, rate=1 / dt, **tile_settings)
    t0 = time.perf_counter()
    for w in windows:
        cutrace.render(sc, tw, th, structure=st, device=dev, nthreads=1, crop=w, **render_kwargs(tile_cam), **tile_opts)
    dt = time.perf_counter() - t0
    record(kind="single_process_tiles", workers=0, items=len(windows), seconds=dt, rate=len(windows) / dt,
           **tile_settings)
    st.closest_hit(rays[:1024], device=dev, nthreads=1)  # warm-up: the Tracer is made on first use
    t0 = time.perf_counter()
    st.closest_hit(rays, device=dev, nthreads=1)
    dt = time.perf_counter() - t0
    record(kind="single_process_rays", workers=0, items=len(rays), seconds=dt, rate=len(rays) / dt)
    work = dict(scene_path=scene_path, cams=cams, rays=rays, size=(width, height), tile_frame=(tw, th),
                tile_cam=tile_cam, tile_opts=tile_opts, tile_settings=tile_settings, windows=windows)
    run_workers(a, work, record, t_start)
    out.close()
    print(f"total {time.perf_counter() - t_start:.1f} s", flush=True)


def run_workers(a, work, record, t_start):
    """The runs on a local Ray cluster, for every worker count of --workers (`work`: what main set up)."""
    scene_path, cams, rays, windows = work["scene_path"], work["cams"], work["rays"], work["windows"]
    (width, height), (tw, th) = work["size"], work["tile_frame"]
    tile_cam, tile_opts, tile_settings = work["tile_cam"], work["tile_opts"], work["tile_settings"]
    workers = [int(w) for w in a.workers.split(",")]
    ray.init(num_cpus=max(workers), object_store_memory=512 * 1024 * 1024, include_dashboard=False,
             log_to_driver=False)
    gpus = ray.cluster_resources().get("GPU", 0.0)
    for w in workers:
        if time.perf_counter() - t_start > a.budget_s:
            print(f"budget of {a.budget_s} s spent: no run with {w} workers or more", flush=True)
            break
        t0 = time.perf_counter()
        pool_kw = {"gpus_per_worker": min(1.0, gpus / w)} if a.device == "cuda" else {}
        pool = cd.WorkerPool(scene_path, accel="bvh", device=a.device, workers=w, threads_per_worker=1, **pool_kw)
        record(kind="startup", workers=w, items=w, seconds=time.perf_counter() - t0, rate=None)
        pool.render_frames(cams[:w], width=width, height=height)  # warm-up
        pool.trace_rays(rays[: a.shard_rays * w], shard_rays=a.shard_rays)

        def timed(kind, items, run, **extra):
            t0 = time.perf_counter()
            run()
            dt = time.perf_counter() - t0
            record(kind=kind, workers=w, items=items, seconds=dt, rate=items / dt,
                   task_seconds=pool.last_run["task_seconds"], **extra)

        timed("frames", len(cams), lambda: pool.render_frames(cams, width=width, height=height))
        timed("tiles", len(windows), lambda: pool.render_tiles(tile_cam, width=tw, height=th, tile=a.tile, **tile_opts),
              **tile_settings)
        timed("rays", len(rays), lambda: pool.trace_rays(rays, shard_rays=a.shard_rays), shard_rays=a.shard_rays)
        t0 = time.perf_counter()
        pool.trace_rays(rays[: a.tasks], shard_rays=1)
        dt = time.perf_counter() - t0
        record(kind="task_overhead", workers=w, items=a.tasks, seconds=dt, rate=a.tasks / dt,
               task_seconds=pool.last_run["task_seconds"], ms_per_task=1e3 * dt / a.tasks)
        pool.close()
    ray.shutdown()


if __name__ == "__main__":
    main()
