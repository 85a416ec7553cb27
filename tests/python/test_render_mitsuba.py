"""cutrace's path tracer against Mitsuba 3 (an independent renderer, its CPU `scalar_rgb` variant) on
the shared Cornell box: the Mitsuba scene description is written here from the same OBJ/MTL files,
both render at reduced size, and the relative RMSE of cutrace's image against Mitsuba's stays under
a stated bound. bench/compare_mitsuba.py runs the same at full size.

Mapping (cutrace's path tracer → Mitsuba 3): Lambert Kd → two-sided `diffuse` (cutrace's opaque
BSDFs shade both sides); Ke → an `area` emitter (one-sided along the winding normal in both);
the camera → `perspective` with the vertical field of view; the tent filter of radius 1 → `tent`;
max depth d bounces → Mitsuba's `max_depth` d + 1 (it counts path segments); Russian roulette in
both from the third bounce.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

# Standard view of the Cornell box OBJs (they carry no camera): the box spans x, z ∈ [-1, 1], y ∈ [0, 2].
CORNELL_VIEW = {"eye": (0.0, 1.0, 3.9), "target": (0.0, 1.0, 0.0), "up": (0.0, 1.0, 0.0), "fov": 40.0}


def read_obj(path: Path) -> dict[str, dict]:
    """Triangles of an OBJ (fan-triangulated) grouped by material, with each material's Kd and Ke."""
    folder = path.parent
    verts: list[list[float]] = []
    groups: dict[str, list[list[int]]] = {}
    materials: dict[str, dict] = {}
    current = "default"
    for raw in path.read_text().splitlines():
        parts = raw.split("#")[0].split()
        if not parts:
            continue
        if parts[0] == "v":
            verts.append([float(x) for x in parts[1:4]])
        elif parts[0] == "f":
            idx = [int(p.split("/")[0]) for p in parts[1:]]
            idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
            for k in range(1, len(idx) - 1):
                groups.setdefault(current, []).append([idx[0], idx[k], idx[k + 1]])
        elif parts[0] == "usemtl":
            current = parts[1]
        elif parts[0] == "mtllib":
            materials.update(read_mtl(folder / " ".join(parts[1:])))
    v = np.asarray(verts, dtype=np.float64)
    out = {}
    for name, faces in groups.items():
        m = materials.get(name, {"Kd": [0.8, 0.8, 0.8], "Ke": [0.0, 0.0, 0.0]})
        out[name] = {"vertices": v, "faces": np.asarray(faces, dtype=np.int64), **m}
    return out


def read_mtl(path: Path) -> dict[str, dict]:
    mats: dict[str, dict] = {}
    cur = None
    for raw in path.read_text().splitlines():
        parts = raw.split("#")[0].split()
        if not parts:
            continue
        if parts[0] == "newmtl":
            cur = mats.setdefault(parts[1], {"Kd": [0.8, 0.8, 0.8], "Ke": [0.0, 0.0, 0.0]})
        elif cur is not None and parts[0] in ("Kd", "Ke"):
            cur[parts[0]] = [float(x) for x in parts[1:4]]
    return mats


def write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """An ASCII PLY of just the vertices the faces use."""
    used, inverse = np.unique(faces.reshape(-1), return_inverse=True)
    v = vertices[used]
    f = inverse.reshape(-1, 3)
    lines = ["ply", "format ascii 1.0", f"element vertex {len(v)}", "property float x", "property float y",
             "property float z", f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]
    lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in v]
    lines += [f"3 {a} {b} {c}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")


