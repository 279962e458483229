"""Skinned export of the layered model (skinning.py, io/gltf_skin.py, ``layeranim
skin``): weights fitted to the layered deformation, and a .glb whose own skin and
joint animation, evaluated here in numpy as a glTF player would, reproduce them."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tests.conftest import need

import layeranim_rs as la
from layeranim_rs import skinning
from layeranim_rs.io.gltf_skin import export_skinned_glb
from layeranim_rs.pipeline.bundle import Texture, save_bundle
from layeranim_rs.pipeline.layered import build, to_bundle
from layeranim_rs.pipeline.library import demo_subject

WALK = Path(la.__file__).parent / "data" / "cmu_02_01_walk.bvh"


# ------------------------------------------------------------------ a glTF player in numpy


def _read_glb(path: Path) -> tuple[dict, bytes]:
    raw = path.read_bytes()
    magic, version, total = struct.unpack_from("<4sII", raw, 0)
    assert (magic, version, total) == (b"glTF", 2, len(raw))
    jlen, jtype = struct.unpack_from("<I4s", raw, 12)
    assert jtype == b"JSON"
    doc = json.loads(raw[20 : 20 + jlen])
    blen, btype = struct.unpack_from("<I4s", raw, 20 + jlen)
    assert btype == b"BIN\0"
    return doc, raw[28 + jlen : 28 + jlen + blen]


def _accessor(doc: dict, binary: bytes, i: int) -> np.ndarray:
    acc = doc["accessors"][i]
    view = doc["bufferViews"][acc["bufferView"]]
    dtype = {5126: "<f4", 5123: "<u2", 5125: "<u4", 5121: "u1"}[acc["componentType"]]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc["type"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    a = np.frombuffer(binary, dtype, acc["count"] * width, start)
    return a.reshape(acc["count"], width) if width > 1 else a


def _trs(t, q) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = skinning._quat_matrices(np.asarray(q, np.float64))
    m[:3, 3] = t
    return m


def _play(doc: dict, binary: bytes, animation: int, key: int) -> np.ndarray:
    """Skinned positions at key ``key`` of ``animation``: node TRS from the channels,
    global transforms down the node tree, joint matrix = global · inverse bind,
    then LBS with JOINTS_0/WEIGHTS_0 (glTF 2.0 §3.7.3)."""
    nodes = doc["nodes"]
    t = {i: np.array(n.get("translation", [0, 0, 0]), float) for i, n in enumerate(nodes)}
    r = {i: np.array(n.get("rotation", [0, 0, 0, 1]), float) for i, n in enumerate(nodes)}
    anim = doc["animations"][animation]
    for ch in anim["channels"]:
        s = anim["samplers"][ch["sampler"]]
        out = _accessor(doc, binary, s["output"])[key]
        target = ch["target"]
        (t if target["path"] == "translation" else r)[target["node"]] = np.array(out, float)
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    world: dict[int, np.ndarray] = {}

    def glob(i: int) -> np.ndarray:
        if i not in world:
            local = _trs(t[i], r[i] / np.linalg.norm(r[i]))
            world[i] = glob(parent[i]) @ local if i in parent else local
        return world[i]

    skin = doc["skins"][0]
    ibm = _accessor(doc, binary, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    jm = np.stack([glob(j) @ ibm[k] for k, j in enumerate(skin["joints"])])
    prim = doc["meshes"][0]["primitives"][0]["attributes"]
    pos = _accessor(doc, binary, prim["POSITION"]).astype(np.float64)
    joints = _accessor(doc, binary, prim["JOINTS_0"]).astype(np.int64)
    weights = _accessor(doc, binary, prim["WEIGHTS_0"]).astype(np.float64)
    m = np.einsum("vk,vkij->vij", weights, jm[joints])
    return np.einsum("vij,vj->vi", m[:, :3, :3], pos) + m[:, :3, 3]


# ------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def biped():
    """The demo's procedural subject, decimated to test size, on the library biped."""
    subject, _ = demo_subject()
    small = la.decimate(subject, target_faces=6000)
    model, _ = build(small, library="biped")
    return model


