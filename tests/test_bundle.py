"""The .lam bundle: exact round trips, and every kind of damage rejected with its own
message (pipeline/bundle.py, docs/bundle.md)."""

from __future__ import annotations

import hashlib
import io
import json
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from animated_mesh import cylinder, png_bytes, with_texture
from conftest import need
from layeranim_rs import FormatError, TriMesh
from layeranim_rs.io.texture import Texture, texture_of
from layeranim_rs.pipeline.bundle import Bundle, BundleError, load_bundle, save_bundle


def make_bundle() -> Bundle:
    high = cylinder(6, 8, texture="skin.png")
    control = cylinder(3, 4)
    n = high.n_vertices
    rng = np.random.default_rng(1)
    return Bundle(
        highres=high,
        texture=Texture("skin.png", png_bytes()),
        control=control,
        skeleton={"joints": [{"name": "root", "parent": None, "offset": [0, 0, 0]}]},
        surface_binding={  # the names SurfaceBinding.save uses
            "faces": rng.integers(0, control.n_faces, n).astype(np.uint32),
            "alpha_beta": rng.random((n, 2)).astype(np.float32),
            "offsets": rng.standard_normal(n),
            "fallback": np.array([3, 17], dtype=np.uint32),
        },
        skeleton_binding={
            "segment": np.zeros(control.n_vertices, dtype=np.int32),
            "params": rng.random((control.n_vertices, 5)).astype(np.float32),
        },
        deformer="joint_plane",
        units="m",
        provenance={"source": "synthetic cylinder", "steps": ["test"]},
        metadata={"note": "ünïcode ok", "frames": 3},
    )


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    p = tmp_path / "model.lam"
    save_bundle(make_bundle(), p)
    return p


def assert_same(a: Bundle, b: Bundle) -> None:
    assert a.highres == b.highres
    assert a.control == b.control
    assert a.texture == b.texture
    assert a.skeleton == b.skeleton
    for sa, sb in (
        (a.surface_binding, b.surface_binding),
        (a.skeleton_binding, b.skeleton_binding),
    ):
        assert sorted(sa) == sorted(sb)
        for k in sa:
            assert sa[k].dtype == sb[k].dtype
            np.testing.assert_array_equal(sa[k], sb[k])
    assert (a.deformer, a.units, a.provenance, a.metadata) == (
        b.deformer,
        b.units,
        b.provenance,
        b.metadata,
    )


def test_round_trip_exact(saved: Path, tmp_path: Path) -> None:
    b = load_bundle(saved)
    assert_same(make_bundle(), b)
    assert b.manifest is not None and b.manifest["format_version"] == 1
    assert b.highres.texture == "skin.png" and b.texture is not None
    assert b.texture.data.startswith(b"\x89PNG")
    # saving what was loaded gives the same members (same hashes)
    again = tmp_path / "again.lam"
    save_bundle(b, again)
    m1 = {e["name"]: e["sha256"] for e in b.manifest["members"]}
    m2 = {e["name"]: e["sha256"] for e in load_bundle(again).manifest["members"]}  # type: ignore[index]
    assert m1 == m2


def test_minimal_bundle(tmp_path: Path) -> None:
    mesh = TriMesh(np.eye(3, dtype=np.float32), np.array([[0, 1, 2]], dtype=np.uint32))
    save_bundle(Bundle(highres=mesh), tmp_path / "m.lam")
    b = load_bundle(tmp_path / "m.lam")
    assert b.highres == mesh and b.control is None and b.texture is None


def test_save_is_atomic_and_rejects_bad_input(tmp_path: Path) -> None:
    b = make_bundle()
    b.surface_binding["offsets"] = np.zeros(3)
    with pytest.raises(ValueError, match="one per high-res vertex"):
        save_bundle(b, tmp_path / "bad.lam")
    b = make_bundle()
    b.metadata = {"x": object()}
    with pytest.raises(TypeError):
        save_bundle(b, tmp_path / "bad.lam")
    b = make_bundle()
    b.surface_binding["objects"] = np.array([None] * b.highres.n_vertices, dtype=object)
    with pytest.raises(ValueError, match="numbers only"):
        save_bundle(b, tmp_path / "bad.lam")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ damage helpers


