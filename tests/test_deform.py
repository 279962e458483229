"""Control-model deformers (SPEC §6–§7): the skeleton binding (joint-plane deformer),
LBS and DQS through the Python API; the .mhw reader; the MakeHuman body on a walk."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import need
from layeranim_rs import (
    DualQuaternionSkinning,
    InvalidInputError,
    LinearBlendSkinning,
    Pose,
    Skeleton,
    SkeletonBinding,
    TriMesh,
    segment_colours,
)
from layeranim_rs.benchmarks import deform_quality as dq
from layeranim_rs.io import ply


@pytest.fixture(scope="module")
def cyl() -> tuple[TriMesh, Skeleton, SkeletonBinding]:
    mesh, skel = dq.cylinder()
    return mesh, skel, SkeletonBinding.bind(mesh, skel)


def test_bind_report_and_parameters(cyl):
    mesh, skel, b = cyl
    r = b.report
    assert r["vertices"] == mesh.n_vertices == len(b) == b.n_vertices
    assert r["bracketed"] == mesh.n_vertices and r["clamped"] == 0 and r["occluded"] == 0
    seg = b.segments
    assert seg.shape == (mesh.n_vertices,) and set(np.unique(seg)) == {1, 2}
    y = mesh.vertices[:, 1]
    assert np.all(seg[y < 0.99] == 1) and np.all(seg[y > 1.01] == 2)
    p = b.parameters()
    assert np.all((p["alpha"] >= 0) & (p["alpha"] <= 1))
    ring = mesh.vertices[:, 1] > 0.5
    # straight rest limb: both radii are the cylinder radius
    side = ring & (np.abs(mesh.vertices[:, 1] - 2.0) > 1e-6)
    assert np.allclose(p["rho_prox"][side], dq.R, atol=1e-6)
    assert np.allclose(p["d0"][side], dq.R, atol=1e-6)
    assert b.skeleton == skel


@pytest.mark.parametrize("kind", ["joint-plane", "LBS", "DQS"])
def test_every_deformer_is_exact_at_rest_and_writes_into_a_buffer(cyl, kind):
    mesh, skel, _ = cyl
    d = dq.cylinder_deformers(mesh, skel)[kind]
    out = d.deform(Pose.rest(skel))
    assert out.dtype == np.float32 and out.shape == (mesh.n_vertices, 3)
    assert np.max(np.abs(out - mesh.vertices)) <= 1e-6 * mesh.diagonal()
    pose = dq.chain_pose(70, 40)
    buf = np.zeros((mesh.n_vertices, 3), dtype=np.float32)
    d.deform_into(pose, buf)
    assert np.array_equal(buf, d.deform(pose))
    with pytest.raises(ValueError, match="shape"):
        d.deform_into(pose, np.zeros((3, 3), dtype=np.float32))
    with pytest.raises(TypeError, match="float32"):
        d.deform_into(pose, np.zeros((mesh.n_vertices, 3)))
    with pytest.raises(ValueError, match="C-contiguous"):
        d.deform_into(pose, np.zeros((3, mesh.n_vertices), dtype=np.float32).T)
    with pytest.raises(InvalidInputError, match="joints"):
        d.deform(Pose(np.array([[0, 0, 0, 1.0]] * 2), [0, 0, 0]))


def test_joint_plane_beats_skinning_on_the_cylinder(cyl):
    mesh, skel, _ = cyl
    figs = {
        n: dq.cylinder_figures(d, mesh, skel) for n, d in dq.cylinder_deformers(mesh, skel).items()
    }
    jp, lbs, dqs = figs["joint-plane"], figs["LBS"], figs["DQS"]
    # SPEC §7 and the targets
    assert abs(jp["bend 90° volume"] - 1) <= 0.01 and jp["bend 90° bulge"] <= 1.01
    assert jp["bend 90° edge stretch"] < 2.0
    assert jp["twist 180° volume"] >= 0.99 and jp["twist 180° joint-ring radius"] >= 0.98
    assert abs(jp["twist 90° smallest cross-section"] - 1) < 0.02
    assert jp["twist 90° linearity error (°)"] < 1.0
    # the known artefacts of the skinning methods on the same weights
    assert lbs["bend 90° volume"] < jp["bend 90° volume"]
    assert lbs["twist 180° joint-ring radius"] < 0.1
    assert dqs["bend 90° bulge"] > 1.01
    assert dqs["twist 180° linearity error (°)"] > 30


def test_seamless_across_the_joint_plane(cyl):
    mesh, skel, _ = cyl
    everywhere = ([0, -100, 0], [0, 1, 0])
    lower = SkeletonBinding.bind(mesh, skel, [(*everywhere, ["end"])])
    upper = SkeletonBinding.bind(mesh, skel, [(*everywhere, [1])])
    ring = np.abs(mesh.vertices[:, 1] - 1.0) < 1e-6
    assert np.all(lower.segments[ring] == 1) and np.all(upper.segments[ring] == 2)
    assert lower.report["constrained"] == mesh.n_vertices
    for pose in (dq.chain_pose(90), dq.chain_pose(130, 60), dq.chain_pose(0, 120)):
        a, c = lower.deform(pose), upper.deform(pose)
        assert np.max(np.abs(a[ring] - c[ring])) < 1e-5


def test_bad_input_is_a_clear_error(cyl):
    mesh, skel, _ = cyl
    far = Skeleton(["a", "b"], [-1, 0], np.array([[10.0, 0, 0], [0, 1, 0]]))
    with pytest.raises(InvalidInputError, match="outside the control mesh"):
        SkeletonBinding.bind(mesh, far)
    flat = Skeleton(["a", "b", "c"], [-1, 0, 1], np.zeros((3, 3)))
    with pytest.raises(InvalidInputError, match="non-zero length"):
        SkeletonBinding.bind(mesh, flat)
    with pytest.raises(ValueError, match="no joint named"):
        SkeletonBinding.bind(mesh, skel, [([0, 0, 0], [0, 1, 0], ["nope"])])
    with pytest.raises(InvalidInputError, match="not a segment"):
        SkeletonBinding.bind(mesh, skel, [([0, 0, 0], [0, 1, 0], [0])])
    with pytest.raises(InvalidInputError, match="non-zero"):
        SkeletonBinding.bind(mesh, skel, [([0, 0, 0], [0, 0, 0], [1])])
    with pytest.raises(InvalidInputError, match="unit quaternion"):
        Pose(np.array([[0, 0, 0, 1.0], [0, 0, 0, 2.0], [0, 0, 0, 1.0]]), [0, 0, 0])
    n = mesh.n_vertices
    with pytest.raises(InvalidInputError):
        LinearBlendSkinning(mesh, skel, np.full((n, 1), 7, np.uint32), np.ones((n, 1)))
    with pytest.raises(InvalidInputError, match="finite"):
        LinearBlendSkinning(mesh, skel, np.zeros((n, 1), np.uint32), np.full((n, 1), np.nan))
    with pytest.raises(ValueError, match="same shape"):
        DualQuaternionSkinning(mesh, skel, np.zeros((n, 2), np.uint32), np.ones((n, 1)))
    lbs = LinearBlendSkinning(mesh, skel, np.zeros((n, 1), np.int64), np.zeros((n, 1)))
    assert lbs.report["unweighted"] == n  # counted fallback: bound to the root


def test_given_weights_round_trip(cyl):
    mesh, skel, b = cyl
    auto = LinearBlendSkinning.from_binding(b)
    j, w = auto.weights
    assert j.shape == w.shape and np.allclose(w.sum(1), 1)
    again = DualQuaternionSkinning(mesh, skel, j, w)
    pose = dq.chain_pose(60)
    assert np.allclose(
        again.deform(pose), DualQuaternionSkinning.from_binding(b).deform(pose), atol=1e-6
    )


def test_segment_colouring_ply(cyl, tmp_path):
    mesh, _, b = cyl
    c = segment_colours(b)
    assert c.shape == (mesh.n_vertices, 3) and c.dtype == np.uint8
    seg = b.segments
    assert not np.array_equal(c[seg == 1][0], c[seg == 2][0])
    from layeranim_rs.segments import save_segment_ply

    path = tmp_path / "segments.ply"
    save_segment_ply(b, mesh, path)
    back = ply.load(path)
    assert np.array_equal(back.attributes["color"], c)


def test_mhw_reader(tmp_path):
    from layeranim_rs.io import mhw

    skel = Skeleton(["root", "a", "b"], [-1, 0, 1], np.array([[0, 0, 0], [0, 1, 0], [0, 1, 0.0]]))
    p = tmp_path / "w.mhw"
    p.write_text(json.dumps({"weights": {"a": [[0, 0.5], [2, 1.0]], "b": [[0, 0.5]]}}, indent=1))
    j, w = mhw.load(p, skel, 3)
    assert j.shape == (3, 2)
    assert sorted(zip(j[0], w[0], strict=True)) == [(1, 0.5), (2, 0.5)]
    assert w[1].sum() == 0 and j[2][0] == 1
    # through a vertex map (a group of the base mesh)
    j, w = mhw.load(p, skel, 1, vertex_map=np.array([-1, -1, 0]))
    assert j.shape == (1, 1) and j[0, 0] == 1 and w[0, 0] == 1.0
    p.write_text('{"weights": {\n"a": [[0, 0.5]],\n"zz": [[1, 1.0]]}}')
    with pytest.raises(Exception, match=r"w\.mhw:3.*'zz' is not a joint"):
        mhw.load(p, skel, 3)
    p.write_text('{"weights": {\n"a": [[9, 0.5]]}}')
    with pytest.raises(Exception, match=r"w\.mhw:2.*vertex 9 outside"):
        mhw.load(p, skel, 3)


def _makehuman(shared_data: Path):
    for rel in ("makehuman/base.obj", "makehuman/default_weights.mhw", "mocap_bvh/cmu/02_01.bvh"):
        need(shared_data / rel)
    body, skel, joints, weights = dq.makehuman(shared_data)
    return body, skel, joints, weights, SkeletonBinding.bind(body, skel)


@pytest.mark.slow
def test_makehuman_body_plays_the_walk_without_nan(shared_data: Path):
    body, skel, joints, weights, b = _makehuman(shared_data)
    r = b.report
    assert r["vertices"] == body.n_vertices and r["occluded"] < 0.01 * body.n_vertices
    # the face bones of the rig lie outside the body surface and are never attached
    assert r["outside_segments"] and not set(r["outside_segments"]) & set(b.segments.tolist())
    rest = b.deform(Pose.rest(skel))
    assert np.max(np.abs(rest - body.vertices)) <= 1e-6 * body.diagonal()
    motion = dq.walk(shared_data, skel)
    out = np.empty((body.n_vertices, 3), dtype=np.float32)
    for f in range(motion.frames):
        b.deform_into(motion.pose(f), out)
        assert np.isfinite(out).all(), f"NaN at frame {f}"
    for d in (LinearBlendSkinning(body, skel, joints, weights),):
        d.deform_into(motion.pose(0), out)
        assert np.isfinite(out).all()


def _walk_stretch(shared_data: Path, body, skel, b, step: int = 3) -> float:
    """Largest edge stretch over the walk (every ``step``-th frame); no frame has a NaN."""
    motion = dq.walk(shared_data, skel)
    e = dq.edges(body)
    rest = body.vertices.astype(np.float64)
    out = np.empty((body.n_vertices, 3), dtype=np.float32)
    worst = 1.0
    for f in range(0, motion.frames, step):
        b.deform_into(motion.pose(f), out)
        assert np.isfinite(out).all(), f"NaN at frame {f}"
        worst = max(worst, dq.edge_stretch(rest, out.astype(np.float64), e))
    return worst


@pytest.mark.slow
def test_makehuman_walk_keeps_the_torso_off_the_arms_and_the_seams_closed(shared_data: Path):
    body, skel, joints, weights, b = _makehuman(shared_data)
    torso = dq.torso_vertices(skel, joints, weights)
    assert torso.sum() > 1000
    arm = dq.arm_attached(skel, b)
    assert arm.sum() > 500
    assert not np.any(torso & arm), np.flatnonzero(torso & arm)
    # the seams between segments that share no joint (chest/arm, the two thighs, the
    # face bones) are blended; unblended they tore edges to ~16x over this walk
    r = b.report
    assert r["seam_edges"] > 0 and r["seam_blended"] > 0
    worst = _walk_stretch(shared_data, body, skel, b)
    assert worst < 2.4, worst


@pytest.mark.slow
def test_makehuman_walk_keeps_edges_under_2x(shared_data: Path):
    # the target, every frame: no edge past 2x (measured 1.59, on the inner
    # thigh in the blend zone of the seam between the legs; LBS with the artist's
    # weights reaches ~4.1x, the earlier blend profile 2.08x)
    body, skel, _joints, _weights, b = _makehuman(shared_data)
    worst = _walk_stretch(shared_data, body, skel, b, step=1)
    assert worst < 1.8, worst


@pytest.mark.slow
def test_makehuman_toe_bends_keep_the_foot_hub_together(shared_data: Path):
    # CMU 05_06 bends the toes hard: at the foot's hub of five toe branches the shin's
    # term blended into a foot vertex follows the blend's own weights of the branches
    # (measured 5.23x; 7.94x with the plane-distance branch weights there, LBS ~13x)
    need(shared_data / "mocap_bvh" / "cmu" / "05_06.bvh")
    from layeranim_rs.motion import load_motion
    from layeranim_rs.retarget import retarget

    body, skel, _joints, _weights, b = _makehuman(shared_data)
    motion = retarget(load_motion(shared_data / "mocap_bvh" / "cmu" / "05_06.bvh"), skel)
    e = dq.edges(body)
    rest = body.vertices.astype(np.float64)
    out = np.empty((body.n_vertices, 3), dtype=np.float32)
    worst = 1.0
    for f in range(motion.frames):
        b.deform_into(motion.pose(f), out)
        assert np.isfinite(out).all(), f"NaN at frame {f}"
        worst = max(worst, dq.edge_stretch(rest, out.astype(np.float64), e))
    assert worst < 6.0, worst


def _random_pose(skel, rng: np.random.Generator, max_deg: float) -> Pose:
    """Every non-root joint turned by up to ``max_deg`` about a random axis."""
    rots = np.asarray(Pose.rest(skel).rotations, dtype=np.float64).copy()
    for j in range(len(skel.names)):
        if skel.parents[j] < 0:
            continue
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        a = np.radians(rng.uniform(0, max_deg))
        x1, y1, z1, w1 = rots[j]
        x2, y2, z2 = ax * np.sin(a / 2)
        w2 = np.cos(a / 2)
        rots[j] = [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ]
    return Pose(rots, [0.0, 0.0, 0.0])


def test_rigged_gltf_character_deforms_without_tears(shared_data: Path):
    # another character than MakeHuman: CesiumMan's own skin, random poses
    from layeranim_rs.io.gltf import load_skinned_mesh

    mesh, skel, joints, weights = load_skinned_mesh(
        need(shared_data / "rigged_gltf" / "CesiumMan" / "CesiumMan.glb")
    )
    b = SkeletonBinding.bind(mesh, skel)
    rest = mesh.vertices.astype(np.float64)
    assert np.max(np.abs(b.deform(Pose.rest(skel)) - rest)) <= 1e-6 * mesh.diagonal()
    lbs = LinearBlendSkinning(mesh, skel, joints, weights)
    e = dq.edges(mesh)
    rng = np.random.default_rng(1)
    worst = {"jp": 1.0, "lbs": 1.0}
    for _ in range(20):
        pose = _random_pose(skel, rng, 25.0)
        for name, d in (("jp", b), ("lbs", lbs)):
            out = d.deform(pose).astype(np.float64)
            assert np.isfinite(out).all()
            worst[name] = max(worst[name], dq.edge_stretch(rest, out, e))
    # measured: joint-plane 1.45, LBS with the file's weights 3.81
    assert worst["jp"] < 2.0 and worst["jp"] < worst["lbs"], worst
