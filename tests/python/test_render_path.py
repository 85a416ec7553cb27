"""cutrace.render with the path tracer: options, determinism, errors."""

import numpy as np
import pytest

import cutrace


def test_path_render_is_deterministic_and_seeded():
    a = cutrace.render("demo", 24, 18, device="cpu", integrator="path", spp=4, seed=3)
    b = cutrace.render("demo", 24, 18, device="cpu", integrator="path", spp=4, seed=3, nthreads=1)
    c = cutrace.render("demo", 24, 18, device="cpu", integrator="path", spp=4, seed=4)
    assert a.shape == (18, 24, 3) and a.dtype == np.float32
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.isfinite(a).all() and a.mean() > 0


def test_whitted_antialiasing_and_depth_ranges():
    one = cutrace.render("demo", 24, 18, device="cpu")
    many = cutrace.render("demo", 24, 18, device="cpu", spp=16)
    assert not np.array_equal(one, many)  # filtered samples instead of the pixel centre
    assert abs(float(one.mean()) - float(many.mean())) < 0.05
    cutrace.render("demo", 8, 8, device="cpu", integrator="path", spp=1, max_depth=40)  # path allows deep paths


def test_bad_path_options_are_value_errors():
    with pytest.raises(ValueError, match="integrator"):
        cutrace.render("demo", 8, 8, device="cpu", integrator="photon")
    with pytest.raises(ValueError, match="aperture"):
        cutrace.render("demo", 8, 8, device="cpu", integrator="path", aperture=-1.0)
    with pytest.raises(ValueError, match="path integrator"):
        cutrace.render("demo", 8, 8, device="cpu", env="sky.hdr")
    with pytest.raises(RuntimeError, match="missing.hdr"):
        cutrace.render("demo", 8, 8, device="cpu", integrator="path", env="missing.hdr")


def test_wavefront_pipeline_gives_the_megakernel_image():
    opts = dict(device="cpu", integrator="path", spp=3, seed=2, max_depth=5)
    mega = cutrace.render("demo", 20, 14, **opts)
    wave = cutrace.render("demo", 20, 14, pipeline="wavefront", **opts)
    assert np.array_equal(mega, wave)
    with pytest.raises(ValueError, match="megakernel, wavefront"):
        cutrace.render("demo", 8, 8, device="cpu", integrator="path", pipeline="sorted")
    with pytest.raises(ValueError, match="path integrator"):
        cutrace.render("demo", 8, 8, device="cpu", pipeline="wavefront")
