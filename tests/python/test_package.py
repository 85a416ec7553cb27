"""The package itself: public names, docstrings, and type stubs that match the module."""

import ast
from pathlib import Path

import cutrace
from cutrace import _cutrace


def stub_tree():
    path = Path(_cutrace.__file__).with_name("_cutrace.pyi")
    assert path.is_file(), "the type stubs ship beside the module"
    assert path.with_name("py.typed").is_file()
    return ast.parse(path.read_text())


def test_public_names_and_docstrings():
    assert cutrace.__version__.count(".") == 2
    for name in cutrace.__all__:
        obj = getattr(cutrace, name)
        if callable(obj):
            assert obj.__doc__, f"{name} has no docstring"
    for name in ["add_triangles", "add_spheres", "cast_rays", "test_occlusions", "count_intersections",
                 "list_intersections"]:
        assert getattr(cutrace.RaycastingScene, name).__doc__, name
    assert issubclass(cutrace.OutOfMemoryError, MemoryError)


def test_stubs_match_the_module():
    tree = stub_tree()
    top = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    module = {n for n in dir(_cutrace) if not n.startswith("__")}
    assert module <= top, f"missing from the stubs: {module - top}"
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    for cls in ["RaycastingScene", "Scene", "InstancedScene"]:
        stubbed = {n.name for n in classes[cls].body if isinstance(n, ast.FunctionDef)}
        stubbed |= {n.target.id for n in classes[cls].body if isinstance(n, ast.AnnAssign)}
        actual = {n for n in dir(getattr(_cutrace, cls)) if not n.startswith("__")}
        assert actual <= stubbed, f"{cls}: missing from the stubs: {actual - stubbed}"


def test_structures_come_from_the_engines_table():
    rows = {s["name"]: s for s in cutrace.structures()}
    assert list(rows)[0] == "brute"
    assert {n for n, s in rows.items() if s["binary_bvh"]} == {"bvh", "bvh-stackless", "cwbvh"}
    assert rows["bvh"]["kernels"] == ["megakernel", "persistent", "wavefront"]
    assert rows["brute"]["kernels"] == ["megakernel"]
    for name in rows:  # every name is an accel the scene accepts
        cutrace.RaycastingScene(device="cpu", accel=name)
