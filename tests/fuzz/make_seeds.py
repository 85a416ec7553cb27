#!/usr/bin/env python3
"""Seed corpora for the loader fuzzers, made at run time from the shared scenes (never committed).

    make_seeds.py SCENES_DIR OUT_DIR

writes OUT_DIR/<loader>/ (obj, ply, gltf, scene_json) and OUT_DIR/assets/, the files seeds reference
(MTL libraries, an external glTF buffer, small meshes for the scene seeds), which the harnesses copy
into their scene folder ($CUTRACE_FUZZ_ASSETS). Large scenes are cut down to their first few hundred
vertices and the faces that use only those, keeping how the real files are written (CRLF, quads,
v/vt/vn references, extra PLY properties), so every seed stays a few kilobytes and fast to mutate.
Missing scenes are skipped; the committed hand-written seeds (tests/fuzz/seeds) always exist.
"""
import base64
import json
import os
import shutil
import struct
import sys

KEEP = 300          # vertices kept from a large mesh
MAX_BYTES = 24000   # a seed is cut here (at a line end)


def cut_obj(text, keep=KEEP):
    """The OBJ lines up to MAX_BYTES, with the first `keep` v/vt/vn and the faces that use only those."""
    counts = {"v": 0, "vt": 0, "vn": 0}
    out, size = [], 0
    for line in text.splitlines(keepends=True):
        parts = line.split()
        key = parts[0] if parts else ""
        if key in counts:
            counts[key] += 1
            if counts[key] > keep:
                continue
        elif key == "f":
            ok = True
            for ref in parts[1:]:
                for k, num in zip(("v", "vt", "vn"), ref.split("/")):
                    n = int(num) if num.lstrip("+-").isdigit() else 0
                    if num and not (0 < abs(n) <= min(keep, counts[k])):  # negative: relative
                        ok = False
            if not ok:
                continue
        out.append(line)
        size += len(line)
        if size > MAX_BYTES:
            break
    return "".join(out)


def read_ply_header(data):
    end = data.index(b"end_header") + len(b"end_header")
    end = data.index(b"\n", end) + 1
    return data[:end].decode("ascii", "replace"), end


def cut_ascii_ply(data, keep=KEEP):
    header, start = read_ply_header(data)
    lines = data[start:].decode("ascii", "replace").splitlines(keepends=True)
    nv = int(next(l for l in header.splitlines() if l.startswith("element vertex")).split()[2])
    verts = lines[:min(keep, nv)]
    faces = []
    for l in lines[nv:]:
        p = l.split()
        if p and all(0 <= int(i) < len(verts) for i in p[1:1 + int(p[0])]):
            faces.append(l)
        if len(faces) >= 2 * keep:
            break
    out = []
    for l in header.splitlines(keepends=True):
        if l.startswith("element vertex"):
            l = "element vertex %d\n" % len(verts)
        elif l.startswith("element face"):
            l = "element face %d\n" % len(faces)
        out.append(l)
    return ("".join(out) + "".join(verts) + "".join(faces)).encode()


def binary_ply_mesh(data, keep=KEEP):
    """Vertices and triangles of a shared binary PLY (float32 x y z; faces uchar 3 + int32 x3)."""
    header, start = read_ply_header(data)
    nv = int(next(l for l in header.splitlines() if l.startswith("element vertex")).split()[2])
    nf = int(next(l for l in header.splitlines() if l.startswith("element face")).split()[2])
    verts = [struct.unpack_from("<3f", data, start + 12 * i) for i in range(min(keep, nv))]
    tris, off = [], start + 12 * nv
    for _ in range(nf):
        n = data[off]
        idx = struct.unpack_from("<%di" % n, data, off + 1)
        off += 1 + 4 * n
        if n == 3 and max(idx) < len(verts):
            tris.append(idx)
        if len(tris) >= 2 * keep:
            break
    return verts, tris


def binary_ply(verts, tris, big=False):
    e = ">" if big else "<"
    head = ("ply\nformat binary_%s_endian 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
            "property float z\nelement face %d\nproperty list uchar int vertex_indices\nend_header\n"
            % ("big" if big else "little", len(verts), len(tris)))
    body = b"".join(struct.pack(e + "3f", *v) for v in verts)
    body += b"".join(struct.pack(e + "B3i", 3, *t) for t in tris)
    return head.encode() + body


def gltf_parts(verts, tris):
    pos = b"".join(struct.pack("<3f", *v) for v in verts)
    idx = b"".join(struct.pack("<3H", *t) for t in tris)
    idx += b"\0" * (-len(idx) % 4)
    lo = [min(v[k] for v in verts) for k in range(3)]
    hi = [max(v[k] for v in verts) for k in range(3)]
    doc = {"asset": {"version": "2.0", "generator": "cutrace make_seeds.py"}, "scene": 0,
           "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "scale": [0.5, 0.5, 0.5]}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
           "materials": [{"name": "teapot", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.6, 0.2, 1]}}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "type": "VEC3", "count": len(verts),
                          "min": lo, "max": hi},
                         {"bufferView": 1, "componentType": 5123, "type": "SCALAR", "count": 3 * len(tris)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(pos)},
                           {"buffer": 0, "byteOffset": len(pos), "byteLength": 6 * len(tris)}],
           "buffers": [{"byteLength": len(pos) + len(idx)}]}
    return doc, pos + idx


