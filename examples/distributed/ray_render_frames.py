#!/usr/bin/env python3
"""Renders a camera path on a Ray cluster:
`python ray_render_frames.py SCENE CAMERAS.json OUT_PATTERN [WIDTHxHEIGHT]`, e.g. out/frame_%05d.exr.

Without RAY_ADDRESS a local cluster is started on this machine; with RAY_ADDRESS=ray://head:10001
(or `ray start` on this node and RAY_ADDRESS=auto) the same code runs on the cluster. Every node
must see SCENE, CAMERAS.json and the output folder at the same paths (a shared file system).
"""

import sys

import ray

import cutrace.distributed as cd


def main():
    scene, cameras, pattern = sys.argv[1:4]
    width, height = (int(v) for v in (sys.argv[4] if len(sys.argv) > 4 else "640x480").split("x"))
    ray.init()
    done = cd.render_frames(scene, cameras, output=pattern, width=width, height=height,
                            progress=lambda d, t: print(f"\r{d}/{t} frames", end="", file=sys.stderr, flush=True))
    print(f"\n{len(done)} frames in {pattern}", file=sys.stderr)


if __name__ == "__main__":
    main()
