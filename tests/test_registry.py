"""The one format table (io/registry.py): every row resolves to a real function, an
unknown suffix is reported once per kind and verb with what that kind supports, and
format modules import nothing above io/."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import numpy as np
import pytest

import layeranim_rs as la
from layeranim_rs.io import registry

IO = Path(registry.__file__).parent


def test_every_row_names_a_function_of_its_module() -> None:
    seen = set()
    for f in registry.FORMATS:
        assert f.kind in registry.KINDS
        assert f.load or f.save, f
        mod = importlib.import_module(f.module)
        for verb in ("load", "save"):
            if getattr(f, verb):
                assert callable(registry.function(f, verb)), (f, verb)
                assert getattr(mod, getattr(f, verb)) is registry.function(f, verb)
        for s in f.suffixes:
            assert s.startswith(".") and s == s.lower()
            # one reader and one writer per (kind, suffix)
            assert (f.kind, s) not in seen, (f.kind, s)
            seen.add((f.kind, s))


def test_suffixes_per_kind_and_verb() -> None:
    assert registry.suffixes("mesh", "save") == [".obj", ".ply", ".stl"]
    assert registry.suffixes("mesh", "load") == [".glb", ".gltf", ".obj", ".ply", ".stl"]
    assert la.io.mesh_formats() == [".obj", ".ply", ".stl"]
    assert registry.suffixes("skeleton", "save") == [".bvh", ".json"]
    assert la.io.SKELETON_FORMATS == (".bvh", ".glb", ".gltf", ".json", ".mhskel")
    assert registry.suffixes("motion", "load") == [".bvh", ".glb", ".gltf", ".json"]
    assert registry.suffixes("motion", "save") == [".bvh", ".json"]
    assert la.io.animation_formats() == [".glb", ".pc2", ".usd", ".usda", ".usdc"]
    assert registry.suffixes("bundle") == [".lam"]
    with pytest.raises(ValueError, match="unknown kind of file 'texture'"):
        registry.formats("texture")
    with pytest.raises(ValueError, match="verb must be"):
        registry.formats("mesh", "read")


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda p: la.load_mesh(p / "a.fbx"), r"unknown mesh format '\.fbx'; known: \.glb, "),
        (lambda p: la.load_mesh(p / "noext"), r"unknown mesh format '\(no suffix\)'"),
        (lambda p: la.load_skeleton(p / "a.obj"), r"unknown skeleton format '\.obj'"),
        (lambda p: la.load_motion(p / "a.fbx"), r"unknown motion format '\.fbx'; known: \.bvh"),
        (
            lambda p: la.save_skeleton(la.load_skeleton(p / "s.json"), p / "s.glb"),
            r"skeletons are saved as \.bvh, \.json, not '\.glb'",
        ),
        (
            lambda p: la.save_motion(
                la.Motion(
                    la.load_skeleton(p / "s.json"),
                    np.tile([0.0, 0, 0, 1], (2, 2, 1)),
                    np.zeros((2, 3)),
                    0.1,
                ),
                p / "m.glb",
            ),
            r"motions are saved as \.bvh, \.json, not '\.glb'",
        ),
        (
            lambda p: la.io.save_animation(p / "a.fbx", None, None),
            r"unknown animation format '\.fbx'.*or a folder for an OBJ sequence",
        ),
        (
            lambda p: registry.save("animation", p / "a.glb", None, None, format="fbx"),
            r"unknown animation format 'fbx'; known: glb, pc2, usd, obj",
        ),
    ],
)
def test_unknown_formats_name_the_file_and_what_is_known(tmp_path: Path, call, message) -> None:
    sk = la.Skeleton(["root", "tip"], [-1, 0], np.array([[0.0, 0, 0], [0, 1, 0]]))
    la.save_skeleton(sk, tmp_path / "s.json")
    with pytest.raises(ValueError, match=message) as e:
        call(tmp_path)
    assert str(tmp_path) in str(e.value)
    # nothing written half-way
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


def test_unknown_format_is_reported_before_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown motion format"):
        la.load_motion(tmp_path / "missing.fbx")
    with pytest.raises(FileNotFoundError, match="no such file"):
        la.load_motion(tmp_path / "missing.bvh")


def test_motion_round_trip_through_the_registry(tmp_path: Path) -> None:
    sk = la.Skeleton(["root", "tip"], [-1, 0], np.array([[0.0, 1, 0], [0, 1, 0]]))
    rot = np.tile([0.0, 0, 0, 1], (5, 2, 1))
    rot[:, 1] = [[0, 0, np.sin(a / 2), np.cos(a / 2)] for a in np.linspace(0, 1, 5)]
    m = la.Motion(sk, rot, np.tile([0.0, 1, 0], (5, 1)), 0.1)
    for suffix in (".json", ".bvh"):
        la.save_motion(m, tmp_path / f"m{suffix}")
        back = registry.load("motion", tmp_path / f"m{suffix}")
        assert isinstance(back, dict)  # a format module returns plain arrays
        clip = la.Motion.from_arrays(back)
        np.testing.assert_allclose(clip.joint_positions(), m.joint_positions(), atol=1e-9)


def test_format_modules_import_nothing_above_io() -> None:
    above = ("layeranim_rs.motion", "layeranim_rs.pipeline", "layeranim_rs.commands")
    for f in sorted(IO.glob("*.py")):
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            for n in names:
                assert not n.startswith(above), f"{f.name} imports {n}"