def glb(doc, buf):
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    chunks = struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(buf), b"BIN\0") + buf
    return b"glTF" + struct.pack("<II", 2, 12 + len(chunks)) + chunks


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    scenes, out = sys.argv[1], sys.argv[2]
    dirs = {k: os.path.join(out, k) for k in ("obj", "ply", "gltf", "scene_json", "assets")}
    for d in dirs.values():
        os.makedirs(d, exist_ok=True)

    def have(rel):
        return os.path.isfile(os.path.join(scenes, rel))

    def read(rel):
        with open(os.path.join(scenes, rel), "rb") as f:
            return f.read()

    def write(kind, name, data):
        with open(os.path.join(dirs[kind], name), "wb") as f:
            f.write(data if isinstance(data, bytes) else data.encode())

    made = []
    # OBJ: the small Cornell boxes as they are (their MTL libraries as assets), the teapot cut down
    cornell = os.path.join(scenes, "cornell_box")
    if os.path.isdir(cornell):
        for name in sorted(os.listdir(cornell)):
            path = os.path.join(cornell, name)
            if name.endswith(".mtl"):
                shutil.copyfile(path, os.path.join(dirs["assets"], name))
            elif name.endswith(".obj"):
                text = read(os.path.join("cornell_box", name)).decode("utf-8", "replace")
                write("obj", name, text if len(text) <= MAX_BYTES else cut_obj(text))
                made.append("obj/" + name)
    if have("teapot/teapot.obj"):
        if have("teapot/default.mtl"):
            shutil.copyfile(os.path.join(scenes, "teapot/default.mtl"), os.path.join(dirs["assets"], "default.mtl"))
        teapot = cut_obj(read("teapot/teapot.obj").decode("utf-8", "replace"))
        write("obj", "teapot_cut.obj", teapot)
        write("assets", "teapot_cut.obj", teapot)
        made.append("obj/teapot_cut.obj")
    # PLY: the ASCII originals and the binary little-endian ones, cut down; a big-endian teapot
    for rel, name in (("bunny/bun_zipper.ply", "bunny_ascii_cut.ply"), ("dragon/dragon_res4_ascii.ply", "dragon_ascii_cut.ply")):
        if have(rel):
            write("ply", name, cut_ascii_ply(read(rel)))
            made.append("ply/" + name)
    meshes = {}
    for rel in ("teapot.ply", "bunny.ply"):
        if have(rel):
            meshes[rel] = binary_ply_mesh(read(rel))
            write("ply", rel.replace(".ply", "_cut.ply"), binary_ply(*meshes[rel]))
            made.append("ply/" + rel.replace(".ply", "_cut.ply"))
    if "teapot.ply" in meshes:
        write("ply", "teapot_cut_be.ply", binary_ply(*meshes["teapot.ply"], big=True))
        write("assets", "bunny_cut.ply", binary_ply(*meshes.get("bunny.ply", meshes["teapot.ply"])))
        made.append("ply/teapot_cut_be.ply")
        # glTF: the cut teapot as .gltf (data URI), .gltf + external .bin, and .glb
        doc, buf = gltf_parts(*meshes["teapot.ply"])
        inline = json.loads(json.dumps(doc))
        inline["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(buf).decode()
        write("gltf", "teapot_data_uri.gltf", json.dumps(inline, indent=1))
        external = json.loads(json.dumps(doc))
        external["buffers"][0]["uri"] = "teapot_cut.bin"
        write("gltf", "teapot_external.gltf", json.dumps(external, indent=1))
        write("assets", "teapot_cut.bin", buf)
        write("assets", "teapot_cut.gltf", json.dumps(external))
        write("gltf", "teapot.glb", glb(doc, buf))
        made += ["gltf/teapot_data_uri.gltf", "gltf/teapot_external.gltf", "gltf/teapot.glb"]
    # JSON scenes over the cut meshes (assets), placed as in the documentation's example
    if made:
        scene = {"_doc": "the cut teapot and bunny in the demo room", "demo": True,
                 "materials": {"chrome": {"diffuse": 0.05, "mirror": [0.9, 0.9, 0.9], "fresnel_mirror": True}},
                 "meshes": [{"path": "teapot_cut.obj", "transform": {"translate": [0, -1, 0], "scale": 0.01}},
                            {"path": "bunny_cut.ply", "material": "chrome",
                             "transform": {"translate": [0, -1.19, 0], "rotate": [30, 0, 1, 0], "scale": 6}},
                            {"path": "teapot_cut.gltf", "matrix": [0.01, 0, 0, 0.3, 0, 0.01, 0, -1, 0, 0, 0.01, 0, 0, 0, 0, 1]}],
                 "spheres": [{"center": [0.5, -0.8, 0.5], "radius": 0.2, "material": "chrome"}]}
        write("scene_json", "real_meshes.json", json.dumps(scene, indent=1))
        made.append("scene_json/real_meshes.json")
    print("make_seeds: %d seeds from %s" % (len(made), scenes))


if __name__ == "__main__":
    main()
