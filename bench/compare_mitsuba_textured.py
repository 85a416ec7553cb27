#!/usr/bin/env python3
"""cutrace's textured rendering against Mitsuba 3 at full size on the shared TextureCoordinateTest glTF.

Both renderers get the same data (tests/python/test_render_textures.py, render_uv_pair, has the
mapping: Lambert squares of baseColorFactor × the sRGB template, bilinear, repeat, under a uniform
sky, direct light); prints the relative RMSE (per channel and of the mean, on the raw pixels and on
4 × 4 tile means) and saves both images as EXR.

    python3 bench/compare_mitsuba_textured.py [--size 256 --spp 1024 --mitsuba-spp 1024] [--no-mipmaps] [--out DIR]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "python"))

from test_render_mitsuba import block_mean, relative_rmse  # noqa: E402
from test_render_textures import UV_TILE, render_uv_pair  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=256, help="image width and height")
    ap.add_argument("--spp", type=int, default=1024, help="cutrace samples per pixel")
    ap.add_argument("--mitsuba-spp", type=int, default=1024)
    ap.add_argument("--no-mipmaps", action="store_true", help="cutrace reads textures at level 0, as Mitsuba's bitmap")
    ap.add_argument("--out", type=Path, default=Path("."))
    a = ap.parse_args()

    import cutrace

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        ours, ref = render_uv_pair(Path(tmp), a.size, a.spp, a.mitsuba_spp, mipmaps=not a.no_mipmaps)
    elapsed = time.perf_counter() - t0
    a.out.mkdir(parents=True, exist_ok=True)
    cutrace.write_image(a.out / "uv_test_cutrace.exr", ours.astype(np.float32))
    cutrace.write_image(a.out / "uv_test_mitsuba.exr", ref.astype(np.float32))
    per, mean = relative_rmse(ours, ref)
    per_t, mean_t = relative_rmse(block_mean(ours, UV_TILE), block_mean(ref, UV_TILE))
    print(f"TextureCoordinateTest {a.size}x{a.size}, cutrace {a.spp} spp (mipmaps {not a.no_mipmaps}), Mitsuba scalar_rgb {a.mitsuba_spp} spp "
          f"({elapsed:.1f} s both)")
    print(f"relative RMSE, pixels:          R {per[0]:.4f} G {per[1]:.4f} B {per[2]:.4f} mean {mean:.4f}")
    print(f"relative RMSE, {UV_TILE}x{UV_TILE} tile means: R {per_t[0]:.4f} G {per_t[1]:.4f} B {per_t[2]:.4f} mean {mean_t:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
