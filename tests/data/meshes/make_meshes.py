#!/usr/bin/env python3
"""Writes the small meshes of tests/data/meshes, so the unit suite has loaded meshes of its own
(the shared scenes may be missing on a fresh clone). Deterministic; run from anywhere:
  knot.ply    a (2,3) torus knot tube, binary little-endian PLY: thin, curved, self-approaching
  stairs.obj  a staircase of boxes sharing faces and edges (coplanar ties, axis-parallel rays)
"""
import math
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))


def knot(segments=160, sides=8, radius=0.18):
    def centre(t):
        r = 2.0 + math.cos(3 * t)
        return (r * math.cos(2 * t), r * math.sin(2 * t), math.sin(3 * t))

    verts, faces = [], []
    for i in range(segments):
        t = 2 * math.pi * i / segments
        p, q = centre(t), centre(t + 1e-3)
        d = [q[k] - p[k] for k in range(3)]
        n = math.sqrt(sum(x * x for x in d))
        d = [x / n for x in d]
        a = [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0]
        u = [d[1] * a[2] - d[2] * a[1], d[2] * a[0] - d[0] * a[2], d[0] * a[1] - d[1] * a[0]]
        n = math.sqrt(sum(x * x for x in u))
        u = [x / n for x in u]
        v = [d[1] * u[2] - d[2] * u[1], d[2] * u[0] - d[0] * u[2], d[0] * u[1] - d[1] * u[0]]
        for j in range(sides):
            s = 2 * math.pi * j / sides
            verts.append(tuple(p[k] + radius * (math.cos(s) * u[k] + math.sin(s) * v[k]) for k in range(3)))
    for i in range(segments):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            c, d = ((i + 1) % segments) * sides + j, ((i + 1) % segments) * sides + (j + 1) % sides
            faces += [(a, c, b), (b, c, d)]
    header = ("ply\nformat binary_little_endian 1.0\ncomment tests/data/meshes/make_meshes.py\n"
              f"element vertex {len(verts)}\nproperty float x\nproperty float y\nproperty float z\n"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    with open(os.path.join(HERE, "knot.ply"), "wb") as f:
        f.write(header.encode())
        for p in verts:
            f.write(struct.pack("<3f", *p))
        for t in faces:
            f.write(struct.pack("<B3i", 3, *t))


def stairs(steps=12):
    lines = ["# tests/data/meshes/make_meshes.py: a staircase of unit boxes sharing faces"]
    count = 0
    for i in range(steps):
        for h in range(i + 1):  # a column of i + 1 boxes: inner faces coincide with the neighbours'
            x0, y0 = float(i), float(h)
            corners = [(x0 + dx, y0 + dy, dz * 2.0) for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)]
            for c in corners:
                lines.append("v %g %g %g" % c)
            for q in ((1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)):
                lines.append("f " + " ".join(str(count + k) for k in q))  # quads, fan-triangulated
            count += 8
    with open(os.path.join(HERE, "stairs.obj"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    knot()
    stairs()
