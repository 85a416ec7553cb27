"""Shared fixtures of the Python tests: random scenes and rays, and a NumPy brute-force reference."""

import os
from pathlib import Path

import numpy as np
import pytest

import cutrace

REPO = Path(__file__).resolve().parents[2]
ACCELS = [s["name"] for s in cutrace.structures()]  # the engine's table (accel/structures.h)
INVALID = 0xFFFFFFFF


def scenes_dir() -> Path:
    """The shared scenes: $CUTRACE_SCENES, else ../shared/scenes beside the checkout."""
    return Path(os.environ.get("CUTRACE_SCENES", REPO.parent / "shared" / "scenes"))


def scene_file(name: str) -> Path:
    path = scenes_dir() / name
    if not path.is_file():
        pytest.skip(f"shared scene {path} not found (set CUTRACE_SCENES)")
    return path


def random_soup(rng, n_triangles=300, size=0.35):
    """A soup of random triangles in [-1, 1]^3 (no shared edges, so no exact ties)."""
    centers = rng.uniform(-1, 1, (n_triangles, 1, 3))
    vertices = (centers + rng.uniform(-size, size, (n_triangles, 3, 3))).reshape(-1, 3).astype(np.float32)
    triangles = np.arange(3 * n_triangles, dtype=np.uint32).reshape(-1, 3)
    return vertices, triangles


def random_rays(rng, n=2000, radius=3.0):
    """Rays from a sphere around [-1, 1]^3 towards random points inside it, unnormalised directions
    (t is in units of the direction's length), plus a few in random directions."""
    origins = rng.normal(size=(n, 3))
    origins *= radius / np.linalg.norm(origins, axis=1, keepdims=True)
    targets = rng.uniform(-1, 1, (n, 3))
    dirs = (targets - origins) * rng.uniform(0.2, 2.0, (n, 1))
    k = n // 10
    dirs[:k] = rng.normal(size=(k, 3))
    return np.concatenate([origins, dirs], axis=1).astype(np.float32)


def brute_force_t(vertices, triangles, rays):
    """t of every ray against every triangle (Möller–Trumbore in float64), inf where it misses: (R, T)."""
    v = vertices.astype(np.float64)[triangles.astype(np.int64)]
    v0, e1, e2 = v[:, 0], v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
    o = rays[:, None, :3].astype(np.float64)
    d = rays[:, None, 3:].astype(np.float64)
    p = np.cross(d, e2[None])
    det = np.einsum("rtk,tk->rt", p, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o - v0[None]
        u = np.einsum("rtk,rtk->rt", s, p) * inv
        q = np.cross(s, e1[None])
        w = np.einsum("rtk,rtk->rt", d, q) * inv
        t = np.einsum("tk,rtk->rt", e2, q) * inv
    hit = (np.abs(det) > 1e-12) & (u >= 0) & (w >= 0) & (u + w <= 1) & (t >= 0)
    return np.where(hit, t, np.inf)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def soup(rng):
    return random_soup(rng)


@pytest.fixture
def rays(rng):
    return random_rays(rng)


def make_scene(vertices, triangles, accel="bvh", device="cpu"):
    scene = cutrace.RaycastingScene(device=device, accel=accel)
    scene.add_triangles(vertices, triangles)
    return scene