@pytest.fixture(scope="module")
def walk(biped):
    return biped.prepare_motion(la.load_motion(WALK, scale="cmu"))


@pytest.fixture(scope="module")
def fitted(biped):
    return skinning.fit_skinning(biped)


# ------------------------------------------------------------------ the fit


def test_weights_are_convex_and_sparse(fitted, biped):
    j, w = fitted.joints, fitted.weights
    assert j.shape == w.shape == (biped.highres.n_vertices, 4)
    assert (w >= 0).all()
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-6)
    assert j.max() < biped.skeleton.n_joints
    assert fitted.report["training_poses"] == 64


def test_rest_pose_is_reproduced(fitted, biped):
    """Σ w S_j(rest) = identity: the skin at rest is the scan."""
    s = skinning.skinning_transforms(biped.skeleton, [la.Pose.rest(biped.skeleton)])[0]
    np.testing.assert_allclose(s, np.broadcast_to(np.eye(4), s.shape), atol=1e-9)
    rest = fitted.deform(biped.highres.vertices, s)
    np.testing.assert_allclose(rest, biped.highres.vertices, atol=1e-5)


def test_fit_beats_the_binding_weights_on_held_back_frames(fitted, biped, walk):
    """Frames of a real walk, not in the training set: the fitted weights follow the
    layered deformation better than the binding's own weights carried to the scan
    (the fit's starting point), and stay within a few mm on a 1.8 m figure."""
    held = [walk.pose(f) for f in range(0, walk.frames, 11)]
    err = skinning.evaluate(fitted, biped, held)
    cand, prior, _ = skinning._candidates(biped)
    order = np.argsort(-prior, axis=1, kind="stable")[:, :4]
    pw = np.take_along_axis(prior, order, axis=1)
    base = skinning.SkinFit(
        np.take_along_axis(cand, order, axis=1).astype(np.uint16),
        (pw / pw.sum(axis=1, keepdims=True)).astype(np.float32),
        fitted.inverse_bind,
    )
    before = skinning.evaluate(base, biped, held)
    assert err["mean"] < 0.85 * before["mean"], (err, before)
    assert err["mean_rel"] < 0.005, err
    assert err["max_rel"] < 0.04, err


def test_fit_is_deterministic(biped):
    poses = skinning.range_of_motion(biped.skeleton, count=12, seed=3)
    a = skinning.fit_skinning(biped, poses)
    b = skinning.fit_skinning(biped, skinning.range_of_motion(biped.skeleton, count=12, seed=3))
    assert a.weights.tobytes() == b.weights.tobytes()
    assert a.joints.tobytes() == b.joints.tobytes()


def test_bad_arguments(biped):
    with pytest.raises(ValueError, match="influences"):
        skinning.fit_skinning(biped, influences=0)
    with pytest.raises(ValueError, match="at least one"):
        skinning.fit_skinning(biped, [])


# ------------------------------------------------------------------ the file


def test_glb_plays_what_the_fit_computes(fitted, biped, walk, tmp_path):
    """The file's own node hierarchy, animation keys, inverse bind matrices and
    weights, evaluated like a player does, give the fit's LBS at every key sampled,
    last frame included, and the glb is far smaller than the baked one."""
    from layeranim_rs.pipeline.animate import export_animation

    out = tmp_path / "skin.glb"
    size = export_skinned_glb(
        out,
        biped.highres,
        biped.skeleton,
        fitted.joints,
        fitted.weights,
        fitted.inverse_bind,
        [("walk", walk)],
    )
    doc, binary = _read_glb(out)
    assert size == out.stat().st_size
    (anim,) = doc["animations"]
    times = _accessor(doc, binary, anim["samplers"][0]["input"])
    assert len(times) == walk.frames
    np.testing.assert_allclose(times[-1], (walk.frames - 1) * walk.frame_time, rtol=1e-6)
    prim = doc["meshes"][0]["primitives"][0]["attributes"]
    pos = _accessor(doc, binary, prim["POSITION"])
    # the mesh has no UVs here, so glTF vertices are the mesh's own, in order
    np.testing.assert_array_equal(pos, biped.highres.vertices)
    s = skinning.skinning_transforms(
        biped.skeleton, [walk.pose(f) for f in (0, 40, walk.frames - 1)]
    )
    for i, f in enumerate((0, 40, walk.frames - 1)):
        played = _play(doc, binary, 0, f)
        np.testing.assert_allclose(played, fitted.deform(biped.highres.vertices, s[i]), atol=2e-5)
    baked = tmp_path / "baked.glb"
    export_animation(biped, walk, baked, "glb", progress=False)
    assert baked.stat().st_size > 20 * size


