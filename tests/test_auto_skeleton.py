"""Automatic skeletons (docs/skeleton.md, "Automatic skeletons") on procedural shapes
with known skeletons, and the control model generated from a scan (issue 19)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import layeranim_rs as la
import shapes
from layeranim_rs.pipeline.autoskel import auto_skeleton, inside

SHAPES = {
    "quadruped": shapes.quadruped_shape,
    "snake": shapes.snake_shape,
    "star5": shapes.star_shape,
    "biped_lying_a_pose": shapes.biped_on_its_side,
}


@pytest.fixture(scope="module", params=sorted(SHAPES))
def case(request):
    mesh, truth = SHAPES[request.param]()
    sk, rep = auto_skeleton(mesh)
    return request.param, mesh, truth, sk, rep


def test_every_joint_lies_inside_the_mesh(case):
    _name, mesh, _truth, sk, rep = case
    w = inside(mesh, sk.rest_positions())
    assert (w > 0.5).all(), dict(zip(sk.names, w, strict=True))
    assert rep.outside == {}


def test_the_branch_count_is_the_truths(case):
    name, _mesh, truth, sk, rep = case
    assert rep.ends == len(truth.ends), (name, rep.summary())
    leaves = [i for i in range(len(sk.names)) if not sk.children(i)]
    # the root may be an end itself only when asked; at the centre it is not a leaf
    assert len(leaves) == len(truth.ends)


def test_ends_and_forks_lie_within_a_tenth_of_their_limb_of_the_truth(case):
    name, _mesh, truth, sk, _rep = case
    pos = sk.rest_positions()
    for e, limb in zip(truth.ends, truth.limb, strict=True):
        d = np.linalg.norm(pos - e, axis=1).min()
        assert d <= 0.1 * limb, (name, e, d, limb)
    forks = pos[[i for i in range(len(sk.names)) if len(sk.children(i)) + (i != sk.root) >= 3]]
    assert len(forks) >= len(truth.forks), name
    for f, limb in zip(truth.forks, truth.fork_limb, strict=True):
        d = np.linalg.norm(forks - f, axis=1).min()
        assert d <= 0.1 * limb, (name, f, d, limb)


def test_the_root_is_at_the_centre_of_mass_or_where_asked():
    mesh, _truth = shapes.star_shape()
    sk, rep = auto_skeleton(mesh)
    com = np.asarray(rep.centre_of_mass)
    assert np.linalg.norm(sk.rest_positions()[sk.root] - com) < 0.1
    sk2, _ = auto_skeleton(mesh, root="+x")
    p = sk2.rest_positions()
    assert sk2.children(sk2.root) and len(sk2.children(sk2.root)) == 1  # an end
    assert p[sk2.root, 0] == pytest.approx(p[:, 0].max())
    with pytest.raises(la.InvalidInputError, match="no end or fork named"):
        auto_skeleton(mesh, root="nose")


def test_joint_count_and_spacing_are_obeyed():
    mesh, _truth = shapes.snake_shape()
    for n in (6, 12, 20):
        sk, _ = auto_skeleton(mesh, joints=n)
        assert abs(len(sk.names) - n) <= 1
    sk, rep = auto_skeleton(mesh, spacing=0.1)
    p = sk.rest_positions()
    bones = [np.linalg.norm(p[i] - p[q]) for i, q in enumerate(sk.parents) if q >= 0]
    assert max(bones) < 0.16 and rep.spacing == 0.1


def test_a_rotated_scan_gives_the_rotated_skeleton():
    mesh, _truth = shapes.star_shape()
    sk, _ = auto_skeleton(mesh)
    r = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    turned = mesh.with_vertices(np.ascontiguousarray(mesh.vertices @ r.T))
    sk2, _ = auto_skeleton(turned)
    a, b = sk.rest_positions() @ r.T, sk2.rest_positions()
    assert len(a) == len(b)
    d = np.linalg.norm(a[:, None] - b[None], axis=2).min(axis=1)
    assert d.max() < 0.03


def test_bad_input_is_refused():
    mesh, _ = shapes.snake_shape()
    with pytest.raises(la.InvalidInputError):
        auto_skeleton(mesh, joints=1)
    with pytest.raises(la.InvalidInputError):
        auto_skeleton(mesh, spacing=-1.0)


def test_skeleton_auto_command_writes_a_loadable_file(tmp_path):
    mesh, _truth = shapes.star_shape()
    src = tmp_path / "star.ply"
    la.save_mesh(mesh, src)
    out = tmp_path / "star.json"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "layeranim_rs",
            "skeleton",
            "auto",
            str(src),
            "-o",
            str(out),
            "--joints",
            "16",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    sk = la.load_skeleton(out)
    assert abs(len(sk.names) - 16) <= 1
    assert json.loads(out.read_text())["format"] == "layeranim.skeleton"


# ------------------------------------------------------------ generated control model


@pytest.fixture(scope="module")
def animal():
    return shapes.quadruped_shape()


@pytest.mark.parametrize("faces", [400, 1500, 3000])
def test_the_generated_control_is_watertight_one_piece_and_has_the_faces_asked(animal, faces):
    from layeranim_rs.pipeline.control import generate_control

    mesh, _ = animal
    c, rep = generate_control(mesh, target_faces=faces)
    t = c.topology()
    assert t["watertight"] and t["components"] == 1 and t["consistently_oriented"]
    assert len(t["non_manifold_edges"]) == 0
    assert abs(c.n_faces - faces) <= 0.05 * faces, rep.summary()
    assert c.signed_volume() > 0  # outward
    if faces >= 1500:
        assert rep.distance_max < 0.03 * mesh.diagonal(), rep.summary()
    else:  # too few faces for the toes: said, with the distance
        far = rep.distance_max > 0.03 * mesh.diagonal()
        assert far == any("lie up to" in w for w in rep.warnings)


def test_a_missed_face_count_is_said_with_its_size(animal):
    from layeranim_rs.pipeline.control import generate_control

    mesh, _ = animal
    # a voxel so coarse the fused surface has fewer faces than asked
    c, rep = generate_control(mesh, target_faces=20000, voxel_size=0.05)
    assert c.n_faces < 20000 * 0.95
    assert any("from the 20000 asked" in w for w in rep.warnings)


def test_build_with_a_skeleton_alone_binds_a_generated_control_exactly_at_rest(animal):
    from layeranim_rs.pipeline.layered import build

    mesh, _ = animal
    sk, _ = auto_skeleton(mesh)
    model, rep = build(mesh, library=None, skeleton=sk, control_faces=1200)
    assert rep.control is not None and rep.control.watertight
    assert abs(model.control.n_faces - 1200) <= 60
    # rest exactness of both bindings (SPEC §6, §2.2)
    rest = model.skeleton_binding.deform(la.Pose.rest(model.skeleton))
    np.testing.assert_allclose(rest, model.control.vertices, atol=1e-5 * mesh.diagonal())
    hi = model.surface_binding.deform(np.ascontiguousarray(model.control.vertices))
    np.testing.assert_allclose(hi, model.highres.vertices, atol=1e-5 * mesh.diagonal())
    assert rep.joints_outside == {}
    # the automatic path gives the same through skeleton="auto"
    model2, rep2 = build(mesh, library=None, skeleton="auto", control_faces=1200)
    assert rep2.auto is not None and model2.skeleton.names == sk.names


def test_build_warns_about_joints_outside_and_a_template_that_does_not_fit(animal):
    from layeranim_rs.pipeline.layered import build

    mesh, _ = animal
    # the animal lies along x: a biped stood up on y does not fit it
    _model, rep = build(mesh, library="biped", control_faces=800)
    assert rep.joints_outside, "a biped in a quadruped must stick out somewhere"
    assert any("outside the scan" in w for w in rep.warnings)
    assert rep.control_distance[1] > 0


def test_a_template_fits_any_up_axis():
    from layeranim_rs.pipeline.fit import detect_forward, fit_template
    from layeranim_rs.pipeline.library import animal, body_mesh, template

    t = animal()  # lies along +x, y up
    mesh = body_mesh(t, spacing=0.015)
    # stand it on z (y → z) and check the fitted quadruped's head is at the front (+x)
    r = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    v = mesh.vertices @ r.T
    assert detect_forward(v, "z", "quadruped") == "x"
    fitted, _ = fit_template(template("quadruped"), v, up="z")
    head = fitted.positions[fitted.index("Head_end")]
    tail = fitted.positions[fitted.index("Tail_end")]
    assert head[0] > tail[0] + 0.5
    assert fitted.positions[fitted.index("LeftHindFoot")][2] < fitted.positions[0][2]
