"""``RaycastingScene.create_rays_pinhole``: Open3D's two overloads, in NumPy."""

from __future__ import annotations

import numpy as np


def _matrix(value, shape, name):
    m = np.asarray(value.numpy() if hasattr(value, "numpy") else value, dtype=np.float64)
    if m.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name} must be finite")
    return m


def _size(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _from_matrices(intrinsic, extrinsic, width, height):
    try:
        k_inv, e_inv = np.linalg.inv(intrinsic), np.linalg.inv(extrinsic)
    except np.linalg.LinAlgError:
        raise ValueError("intrinsic_matrix and extrinsic_matrix must be invertible") from None
    ys, xs = np.mgrid[0:height, 0:width]
    pixels = np.stack([xs + 0.5, ys + 0.5, np.ones_like(xs)], axis=-1).astype(np.float64)
    dirs = pixels @ k_inv.T @ e_inv[:3, :3].T
    origins = np.broadcast_to(e_inv[:3, 3], dirs.shape)
    return np.ascontiguousarray(np.concatenate([origins, dirs], axis=-1), dtype=np.float32)


def create_rays_pinhole(*args, **kwargs):
    """Rays of a pinhole camera, float32 (height_px, width_px, 6): origin xyz, direction xyz.

    ``create_rays_pinhole(intrinsic_matrix, extrinsic_matrix, width_px, height_px)``: a 3×3
    intrinsic matrix and a 4×4 world-to-camera matrix; pixel (x, y) looks through its centre
    (x + 0.5, y + 0.5); directions are unnormalised (camera z = 1).

    ``create_rays_pinhole(fov_deg, center, eye, up, width_px, height_px)``: a camera at ``eye``
    looking at ``center`` with ``up``, ``fov_deg`` the horizontal field of view in degrees.
    Both as Open3D's ``RaycastingScene.create_rays_pinhole``.
    """
    names_k = ("intrinsic_matrix", "extrinsic_matrix", "width_px", "height_px")
    names_f = ("fov_deg", "center", "eye", "up", "width_px", "height_px")
    if len(args) + len(kwargs) == 4 and set(kwargs) <= set(names_k):
        a = dict(zip(names_k, args), **kwargs)
        if set(a) != set(names_k):
            raise TypeError(f"create_rays_pinhole() takes {', '.join(names_k)}")
        return _from_matrices(_matrix(a["intrinsic_matrix"], (3, 3), "intrinsic_matrix"),
                              _matrix(a["extrinsic_matrix"], (4, 4), "extrinsic_matrix"),
                              _size(a["width_px"], "width_px"), _size(a["height_px"], "height_px"))
    a = dict(zip(names_f, args), **kwargs)
    if len(args) + len(kwargs) != 6 or set(a) != set(names_f):
        raise TypeError(f"create_rays_pinhole() takes ({', '.join(names_k)}) or ({', '.join(names_f)})")
    width, height = _size(a["width_px"], "width_px"), _size(a["height_px"], "height_px")
    fov = float(a["fov_deg"])
    if not (0.0 < fov < 180.0):
        raise ValueError(f"fov_deg must be in (0, 180), got {fov}")
    center, eye, up = (_matrix(a[k], (3,), k) for k in ("center", "eye", "up"))
    forward = center - eye
    right = np.cross(up, forward)
    if np.linalg.norm(forward) == 0.0 or np.linalg.norm(right) == 0.0:
        raise ValueError("eye must differ from center, and up must not be parallel to center - eye")
    forward /= np.linalg.norm(forward)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    focal = 0.5 * width / np.tan(np.radians(fov) / 2.0)
    intrinsic = np.array([[focal, 0.0, 0.5 * width], [0.0, focal, 0.5 * height], [0.0, 0.0, 1.0]])
    rotation = np.stack([right, down, forward])
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = rotation
    extrinsic[:3, 3] = -rotation @ eye
    return _from_matrices(intrinsic, extrinsic, width, height)
