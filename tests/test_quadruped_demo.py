"""``layeranim demo --subject quadruped`` (issue 19): a procedural animal scanned,
fused, given an automatic skeleton and a generated control model, walked by a
key-framed trot; the walk stays whole and the outputs open."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import layeranim_rs as la


@pytest.fixture(scope="module")
def quad_out(tmp_path_factory) -> Path:
    from layeranim_rs.pipeline.demo import run_quadruped_demo

    out = tmp_path_factory.mktemp("quad")
    run_quadruped_demo(out, log=lambda _m: None)
    return out


def test_the_trot_stays_whole(quad_out):
    s = json.loads((quad_out / "demo.json").read_text())
    assert s["nan"] is False
    assert s["worst_edge_stretch"] <= 2.0
    assert s["warnings"] == []


def test_the_outputs_open_and_agree(quad_out):
    from layeranim_rs.io.pc2 import read_pc2
    from layeranim_rs.pipeline.bundle import load_bundle
    from layeranim_rs.pipeline.layered import from_bundle

    model = from_bundle(load_bundle(quad_out / "model.lam"), "model.lam")
    t = model.control.topology()
    assert t["watertight"] and t["components"] == 1
    motion = la.load_motion(quad_out / "trot.json")
    assert motion.skeleton.names == model.skeleton.names
    pc2 = read_pc2(quad_out / "trot.pc2")
    assert pc2.n_points == model.highres.n_vertices
    last = motion.frames - 1
    for f, _c, h in model.animate(motion, range(last, last + 1)):
        np.testing.assert_allclose(pc2.frames[f], h, atol=1e-6)
    # it walks: the root moves forward, the feet swing
    root = np.array([motion.pose(f).root_translation for f in range(motion.frames)])
    assert root[-1, 0] - root[0, 0] > 0.2
    for png in ("trot.png", "mapping.png", "control.png"):
        assert (quad_out / png).stat().st_size > 10_000


def test_a_walk_needs_four_feet():
    from layeranim_rs.pipeline.demo import walk_keyframes

    sk = la.Skeleton(["a", "b", "c"], [-1, 0, 1], np.array([[0, 0, 0], [0, 1, 0], [0, 1, 0.0]]))
    with pytest.raises(ValueError, match="four feet"):
        walk_keyframes(sk)
