"""load(), render(), write_image(), camera_rays() and `python -m cutrace`."""

import os
import subprocess
import sys

import numpy as np
import pytest

import cutrace
from conftest import scene_file


def test_load_teapot_and_cast_camera_rays():
    mesh = cutrace.load(scene_file("teapot.ply"))
    assert isinstance(mesh, cutrace.Scene) and mesh.num_triangles > 1000
    assert mesh.vertices.dtype == np.float32 and mesh.vertices.shape == (mesh.num_vertices, 3)
    assert mesh.triangles.dtype == np.uint32 and mesh.triangles.shape == (mesh.num_triangles, 3)
    lo, hi = np.array(mesh.bounds[0]), np.array(mesh.bounds[1])
    center = (lo + hi) / 2
    eye = center + np.array([0, 0, 1.5 * np.linalg.norm(hi - lo)])
    rays = cutrace.camera_rays(64, 48, eye=eye.tolist(), target=center.tolist(), fov=40)
    assert rays.shape == (48, 64, 6) and rays.dtype == np.float32
    a, b = cutrace.RaycastingScene(device="cpu"), cutrace.RaycastingScene(device="cpu")
    a.add_triangles(mesh)
    b.add_triangles(mesh.vertices, mesh.triangles)
    ans = a.cast_rays(rays)
    assert ans["t_hit"].shape == (48, 64)
    assert 0.05 < np.isfinite(ans["t_hit"]).mean() < 0.95
    np.testing.assert_array_equal(ans["t_hit"], b.cast_rays(rays)["t_hit"])
    assert ans["primitive_ids"][24, 32] < mesh.num_triangles  # the centre pixel sees the teapot


def test_load_demo_scene_has_spheres_and_camera():
    demo = cutrace.load("demo")
    assert demo.num_spheres >= 2 and demo.num_triangles > 0
    assert demo.sphere_centers.shape == (demo.num_spheres, 3) and demo.sphere_radii.shape == (demo.num_spheres,)
    assert set(demo.camera) == {"eye", "target", "up", "fov"}
    assert "triangles" in repr(demo)


def test_load_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        cutrace.load(tmp_path / "nope.obj")
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nf 1 2 9\n")
    with pytest.raises(ValueError, match="bad.obj"):
        cutrace.load(bad)


def test_render_returns_an_image(tmp_path):
    img = cutrace.render("demo", 64, 48, device="cpu", max_depth=3)
    assert img.shape == (48, 64, 3) and img.dtype == np.float32
    assert np.all(np.isfinite(img)) and img.mean() > 0.01
    moved = cutrace.render(cutrace.load("demo"), 64, 48, device="cpu", fov=20.0, lights=[(0, 0.9, 0, 0.5)])
    assert moved.shape == (48, 64, 3) and not np.array_equal(moved, img)
    out = tmp_path / "demo.png"
    cutrace.write_image(out, img)
    assert out.stat().st_size > 100
    with pytest.raises(ValueError, match="extension"):
        cutrace.write_image(tmp_path / "demo.bmp", img)


def test_render_crop_is_that_window_of_the_full_render():
    full = cutrace.render("demo", 37, 23, device="cpu", integrator="path", spp=3, seed=2)
    for x0, y0, x1, y1 in [(0, 0, 37, 23), (5, 3, 37, 23), (36, 22, 37, 23), (0, 11, 37, 12), (8, 0, 20, 9)]:
        tile = cutrace.render("demo", 37, 23, device="cpu", integrator="path", spp=3, seed=2, crop=(x0, y0, x1, y1))
        assert tile.shape == (y1 - y0, x1 - x0, 3)
        assert tile.tobytes() == np.ascontiguousarray(full[y0:y1, x0:x1]).tobytes()


def test_render_matches_the_cli(tmp_path):
    img = cutrace.render("demo", 40, 30, device="cpu")
    exr = tmp_path / "cli.exr"
    cli = subprocess.run([sys.executable, "-m", "cutrace", "render", "demo", "-o", str(exr), "--width", "40",
                          "--height", "30", "--device", "cpu", "-q"], capture_output=True, text=True)
    assert cli.returncode == 0, cli.stderr
    ours = tmp_path / "py.exr"
    cutrace.write_image(ours, img)
    assert ours.read_bytes() == exr.read_bytes()


def test_python_m_cutrace_runs_the_cli():
    out = subprocess.run([sys.executable, "-m", "cutrace", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "render" in out.stdout and "bench" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "cutrace", "render"], capture_output=True, text=True)
    assert bad.returncode == 2  # the CLI's exit code for a bad command line comes through
    info = subprocess.run([sys.executable, "-m", "cutrace", "info", "demo", "--json"], capture_output=True, text=True,
                          env={**os.environ})
    assert info.returncode == 0 and '"spheres"' in info.stdout
