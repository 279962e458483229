"""Skeleton, Pose, FK, joint frames, IK from Python; skeleton files (JSON, glTF,
MakeHuman); key-frame JSON; malformed inputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import layeranim_rs as la
from conftest import need
from layeranim_rs.io import gltf, load_skeleton, save_skeleton
from layeranim_rs.motion import load_motion, save_motion


def arm() -> la.Skeleton:
    return la.Skeleton(
        ["shoulder", "elbow", "wrist", "tip"],
        [-1, 0, 1, 2],
        np.array([[0, 1.5, 0], [0.3, 0, 0], [0.25, 0, 0.05], [0.1, 0, 0]], dtype=float),
    )


def rot(axis: list[float], angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.array([*(a * np.sin(angle / 2)), np.cos(angle / 2)])


def test_skeleton_validation_errors() -> None:
    off = np.zeros((3, 3))
    with pytest.raises(la.InvalidInputError, match="cycle"):
        la.Skeleton(["a", "b", "c"], [-1, 2, 1], off)
    with pytest.raises(la.InvalidInputError, match="parents"):
        la.Skeleton(["a", "b", "c"], [-1, 0, 7], off)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        la.Skeleton(["a", "b", "c"], [-1, 0, 1], np.zeros((3, 2)))
    with pytest.raises(la.InvalidInputError, match="rest_rotations"):
        la.Skeleton(["a", "b", "c"], [-1, 0, 1], off, np.ones((3, 4)))


def test_fk_pose_and_clip_agree() -> None:
    s = arm()
    q = np.stack([rot([0, 0, 1], 0.3 * k) for k in range(4)])
    p = la.Pose(q, [1.0, 2.0, 3.0])
    pos, r = s.fk(p)
    cpos, cr = s.fk_clip(q[None], np.array([[1.0, 2.0, 3.0]]))
    assert np.array_equal(pos, cpos[0]) and np.array_equal(r, cr[0])
    assert np.allclose(pos[0], [1, 2, 3])
    rest = s.fk(la.Pose.rest(s))[0]
    assert np.allclose(rest, s.rest_positions())


def test_joint_frames_bisect_and_twist() -> None:
    s = arm()
    keys = s.frame_keys()
    assert keys[1] == (1, 2, "chain") and keys[-1] == (3, -1, "end")
    bent = np.stack(
        [
            np.array([0, 0, 0, 1.0]),
            rot([0, 1, 0], 0.8),
            np.array([0, 0, 0, 1.0]),
            np.array([0, 0, 0, 1.0]),
        ]
    )
    pos, r = s.fk(la.Pose(bent, [0, 1.5, 0]))
    fr = s.joint_frames(pos, r)
    y = fr[1, 2]
    a = (pos[2] - pos[1]) / np.linalg.norm(pos[2] - pos[1])
    b = (pos[0] - pos[1]) / np.linalg.norm(pos[0] - pos[1])
    assert y @ a > 0 > y @ b and abs(y @ a + y @ b) < 1e-12
    for f in fr:
        m = f[1:]
        assert np.allclose(m @ m.T, np.eye(3), atol=1e-12)
        assert np.allclose(np.cross(m[0], m[1]), m[2], atol=1e-12)
    # twist the hand bone (wrist → tip) about its own axis: its end frame turns by φ
    axis = s.rest_offsets[3]
    phi = 0.7
    tw = np.tile([0, 0, 0, 1.0], (4, 1))
    tw[2] = rot(axis, phi)
    pos, r = s.fk(la.Pose(tw, [0, 1.5, 0]))
    fr = s.joint_frames(pos, r)
    rest = s.rest_frames()
    x0, x1, yy = rest[3, 1], fr[3, 1], fr[3, 2]
    assert np.allclose(pos, s.rest_positions())
    assert abs(np.arctan2(np.cross(x0, x1) @ yy, x0 @ x1) - phi) < 1e-12


def test_two_bone_ik_reaches_and_extends() -> None:
    s = arm()
    p = la.Pose.rest(s)
    target = [0.2, 1.2, 0.3]
    out, reached, dist = la.two_bone_ik(s, p, 2, target, pole=[0, 1.5, 5])
    assert reached and dist < 1e-6
    assert np.linalg.norm(s.fk(out)[0][2] - target) < 1e-6
    out, reached, dist = la.two_bone_ik(s, p, 2, [5.0, 0.0, 0.0])
    assert not reached
    pos = s.fk(out)[0]
    full = np.linalg.norm(pos[1] - pos[0]) + np.linalg.norm(pos[2] - pos[1])
    assert abs(np.linalg.norm(pos[2] - pos[0]) - full) < 1e-9


def test_skeleton_json_round_trip_and_errors(tmp_path: Path) -> None:
    s = la.Skeleton(["r", "a", "b"], [-1, 0, 0], np.eye(3), np.tile([0, 0, 0.6, 0.8], (3, 1)))
    save_skeleton(s, tmp_path / "s.json")
    assert load_skeleton(tmp_path / "s.json") == s
    obj = json.loads((tmp_path / "s.json").read_text())
    assert obj["format"] == "layeranim.skeleton" and obj["version"] == 1
    bad = {
        '{"format": "layeranim.skeleton", "joints": [': "1:",
        json.dumps({"joints": [{"name": "a", "parent": "zz", "offset": [0, 0, 0]}]}): '"zz"',
        json.dumps({"joints": [{"name": "a", "parent": None, "offset": [0, "x", 0]}]}): '"x"',
        json.dumps(
            {
                "joints": [
                    {"name": "a", "parent": "b", "offset": [0, 0, 0]},
                    {"name": "b", "parent": "a", "offset": [0, 0, 0]},
                ]
            }
        ): "cycle",
    }
    for text, needle in bad.items():
        (tmp_path / "bad.json").write_text(text)
        with pytest.raises(la.FormatError) as e:
            load_skeleton(tmp_path / "bad.json")
        assert "bad.json" in str(e.value) and needle in str(e.value), str(e.value)


def test_keyframes_slerp_resample_and_round_trip(tmp_path: Path) -> None:
    s = arm()
    from layeranim_rs.io import skeleton_json

    doc = {
        "format": "layeranim.keyframes",
        "version": 1,
        "fps": 10,
        "skeleton": skeleton_json.to_object(s),
        "root": {"times": [0, 1], "translations": [[0, 1.5, 0], [1, 1.5, 0]]},
        "tracks": {
            "elbow": {"times": [0, 1], "rotations": [[0, 0, 0, 1], list(rot([0, 0, 1], 1.0))]},
            "wrist": {"times": [0, 1], "euler": [[0, 0, 0], [0, 0, 90]], "order": "XYZ"},
        },
    }
    (tmp_path / "k.json").write_text(json.dumps(doc))
    m = load_motion(tmp_path / "k.json")
    assert m.frames == 11 and abs(m.fps - 10) < 1e-12
    assert np.allclose(m.local_rotations[5, 1], rot([0, 0, 1], 0.5))
    assert np.allclose(m.root_translations[5], [0.5, 1.5, 0])
    assert np.allclose(m.local_rotations[10, 2], rot([0, 0, 1], np.pi / 2))
    save_motion(m, tmp_path / "k2.json")
    m2 = load_motion(tmp_path / "k2.json")
    assert np.allclose(m2.joint_positions(), m.joint_positions(), atol=1e-12)
    r = m.resample(20)
    assert r.frames == 21 and np.allclose(r.joint_positions()[10], m.joint_positions()[5])
    doc["tracks"]["nose"] = doc["tracks"]["elbow"]
    (tmp_path / "bad.json").write_text(json.dumps(doc, indent=1))
    with pytest.raises(la.FormatError, match=r"bad.json:\d+: .*'nose'"):
        load_motion(tmp_path / "bad.json")


def test_gltf_rest_joints_agree_with_inverse_bind_matrices(shared_data: Path) -> None:
    root = shared_data / "rigged_gltf"
    files = [
        root / "CesiumMan/CesiumMan.gltf",
        root / "CesiumMan/CesiumMan.glb",
        root / "RiggedSimple/RiggedSimple.gltf",
        root / "RiggedSimple/RiggedSimple.glb",
        root / "SimpleSkin/SimpleSkin.gltf",
    ]
    for f in files:
        need(f)
        s = load_skeleton(f)
        bind, nodes = gltf.inverse_bind_positions(f)
        size = max(s.size(), 1e-9)
        rest = s.rest_positions()[-len(bind) :]
        assert np.abs(rest - nodes).max() < 1e-6 * size, f.name  # scale (1 ± 2e-7) removed
        assert np.abs(bind - rest).max() < 1e-4 * size, f.name
    assert len(load_skeleton(root / "CesiumMan/CesiumMan.glb")) == 19


def test_gltf_malformed(tmp_path: Path) -> None:
    (tmp_path / "a.gltf").write_text('{"asset": {"version": "2.0"}, "skins": [}')
    with pytest.raises(la.FormatError, match=r"a.gltf:1:"):
        load_skeleton(tmp_path / "a.gltf")
    doc = {
        "asset": {"version": "2.0"},
        "nodes": [{"children": [1]}, {"children": [0]}],
        "skins": [{"joints": [0, 1]}],
    }
    (tmp_path / "b.gltf").write_text(json.dumps(doc))
    with pytest.raises(la.FormatError, match=r"b\.gltf"):
        load_skeleton(tmp_path / "b.gltf")


def test_makehuman_skeleton(shared_data: Path) -> None:
    f = need(shared_data / "makehuman/default.mhskel")
    s = load_skeleton(f)
    bones = json.loads(f.read_text())["bones"]
    assert len([n for n in s.names if not n.endswith("_end")]) == len(bones) == 163
    pos = s.rest_positions()
    # decimetres, +Y up: the head is ~16 dm above the feet
    assert 14 < pos[s.index("head")][1] - pos[s.index("foot.L")][1] < 18
    assert pos[s.index("upperarm01.L")][0] > 0


def test_resolve_scale_takes_numbers_their_text_and_units():
    from layeranim_rs.motion import UNITS, resolve_scale

    assert resolve_scale(2.5) == 2.5
    assert resolve_scale("2.5") == 2.5
    assert resolve_scale("cm") == UNITS["cm"]
    for bad in ("furlong", "-1", "0", "nan"):
        with pytest.raises(ValueError):
            resolve_scale(bad)