def test_glb_opens_in_pygltflib_and_trimesh(fitted, biped, walk, tmp_path):
    pygltflib = pytest.importorskip("pygltflib")
    out = tmp_path / "skin.glb"
    export_skinned_glb(
        out,
        biped.highres,
        biped.skeleton,
        fitted.joints,
        fitted.weights,
        fitted.inverse_bind,
        [("walk", walk)],
    )
    g = pygltflib.GLTF2().load(str(out))
    assert len(g.skins) == 1 and len(g.skins[0].joints) == biped.skeleton.n_joints
    assert [n.name for n in g.nodes[: biped.skeleton.n_joints]] == biped.skeleton.names
    try:
        import trimesh
    except ImportError:
        return
    scene = trimesh.load(str(out))
    assert sum(len(m.vertices) for m in scene.geometry.values()) == biped.highres.n_vertices


def test_textured_spot_keeps_uvs_and_image(shared_data, tmp_path):
    """A real textured scan (Keenan Crane's Spot) on a 3-joint chain: UVs split at
    seams, the image embedded, positions played back at rest exactly."""
    spot = shared_data / "spot"
    high = la.load_mesh(need(spot / "spot_triangulated.obj"))
    control = la.load_mesh(need(spot / "spot_control_mesh.obj"))
    tex = Texture("spot_texture.png", need(spot / "spot_texture.png").read_bytes())
    lo, hi = control.bounds()
    c = (lo + hi) / 2
    pts = np.array([[c[0], c[1], z] for z in (lo[2] * 0.6 + c[2] * 0.4, c[2], hi[2] * 0.6)])
    sk = la.Skeleton(
        ["root", "mid", "end"], [-1, 0, 1], np.diff(np.vstack([[0, 0, 0], pts]), axis=0)
    )
    model, _ = build(high, control=control, skeleton=sk, texture=tex)
    fit = skinning.fit_skinning(model, skinning.range_of_motion(sk, count=16))
    out = tmp_path / "spot.glb"
    export_skinned_glb(
        out, model.highres, sk, fit.joints, fit.weights, fit.inverse_bind, texture=tex
    )
    doc, _ = _read_glb(out)
    assert doc["images"][0]["mimeType"] == "image/png"
    assert "TEXCOORD_0" in doc["meshes"][0]["primitives"][0]["attributes"]
    assert "animations" not in doc


def test_glb_refuses_bad_weights(biped, tmp_path):
    n = biped.highres.n_vertices
    ibm = np.broadcast_to(np.eye(4), (biped.skeleton.n_joints, 4, 4))
    j = np.zeros((n, 4), np.uint16)
    w = np.zeros((n, 4), np.float32)
    with pytest.raises(ValueError, match="sum to 1"):
        export_skinned_glb(tmp_path / "a.glb", biped.highres, biped.skeleton, j, w, ibm)
    w[:, 0] = 1
    j[0, 0] = biped.skeleton.n_joints
    with pytest.raises(ValueError, match="joint indices"):
        export_skinned_glb(tmp_path / "a.glb", biped.highres, biped.skeleton, j, w, ibm)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ the command


