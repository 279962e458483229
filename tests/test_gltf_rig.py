"""Rigged glTF through the registry and the CLI (io/gltf.py): a character's mesh at
rest with its rigid parts, its animations as motion, ``build``/``animate``/``motion``
on ``.glb``/``.gltf`` files. The oracle everywhere is a direct numpy evaluation of the
glTF node hierarchy written here from the glTF 2.0 spec, not the reader's code."""

from __future__ import annotations

import base64
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import layeranim_rs as la
from conftest import need
from layeranim_rs.cli import main
from layeranim_rs.io import gltf
from layeranim_rs.io.notes import FormatWarning

# ------------------------------------------------------------------ the oracle


def quat_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 1 - 1e-12:
        q = a + s * (b - a)
        return q / np.linalg.norm(q)
    th = np.arccos(d)
    return (np.sin((1 - s) * th) * a + np.sin(s * th) * b) / np.sin(th)


class Oracle:
    """Reads the JSON and buffers itself, evaluates samplers and world matrices."""

    def __init__(self, path: Path) -> None:
        raw = path.read_bytes()
        self.bin = b""
        if raw[:4] == b"glTF":
            n = int.from_bytes(raw[12:16], "little")
            self.doc = json.loads(raw[20 : 20 + n])
            m = int.from_bytes(raw[20 + n : 24 + n], "little")
            self.bin = raw[28 + n : 28 + n + m]
        else:
            self.doc = json.loads(raw.decode("utf-8-sig"))
        self.path = path

    def buffer(self, i: int) -> bytes:
        b = self.doc["buffers"][i]
        uri = b.get("uri")
        if uri is None:
            return self.bin
        if uri.startswith("data:"):
            return base64.b64decode(uri.split(",", 1)[1])
        return (self.path.parent / uri).read_bytes()

    def accessor(self, i: int) -> np.ndarray:
        a = self.doc["accessors"][i]
        dt = {5126: "<f4", 5123: "<u2", 5125: "<u4", 5121: "u1"}[a["componentType"]]
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[a["type"]]
        bv = self.doc["bufferViews"][a["bufferView"]]
        data = self.buffer(bv["buffer"])
        off = bv.get("byteOffset", 0) + a.get("byteOffset", 0)
        item = np.dtype(dt).itemsize * width
        stride = bv.get("byteStride") or item
        rows = [
            np.frombuffer(data, dt, width, off + k * stride).astype(float)
            for k in range(a["count"])
        ]
        return np.array(rows).reshape(a["count"], width)

    def value(self, sampler: dict[str, Any], path: str, t: float) -> np.ndarray:
        times = self.accessor(sampler["input"])[:, 0]
        out = self.accessor(sampler["output"])
        interp = sampler.get("interpolation", "LINEAR")
        if interp == "CUBICSPLINE":
            out = out.reshape(len(times), 3, -1)
        if t <= times[0]:
            return out[0, 1] if interp == "CUBICSPLINE" else out[0]
        if t >= times[-1]:
            return out[-1, 1] if interp == "CUBICSPLINE" else out[-1]
        k = int(np.searchsorted(times, t, side="right") - 1)
        td = times[k + 1] - times[k]
        s = (t - times[k]) / td
        if interp == "STEP":
            return out[k]
        if interp == "LINEAR":
            if path == "rotation":
                return slerp(out[k], out[k + 1], s)
            return out[k] + s * (out[k + 1] - out[k])
        p0, m0 = out[k, 1], td * out[k, 2]
        p1, m1 = out[k + 1, 1], td * out[k + 1, 0]
        v = (
            (2 * s**3 - 3 * s**2 + 1) * p0
            + (s**3 - 2 * s**2 + s) * m0
            + (-2 * s**3 + 3 * s**2) * p1
            + (s**3 - s**2) * m1
        )
        return v / np.linalg.norm(v) if path == "rotation" else v

    def world(self, t: float | None, animation: int = 0) -> list[np.ndarray]:
        nodes = self.doc["nodes"]
        trs: list[dict[str, np.ndarray]] = [{} for _ in nodes]
        if t is not None:
            a = self.doc["animations"][animation]
            for ch in a["channels"]:
                tg = ch["target"]
                trs[tg["node"]][tg["path"]] = self.value(
                    a["samplers"][ch["sampler"]], tg["path"], t
                )
        local = []
        for i, n in enumerate(nodes):
            if "matrix" in n:
                local.append(np.array(n["matrix"], float).reshape(4, 4).T)
                continue
            m = np.eye(4)
            r = trs[i].get("rotation", n.get("rotation", [0, 0, 0, 1]))
            s = trs[i].get("scale", n.get("scale", [1, 1, 1]))
            m[:3, :3] = quat_matrix(np.asarray(r)) @ np.diag(s)
            m[:3, 3] = trs[i].get("translation", n.get("translation", [0, 0, 0]))
            local.append(m)
        parent = [-1] * len(nodes)
        for i, n in enumerate(nodes):
            for c in n.get("children", []):
                parent[c] = i
        out: list[np.ndarray] = []
        for i in range(len(nodes)):
            m, p = local[i], parent[i]
            while p >= 0:
                m = local[p] @ m
                p = parent[p]
            out.append(m)
        return out

    def skinned(self, t: float | None, animation: int = 0) -> np.ndarray:
        """Every skinned vertex, then every rigid part below a joint, posed at ``t``."""
        w = self.world(t, animation)
        sk = self.doc["skins"][0]
        joints = sk["joints"]
        ibm = self.accessor(sk["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
        mats = np.array([w[j] for j in joints]) @ ibm
        out = []
        for n in self.doc["nodes"]:
            if n.get("skin") == 0:
                for prim in self.doc["meshes"][n["mesh"]]["primitives"]:
                    at = prim["attributes"]
                    v = self.accessor(at["POSITION"])
                    j = self.accessor(at["JOINTS_0"]).astype(int)
                    wt = self.accessor(at["WEIGHTS_0"])
                    wt /= wt.sum(1, keepdims=True)
                    vh = np.c_[v, np.ones(len(v))]
                    out.append(np.einsum("nk,nkab,nb->na", wt, mats[j], vh)[:, :3])
        parent = {c: i for i, n in enumerate(self.doc["nodes"]) for c in n.get("children", [])}
        for i, n in enumerate(self.doc["nodes"]):
            if "mesh" in n and "skin" not in n:
                a = i
                while a in parent and a not in joints:
                    a = parent[a]
                if a not in joints:
                    continue
                for prim in self.doc["meshes"][n["mesh"]]["primitives"]:
                    v = self.accessor(prim["attributes"]["POSITION"])
                    out.append(v @ w[i][:3, :3].T + w[i][:3, 3])
        return np.concatenate(out)


def joint_world(o: Oracle, t: float | None, animation: int = 0) -> np.ndarray:
    w = o.world(t, animation)
    return np.array([w[j][:3, 3] for j in o.doc["skins"][0]["joints"]])


# ------------------------------------------------------------ a synthetic rig


class Writer:
    """A tiny glTF writer (one embedded buffer) for synthetic rigs."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.doc: dict[str, Any] = {
            "asset": {"version": "2.0"},
            "bufferViews": [],
            "accessors": [],
            "nodes": [],
            "meshes": [],
        }

    def acc(self, a: Any, kind: str, comp: int = 5126) -> int:
        arr = np.ascontiguousarray(a, {5126: "<f4", 5123: "<u2", 5122: "<i2"}[comp])
        while len(self.buf) % 4:
            self.buf.append(0)
        self.doc["bufferViews"].append(
            {"buffer": 0, "byteOffset": len(self.buf), "byteLength": arr.nbytes}
        )
        self.buf += arr.tobytes()
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[kind]
        acc: dict[str, Any] = {
            "bufferView": len(self.doc["bufferViews"]) - 1,
            "componentType": comp,
            "count": arr.size // width,
            "type": kind,
        }
        if kind == "SCALAR" and comp == 5126:
            acc["min"], acc["max"] = [float(arr.min())], [float(arr.max())]
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def node(self, **n: Any) -> int:
        self.doc["nodes"].append(n)
        return len(self.doc["nodes"]) - 1

    def box(self, center: Any, half: Any, skin_joint: int | None = None) -> int:
        c, h = np.asarray(center, float), np.asarray(half, float)
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        v = c + corners * h
        quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
        f = [[a, b, c_] for a, b, c_, d in quads] + [[a, c_, d] for a, b, c_, d in quads]
        attrs = {"POSITION": self.acc(v, "VEC3")}
        if skin_joint is not None:
            attrs["JOINTS_0"] = self.acc(np.tile([skin_joint, 0, 0, 0], (8, 1)), "VEC4", 5123)
            attrs["WEIGHTS_0"] = self.acc(np.tile([1.0, 0, 0, 0], (8, 1)), "VEC4")
        ind = self.acc(np.array(f).ravel(), "SCALAR", 5123)
        self.doc["meshes"].append({"primitives": [{"attributes": attrs, "indices": ind}]})
        return len(self.doc["meshes"]) - 1

    def load(self, path: Path) -> None:
        """Continue from a file this writer saved."""
        self.doc = json.loads(path.read_text())
        self.buf = bytearray(base64.b64decode(self.doc.pop("buffers")[0]["uri"].split(",")[1]))

    def save(self, path: Path) -> Path:
        uri = "data:application/octet-stream;base64," + base64.b64encode(self.buf).decode()
        self.doc["buffers"] = [{"byteLength": len(self.buf), "uri": uri}]
        path.write_text(json.dumps(self.doc))
        return path


def rig(path: Path, s: float) -> Path:
    """A figure in metres (Z-up, like a Blender export) under an armature node scaled by
    ``s`` and turned Y-up, geometry in armature units (1/s m). Only the pelvis is skinned;
    torso, head and leg are rigid meshes: on a joint node, below a joint with its own
    scale, below a joint. A loose prop hangs below nothing. Two animations: 'stride'
    (STEP leg, CUBICSPLINE spine, LINEAR hips translation, a scale on the spine) and
    'wave' (rotations only)."""
    u = 1.0 / s
    w = Writer()
    w.node(name="Armature", scale=[s, s, s], rotation=[-np.sqrt(0.5), 0, 0, np.sqrt(0.5)])
    hips = w.node(name="hips", translation=[0, 0, 1.0 * u])
    spine = w.node(
        name="spine",
        translation=[0, 0, 0.3 * u],
        mesh=w.box([0, 0, 0.2 * u], [0.15 * u, 0.1 * u, 0.25 * u]),
    )
    head = w.node(name="head", translation=[0, 0, 0.4 * u])
    leg = w.node(name="leg", translation=[0.08 * u, 0, -0.1 * u])
    shin = w.node(name="shin", translation=[0, 0, -0.45 * u])
    pelvis_mesh = w.box([0, 0, 1.0 * u], [0.15 * u, 0.1 * u, 0.12 * u], skin_joint=0)
    body = w.node(name="pelvis", mesh=pelvis_mesh, skin=0)
    head_part = w.node(
        name="helmet",
        translation=[0, 0, 0.15 * u],
        scale=[2, 2, 2],
        mesh=w.box([0, 0, 0], [0.05 * u] * 3),
    )
    leg_part = w.node(name="thigh", mesh=w.box([0, 0, -0.25 * u], [0.06 * u, 0.06 * u, 0.3 * u]))
    prop = w.node(name="floor", mesh=w.box([0, 0, 0], [1, 1, 0.01]))
    nodes = w.doc["nodes"]
    nodes[0]["children"] = [hips, body]
    nodes[hips]["children"] = [spine, leg]
    nodes[spine]["children"] = [head]
    nodes[head]["children"] = [head_part]
    nodes[leg]["children"] = [shin, leg_part]
    joints = [hips, spine, head, leg, shin]
    # bind matrices: joint world at rest, inverted, times the mesh node's (the armature)
    rest = Oracle.__new__(Oracle)
    rest.doc = w.doc
    world = rest.world(None)
    ibm = np.array([np.linalg.inv(world[j]) @ world[0] for j in joints])
    w.doc["skins"] = [
        {"joints": joints, "inverseBindMatrices": w.acc(ibm.transpose(0, 2, 1), "MAT4")}
    ]
    w.doc["scenes"] = [{"nodes": [0, prop]}]

    def rot(axis: int, deg: np.ndarray) -> np.ndarray:
        q = np.zeros((len(deg), 4))
        q[:, axis] = np.sin(np.radians(deg) / 2)
        q[:, 3] = np.cos(np.radians(deg) / 2)
        return q

    t = w.acc([0.25, 0.5, 1.0, 1.5], "SCALAR")
    cubic = np.stack(
        [
            rot(1, np.array([0.0, 20, -30, 10])) * 0.3,
            rot(1, np.array([0.0, 20, -30, 10])),
            rot(1, np.array([0.0, 20, -30, 10])) * -0.2,
        ],
        axis=1,
    )
    samplers = [
        {
            "input": t,
            "output": w.acc(rot(0, np.array([0.0, 40, -40, 10])), "VEC4"),
            "interpolation": "STEP",
        },
        {"input": t, "output": w.acc(cubic.reshape(-1, 4), "VEC4"), "interpolation": "CUBICSPLINE"},
        {
            "input": t,
            "output": w.acc(
                np.array([[0, 0, 1], [0, 0.1, 1.05], [0.2, 0.3, 1], [0.3, 0.3, 0.95]]) * u, "VEC3"
            ),
        },
        {
            "input": t,
            "output": w.acc([[1, 1, 1], [1.5, 1.5, 1.5], [1, 1, 1], [0.8, 0.8, 0.8]], "VEC3"),
        },
    ]
    stride = {
        "name": "stride",
        "samplers": samplers,
        "channels": [
            {"sampler": 0, "target": {"node": leg, "path": "rotation"}},
            {"sampler": 1, "target": {"node": spine, "path": "rotation"}},
            {"sampler": 2, "target": {"node": hips, "path": "translation"}},
            {"sampler": 3, "target": {"node": spine, "path": "scale"}},
        ],
    }
    t2 = w.acc([0.0, 1.0], "SCALAR")
    wave = {
        "name": "wave",
        "samplers": [
            {"input": t2, "output": w.acc(rot(2, np.array([0.0, 60])), "VEC4")},
            {"input": t2, "output": w.acc(rot(0, np.array([0.0, -50])), "VEC4")},
        ],
        "channels": [
            {"sampler": 0, "target": {"node": spine, "path": "rotation"}},
            {"sampler": 1, "target": {"node": leg, "path": "rotation"}},
        ],
    }
    w.doc["animations"] = [stride, wave]
    return w.save(path)


def winding(mesh: la.TriMesh, p: np.ndarray) -> float:
    """Generalised winding number of point ``p`` (1 inside a closed outward mesh)."""
    tri = mesh.vertices.astype(float)[mesh.faces.astype(int)] - p
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    la_, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = la_ * lb * lc + (a * b).sum(1) * lc + (b * c).sum(1) * la_ + (c * a).sum(1) * lb
    return float(np.arctan2(num, den).sum() / (2 * np.pi))


# ------------------------------------------------------------------- tests


@pytest.mark.parametrize("s", [100.0, 0.01])
def test_rigid_parts_and_armature_scale(tmp_path: Path, s: float) -> None:
    path = rig(tmp_path / "rig.gltf", s)
    with pytest.warns(FormatWarning, match="floor"):
        mesh, skel, joints, weights = gltf.load_skinned_mesh(path)
    o = Oracle(path)
    # every part: the skinned pelvis and the three rigid parts, none of the loose prop
    assert mesh.n_vertices == 4 * 8 and mesh.n_faces == 4 * 12
    np.testing.assert_allclose(mesh.vertices, o.skinned(None), atol=1e-6)
    # the figure is 1.6 m tall (thigh bottom 0.35 m, helmet top 1.95 m) at any armature scale
    assert abs(np.ptp(mesh.vertices[:, 1]) - 1.6) < 1e-5
    rest = skel.fk(la.Pose(skel.rest_rotations, skel.rest_offsets[skel.root]))[0]
    np.testing.assert_allclose(rest, joint_world(o, None), atol=1e-9)
    for name, p in zip(skel.names, rest, strict=True):
        assert winding(mesh, p) > 0.5, f"joint {name} at {p} is outside the mesh"
    # rigid parts carry one joint each: the torso the spine, the helmet the head
    names = list(skel.names)
    first = {k * 8: names[joints[k * 8, 0]] for k in range(4)}
    assert first == {0: "hips", 8: "spine", 16: "head", 24: "leg"}
    assert (weights[:, 0] == 1).all()


@pytest.mark.parametrize("s", [100.0, 0.01])
def test_rig_animations_match_the_node_hierarchy(tmp_path: Path, s: float) -> None:
    path = rig(tmp_path / "rig.gltf", s)
    o = Oracle(path)
    assert [a["name"] for a in gltf.animations(path)] == ["stride", "wave"]
    for anim, name in ((0, "stride"), (1, 1), (1, "1")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FormatWarning)
            m = la.load_motion(path, animation=name, fps=24)
        start = gltf.animations(path)[anim]["start"]
        pos = m.joint_positions()
        size = m.skeleton.size()
        for k in range(m.frames):
            t = start + k / 24
            err = np.abs(pos[k] - joint_world(o, t, anim)).max()
            # 1e-8: the core's slerp (glam) takes an approximate arccos
            assert err < 1e-8 * size, (name, k, t, err)
    # the stride's spine scale moves the head: offsets follow (local translations)
    stride = la.load_motion(path, animation="stride")
    assert stride.local_translations is not None
    wave = la.load_motion(path, animation="wave")
    assert wave.local_translations is None


def test_rig_rigid_parts_follow_their_joints(tmp_path: Path) -> None:
    path = rig(tmp_path / "rig.gltf", 100.0)
    o = Oracle(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        mesh, skel, joints, weights = gltf.load_skinned_mesh(path)
        m = la.load_motion(path, animation="wave", fps=10)
    lbs = la.LinearBlendSkinning(mesh, skel, joints, weights)
    for k in range(m.frames):
        np.testing.assert_allclose(lbs.deform(m.pose(k)), o.skinned(k / 10, 1), atol=2e-6)


def test_cesiumman_animation_matches_the_node_hierarchy(shared_data: Path) -> None:
    for path in (
        need(shared_data / "rigged_gltf/CesiumMan/CesiumMan.glb"),
        need(shared_data / "rigged_gltf/CesiumMan/CesiumMan.gltf"),
        need(shared_data / "rigged_gltf/RiggedSimple/RiggedSimple.glb"),
        need(shared_data / "rigged_gltf/SimpleSkin/SimpleSkin.gltf"),
    ):
        o = Oracle(path)
        m = la.load_motion(path, fps=25)
        (info,) = gltf.animations(path)
        assert m.frames == int(np.floor((info["end"] - info["start"]) * 25 + 1e-9)) + 1
        pos = m.joint_positions()
        shift = len(m.skeleton) - len(o.doc["skins"][0]["joints"])
        size = m.skeleton.size()
        for k in range(0, m.frames, 3):
            want = joint_world(o, info["start"] + k / 25)
            err = np.abs(pos[k, shift:] - want).max()
            # 1e-6: the files' float32 matrices are orthogonal to ~1e-7 only, and a
            # skeleton's rotations are exact rotations
            assert err < 1e-6 * max(size, 1.0), (path.name, k, err)
        # the file's own skin weights on our skeleton give the file's own skinning
        mesh, skel, joints, weights = gltf.load_skinned_mesh(path)
        lbs = la.LinearBlendSkinning(mesh, skel, joints, weights)
        for k in (0, m.frames // 2, m.frames - 1):
            got = lbs.deform(m.pose(k))
            want = o.skinned(info["start"] + k / 25)
            assert np.abs(got - want).max() < 1e-5 * max(size, 1.0), (path.name, k)


def test_cesiumman_build_animate_export_by_the_cli(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    glb = need(shared_data / "rigged_gltf/CesiumMan/CesiumMan.glb")
    lam = tmp_path / "cesium.lam"
    assert main(["build", str(glb), "-o", str(lam)]) == 0
    out = capsys.readouterr().out
    assert "joints_outside               []" in out
    assert main(["motion", "info", str(glb)]) == 0
    assert "animation 0     (unnamed): 57 channels, 0–2 s" in capsys.readouterr().out
    out_glb = tmp_path / "walk.glb"
    assert main(["animate", str(lam), str(glb), "--animation", "0", "-o", str(out_glb)]) == 0
    assert "61 frames" in capsys.readouterr().out
    from pygltflib import GLTF2

    doc = GLTF2().load(str(out_glb))
    assert len(doc.meshes[0].primitives[0].targets) == 61
    # the character's own texture (in the GLB's binary chunk) travels to the export
    assert len(doc.images) == 1 and doc.images[0].mimeType == "image/jpeg"
    # the bundle's skeleton follows the file's joints exactly, and the joint-plane
    # deformed mesh follows the file's own skinning (another deformer: within 2-3 cm
    # median, 10 cm at 95% on a 1.5 m figure; measured 0.7-2.1 cm and 4-8.5 cm)
    from layeranim_rs.io.bundle import load_bundle
    from layeranim_rs.pipeline.layered import from_bundle

    bundle = load_bundle(lam)
    assert bundle.texture is not None and bundle.texture.data == gltf.texture(glb).data
    assert bundle.texture.data[:3] == b"\xff\xd8\xff"
    model = from_bundle(bundle, str(lam))
    motion = model.prepare_motion(la.load_motion(glb))
    o = Oracle(glb)
    frames = [0, 20, 40, 60]
    for f, _c, h in model.animate(motion, range(0, 61, 20)):
        joints = model.skeleton.fk(motion.pose(f))[0]
        np.testing.assert_allclose(joints, joint_world(o, f / 30), atol=1e-6)
        d = np.linalg.norm(h - o.skinned(f / 30), axis=1)
        assert np.median(d) < 0.03 and np.percentile(d, 95) < 0.1, (f, np.median(d))
        frames.remove(f)
    assert not frames


def test_synthetic_rig_builds_and_animates_by_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = rig(tmp_path / "robot.gltf", 100.0)
    lam = tmp_path / "robot.lam"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        assert main(["build", str(path), "-o", str(lam)]) == 0
        out = capsys.readouterr().out
        assert "joints_outside               []" in out
        assert "vertices                     32" in out
        seq = tmp_path / "seq"
        assert main(["animate", str(lam), str(path), "--animation", "wave", "-o", f"{seq}/"]) == 0
        assert len(list(seq.glob("*.obj"))) == 31
        assert (
            main(["motion", "convert", str(path), str(tmp_path / "w.bvh"), "--animation", "wave"])
            == 0
        )
    back = la.load_motion(tmp_path / "w.bvh")
    assert back.frames == 31


def test_glb_as_mesh_skeleton_and_motion_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = rig(tmp_path / "rig.gltf", 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        mesh = la.load_mesh(path)
        assert mesh.n_vertices == 32
        with pytest.raises(
            ValueError, match=r"no animation 'run'; the file has 0: stride, 1: wave"
        ):
            la.load_motion(path, animation="run")
        with pytest.raises(ValueError, match="no animation 2"):
            la.load_motion(path, animation=2)
    with pytest.raises(ValueError, match=r"meshes are saved as .obj, .ply, .stl, not '.glb'"):
        la.save_mesh(mesh, tmp_path / "x.glb")
    bvh = tmp_path / "x.bvh"
    la.save_skeleton(la.load_skeleton(path), bvh)
    with pytest.raises(ValueError, match="'animation' applies to glTF animations"):
        la.load_motion(bvh, animation=0)
    assert main(["motion", "info", str(bvh), "--animation", "1"]) == 1
    err = capsys.readouterr().err
    assert (
        "applies to glTF" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    )
    w = Writer()
    w.node(name="lonely", mesh=w.box([0, 0, 0], [1, 1, 1]))
    still = w.save(tmp_path / "still.gltf")
    with pytest.raises(la.FormatError, match="no animation"):
        la.load_motion(still)


def test_quantised_rotation_keys_are_normalised(tmp_path: Path) -> None:
    """Rotation keys stored as normalised int16 (KHR_mesh_quantization, glTF 2.0 §3.11)
    give the float clip to the keys' precision."""
    path = rig(tmp_path / "rig.gltf", 1.0)
    w = Writer()
    w.load(path)
    wave = w.doc["animations"][1]
    o = Oracle(path)
    keys = o.accessor(wave["samplers"][0]["output"])
    q = w.acc(np.round(keys * 32767), "VEC4", 5122)
    w.doc["accessors"][q]["normalized"] = True
    wave["samplers"][0]["output"] = q
    quantised = w.save(tmp_path / "quantised.gltf")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        a = la.load_motion(path, animation="wave").joint_positions()
        b = la.load_motion(quantised, animation="wave").joint_positions()
    assert 0 < np.abs(a - b).max() < 1e-4


def test_a_skin_with_several_root_joints_animates_under_its_synthetic_root(
    tmp_path: Path,
) -> None:
    """Without the hips in the skin, spine and leg are both roots: the skeleton gets a
    common root and the clip moves both through it (their offsets from it animate)."""
    path = rig(tmp_path / "rig.gltf", 100.0)
    w = Writer()
    w.load(path)
    o = Oracle(path)
    sk = w.doc["skins"][0]
    ibm = o.accessor(sk["inverseBindMatrices"])
    sk["joints"] = sk["joints"][1:]
    sk["inverseBindMatrices"] = w.acc(ibm[1:], "MAT4")
    two = w.save(tmp_path / "two_roots.gltf")
    o2 = Oracle(two)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        m = la.load_motion(two, animation="stride", fps=20)
    assert m.skeleton.names[0] == "skin0_root" and len(m.skeleton) == 5
    assert m.local_translations is not None
    pos = m.joint_positions()
    start = gltf.animations(two)[0]["start"]
    for k in range(m.frames):
        want = joint_world(o2, start + k / 20)
        assert np.abs(pos[k, 1:] - want).max() < 1e-8 * m.skeleton.size(), k
