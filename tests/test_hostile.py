"""Hostile input (issue 20): each reproduced case ends in the package's own error
(naming the file), never another exception, a Rust panic, a hang or a blow-up."""

from __future__ import annotations

import io
import json
import struct
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

import layeranim_rs as la
from layeranim_rs import FormatError, TriMesh

TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


def tri() -> TriMesh:
    return TriMesh(np.eye(3, dtype=np.float32), np.array([[0, 1, 2]], np.uint32))


# ---------------------------------------------------------------- the interpreter


@pytest.mark.parametrize("lib", ["/dev/zero", "../outside.mtl", "/etc/passwd", "sub"])
def test_obj_material_library_is_confined_and_capped(tmp_path: Path, lib: str) -> None:
    (tmp_path / "outside.mtl").write_text("newmtl a\nmap_Kd secret.png\n")
    d = tmp_path / "asset"
    (d / "sub").mkdir(parents=True)
    (d / "x.obj").write_text(f"mtllib {lib}\nusemtl a\n{TRI}")
    t0 = time.perf_counter()
    with pytest.warns(la.io.notes.FormatWarning, match="could not be read"):
        m = la.load_mesh(d / "x.obj")
    assert time.perf_counter() - t0 < 5
    assert m.texture is None and m.n_vertices == 3


def test_obj_names_with_line_breaks_cannot_inject(tmp_path: Path) -> None:
    m = TriMesh(
        np.eye(3, dtype=np.float32),
        np.array([[0, 1, 2]], np.uint32),
        face_groups=np.array([0], np.uint32),
        group_names=["g1\nv 5 5 5"],
        material_name="m\nmtllib /dev/zero",
    )
    la.save_mesh(m, tmp_path / "x.obj")
    text = (tmp_path / "x.obj").read_text()
    assert "\nv 5 5 5" not in text and "\nmtllib /dev/zero" not in text
    back = la.load_mesh(tmp_path / "x.obj")
    assert back.n_vertices == 3
    assert back.group_names == ["g1_v 5 5 5"]


def test_ply_writer_refuses_header_injection(tmp_path: Path) -> None:
    m = TriMesh(
        np.eye(3, dtype=np.float32), np.array([[0, 1, 2]], np.uint32), texture="t.png\nelement x 9"
    )
    la.save_mesh(m, tmp_path / "x.ply")
    assert b"\nelement x 9" not in (tmp_path / "x.ply").read_bytes()
    assert la.load_mesh(tmp_path / "x.ply").texture == "t.png_element x 9"
    bad = TriMesh(
        np.eye(3, dtype=np.float32),
        np.array([[0, 1, 2]], np.uint32),
        attributes={"a b\nelement": np.zeros((3, 1), np.float32)},
    )
    with pytest.raises(ValueError, match="PLY property name"):
        la.save_mesh(bad, tmp_path / "y.ply")
    assert not (tmp_path / "y.ply").exists()


def test_rust_entry_points_refuse_nan_instead_of_panicking() -> None:
    tree = la.AabbTree(tri())
    for bad in (np.full((2, 3), np.nan), np.full((1, 3), np.inf)):
        with pytest.raises(la.InvalidInputError, match="points"):
            tree.closest_points(bad)
        with pytest.raises(la.InvalidInputError):
            tree.ray_cast(bad, np.ones((len(bad), 3)))
    f, p, d = tree.closest_points(np.zeros((0, 3)))
    assert len(f) == len(p) == len(d) == 0
    q = np.array([[0, 0, 0, 1.0], [0, 0, 0, 1.0]])
    with pytest.raises(la.InvalidInputError, match="sample times"):
        la._core.sample_rotation_track([0.0, 1.0], q, [float("nan")])
    with pytest.raises(la.InvalidInputError):
        la._core.sample_vector_track([0.0, 1.0], np.zeros((2, 3)), [float("nan")])
    with pytest.raises(la.InvalidInputError):
        la._core.sample_vector_track([0.0, float("inf")], np.zeros((2, 3)), [0.5])
    out = la._core.sample_rotation_track([0.0, 1.0], q, [-1e308, 1e308])
    assert np.allclose(out, q)


# ---------------------------------------------------------------- bounds


def _binary_ply(nv_claimed: int, nf_claimed: int) -> bytes:
    head = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {nv_claimed}\n"
        "property float x\nproperty float y\nproperty float z\n"
        f"element face {nf_claimed}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    body = np.eye(3, dtype="<f4").tobytes() + struct.pack("<B3i", 3, 0, 1, 2)
    return head + body


