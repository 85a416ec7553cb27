"""cutrace.distributed on the GPU: two Ray workers sharing one GPU (gpus_per_worker=0.5) render
frames, render one frame as tiles and trace ray shards exactly as one process does on that GPU.
Skipped without a CUDA device."""

import numpy as np
import pytest

import cutrace

pytestmark = pytest.mark.skipif(not cutrace.cuda_available(), reason=cutrace.cuda_device_description())


def test_two_workers_sharing_one_gpu_equal_one_process():
    import ray

    import cutrace.distributed as cd

    ray.init(num_cpus=2, num_gpus=1, object_store_memory=128 * 1024 * 1024, include_dashboard=False,
             log_to_driver=False)
    try:
        cams = [{"eye": [0.3 * i - 0.6, 0.1, 3.2], "target": [0, 0, 0], "vfov": 45} for i in range(6)]
        with cd.WorkerPool("demo", device="cuda", workers=2, gpus_per_worker=0.5) as pool:
            assert [w["device"] for w in pool.workers] == ["cuda:0", "cuda:0"]
            got = pool.render_frames(cams, width=96, height=64)
            scene = cutrace.load("demo")
            for c, g in zip(cd.load_cameras(cams), got):
                ref = cutrace.render(scene, 96, 64, device="cuda", eye=c["eye"], target=c["target"], up=c["up"],
                                     fov=c["vfov"])
                assert g.tobytes() == ref.tobytes()
            opts = dict(integrator="path", spp=8, seed=3, max_depth=4)
            tiled = pool.render_tiles(cams[2], width=96, height=64, tile=(40, 24), **opts)  # 3 x 3, edges narrower
            c = cd.load_cameras(cams)[2]
            ref = cutrace.render(scene, 96, 64, device="cuda", eye=c["eye"], target=c["target"], up=c["up"],
                                 fov=c["vfov"], **opts)
            assert tiled.tobytes() == ref.tobytes()
            rng = np.random.default_rng(1)
            rays = np.zeros((50000, 8), np.float32)
            rays[:, 0:3] = [0.0, 0.0, 3.0]
            rays[:, 4:7] = rng.uniform(-0.9, 0.9, (50000, 3)) - rays[:, 0:3]
            rays[:, 7] = np.inf
            want = cutrace.Structure.build(scene).closest_hit(rays, device="cuda")
            hits = pool.trace_rays(rays, shard_rays=8192)
            for k in want:
                assert hits[k].tobytes() == want[k].tobytes(), k
    finally:
        ray.shutdown()