def rewrite(
    src: Path,
    dst: Path,
    edit: Callable[[dict[str, bytes], dict[str, Any]], None],
    fix_hashes: bool = True,
) -> Path:
    """Rebuild the zip after ``edit(members, manifest)``; with ``fix_hashes`` the
    manifest's sizes and hashes are recomputed so only the intended damage remains."""
    with zipfile.ZipFile(src) as zf:
        members = {i.filename: zf.read(i) for i in zf.infolist()}
    manifest = json.loads(members.pop("manifest.json"))
    edit(members, manifest)
    if fix_hashes:
        for e in manifest["members"]:
            if e["name"] in members:
                e["size"] = len(members[e["name"]])
                e["sha256"] = hashlib.sha256(members[e["name"]]).hexdigest()
    with zipfile.ZipFile(dst, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
        zf.writestr("manifest.json", json.dumps(manifest))
    return dst


def npy(a: np.ndarray, allow_pickle: bool = False) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, a, allow_pickle=allow_pickle)
    return buf.getvalue()


def entry(manifest: dict[str, Any], name: str) -> dict[str, Any]:
    return next(e for e in manifest["members"] if e["name"] == name)


def rejects(path: Path, kind: str, match: str, **kw: Any) -> BundleError:
    with pytest.raises(BundleError, match=match) as ei:
        load_bundle(path, **kw)
    assert ei.value.kind == kind, str(ei.value)
    assert isinstance(ei.value, FormatError)
    assert str(path) in str(ei.value)
    return ei.value


# ------------------------------------------------------------------ each damage


def test_rewrite_helper_keeps_a_valid_bundle(saved: Path, tmp_path: Path) -> None:
    assert_same(make_bundle(), load_bundle(rewrite(saved, tmp_path / "x.lam", lambda m, j: None)))