def test_ply_counts_are_checked_against_the_file(tmp_path: Path) -> None:
    p = tmp_path / "x.ply"
    p.write_bytes(_binary_ply(3, 99_999_999_999))
    with pytest.raises(FormatError, match="99999999999"):
        la.load_mesh(p)
    p.write_bytes(_binary_ply(4, 1))  # one vertex more than given: face bytes as a vertex
    with pytest.raises(FormatError, match=str(p)):
        la.load_mesh(p)
    p.write_bytes(_binary_ply(3, 1))
    assert la.load_mesh(p).n_faces == 1


def test_ply_range_grid_negative_size(tmp_path: Path) -> None:
    p = tmp_path / "g.ply"
    p.write_text(
        "ply\nformat ascii 1.0\nobj_info num_cols -1\nobj_info num_rows -1\n"
        "element vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
        "element range_grid 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0\n"
    )
    with pytest.raises(FormatError, match="range_grid"):
        la.load_mesh(p)


def _keyframes(tmp_path: Path, **over: object) -> Path:
    doc: dict[str, object] = {
        "format": "layeranim.keyframes",
        "version": 1,
        "fps": 30,
        "skeleton": {"joints": [{"name": "root", "parent": None, "offset": [0, 0, 0]}]},
        "root": {"times": [0, 1], "translations": [[0, 0, 0], [1, 0, 0]]},
    }
    doc.update(over)
    p = tmp_path / "k.json"
    p.write_text(json.dumps(doc))
    return p


def test_keyframes_bounds_and_non_finite(tmp_path: Path) -> None:

    assert la.load_motion(_keyframes(tmp_path)).frames == 31
    with pytest.raises(FormatError, match="MAX_FRAMES"):
        la.load_motion(_keyframes(tmp_path, fps=1e9))
    for root in (
        {"times": [0, 1], "translations": [[0, 0, 0], [1e400, 0, 0]]},
        {"times": [0, 10**400], "translations": [[0, 0, 0], [1, 0, 0]]},
    ):
        p = _keyframes(tmp_path, root=root)
        with pytest.raises(FormatError, match=str(p)):
            la.load_motion(p)
    p = tmp_path / "nan.json"
    p.write_text(_keyframes(tmp_path).read_text().replace("[1, 0, 0]", "[NaN, 0, 0]"))
    with pytest.raises(FormatError, match="NaN"):
        la.load_motion(p)
    p.write_text('{"a": ' * 100_000 + "1" + "}" * 100_000)
    with pytest.raises(FormatError, match="deeply"):
        la.load_motion(p)
    with pytest.raises(FormatError, match="deeply"):
        la.io.skeleton_json.load(p)


def test_bvh_deep_hierarchy_and_tiny_frame_time(tmp_path: Path) -> None:
    from layeranim_rs.io import bvh

    n = 3000
    text = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
    text += "Zrotation Xrotation Yrotation\n"
    for k in range(n):
        text += f"JOINT j{k}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
    text += "End Site\n{\nOFFSET 0 1 0\n}\n" + "}\n" * (n + 1)
    values = " ".join(["0"] * (6 + 3 * n))
    p = tmp_path / "deep.bvh"
    p.write_text(text + f"MOTION\nFrames: 1\nFrame Time: 0.0333\n{values}\n")
    data = bvh.parse(p.read_text(), str(p))
    assert len(data.joints) == n + 2
    p.write_text(text + f"MOTION\nFrames: 1\nFrame Time: 1e-320\n{values}\n")
    with pytest.raises(FormatError, match="frame time"):
        bvh.parse(p.read_text(), str(p))


def _bundle_bytes(tmp_path: Path) -> Path:
    from layeranim_rs.pipeline.bundle import Bundle, save_bundle

    p = tmp_path / "m.lam"
    save_bundle(Bundle(highres=tri()), p)
    return p


def _rewrite(src: Path, dst: Path, edit: object) -> None:
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w") as zo:
        for info in zi.infolist():
            data = zi.read(info)
            out = edit(info, data)  # type: ignore[operator]
            if out is not None:
                info2, data2 = out
                zo.writestr(info2, data2)


