#!/usr/bin/env python3
"""Frames/s and rays/s of cutrace.distributed against the number of Ray workers, and the cost of a
task: a local Ray cluster, CPU workers of one thread each (or one per GPU with --device cuda).

    PYTHONPATH=build/python python3 bench/distributed_scaling.py --workers 1,2 \
        --out bench/results/distributed/<machine>-<date>.jsonl

Each record: workers, kind (single_process_frames | single_process_rays | startup | frames | rays |
task_overhead), items, seconds, rate, the 1-minute load average when it was taken, and the settings. `single_process` is the same work in this process without Ray (the
baseline the workers are compared with). Timings after one untimed warm-up round per pool.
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


def orbit(n, center, radius, vfov, light):
    cams = []
    for i in range(n):
        a = 2 * math.pi * i / n
        eye = [center[0] + radius * math.sin(a), center[1] + 0.2 * radius, center[2] + radius * math.cos(a)]
        cams.append({"eye": eye, "target": list(center), "vfov": vfov, "light": light})
    return cams


def camera_rays8(width, height, eye, target, fov):
    r6 = cutrace.camera_rays(width, height, eye=eye, target=target, fov=fov).reshape(-1, 6)
    rays = np.zeros((r6.shape[0], 8), np.float32)
    rays[:, 0:3] = r6[:, 0:3]
    rays[:, 4:7] = r6[:, 3:6]
    rays[:, 7] = np.inf
    return rays


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "scenes", "bunny.ply"))
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--size", default="160x120")
    ap.add_argument("--rays", type=int, default=1 << 18)
    ap.add_argument("--shard-rays", type=int, default=1 << 15)
    ap.add_argument("--tasks", type=int, default=200, help="tiny tasks timed for the per-task overhead")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    width, height = (int(x) for x in a.size.split("x"))
    workers = [int(w) for w in a.workers.split(",")]
    scene = os.path.abspath(a.scene)
    # the bunny's standard view (views.json), orbited
    center, radius, vfov, light = [-0.017, 0.11, 0.0], 0.24, 40.0, [0.1, 0.3, 0.3]
    cams = orbit(a.frames, center, radius, vfov, light)
    rays = camera_rays8(512, a.rays // 512, [center[0], center[1], radius], center, vfov)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    base = {"date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), "commit": commit,
            "host": socket.gethostname(), "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "scene": os.path.basename(scene), "device": a.device, "width": width, "height": height}
    records = []

    def record(**kw):
        r = dict(base, **kw)
        r["loadavg_1min"] = round(os.getloadavg()[0], 2)  # the machine may be shared: how busy it was
        records.append(r)
        print(json.dumps(r), flush=True)

    # single process, no Ray: the baseline (one thread, as one worker has)
    sc = cutrace.load(scene)
    st = cutrace.Structure.build(sc, accel="bvh")
    dev = "cuda" if a.device == "cuda" else "cpu"
    cutrace.render(sc, width, height, structure=st, device=dev, nthreads=1, eye=cams[0]["eye"], target=center, fov=vfov)
    t0 = time.perf_counter()
    for c in cams:
        cutrace.render(sc, width, height, structure=st, device=dev, nthreads=1, eye=c["eye"], target=c["target"],
                       fov=vfov, lights=[c["light"]])
    dt = time.perf_counter() - t0
    record(kind="single_process_frames", workers=0, items=len(cams), seconds=dt, rate=len(cams) / dt)
    st.closest_hit(rays[:1024], device=dev, nthreads=1)  # warm-up: the Tracer is made on first use
    t0 = time.perf_counter()
    st.closest_hit(rays, device=dev, nthreads=1)
    dt = time.perf_counter() - t0
    record(kind="single_process_rays", workers=0, items=len(rays), seconds=dt, rate=len(rays) / dt)

    ray.init(num_cpus=max(workers), object_store_memory=256 * 1024 * 1024, include_dashboard=False,
             log_to_driver=False)
    for w in workers:
        t0 = time.perf_counter()
        pool = cd.WorkerPool(scene, accel="bvh", device=a.device, workers=w, threads_per_worker=1)
        record(kind="startup", workers=w, items=w, seconds=time.perf_counter() - t0, rate=None)
        pool.render_frames(cams[:w], width=width, height=height)  # warm-up
        pool.trace_rays(rays[: a.shard_rays * w], shard_rays=a.shard_rays)
        t0 = time.perf_counter()
        pool.render_frames(cams, width=width, height=height)
        dt = time.perf_counter() - t0
        record(kind="frames", workers=w, items=len(cams), seconds=dt, rate=len(cams) / dt)
        t0 = time.perf_counter()
        pool.trace_rays(rays, shard_rays=a.shard_rays)
        dt = time.perf_counter() - t0
        record(kind="rays", workers=w, items=len(rays), seconds=dt, rate=len(rays) / dt, shard_rays=a.shard_rays)
        tiny = rays[: a.tasks]
        t0 = time.perf_counter()
        pool.trace_rays(tiny, shard_rays=1)
        dt = time.perf_counter() - t0
        record(kind="task_overhead", workers=w, items=a.tasks, seconds=dt, rate=a.tasks / dt,
               ms_per_task=1e3 * dt / a.tasks)
        pool.close()
    ray.shutdown()
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "a", encoding="utf-8") as f:
        for r in records:
            f.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
