"""Textures through the Python package: a generated PNG on a quad renders its bilinear, sRGB-decoded
value at every pixel's texture coordinates; broken texture files raise errors naming the file; the
shared UV test scene (glTF) renders; and its textured squares, written from the same glTF data as a
Mitsuba 3 scene, match Mitsuba's render within a stated bound."""

from __future__ import annotations

import json
import math
import struct
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

import cutrace

sys.path.insert(0, str(Path(__file__).parent))
from conftest import scene_file  # noqa: E402


def write_png(path: Path, rgba: np.ndarray) -> None:
    """An 8-bit RGBA PNG of rgba (H, W, 4), row 0 at the top (no filter, zlib-compressed)."""
    h, w, _ = rgba.shape
    raw = b"".join(b"\x00" + rgba[y].astype(np.uint8).tobytes() for y in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)) +
                     chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def bilinear_repeat(tex: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear lookup with repeat wrapping of the decoded texture tex (H, W, 3) at (u, v) (top-left origin)."""
    h, w, _ = tex.shape
    x, y = u * w - 0.5, v * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    ax, ay = (x - x0)[..., None], (y - y0)[..., None]
    t = lambda yy, xx: tex[yy % h, xx % w]  # noqa: E731
    return ((1 - ax) * (1 - ay) * t(y0, x0) + ax * (1 - ay) * t(y0, x0 + 1) + (1 - ax) * ay * t(y0 + 1, x0) +
            ax * ay * t(y0 + 1, x0 + 1))


def test_textured_quad_pixels_equal_the_texture(tmp_path):
    rng = np.random.default_rng(3)
    texels = rng.integers(0, 256, (3, 5, 4))
    texels[..., 3] = 255
    write_png(tmp_path / "t.png", texels)
    (tmp_path / "m.mtl").write_text("newmtl glow\nKd 0 0 0\nKe 1 1 1\nmap_Ke t.png\n")
    # the quad fills the view; vt (0, 0) at the bottom left (OBJ's origin), so the image's top row is at the top
    (tmp_path / "q.obj").write_text("mtllib m.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
                                    "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl glow\nf 1/1 2/2 3/3 4/4\n")
    n, dist = 20, 3.0
    fov = 2 * math.degrees(math.atan(1 / dist))
    img = cutrace.render(str(tmp_path / "q.obj"), n, n, device="cpu", eye=(0, 0, dist), target=(0, 0, 0),
                         up=(0, 1, 0), fov=fov, lights=[(0, 0, 5, 0)])
    # pixel centres meet z = 0 at x = (2 (i + 0.5) / n − 1) (the view spans [−1, 1] there)
    c = (2 * (np.arange(n) + 0.5) / n - 1)
    u = (c[None, :] + 1) / 2
    v = (1 - c[::-1, None]) / 2  # row 0 at the top: y = +1 there, v = 0
    u, v = np.broadcast_to(u, (n, n)), np.broadcast_to(v, (n, n))
    want = bilinear_repeat(srgb_to_linear(texels[..., :3] / 255.0), u, v)
    np.testing.assert_allclose(np.asarray(img), want, atol=5e-4)


def test_broken_texture_names_the_file(tmp_path):
    (tmp_path / "bad.png").write_bytes(b"\x89PNG but not really")
    (tmp_path / "m.mtl").write_text("newmtl a\nmap_Kd bad.png\n")
    (tmp_path / "q.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl a\n"
                                    "f 1/1 2/2 3/3\n")
    with pytest.raises(ValueError, match=r"m\.mtl:2: map_Kd: .*bad\.png: texture: not a PNG or JPEG"):
        cutrace.load(str(tmp_path / "q.obj"))


def test_shared_uv_test_scene_renders():
    path = scene_file("texture_coordinate_test/TextureCoordinateTest.gltf")
    img = np.asarray(cutrace.render(str(path), 32, 32, device="cpu", integrator="path", spp=4, max_depth=2))
    assert img.shape == (32, 32, 3) and np.isfinite(img).all() and img.mean() > 0


# ---- against Mitsuba 3

def gltf_squares(path: Path):
    """The UV test scene's primitives: positions, TEXCOORD_0 (or None), indices and baseColorFactor, from
    the .gltf and .bin directly (its nodes have no transforms)."""
    g = json.loads(path.read_text())
    assert all(not (set(n) & {"matrix", "translation", "rotation", "scale"}) for n in g["nodes"])
    buf = (path.parent / g["buffers"][0]["uri"]).read_bytes()

    def read(acc_index):
        a = g["accessors"][acc_index]
        bv = g["bufferViews"][a["bufferView"]]
        dtype = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}[a["componentType"]]
        comps = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[a["type"]]
        start = bv.get("byteOffset", 0) + a.get("byteOffset", 0)
        return np.frombuffer(buf, dtype, a["count"] * comps, start).reshape(a["count"], comps)

    out = []
    for mesh in g["meshes"]:
        for p in mesh["primitives"]:
            m = g["materials"][p["material"]]
            pbr = m["pbrMetallicRoughness"]
            uv = read(p["attributes"]["TEXCOORD_0"]) if "TEXCOORD_0" in p["attributes"] else None
            out.append({"positions": read(p["attributes"]["POSITION"]).astype(np.float64), "uv": uv,
                        "faces": read(p["indices"]).reshape(-1, 3), "base": pbr["baseColorFactor"][:3],
                        "textured": "baseColorTexture" in pbr})
    return out


def write_textured_ply(path: Path, positions, uv, faces) -> None:
    lines = ["ply", "format ascii 1.0", f"element vertex {len(positions)}", "property float x", "property float y",
             "property float z", "property float u", "property float v", f"element face {len(faces)}",
             "property list uchar int vertex_indices", "end_header"]
    uv = np.zeros((len(positions), 2)) if uv is None else uv
    lines += [f"{p[0]:.9g} {p[1]:.9g} {p[2]:.9g} {t[0]:.9g} {t[1]:.9g}" for p, t in zip(positions, uv)]
    lines += [f"3 {a} {b} {c}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def write_constant_hdr(path: Path) -> None:
    """A 8 × 4 Radiance HDR of radiance 1 (RGBE 128 128 128 129), flat (no run-length encoding)."""
    path.write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 4 +X 8\n" + bytes([128, 128, 128, 129]) * 32)


UV_VIEW = {"eye": (0.0, 0.0, 5.0), "target": (0.0, 0.0, 0.0), "up": (0.0, 1.0, 0.0), "fov": 32.0}
# Bound on the relative RMSE (per channel and of the channel mean) of 4 × 4-pixel tile means of the two
# renders, both at 64 × 64 and 256 spp under a uniform white sky. Measured: 0.3–0.4 % per channel (the
# renders' remaining noise); with Mitsuba's v flipped (the texture upside down) it is 1.4–1.7 %, so the
# bound is 1 %. The mostly black-and-white template barely depends on the sRGB decoding
# (test_textured_quad_pixels_equal_the_texture and the unit tests check that).
UV_BOUND = 0.01
UV_TILE = 4


def render_uv_pair(tmp: Path, n: int, spp: int, spp_mitsuba: int, seed: int = 1, mipmaps: bool = True):
    """TextureCoordinateTest's squares as Lambert surfaces of albedo baseColorFactor × the template (sRGB,
    bilinear, repeat), under a uniform environment of radiance 1, direct light only (max depth 1: the sky
    seen through the BSDF sample, occluded where the planes shadow each other), n × n pixels. cutrace reads
    the shared glTF's geometry and texture through an OBJ/MTL written here (the same positions, UVs with v
    flipped back to OBJ's convention, map_Kd = the shared PNG), Mitsuba 3 (scalar_rgb) the same data as
    PLYs with (u, v) and a `bitmap` texture; both start from the same file bytes. `mipmaps`: cutrace's
    mip-mapped filtering (Mitsuba's bitmap has none: bilinear at level 0, averaged by its samples). Returns
    (cutrace, Mitsuba) linear images, float64 (n, n, 3)."""
    import mitsuba as mi

    gltf = scene_file("texture_coordinate_test/TextureCoordinateTest.gltf")
    texture = gltf.parent / "TextureCoordinateTemplate.png"
    prims = gltf_squares(gltf)

    # cutrace: OBJ + MTL (Lambert: Ks 0; Kd = baseColorFactor; map_Kd the template)
    obj, mtl = ["mtllib scene.mtl"], []
    vbase = tbase = 1
    for i, p in enumerate(prims):
        mtl += [f"newmtl m{i}", "Ks 0 0 0", "Kd {} {} {}".format(*p["base"])]
        if p["textured"]:
            (tmp / "template.png").write_bytes(texture.read_bytes())
            mtl.append("map_Kd template.png")
        obj += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in p["positions"]]
        if p["uv"] is not None:
            obj += [f"vt {s:.9g} {1 - t:.9g}" for s, t in p["uv"]]
        obj.append(f"usemtl m{i}")
        for f in p["faces"]:
            obj.append("f " + " ".join(f"{vbase + k}/{tbase + k}" if p["uv"] is not None else f"{vbase + k}" for k in f))
        vbase += len(p["positions"])
        tbase += 0 if p["uv"] is None else len(p["uv"])
    (tmp / "scene.obj").write_text("\n".join(obj) + "\n")
    (tmp / "scene.mtl").write_text("\n".join(mtl) + "\n")
    write_constant_hdr(tmp / "sky.hdr")
    v = UV_VIEW
    ours = np.asarray(cutrace.render(str(tmp / "scene.obj"), n, n, device="cpu", integrator="path", spp=spp,
                                     max_depth=1, eye=v["eye"], target=v["target"], up=v["up"], fov=v["fov"], seed=seed,
                                     env=str(tmp / "sky.hdr"), mipmaps=mipmaps), dtype=np.float64)

    mi.set_variant("scalar_rgb")
    scene = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 2, "rr_depth": 3},
        "sensor": {"type": "perspective", "fov": v["fov"], "fov_axis": "y",
                   "to_world": mi.ScalarTransform4f().look_at(origin=v["eye"], target=v["target"], up=v["up"]),
                   "film": {"type": "hdrfilm", "width": n, "height": n, "rfilter": {"type": "tent"}, "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": spp_mitsuba}},
        "sky": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
    }
    for i, p in enumerate(prims):
        ply = tmp / f"part{i}.ply"
        write_textured_ply(ply, p["positions"], p["uv"], p["faces"])
        albedo = {"type": "rgb", "value": p["base"]}
        if p["textured"]:
            # the factor multiplies the texture: a bitmap scaled per channel is not a Mitsuba texture, so
            # bake factor × decoded texture into a linear float bitmap (raw: no second decoding)
            img = np.asarray(mi.Bitmap(str(texture)).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32,
                                                             srgb_gamma=False))
            albedo = {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(img * np.asarray(p["base"]))),
                      "raw": True, "filter_type": "bilinear", "wrap_mode": "repeat"}
        scene[f"shape{i}"] = {"type": "ply", "filename": str(ply), "face_normals": True,
                              "bsdf": {"type": "twosided", "material": {"type": "diffuse", "reflectance": albedo}}}
    ref = np.asarray(mi.render(mi.load_dict(scene), seed=seed), dtype=np.float64)[..., :3]
    return ours, ref


@pytest.mark.parametrize("mipmaps", [True, False])
def test_uv_test_scene_matches_mitsuba(tmp_path, mipmaps):
    """render_uv_pair at 64 × 64, 256 spp each: tile means within UV_BOUND, mip-mapped (the default) and
    at level 0 (Mitsuba's filter)."""
    pytest.importorskip("mitsuba", reason="Mitsuba 3 (PyPI mitsuba) is not installed")
    from test_render_mitsuba import block_mean, relative_rmse

    ours, ref = render_uv_pair(tmp_path, 64, 256, 256, mipmaps=mipmaps)
    per, mean = relative_rmse(block_mean(ours, UV_TILE), block_mean(ref, UV_TILE))
    print(f"UV test scene vs Mitsuba (mipmaps={mipmaps}): relative RMSE per channel {per}, of the mean {mean:.4f}")
    assert np.all(per <= UV_BOUND), per
    assert mean <= UV_BOUND, mean
