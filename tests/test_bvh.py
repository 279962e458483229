"""BVH import/export: FK against an independent numpy FK on real clips, round trips,
channel layouts, malformed files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import layeranim_rs as la
from conftest import need
from layeranim_rs.io import bvh
from layeranim_rs.motion import UNITS, load_motion, save_motion


def _axis_matrix(axis: str, deg: np.ndarray) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    m = np.zeros((*a.shape, 3, 3))
    i = "XYZ".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    m[..., i, i] = 1
    m[..., j, j] = c
    m[..., k, k] = c
    m[..., j, k] = -s
    m[..., k, j] = s
    return m


def numpy_fk(data: bvh.BvhData) -> np.ndarray:
    """Independent FK straight from the file's Euler channels with 3×3 matrices."""
    frames = data.values.shape[0]
    nj = len(data.joints)
    pos = np.zeros((frames, nj, 3))
    rot = np.zeros((frames, nj, 3, 3))
    col = 0
    for ji, j in enumerate(data.joints):
        local_t = np.repeat(np.array(j.offset, dtype=float)[None], frames, axis=0)
        local_r = np.repeat(np.eye(3)[None], frames, axis=0)
        for ch in j.channels:
            v = data.values[:, col]
            col += 1
            if ch.endswith("position"):
                local_t[:, "XYZ".index(ch[0])] = v
            else:
                local_r = local_r @ _axis_matrix(ch[0], v)
        if j.parent < 0:
            pos[:, ji] = local_t
            rot[:, ji] = local_r
        else:
            rp = rot[:, j.parent]
            pos[:, ji] = pos[:, j.parent] + np.einsum("fab,fb->fa", rp, local_t)
            rot[:, ji] = rp @ local_r
    return pos


def real_bvh(shared: Path) -> list[Path]:
    files = sorted((shared / "mocap_bvh").glob("*/*.bvh"))
    files += sorted((shared / "makehuman").glob("*.bvh"))
    if not files:
        pytest.skip("no BVH files in the shared data")
    return files


def test_fk_matches_independent_numpy_fk_on_every_real_clip(shared_data: Path) -> None:
    for f in real_bvh(shared_data):
        m = load_motion(f)
        data = bvh.parse(f.read_text(), str(f))
        want = numpy_fk(data)
        got = m.joint_positions()
        size = m.skeleton.size()
        assert got.shape == want.shape
        err = np.abs(got - want).max()
        assert err <= 1e-6 * size, f"{f.name}: {err} vs size {size}"
        assert m.skeleton.names == [j.name for j in data.joints]


def test_real_clip_facts(shared_data: Path) -> None:
    walk = load_motion(need(shared_data / "mocap_bvh/cmu/02_01.bvh"))
    assert walk.frames == 343 and abs(walk.fps - 120) < 0.01
    assert len([n for n in walk.skeleton.names if not n.endswith("_end")]) == 31
    assert walk.channel_orders[0] == "ZYX" and walk.channel_orders[2] == "ZYX"
    assert "LeftToeBase_end" in walk.skeleton.names
    bn = load_motion(need(shared_data / "mocap_bvh/bandai_namco/dataset-1_walk_normal_002.bvh"))
    assert bn.channel_orders[1] == "ZXY" and bn.local_translations is not None
    # the root joint carries the forward travel (Z 0 → ~158 cm)
    hips = bn.joint_positions()[:, bn.skeleton.index("Hips")]
    assert 100 < hips[-1, 2] - hips[0, 2] < 200
    # the scale option converts units
    m = load_motion(shared_data / "mocap_bvh/cmu/02_01.bvh", scale="cmu")
    assert np.allclose(m.joint_positions(), walk.joint_positions() * UNITS["cmu"])


def test_export_import_round_trip(shared_data: Path, tmp_path: Path) -> None:
    for f in real_bvh(shared_data):
        m = load_motion(f)
        out = tmp_path / f.name
        save_motion(m, out)
        m2 = load_motion(out)
        # the root's OFFSET is written as zero (its channels hold where it is)
        assert m2.skeleton.names == m.skeleton.names, f.name
        assert m2.skeleton.parents == m.skeleton.parents
        off, off2 = m.skeleton.rest_offsets, m2.skeleton.rest_offsets
        assert np.array_equal(off2[1:], off[1:]) and not off2[0].any()
        assert m2.channels == m.channels
        d = np.abs(np.einsum("fjk,fjk->fj", m.local_rotations, m2.local_rotations))
        assert np.all(d > 1 - 1e-12), f.name
        assert np.array_equal(m2.root_translations, m.root_translations)
        assert np.abs(m2.joint_positions() - m.joint_positions()).max() <= 1e-9 * m.skeleton.size()
        if m.frames > 1000:
            continue  # the long clip once is enough
        # exporting again reproduces the clip
        out2 = tmp_path / ("again_" + f.name)
        save_motion(m2, out2)
        m3 = load_motion(out2)
        assert np.abs(m3.joint_positions() - m2.joint_positions()).max() <= 1e-9 * m.skeleton.size()