def test_bundle_bombs_shapes_and_flags(tmp_path: Path) -> None:
    import hashlib

    from layeranim_rs.io import bundle as B

    good = _bundle_bytes(tmp_path)
    B.load_bundle(good)

    # a member that unpacks to far more than it packs (a zip bomb)
    def bomb(info: zipfile.ZipInfo, data: bytes) -> tuple[zipfile.ZipInfo, bytes]:
        if info.filename == "manifest.json":
            m = json.loads(data)
            for e in m["members"]:
                if e["name"] == "highres/vertices.npy":
                    e["size"] = 64 << 20
                    e["sha256"] = hashlib.sha256(bytes(64 << 20)).hexdigest()
            return info, json.dumps(m).encode()
        if info.filename == "highres/vertices.npy":
            info.compress_type = zipfile.ZIP_DEFLATED
            return info, bytes(64 << 20)
        return info, data

    p = tmp_path / "bomb.lam"
    _rewrite(good, p, bomb)
    with pytest.raises(B.BundleError, match="ratio") as e:
        B.load_bundle(p)
    assert e.value.kind == "too-large"

    # a .npy header claiming (1e12, 3)
    def huge(info: zipfile.ZipInfo, data: bytes) -> tuple[zipfile.ZipInfo, bytes]:
        if info.filename == "manifest.json":
            m = json.loads(data)
            for e in m["members"]:
                if e["name"] == "highres/vertices.npy":
                    e["shape"] = [10**12, 3]
                    e["sha256"] = hashlib.sha256(fake).hexdigest()
                    e["size"] = len(fake)
            return info, json.dumps(m).encode()
        if info.filename == "highres/vertices.npy":
            return info, fake
        return info, data

    buf = io.BytesIO()
    np.save(buf, np.eye(3, dtype="<f4"))
    fake = buf.getvalue().replace(b"(3, 3)", b"(1000000000000, 3)")
    p = tmp_path / "huge.lam"
    _rewrite(good, p, huge)
    with pytest.raises(B.BundleError, match="needs"):
        B.load_bundle(p)

    # unknown compression method and the encryption flag
    for field, value in (("compress_type", 14), ("flag_bits", 0x1)):

        def flag(
            info: zipfile.ZipInfo, data: bytes, field: str = field, value: int = value
        ) -> tuple[zipfile.ZipInfo, bytes]:
            return info, data

        q = tmp_path / f"{field}.lam"
        raw = bytearray(good.read_bytes())
        # patch the central directory entries of every member but the manifest
        with zipfile.ZipFile(good) as z:
            infos = z.infolist()
        for info in infos:
            if info.filename == "manifest.json":
                continue
            needle = struct.pack("<I", 0x02014B50)
            at = 0
            while (at := raw.find(needle, at)) >= 0:
                nlen = struct.unpack_from("<H", raw, at + 28)[0]
                if raw[at + 46 : at + 46 + nlen].decode() == info.filename:
                    if field == "compress_type":
                        struct.pack_into("<H", raw, at + 10, value)
                    else:
                        struct.pack_into("<H", raw, at + 8, value)
                at += 4
        q.write_bytes(bytes(raw))
        with pytest.raises(B.BundleError) as err:
            B.load_bundle(q)
        assert err.value.kind in ("unsupported", "corrupt"), err.value


def test_bundle_manifest_and_semantics(tmp_path: Path) -> None:
    from layeranim_rs.io import bundle as B

    good = _bundle_bytes(tmp_path)

    def manifest(edit: object) -> Path:
        def f(info: zipfile.ZipInfo, data: bytes) -> tuple[zipfile.ZipInfo, bytes]:
            if info.filename == "manifest.json":
                m = json.loads(data)
                edit(m)  # type: ignore[operator]
                return info, json.dumps(m).encode()
            return info, data

        p = tmp_path / "e.lam"
        _rewrite(good, p, f)
        return p

    with pytest.raises(B.BundleError, match="deformer"):
        B.load_bundle(manifest(lambda m: m.update(deformer="nonsense")))
    with pytest.raises(B.BundleError):
        B.load_bundle(manifest(lambda m: m.update(sections=[1, 2])))
    with pytest.raises(B.BundleError):
        B.load_bundle(manifest(lambda m: m["sections"].update(surface_binding=7)))


def test_bundle_cyclic_skeleton_refused_at_load(tmp_path: Path) -> None:
    from layeranim_rs.io import bundle as B

    sk = {
        "format": "layeranim.skeleton",
        "version": 1,
        "joints": [
            {"name": "a", "parent": "b", "offset": [0, 0, 0]},
            {"name": "b", "parent": "a", "offset": [0, 1, 0]},
        ],
    }
    p = tmp_path / "c.lam"
    B.save_bundle(B.Bundle(highres=tri(), skeleton=sk), p)
    with pytest.raises(B.BundleError) as e:
        B.load_bundle(p)
    assert e.value.kind == "skeleton"


