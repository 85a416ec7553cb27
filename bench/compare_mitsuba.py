#!/usr/bin/env python3
"""cutrace's path tracer against Mitsuba 3 at full size on the shared Cornell box.

Writes the Mitsuba scene from the same OBJ/MTL (tests/python/test_render_mitsuba.py has the mapping),
renders both on the CPU, prints the relative RMSE (per channel and of the mean, on the raw pixels and
on 8 × 8 tile means without the tiles that see the light) and the render times, and saves both
images as EXR.

    python3 bench/compare_mitsuba.py [--width 512 --height 512 --spp 1024 --mitsuba-spp 1024]
                                     [--scene ../shared/scenes/cornell_box/CornellBox-Original.obj] [--out DIR]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "python"))

from test_render_mitsuba import CORNELL_VIEW, TILE, block_mean, mitsuba_scene, relative_rmse, without_emitters  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", type=Path, default=REPO.parent / "shared" / "scenes" / "cornell_box" / "CornellBox-Original.obj")
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--height", type=int, default=512)
    ap.add_argument("--spp", type=int, default=1024, help="cutrace samples per pixel")
    ap.add_argument("--mitsuba-spp", type=int, default=1024)
    ap.add_argument("--max-depth", type=int, default=8, help="bounces (Mitsuba gets max_depth + 1)")
    ap.add_argument("--out", type=Path, default=Path("."))
    a = ap.parse_args()
    if not a.scene.is_file():
        print(f"scene {a.scene} not found", file=sys.stderr)
        return 2

    import mitsuba as mi

    import cutrace

    mi.set_variant("scalar_rgb")
    with tempfile.TemporaryDirectory() as tmp:
        scene = mi.load_dict(mitsuba_scene(a.scene, Path(tmp), a.width, a.height, a.mitsuba_spp, a.max_depth))
        t0 = time.perf_counter()
        ref = np.asarray(mi.render(scene, seed=1), dtype=np.float64)[..., :3]
        t_mi = time.perf_counter() - t0
    v = CORNELL_VIEW
    t0 = time.perf_counter()
    ours = np.asarray(cutrace.render(str(a.scene), a.width, a.height, device="cpu", integrator="path", spp=a.spp,
                                     max_depth=a.max_depth, eye=v["eye"], target=v["target"], up=v["up"], fov=v["fov"],
                                     seed=1), dtype=np.float64)
    t_ct = time.perf_counter() - t0
    a.out.mkdir(parents=True, exist_ok=True)
    cutrace.write_image(a.out / "cornell_cutrace.exr", ours.astype(np.float32))
    cutrace.write_image(a.out / "cornell_mitsuba.exr", ref.astype(np.float32))
    per, mean = relative_rmse(ours, ref)
    ours_t, ref_t = block_mean(ours, TILE), block_mean(ref, TILE)
    per_t, mean_t = relative_rmse(ours_t, ref_t, without_emitters(ref, TILE))
    print(f"{a.scene.name} {a.width}x{a.height}, cutrace {a.spp} spp ({t_ct:.1f} s), Mitsuba scalar_rgb {a.mitsuba_spp} spp ({t_mi:.1f} s)")
    print(f"relative RMSE, pixels:          R {per[0]:.4f} G {per[1]:.4f} B {per[2]:.4f} mean {mean:.4f}")
    print(f"relative RMSE, {TILE}x{TILE} tile means without the light's tiles: R {per_t[0]:.4f} G {per_t[1]:.4f} B {per_t[2]:.4f} mean {mean_t:.4f}")
    print(f"mean radiance: cutrace {ours.reshape(-1, 3).mean(axis=0)}, Mitsuba {ref.reshape(-1, 3).mean(axis=0)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