def mitsuba_scene(obj: Path, folder: Path, width: int, height: int, spp: int, max_depth: int, view=CORNELL_VIEW) -> dict:
    """A Mitsuba 3 scene dictionary for an OBJ of Lambert and emissive materials (PLYs written to folder)."""
    import mitsuba as mi

    scene: dict = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth + 1, "rr_depth": 3},
        "sensor": {
            "type": "perspective",
            "fov": view["fov"],
            "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(origin=view["eye"], target=view["target"], up=view["up"]),
            "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "tent"},
                     "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp},
        },
    }
    for i, (name, g) in enumerate(read_obj(obj).items()):
        ply = folder / f"part{i}.ply"
        write_ply(ply, g["vertices"], g["faces"])
        shape = {
            "type": "ply",
            "filename": str(ply),
            "face_normals": True,
            "bsdf": {"type": "twosided", "material": {"type": "diffuse",
                                                       "reflectance": {"type": "rgb", "value": g["Kd"]}}},
        }
        if max(g["Ke"]) > 0:
            shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": g["Ke"]}}
        scene[f"shape_{i}_{name}"] = shape
    return scene


def block_mean(img: np.ndarray, block: int) -> np.ndarray:
    """Mean over block × block pixel tiles (the image cropped to whole tiles)."""
    h, w = (img.shape[0] // block) * block, (img.shape[1] // block) * block
    return img[:h, :w].reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))


def relative_rmse(a: np.ndarray, b: np.ndarray, keep: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """RMSE of a against b per channel, divided by b's mean per channel; and of the channel mean.
    `keep` (H, W booleans) restricts both to those pixels."""
    if keep is None:
        keep = np.ones(a.shape[:2], dtype=bool)
    a, b = a[keep], b[keep]
    per = np.sqrt(((a - b) ** 2).mean(axis=0)) / b.mean(axis=0)
    am, bm = a.mean(axis=1), b.mean(axis=1)
    mean = float(np.sqrt(((am - bm) ** 2).mean()) / bm.mean())
    return per, mean


def without_emitters(ref: np.ndarray, block: int) -> np.ndarray:
    """Tiles of `ref` (pixels) that do not see an emitter directly (no pixel above radiance 1). Where the light
    (radiance 17, 12, 4 against about 0.2 elsewhere) fills part of a tile, the tile's value is the
    pixel filter's average over that step edge: at a few hundred spp its noise alone is several
    percent of the image mean in both renders, which would hide any difference elsewhere."""
    h, w = (ref.shape[0] // block) * block, (ref.shape[1] // block) * block
    peak = ref[:h, :w].mean(axis=2).reshape(h // block, block, w // block, block).max(axis=(1, 3))
    return peak <= 1.0


# Comparison metric: images are averaged over 8 × 8 pixel tiles first (so the bound measures bias,
# not the per-pixel noise of two finite renders); tiles that see the light directly are left out
# (without_emitters); the relative RMSE per channel and of the channel mean must stay under 3 %
# (measured: about 1 %, the two renders' remaining noise).
TILE = 8
BOUND = 0.03


def render_pair(obj: Path, tmp: Path, width: int, height: int, spp_cutrace: int, spp_mitsuba: int, depth: int):
    import mitsuba as mi

    import cutrace

    mi.set_variant("scalar_rgb")
    ref = np.asarray(mi.render(mi.load_dict(mitsuba_scene(obj, tmp, width, height, spp_mitsuba, depth)), seed=1))[..., :3]
    v = CORNELL_VIEW
    img = cutrace.render(str(obj), width, height, device="cpu", integrator="path", spp=spp_cutrace, max_depth=depth,
                         eye=v["eye"], target=v["target"], up=v["up"], fov=v["fov"], seed=1)
    return np.asarray(img, dtype=np.float64), np.asarray(ref, dtype=np.float64)


def test_cornell_box_matches_mitsuba(tmp_path):
    pytest.importorskip("mitsuba", reason="Mitsuba 3 (PyPI mitsuba) is not installed")
    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import scene_file

    obj = scene_file("cornell_box/CornellBox-Original.obj")
    ours, ref = render_pair(obj, tmp_path, 64, 64, 256, int(os.environ.get("CUTRACE_MITSUBA_SPP", "256")), 8)
    ours_t, ref_t = block_mean(ours, TILE), block_mean(ref, TILE)
    per, mean = relative_rmse(ours_t, ref_t, without_emitters(ref, TILE))
    print(f"relative RMSE per channel {per}, of the mean {mean:.4f}")
    assert np.all(per <= BOUND), per
    assert mean <= BOUND, mean