SMALL = """HIERARCHY
ROOT hip
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
  JOINT knee
  {
    OFFSET 0 -2 0
    CHANNELS 3 Xrotation Zrotation Yrotation
    JOINT foot
    {
      OFFSET 0 -2 0
      CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
      End Site
      {
        OFFSET 0 0 1
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
1 2 3 10 20 30 40 50 60 0 -2.5 0 5 6 7
0 0 0 0 0 0 0 0 0 0 -2 0 0 0 0
"""


def test_any_channel_order_crlf_and_position_channels(tmp_path: Path) -> None:
    for eol in ("\n", "\r\n"):
        p = tmp_path / "s.bvh"
        p.write_bytes(SMALL.replace("\n", eol).encode())
        m = load_motion(p)
        assert m.skeleton.names == ["hip", "knee", "foot", "foot_end"]
        assert m.channel_orders == ["YXZ", "XZY", "ZYX", None]
        want = numpy_fk(bvh.parse(SMALL, "s"))
        assert np.abs(m.joint_positions() - want).max() < 1e-12
        # the foot's position channels replace its offset (frame 0: length 2.5)
        assert np.allclose(m.local_translations[0, 2], [0, -2.5, 0])
        save_motion(m, tmp_path / "o.bvh")
        m2 = load_motion(tmp_path / "o.bvh")
        assert np.abs(m2.joint_positions() - m.joint_positions()).max() < 1e-12


BAD = [
    (SMALL.replace("  }\n}\nMOTION", "  }\nMOTION"), "unbalanced"),
    (SMALL.replace("CHANNELS 3 Xrotation", "CHANNELS 4 Xrotation"), "channel"),
    (SMALL.replace("0 0 0 0 0 0 0 0 0 0 -2 0 0 0 0", "0 0 0 0 0 0 0 0 0 0 -2 0 0 0"), "14 values"),
    (SMALL.replace("40 50 60", "40 fifty 60"), "'fifty'"),
    (SMALL.replace("OFFSET 0 -2 0\n    CH", "OFFSET 0 x 0\n    CH"), "'x'"),
    (SMALL.replace("Frames: 2", "Frames: 3"), "only 2"),
    (SMALL.replace("Frames: 2", "Frames: 1"), "more frame lines"),
    (SMALL.replace("Frame Time: 0.04", "Frame Time: abc"), "'abc'"),
    (SMALL.replace("ROOT hip", "ROOT"), "expected"),
    (SMALL[:200], "end of file"),
    ("", "HIERARCHY"),
]


@pytest.mark.parametrize(("text", "needle"), BAD)
def test_malformed_bvh_names_line_and_token(tmp_path: Path, text: str, needle: str) -> None:
    p = tmp_path / "bad.bvh"
    p.write_text(text)
    with pytest.raises(la.FormatError) as e:
        load_motion(p)
    msg = str(e.value)
    assert "bad.bvh:" in msg and needle in msg, msg


def test_names_with_spaces_tabs_and_end_site_names(tmp_path: Path) -> None:
    text = SMALL.replace("JOINT knee", "JOINT left\tknee joint").replace("  ", "\t")
    p = tmp_path / "t.bvh"
    p.write_text(text)
    m = load_motion(p)
    assert m.skeleton.names == ["hip", "left knee joint", "foot", "foot_end"]
    save_motion(m, tmp_path / "o.bvh")
    assert load_motion(tmp_path / "o.bvh").skeleton == m.skeleton


def test_skeleton_only_bvh_and_zero_frames(tmp_path: Path) -> None:
    text = SMALL.split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.1\n"
    p = tmp_path / "z.bvh"
    p.write_text(text)
    m = load_motion(p)
    assert m.frames == 0 and m.joint_positions().shape == (0, 4, 3)
    assert la.load_skeleton(p).names == ["hip", "knee", "foot", "foot_end"]


def test_channels_before_offset_is_accepted(tmp_path: Path) -> None:
    text = SMALL.replace(
        "    OFFSET 0 -2 0\n    CHANNELS 3 Xrotation Zrotation Yrotation",
        "    CHANNELS 3 Xrotation Zrotation Yrotation\n    OFFSET 0 -2 0",
    )
    assert text != SMALL
    p = tmp_path / "c.bvh"
    p.write_text(text)
    a = load_motion(p).joint_positions()
    p.write_text(SMALL)
    assert np.array_equal(a, load_motion(p).joint_positions())
