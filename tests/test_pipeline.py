"""The scan-to-rig pipeline: library models, automatic fit, build → bundle →
animate → export, the demo, a textured model and a rigged glTF as control model."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from tests.conftest import need

import layeranim_rs as la
from layeranim_rs.io.pc2 import read_pc2
from layeranim_rs.pipeline.animate import export_animation, parse_frames
from layeranim_rs.pipeline.bundle import Texture, load_bundle, save_bundle
from layeranim_rs.pipeline.fit import fit_template
from layeranim_rs.pipeline.layered import build, from_bundle, to_bundle
from layeranim_rs.pipeline.library import LIBRARY, control_model, demo_subject, template


def _motion(skeleton: la.Skeleton, joint: int, axis: tuple[float, float, float], frames: int = 6):
    """A clip that turns one joint from 0 to 90° about ``axis`` (its rest pose elsewhere)."""
    rest = np.array(skeleton.rest_rotations)
    rot = np.repeat(rest[None], frames, axis=0)
    ax = np.asarray(axis, float) / np.linalg.norm(axis)
    for f in range(frames):
        a = 0.5 * np.radians(90.0) * f / (frames - 1)
        q = np.array([*(np.sin(a) * ax), np.cos(a)])
        r = rest[joint]
        # q ⊗ rest (apply the turn after the rest rotation)
        x1, y1, z1, w1 = q
        x2, y2, z2, w2 = r
        rot[f, joint] = [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ]
    root = np.repeat(skeleton.rest_positions()[skeleton.root][None], frames, axis=0)
    return la.Motion(skeleton, rot, root, 1 / 30)


@pytest.mark.parametrize("kind", sorted(LIBRARY))
def test_library_control_models_are_closed_and_small(kind):
    t = template(kind)
    c = control_model(t, target_faces=1200)
    topo = c.topology()
    assert topo["watertight"] and topo["consistently_oriented"] and topo["components"] == 1
    assert 400 <= c.n_faces <= 1200
    assert c.signed_volume() > 0


def test_fit_places_the_biped_inside_a_scan_of_other_proportions():
    subject, truth = demo_subject()
    fitted, report = fit_template(template("biped"), subject.vertices)
    err = np.linalg.norm(fitted.positions - truth.positions, axis=1)
    # knees and elbows slide along the limb (the fit does not find them along the axis)
    assert err.max() < 0.08, dict(zip(truth.names, err.round(3), strict=True))
    assert np.median(err) < 0.03
    assert sum(1 for s in report.support.values() if s > 0) >= 20
    with pytest.raises(ValueError, match="vertices"):
        fit_template(template("biped"), np.zeros((3, 3)))


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory) -> Path:
    from layeranim_rs.pipeline.demo import run_demo

    out = tmp_path_factory.mktemp("demo")
    lines: list[str] = []
    run_demo(out, log=lines.append)
    assert any(line.startswith("done in") for line in lines)
    return out


@pytest.mark.slow
def test_demo_outputs_open_and_agree_with_the_bindings(demo_out):
    summary = json.loads((demo_out / "demo.json").read_text())
    assert summary["fused"]["components"] == 1 and summary["fused"]["watertight"]
    assert summary["bindings"]["surface_binding"]["fallback"] == 0
    model = from_bundle(load_bundle(demo_out / "model.lam"), "model.lam")
    from layeranim_rs.pipeline.demo import WALK, bundled

    motion = model.prepare_motion(la.load_motion(bundled(WALK), scale="cmu"))
    frames = range(0, motion.frames, 4)
    # PC2 + rest OBJ reproduce the bindings' positions frame by frame
    pc2 = read_pc2(demo_out / "walk.pc2")
    rest = la.load_mesh(demo_out / "walk.obj")
    assert rest.n_vertices == model.highres.n_vertices == pc2.n_points
    np.testing.assert_array_equal(rest.vertices, model.highres.vertices)
    assert pc2.n_samples == len(frames)
    for k, (_f, _c, h) in enumerate(model.animate(motion, frames)):
        np.testing.assert_array_equal(pc2.frames[k], h)
    # the .glb loads with pygltflib, with POSITION bounds that match the data
    pygltflib = pytest.importorskip("pygltflib")
    g = pygltflib.GLTF2().load(str(demo_out / "walk.glb"))
    blob = g.binary_blob()
    pos = g.accessors[g.meshes[0].primitives[0].attributes.POSITION]
    view = g.bufferViews[pos.bufferView]
    start = (view.byteOffset or 0) + (pos.byteOffset or 0)
    data = np.frombuffer(blob, np.float32, pos.count * 3, start).reshape(-1, 3)
    np.testing.assert_allclose(pos.min, data.min(axis=0), rtol=0, atol=1e-6)
    np.testing.assert_allclose(pos.max, data.max(axis=0), rtol=0, atol=1e-6)
    assert len(g.meshes[0].primitives[0].targets) == len(frames)


@pytest.mark.slow
def test_bundle_round_trips_exactly(demo_out, tmp_path):
    b = load_bundle(demo_out / "model.lam")
    model = from_bundle(b, "model.lam")
    again = tmp_path / "again.lam"
    save_bundle(to_bundle(model, b.metadata), again)
    b2 = load_bundle(again)
    assert b2.highres == b.highres and b2.control == b.control
    assert b2.skeleton == b.skeleton
    for k in b.surface_binding:
        np.testing.assert_array_equal(b2.surface_binding[k], b.surface_binding[k])
    for k in b.skeleton_binding:
        np.testing.assert_array_equal(b2.skeleton_binding[k], b.skeleton_binding[k])


def test_mismatched_bundle_is_rejected(tmp_path):
    t = template("chain")
    control = control_model(t, target_faces=600)
    from layeranim_rs.pipeline.layered import template_skeleton

    sk = template_skeleton(t)
    model, _ = build(control, control=control, skeleton=sk)
    bundle = to_bundle(model)
    bundle.skeleton_binding = {k: np.roll(v, 1, axis=0) for k, v in bundle.skeleton_binding.items()}
    path = tmp_path / "bad.lam"
    save_bundle(bundle, path)
    with pytest.raises(la.FormatError, match="skeleton binding"):
        from_bundle(load_bundle(path), str(path))


def test_spot_keeps_its_texture_through_build_animate_export(shared_data, tmp_path):
    spot = shared_data / "spot"
    high = la.load_mesh(need(spot / "spot_triangulated.obj"))
    control = la.load_mesh(need(spot / "spot_control_mesh.obj"))
    tex = Texture("spot_texture.png", need(spot / "spot_texture.png").read_bytes())
    lo, hi = control.bounds()
    # a chain along the cow's long axis (z), inside the body
    c = (lo + hi) / 2
    z = [lo[2] * 0.6 + c[2] * 0.4, c[2], hi[2] * 0.6]
    pts = np.array([[c[0], c[1], zi] for zi in z])
    offsets = np.diff(np.vstack([[0, 0, 0], pts]), axis=0)
    sk = la.Skeleton(["root", "mid", "end"], [-1, 0, 1], offsets)
    model, _ = build(high, control=control, skeleton=sk, texture=tex)
    assert model.surface_binding.report()["fallback"] == 0
    path = tmp_path / "spot.lam"
    save_bundle(to_bundle(model), path)
    back = from_bundle(load_bundle(path), str(path))
    assert back.texture is not None and back.texture.data == tex.data
    np.testing.assert_array_equal(back.highres.uvs, high.uvs)
    motion = _motion(back.skeleton, 1, (1.0, 0.0, 0.0))
    glb = tmp_path / "spot.glb"
    export_animation(back, motion, glb, "glb", progress=False)
    raw = glb.read_bytes()
    json_len = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20 : 20 + json_len])
    assert doc["images"] and doc["images"][0]["mimeType"] == "image/png"
    assert "TEXCOORD_0" in doc["meshes"][0]["primitives"][0]["attributes"]
    objs = export_animation(back, motion, tmp_path / "seq", "obj", parse_frames("0:3", 6))
    assert len(objs) == 3 and (tmp_path / "seq" / "spot_texture.png").exists()


def test_rigged_gltf_is_a_control_model_that_animates_and_exports(shared_data, tmp_path):
    from layeranim_rs.io.gltf import load_skinned_mesh

    path = need(shared_data / "rigged_gltf" / "CesiumMan" / "CesiumMan.glb")
    mesh, sk, joints, weights = load_skinned_mesh(path)
    assert mesh.n_vertices == len(joints) == len(weights) and mesh.uvs is not None
    assert joints.max() < len(sk.names)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-6)
    # the skinned rest mesh lies around the skeleton
    lo, hi = mesh.bounds()
    jp = sk.rest_positions()
    assert (jp >= lo - 0.05).all() and (jp <= hi + 0.05).all()
    model, _ = build(mesh, control=mesh, skeleton=sk, deformer="lbs")
    # turn the joint that moves the most vertices' weights (names are node numbers here)
    joint = int(np.bincount(joints[weights > 0.5], minlength=len(sk.names))[1:].argmax()) + 1
    motion = _motion(sk, joint, (0.0, 0.0, 1.0))
    out = export_animation(model, motion, tmp_path / "cesium.pc2", "pc2", progress=False)
    assert [p.suffix for p in out] == [".pc2", ".obj"]  # the main file first
    pc2 = read_pc2(out[0])
    assert pc2.n_samples == motion.frames and np.isfinite(pc2.frames).all()
    np.testing.assert_allclose(pc2.frames[0], mesh.vertices, atol=1e-5 * mesh.diagonal())
    assert np.abs(pc2.frames[-1] - pc2.frames[0]).max() > 1e-3


def test_parse_frames():
    assert parse_frames(None, 5) == range(5)
    assert parse_frames("1:4", 10) == range(1, 4)
    assert parse_frames("0:10:3", 10) == range(0, 10, 3)
    assert parse_frames("-2:", 10) == range(8, 10)
    for bad in ("a:b", "1:2:3:4", "5:5"):
        with pytest.raises(ValueError, match="frames"):
            parse_frames(bad, 10)


@pytest.mark.slow
def test_view_of_a_bundle_moves_both_layers_with_the_motion(demo_out):
    from layeranim_rs.commands.view import _bundle_session
    from layeranim_rs.pipeline.demo import WALK, bundled

    clip = la.load_motion(bundled(WALK), scale="cmu")
    s = _bundle_session(str(demo_out / "model.lam"), clip, (160, 120))
    layout = s.player.layout()
    assert {m["name"] for m in layout["moving"]} == {"control", "high-res"}
    model = from_bundle(load_bundle(demo_out / "model.lam"), "model.lam")
    motion = model.prepare_motion(clip)
    rec, n = s.player.chunk(40, 1)
    s.player.release()
    assert n == 1
    o = 3 * layout["joints"]
    got = {}
    for m in layout["moving"]:
        got[m["name"]] = rec[o : o + 3 * m["vertices"]].reshape(-1, 3)
        o += 3 * m["vertices"]
    for _f, c, h in model.animate(motion, range(40, 41)):
        np.testing.assert_array_equal(got["control"], c)
        np.testing.assert_array_equal(got["high-res"], h)
    rec0, _ = s.player.chunk(0, 1)
    s.player.release()
    assert not np.array_equal(rec0, rec)
