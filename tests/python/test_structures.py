"""cutrace.Structure: build, save, load (refusals with their reasons), trace and render with it, and
device names."""

import numpy as np
import pytest

import cutrace
from conftest import ACCELS


@pytest.fixture(scope="module")
def demo():
    return cutrace.load("demo")


def rays_into(n, seed=3):
    rng = np.random.default_rng(seed)
    r = np.zeros((n, 8), np.float32)
    r[:, 0:3] = rng.uniform(-0.5, 0.5, (n, 3)) + np.array([0.0, 0.0, 3.0])
    r[:, 4:7] = rng.uniform(-0.9, 0.9, (n, 3)) - r[:, 0:3]
    r[:, 7] = np.inf
    return r


@pytest.mark.parametrize("accel", ACCELS)
def test_saved_and_loaded_equals_built(demo, accel, tmp_path):
    s = cutrace.Structure.build(demo, accel=accel)
    path = tmp_path / "s.ctstruct"
    s.save(path)
    back = cutrace.Structure.load(path, demo)
    assert (back.accel, back.num_primitives, back.nbytes) == (accel, s.num_primitives, s.nbytes)
    rays = rays_into(3000).reshape(30, 100, 8)
    a, b = s.closest_hit(rays), back.closest_hit(rays)
    assert a["t_hit"].shape == (30, 100) and a["primitive_uvs"].shape == (30, 100, 2)
    for k in a:
        assert a[k].tobytes() == b[k].tobytes()
    assert (a["primitive_ids"] != 0xFFFFFFFF).mean() > 0.5
    assert s.any_hit(rays).tobytes() == back.any_hit(rays).tobytes()
    back.save(tmp_path / "again.ctstruct")
    assert (tmp_path / "again.ctstruct").read_bytes() == path.read_bytes()


def test_render_with_a_structure_equals_render_that_builds(demo, tmp_path):
    s = cutrace.Structure.build(demo, accel="cwbvh", builder="ploc")
    s.save(tmp_path / "c.ctstruct")
    loaded = cutrace.Structure.load(tmp_path / "c.ctstruct")
    ref = cutrace.render(demo, 32, 24, accel="cwbvh", device="cpu")
    assert cutrace.render(demo, 32, 24, structure=loaded, device="cpu").tobytes() == ref.tobytes()
    other = cutrace.Structure.build(cutrace.icosphere(), accel="bvh")
    with pytest.raises(RuntimeError, match="not this scene's structure"):  # as every render error
        cutrace.render(demo, 32, 24, structure=other, device="cpu")


def test_bad_files_are_refused_with_their_reason(demo, tmp_path):
    good = tmp_path / "good.ctstruct"
    cutrace.Structure.build(demo, accel="bvh").save(good)
    data = good.read_bytes()
    cases = {
        "magic": (b"NOTMAGIC" + data[8:], "not a cutrace structure file"),
        "version": (data[:8] + b"\x07" + data[9:], "structure format version 7, this cutrace reads version 1"),
        "truncated": (data[: len(data) - 32], "truncated"),
        "header": (data[:50] + bytes([data[50] ^ 1]) + data[51:], "header checksum mismatch"),
        "contents": (data[:-5] + bytes([data[-5] ^ 4]) + data[-4:], "contents checksum mismatch"),
    }
    for name, (content, words) in cases.items():
        p = tmp_path / f"{name}.ctstruct"
        p.write_bytes(content)
        with pytest.raises(ValueError, match=words) as e:
            cutrace.Structure.load(p)
        assert str(p) in str(e.value)
    with pytest.raises(ValueError, match="not this scene's structure"):
        cutrace.Structure.load(good, cutrace.icosphere())
    with pytest.raises(FileNotFoundError):
        cutrace.Structure.load(tmp_path / "missing.ctstruct")


def test_devices_are_named_and_checked(demo):
    s = cutrace.Structure.build(demo, accel="bvh")
    rays = rays_into(10)
    assert s.closest_hit(rays, device="cpu:0")["t_hit"].tobytes() == s.closest_hit(rays, device="CPU:0")["t_hit"].tobytes()
    with pytest.raises(ValueError, match="the CPU is one device"):
        s.closest_hit(rays, device="cpu:1")
    with pytest.raises(ValueError, match="index after ':'"):
        s.closest_hit(rays, device="cuda:x")
    with pytest.raises(RuntimeError, match="cuda:64"):
        s.closest_hit(rays, device="cuda:64")
    with pytest.raises(ValueError, match="the CPU is one device"):
        cutrace.render(demo, 8, 8, device="cpu:2")
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 8\)"):
        s.closest_hit(np.zeros((4, 6), np.float32))