# ---------------------------------------------------------------- paths


def _gltf(tmp_path: Path, uri: str) -> Path:
    doc = {
        "asset": {"version": "2.0"},
        "nodes": [{"name": "a"}, {"name": "b", "translation": [0, 1, 0]}],
        "skins": [{"joints": [0, 1], "inverseBindMatrices": 0}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "MAT4"}],
        "bufferViews": [{"buffer": 0, "byteLength": 128}],
        "buffers": [{"uri": uri, "byteLength": 128}],
    }
    doc["nodes"][0]["children"] = [1]  # type: ignore[index]
    p = tmp_path / "asset" / "x.gltf"
    p.parent.mkdir(exist_ok=True)
    p.write_text(json.dumps(doc))
    return p


@pytest.mark.parametrize(
    "uri",
    [
        "/etc/passwd",
        "../../../../etc/passwd",
        "/dev/zero",
        "file:///etc/passwd",
        "http://example.com/x.bin",
        "data:application/octet-stream;base64,@@@@",
        "data:application/octet-stream,AAAA",
        "%2e%2e/secret.bin",
        "link.bin",
    ],
)
def test_gltf_buffer_uris_are_confined(tmp_path: Path, uri: str) -> None:
    from layeranim_rs.io import gltf

    (tmp_path / "secret.bin").write_bytes(bytes(128))
    p = _gltf(tmp_path, uri)
    (p.parent / "link.bin").symlink_to(tmp_path / "secret.bin")
    with pytest.raises(FormatError):
        gltf.inverse_bind_positions(p)


def test_gltf_good_buffer_and_wrong_shapes(tmp_path: Path) -> None:
    import base64

    from layeranim_rs.io import gltf

    ibm = np.tile(np.eye(4, dtype="<f4"), (2, 1, 1))
    ibm[1, 3, 1] = -1  # column-major translation of the inverse bind
    (tmp_path / "asset").mkdir()
    (tmp_path / "asset" / "ibm.bin").write_bytes(ibm.tobytes())
    p = _gltf(tmp_path, "ibm.bin")
    bind, nodes = gltf.inverse_bind_positions(p)
    assert np.allclose(bind, nodes)
    p = _gltf(
        tmp_path, "data:application/octet-stream;base64," + base64.b64encode(ibm.tobytes()).decode()
    )
    assert len(gltf.load_skeleton(p).names) == 2
    doc = json.loads(p.read_text())
    for bad in (
        [],
        {"nodes": "x", "skins": [{"joints": [0]}]},
        {**doc, "nodes": [{"name": "a", "scale": [1e400, 1, 1]}, {"name": "b"}]},
        {**doc, "nodes": [{"name": "a", "scale": [0, 0, 0], "children": [1]}, {"name": "b"}]},
        {**doc, "nodes": [{"rotation": "abcd"}, {}]},
        {
            **doc,
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": -1, "type": "MAT4"}],
        },
        {**doc, "skins": [{"joints": [0, 1], "inverseBindMatrices": 7}]},
    ):
        p.write_text(json.dumps(bad))
        with pytest.raises(FormatError, match=str(p)):
            gltf.load_skeleton(p)
            gltf.inverse_bind_positions(p)
    p.write_bytes(b"\xff\xfe{")
    with pytest.raises(FormatError):
        gltf.load_skeleton(p)
    p.write_text("[" * 100_000)
    with pytest.raises(FormatError):
        gltf.load_skeleton(p)


def test_mhskel_base_mesh_must_stay_inside(tmp_path: Path) -> None:
    from layeranim_rs.io import mhskel

    (tmp_path / "a").mkdir()
    (tmp_path / "real.obj").write_text(TRI)
    (tmp_path / "a" / "base.obj").symlink_to(tmp_path / "real.obj")
    (tmp_path / "a" / "x.mhskel").write_text(
        json.dumps({"bones": {"b": {"head": "h", "tail": "t"}}, "joints": {"h": [0], "t": [1]}})
    )
    with pytest.raises(FormatError, match="out of the asset"):
        mhskel.load(tmp_path / "a" / "x.mhskel")
    # the caller may name a mesh anywhere
    sk = mhskel.load(tmp_path / "a" / "x.mhskel", mesh=tmp_path / "real.obj")
    assert sk.names == ["b", "b_end"]
    (tmp_path / "a" / "x.mhskel").write_text(json.dumps({"bones": {"b": 5}}))
    with pytest.raises(FormatError):
        mhskel.load(tmp_path / "a" / "x.mhskel", vertices=np.zeros((2, 3)))