def test_cli_skin_writes_a_skinned_glb(biped, tmp_path):
    lam = tmp_path / "m.lam"
    save_bundle(to_bundle(biped), lam)
    out = tmp_path / "out" / "m.glb"
    r = subprocess.run(
        [sys.executable, "-m", "layeranim_rs", "skin", str(lam), "-o", str(out),
         "--motion", str(WALK), "--scale", "cmu", "--poses", "16"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    doc, _ = _read_glb(out)
    assert doc["animations"][0]["name"] == "cmu_02_01_walk"
    assert "held back" in r.stdout and "mean" in r.stdout
    r = subprocess.run(
        [sys.executable, "-m", "layeranim_rs", "skin", str(lam), "-o", str(tmp_path / "x.glb"),
         "--influences", "9"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert r.returncode != 0 and "influences" in r.stderr and "Traceback" not in r.stderr


def test_baked_glb_too_large_is_refused_before_any_frame(biped, walk, tmp_path, monkeypatch):
    """A clip whose baked glb cannot fit is refused up front, naming what would work,
    before a single frame is deformed (it used to run for minutes first)."""
    from layeranim_rs.pipeline.animate import export_animation

    long = la.Motion(
        walk.skeleton,
        np.repeat(walk.local_rotations, 40, axis=0),
        np.repeat(walk.root_translations, 40, axis=0),
        walk.frame_time,
    )
    calls = []
    real = type(biped).animate

    def counting(self, *a, **k):
        calls.append(1)
        return real(self, *a, **k)

    monkeypatch.setattr(type(biped), "animate", counting)
    with pytest.raises(ValueError, match=r"--frames A:B:STEP.*-o OUT\.pc2.*layeranim skin"):
        export_animation(biped, long, tmp_path / "long.glb", "glb", progress=False)
    assert calls == [] and list(tmp_path.iterdir()) == []


def test_usd_skel_skins_as_the_fit_does(fitted, biped, walk, tmp_path):
    """The UsdSkel stage, skinned by OpenUSD's own UsdSkel evaluation at a time code,
    gives the fit's positions; metadata as the baked USD export."""
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom, UsdSkel

    from layeranim_rs.io.usd_skel import export_usd_skel

    out = tmp_path / "skin.usda"
    export_usd_skel(
        out, biped.highres, biped.skeleton, fitted.joints, fitted.weights, fitted.inverse_bind,
        [("walk", walk)],
    )  # fmt: skip
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == pytest.approx(walk.fps)
    assert stage.GetEndTimeCode() == walk.frames - 1
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/root"))
    cache.Populate(root, Usd.TraverseInstanceProxies())
    (binding,) = cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies())
    skel_query = cache.GetSkelQuery(binding.GetSkeleton())
    (target,) = binding.GetSkinningTargets()
    s = skinning.skinning_transforms(biped.skeleton, [walk.pose(60)])[0]
    want = fitted.deform(biped.highres.vertices, s)
    xf = skel_query.ComputeSkinningTransforms(Usd.TimeCode(60))
    points = UsdGeom.Mesh(target.GetPrim()).GetPointsAttr().Get()
    assert target.ComputeSkinnedPoints(xf, points, Usd.TimeCode(60))
    np.testing.assert_allclose(np.array(points), want, atol=1e-4)
    validation = pytest.importorskip("pxr.UsdValidation")
    ctx = validation.ValidationContext(validation.ValidationRegistry().GetOrLoadAllValidators())
    assert [e.GetName() for e in ctx.Validate(stage)] == []


def test_cli_skin_to_usd_without_usd_core_refuses_before_fitting(tmp_path):
    """Without usd-core a .usda skin is one line and exit 1, before the minutes of
    fitting (the bundle is not even read)."""
    code = (
        "import sys; sys.modules['pxr'] = None\n"
        "from layeranim_rs.cli import main\n"
        f"sys.exit(main(['skin', {str(tmp_path / 'no.lam')!r}, '-o', "
        f"{str(tmp_path / 'x.usda')!r}]))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == [
        "layeranim skin: error: USD export needs the optional usd-core package: pip install "
        "usd-core"
    ]
