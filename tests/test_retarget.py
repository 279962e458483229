"""Retargeting onto other proportions and namings; the CLI commands."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import layeranim_rs as la
from conftest import need
from layeranim_rs.cli import main
from layeranim_rs.io import save_skeleton
from layeranim_rs.motion import load_motion
from layeranim_rs.retarget import auto_map, canonical_joints, foot_report, leg_length, retarget


def _walk(shared: Path) -> la.Motion:
    return load_motion(need(shared / "mocap_bvh/cmu/02_01.bvh"))


def _stretched(s: la.Skeleton, legs: float, rest: float) -> la.Skeleton:
    """The same skeleton with legs scaled by ``legs`` and everything else by ``rest``."""
    off = s.rest_offsets.copy()
    for i, n in enumerate(s.names):
        if any(k in n for k in ("UpLeg", "Leg", "Foot", "Toe", "HipJoint")):
            off[i] *= legs
        else:
            off[i] *= rest
    return la.Skeleton(s.names, s.parents, off)


def test_walk_on_other_proportions_keeps_feet_on_the_ground(shared_data: Path) -> None:
    walk = _walk(shared_data)
    target = _stretched(walk.skeleton, 1.3, 0.8)
    out = retarget(walk, target)
    src, dst = foot_report(walk), foot_report(out)
    leg = 1.3
    for side in ("left", "right"):
        # lowest foot height scales with the legs: ground stays ground
        assert abs(dst[f"{side}_min_height"] - leg * src[f"{side}_min_height"]) < 1e-6
        # sliding scales with the legs too (root motion scaled by leg length)
        assert abs(dst[f"{side}_sliding_speed"] - leg * src[f"{side}_sliding_speed"]) < 0.05 * leg
    # bone directions follow the source
    ps, pt = walk.joint_positions(), out.joint_positions()
    k, c = walk.skeleton.index("LeftLeg"), walk.skeleton.index("LeftFoot")
    ds = ps[:, c] - ps[:, k]
    dt = pt[:, c] - pt[:, k]
    cos = np.einsum("fk,fk->f", ds, dt) / np.linalg.norm(ds, axis=1) / np.linalg.norm(dt, axis=1)
    assert cos.min() > 1 - 1e-9


def test_retarget_across_namings_and_rest_poses(shared_data: Path) -> None:
    walk = _walk(shared_data)
    bn = load_motion(need(shared_data / "mocap_bvh/bandai_namco/dataset-1_walk_normal_002.bvh"))
    assert canonical_joints(walk.skeleton)[0] == "cmu"
    assert canonical_joints(bn.skeleton)[0] == "bandai"
    m = auto_map(walk.skeleton, bn.skeleton)
    assert m["UpperLeg_L"] == "LeftUpLeg" and m["Hips"] == "Hips"
    for src, dst in ((walk, bn.skeleton), (bn, walk.skeleton)):
        out = retarget(src, dst)
        fs, ft = foot_report(src), foot_report(out)
        ls, lt = leg_length(src.skeleton), leg_length(dst)
        assert ls is not None and lt is not None
        k = lt / ls
        # both feet reach the ground at the source's (scaled) height, within 3% of the
        # target's leg length, although hips, legs and rest poses differ
        for side in ("left", "right"):
            assert abs(ft[f"{side}_min_height"] - k * fs[f"{side}_min_height"]) < 0.03 * lt


def test_unknown_joint_in_a_map_file(shared_data: Path, tmp_path: Path) -> None:
    walk = _walk(shared_data)
    p = tmp_path / "map.json"
    p.write_text('{\n  "Hips": "Hips",\n  "LeftLeg": "NoSuchJoint"\n}\n')
    with pytest.raises(la.FormatError, match=r"map.json:3: .*NoSuchJoint"):
        retarget(walk, walk.skeleton, p)


def test_cli_skeleton_and_motion(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    clip = need(shared_data / "mocap_bvh/cmu/02_01.bvh")
    assert main(["motion", "info", str(clip), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == 343 and info["channel_orders"] == ["ZYX"]
    assert main(["skeleton", "info", str(clip)]) == 0
    assert "naming          cmu" in capsys.readouterr().out
    target = _stretched(_walk(shared_data).skeleton, 1.2, 1.0)
    save_skeleton(target, tmp_path / "t.json")
    out = tmp_path / "out.bvh"
    assert (
        main(["motion", "retarget", str(clip), "--to", str(tmp_path / "t.json"), "-o", str(out)])
        == 0
    )
    assert "foot" in capsys.readouterr().out
    assert load_motion(out).frames == 343
    assert main(["motion", "info", str(tmp_path / "missing.bvh")]) == 1