# ---------------------------------------------------------------- readers, CLI


def test_recording_with_garbage_meta(tmp_path: Path) -> None:
    from layeranim_rs.sensor.link import Recording

    (tmp_path / "stream.bin").write_bytes(b"")
    for meta in (b"{", b"\xff\xfe", b"[1, 2]", b'"x"', b"[" * 100_000):
        (tmp_path / "meta.json").write_bytes(meta)
        with pytest.raises(FormatError, match=r"meta\.json"):
            Recording(tmp_path)


def test_sensor_points_must_be_finite() -> None:
    from layeranim_rs.sensor.protocol import Frame, decode, encode

    f = Frame(
        seq=0,
        sweep=0,
        timestamp_us=0,
        position=np.zeros(3, np.float32),
        quaternion=np.array([0, 0, 0, 1], np.float32),
        points=np.array([[0, 0, 1], [np.nan, 0, 0]], np.float32),
        valid=np.array([True, False]),
    )
    data = encode(f)  # an invalid point may hold anything
    f.valid[1] = True
    with pytest.raises(ValueError, match="not finite"):
        encode(f)
    # a CRC-valid frame whose valid point is NaN: forge it, then decode
    import zlib

    body = bytearray(data[:-4])
    body[-1] |= 0b10  # mark point 1 valid
    forged = bytes(body) + struct.pack("<I", zlib.crc32(bytes(body)))
    frames, stats = decode(forged)
    assert frames == [] and stats.bad_points == 1


def test_cli_one_line_for_bad_input(tmp_path: Path) -> None:
    import subprocess

    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n")
    cases = [
        ["skeleton", "info", str(bad)],
        ["info", str(tmp_path / "missing.ply")],
    ]
    for args in cases:
        r = subprocess.run(
            [sys.executable, "-m", "layeranim_rs", *args], capture_output=True, text=True
        )
        assert r.returncode not in (0, 70), (args, r.stderr)
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_cli_internal_errors_are_one_line_too(monkeypatch: pytest.MonkeyPatch) -> None:
    from layeranim_rs import cli

    parser = cli.build_parser()
    args = parser.parse_args(["info", "x.ply"])

    def boom(_args: object) -> int:
        raise KeyError("unexpected")

    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    monkeypatch.setattr(parser, "parse_args", lambda argv=None: args)
    args.run = boom
    assert cli.main(["info", "x.ply"]) == cli.INTERNAL_ERROR

    def no_usd(_args: object) -> int:
        # what `animate -o x.usd` raises without usd-core
        from layeranim_rs.io.usd_export import export_usd

        export_usd(
            Path("x.usd"), TriMesh(np.eye(3, dtype=np.float32), np.zeros((1, 3), np.uint32)), []
        )
        return 0

    args.run = no_usd
    from layeranim_rs.io import usd_export

    if not usd_export.usd_available():
        assert cli.main(["info", "x.ply"]) == 1


def test_skeleton_info_is_linear_on_a_star(tmp_path: Path) -> None:
    from layeranim_rs.commands.skeleton import summary
    from layeranim_rs.io import skeleton_json

    def timed(n: int) -> float:
        joints = [{"name": "root", "parent": None, "offset": [0, 0, 0]}] + [
            {"name": f"j{k}", "parent": "root", "offset": [k * 1e-3, 1, 0]} for k in range(n)
        ]
        p = tmp_path / f"star{n}.json"
        p.write_text(json.dumps({"format": skeleton_json.FORMAT, "version": 1, "joints": joints}))
        t0 = time.perf_counter()
        summary(str(p))
        return time.perf_counter() - t0

    small, big = timed(5_000), timed(40_000)
    assert big < 20 * small + 0.5, (small, big)  # 8× the joints: linear, not 64×


def test_fusion_repeated_faces_cost_linear_time() -> None:
    # one triangle repeated n times: every corner list of its vertices is n long, and
    # the boundary-edge search was quadratic in it (20k copies: 6.6 s)
    v = np.array([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]], np.float32)

    def timed(n: int) -> float:
        f = np.tile(np.array([[0, 1, 2]], np.uint32), (n, 1))
        fu = la.Fusion(voxel_size=0.01)
        t0 = time.perf_counter()
        rep = fu.integrate((v, f), sigma=0.001)
        assert rep["duplicate_faces"] == n - 1
        return time.perf_counter() - t0

    timed(1000)  # warm up
    small, big = timed(4000), timed(32000)
    assert big < 24 * small + 0.5, (small, big)  # 8× the faces: linear, not 64×