def test_truncated(saved: Path, tmp_path: Path) -> None:
    data = saved.read_bytes()
    for cut in (len(data) // 2, len(data) - 10, 0):
        bad = tmp_path / f"cut{cut}.lam"
        bad.write_bytes(data[:cut])
        rejects(bad, "not-zip", "truncated or not a zip")


def test_not_a_zip(tmp_path: Path) -> None:
    bad = tmp_path / "x.lam"
    bad.write_bytes(b"solid cube\nendsolid\n" * 10)
    rejects(bad, "not-zip", "truncated or not a zip")


def test_no_manifest(saved: Path, tmp_path: Path) -> None:
    bad = tmp_path / "x.lam"
    with zipfile.ZipFile(saved) as src, zipfile.ZipFile(bad, "w") as dst:
        for i in src.infolist():
            if i.filename != "manifest.json":
                dst.writestr(i, src.read(i))
    rejects(bad, "no-manifest", "no manifest.json")


def test_manifest_not_json(saved: Path, tmp_path: Path) -> None:
    bad = tmp_path / "x.lam"
    with zipfile.ZipFile(saved) as src, zipfile.ZipFile(bad, "w") as dst:
        for i in src.infolist():
            dst.writestr(i, b"{not json" if i.filename == "manifest.json" else src.read(i))
    rejects(bad, "manifest", "not valid JSON")


def test_not_a_bundle(saved: Path, tmp_path: Path) -> None:
    bad = rewrite(saved, tmp_path / "x.lam", lambda m, j: j.update(format="something-else"))
    rejects(bad, "not-bundle", "expected 'layeranim-bundle'")


def test_future_version(saved: Path, tmp_path: Path) -> None:
    bad = rewrite(saved, tmp_path / "x.lam", lambda m, j: j.update(format_version=99))
    rejects(bad, "version", "version 99 is not supported")


def test_member_missing(saved: Path, tmp_path: Path) -> None:
    bad = rewrite(saved, tmp_path / "x.lam", lambda m, j: m.pop("control/faces.npy"))
    rejects(bad, "missing", "control/faces.npy is listed in manifest.json but missing")


def test_required_member_not_listed(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        m.pop("highres/faces.npy")
        j["members"] = [e for e in j["members"] if e["name"] != "highres/faces.npy"]

    rejects(rewrite(saved, tmp_path / "x.lam", edit), "missing", "required member highres/faces")


def test_member_unlisted(saved: Path, tmp_path: Path) -> None:
    bad = rewrite(saved, tmp_path / "x.lam", lambda m, j: m.update({"extra.bin": b"hi"}))
    rejects(bad, "unlisted", "extra.bin is in the archive but not in manifest.json")


@pytest.mark.parametrize(
    ("name", "why"),
    [
        ("../evil.npy", "'..'"),
        ("highres/../../evil", "'..'"),
        ("/etc/passwd", "absolute"),
        ("C:/evil", "absolute"),
        ("highres\\evil.npy", "backslash"),
    ],
)
def test_zip_slip(saved: Path, tmp_path: Path, name: str, why: str) -> None:
    bad = rewrite(saved, tmp_path / "x.lam", lambda m, j: m.update({name: b"x"}))
    rejects(bad, "unsafe-name", f"unsafe member name .*{why}.*escape the archive")


def test_zip_slip_in_manifest_only(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        entry(j, "metadata.json")["name"] = "../metadata.json"

    rejects(rewrite(saved, tmp_path / "x.lam", edit), "unsafe-name", "in manifest.json")


def test_duplicate_member(saved: Path, tmp_path: Path) -> None:
    bad = tmp_path / "x.lam"
    with zipfile.ZipFile(saved) as src, zipfile.ZipFile(bad, "w") as dst:
        for i in src.infolist():
            dst.writestr(i, src.read(i))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            dst.writestr("metadata.json", b"{}")
    rejects(bad, "duplicate", "metadata.json appears twice")


def test_tampered_member(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        v = np.load(io.BytesIO(m["highres/vertices.npy"]))
        v[3, 1] += 0.001
        m["highres/vertices.npy"] = npy(v)

    bad = rewrite(saved, tmp_path / "x.lam", edit, fix_hashes=False)
    rejects(bad, "checksum", "member highres/vertices.npy was modified: SHA-256")


def test_tampered_texture(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        t = m["highres/texture/skin.png"]
        m["highres/texture/skin.png"] = t[:-1] + bytes([t[-1] ^ 1])

    bad = rewrite(saved, tmp_path / "x.lam", edit, fix_hashes=False)
    rejects(bad, "checksum", "highres/texture/skin.png was modified")


def test_corrupt_bytes_in_archive(saved: Path, tmp_path: Path) -> None:
    # flip a byte inside the stored texture: the zip CRC catches it
    data = bytearray(saved.read_bytes())
    at = data.index(png_bytes()) + 20
    data[at] ^= 0xFF
    bad = tmp_path / "x.lam"
    bad.write_bytes(bytes(data))
    rejects(bad, "corrupt", "member highres/texture/skin.png is corrupt")


def test_size_mismatch(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        entry(j, "metadata.json")["size"] += 5

    bad = rewrite(saved, tmp_path / "x.lam", edit, fix_hashes=False)
    rejects(bad, "size", "metadata.json is .* bytes in the archive; the manifest declares")


def test_zip_bomb_guard(saved: Path, tmp_path: Path) -> None:
    rejects(saved, "too-large", "limit 1000", max_total_bytes=1000)

    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        entry(j, "highres/vertices.npy")["size"] = 1 << 40

    bad = rewrite(saved, tmp_path / "x.lam", edit, fix_hashes=False)
    rejects(bad, "too-large", "members declare")


def test_pickle_refused(saved: Path, tmp_path: Path) -> None:
    n = make_bundle().highres.n_vertices

    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        m["surface_binding/offsets.npy"] = npy(np.array([{"x": 1}] * n, dtype=object), True)
        entry(j, "surface_binding/offsets.npy")["dtype"] = "|O"

    rejects(rewrite(saved, tmp_path / "x.lam", edit), "pickle", "would need pickle")


def test_dtype_mismatch(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        entry(j, "highres/vertices.npy")["dtype"] = "<f8"

    rejects(rewrite(saved, tmp_path / "x.lam", edit), "dtype", "has dtype <f4; the manifest")


def test_wrong_dtype_for_the_format(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        f = np.load(io.BytesIO(m["highres/faces.npy"])).astype(np.float32)
        m["highres/faces.npy"] = npy(f)
        entry(j, "highres/faces.npy")["dtype"] = "<f4"

    rejects(rewrite(saved, tmp_path / "x.lam", edit), "dtype", "faces.npy has dtype float32")


def test_shape_mismatch(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        entry(j, "highres/uvs.npy")["shape"] = [7, 2]

    rejects(rewrite(saved, tmp_path / "x.lam", edit), "shape", "uvs.npy has shape")


def test_face_index_out_of_range(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        f = np.load(io.BytesIO(m["highres/faces.npy"]))
        f[5, 2] = 1000
        m["highres/faces.npy"] = npy(f)

    bad = rewrite(saved, tmp_path / "x.lam", edit)
    e = rejects(bad, "index", "highres/faces.npy row 5 has index 1000, out of range for 48")
    assert "vertices" in str(e)


def test_uv_index_out_of_range(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        f = np.load(io.BytesIO(m["highres/uv_faces.npy"]))
        f[0, 0] = 999
        m["highres/uv_faces.npy"] = npy(f)

    bad = rewrite(saved, tmp_path / "x.lam", edit)
    rejects(bad, "index", "uv_faces.npy row 0 has index 999.*texture coordinates")


def test_binding_length_mismatch(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        m["surface_binding/offsets.npy"] = npy(np.zeros(5))
        entry(j, "surface_binding/offsets.npy")["shape"] = [5]

    bad = rewrite(saved, tmp_path / "x.lam", edit)
    rejects(bad, "length", "surface_binding/offsets.npy has 5 rows; expected 48 .one per high-res")


def test_skeleton_binding_length_mismatch(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        m["skeleton_binding/segment.npy"] = npy(np.zeros(3, dtype=np.int32))
        entry(j, "skeleton_binding/segment.npy")["shape"] = [3]

    bad = rewrite(saved, tmp_path / "x.lam", edit)
    rejects(bad, "length", "segment.npy has 3 rows; expected 12 .one per control vertex")


def test_binding_triangle_out_of_range(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        t = np.load(io.BytesIO(m["surface_binding/faces.npy"]))
        t[7] = 16  # the control cylinder has 16 triangles
        m["surface_binding/faces.npy"] = npy(t)

    bad = rewrite(saved, tmp_path / "x.lam", edit)
    rejects(bad, "index", "faces.npy row 7 has index 16, out of range for 16 control triangles")


def test_vertex_list_out_of_range(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        m["surface_binding/fallback.npy"] = npy(np.array([3, 48], dtype=np.uint32))

    bad = rewrite(saved, tmp_path / "x.lam", edit)
    rejects(bad, "index", "fallback.npy row 1 has index 48, out of range for 48 high-res")


def test_non_finite(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        d = np.load(io.BytesIO(m["surface_binding/offsets.npy"]))
        d[9] = np.nan
        m["surface_binding/offsets.npy"] = npy(d)

    bad = rewrite(saved, tmp_path / "x.lam", edit)
    rejects(bad, "non-finite", "surface_binding/offsets.npy has a NaN or infinity at row 9")


def test_bad_json_member(saved: Path, tmp_path: Path) -> None:
    bad = rewrite(saved, tmp_path / "x.lam", lambda m, j: m.update({"skeleton.json": b"[1,"}))
    rejects(bad, "json", "skeleton.json is not valid JSON")


def test_counts_disagree(saved: Path, tmp_path: Path) -> None:
    def edit(m: dict[str, bytes], j: dict[str, Any]) -> None:
        doc = json.loads(m["control/mesh.json"])
        doc["n_vertices"] += 1
        m["control/mesh.json"] = json.dumps(doc).encode()

    bad = rewrite(saved, tmp_path / "x.lam", edit)
    rejects(bad, "length", "control/mesh.json says n_vertices=13 but the arrays have 12")


# ------------------------------------------------------------------ real data


def test_spot_keeps_texture_and_uvs(shared_data: Path, tmp_path: Path) -> None:
    spot = need(shared_data / "spot" / "spot_triangulated.obj")
    try:
        from layeranim_rs import load_mesh

        mesh = with_texture(load_mesh(spot), "spot_texture.png")  # no .mtl upstream
    except (ImportError, ValueError) as e:  # OBJ reading not merged yet
        pytest.skip(f"OBJ loading unavailable: {e}")
    assert mesh.uvs is not None
    tex = texture_of(mesh, spot)
    assert tex is not None and tex.name == "spot_texture.png"
    save_bundle(Bundle(highres=mesh, texture=tex, units="unknown"), tmp_path / "spot.lam")
    b = load_bundle(tmp_path / "spot.lam")
    assert b.highres == mesh
    np.testing.assert_array_equal(b.highres.uvs, mesh.uvs)
    np.testing.assert_array_equal(b.highres.uv_faces, mesh.uv_faces)
    assert b.texture is not None
    assert b.texture.data == (shared_data / "spot" / "spot_texture.png").read_bytes()


def test_cli_bundle_check_and_extract(
    saved: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from layeranim_rs.cli import main

    assert main(["bundle", "check", str(saved), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["highres"] == {"vertices": 48, "faces": 80, "uvs": True}
    assert info["texture"] == "skin.png" and info["deformer"] == "joint_plane"
    try:
        import layeranim_rs.io.obj  # noqa: F401
    except ImportError:
        pass
    else:
        out = tmp_path / "x"
        assert main(["bundle", "extract", str(saved), str(out)]) == 0
        assert sorted(p.name for p in out.iterdir()) == [
            "control.obj",
            "highres.mtl",
            "highres.obj",
            "metadata.json",
            "skeleton.json",
            "skin.png",
        ]
        assert (out / "skin.png").read_bytes() == png_bytes()
    bad = tmp_path / "bad.lam"
    bad.write_bytes(saved.read_bytes()[:100])
    capsys.readouterr()
    assert main(["bundle", "check", str(bad)]) == 1
    assert "truncated or not a zip" in capsys.readouterr().err


@pytest.mark.parametrize(
    "dtype", ["<f4", "<f8", "|u1", "<u2", "<u4", "<u8", "|i1", "<i2", "<i4", "<i8", "|b1"]
)
def test_every_allowed_dtype_round_trips(tmp_path: Path, dtype: str) -> None:
    b = make_bundle()
    n = b.highres.n_vertices
    a = (np.arange(n * 2).reshape(n, 2) % 7).astype(dtype)
    b.surface_binding["extra"] = a
    save_bundle(b, tmp_path / "m.lam")
    got = load_bundle(tmp_path / "m.lam").surface_binding["extra"]
    assert got.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(got, a)


def test_big_endian_input_is_stored_little_endian(tmp_path: Path) -> None:
    b = make_bundle()
    d = b.surface_binding["offsets"].astype(">f8")
    b.surface_binding["offsets"] = d
    save_bundle(b, tmp_path / "m.lam")
    got = load_bundle(tmp_path / "m.lam").surface_binding["offsets"]
    assert got.dtype.str == "<f8"
    np.testing.assert_array_equal(got, d)
