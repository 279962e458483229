"""Exports: PC2 point caches, glTF binary, OBJ sequences, USD (io/pc2.py,
io/gltf_export.py, io/obj_sequence.py, io/usd_export.py; docs/exports.md)."""

from __future__ import annotations

import json
import struct
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from animated_mesh import cylinder, frame, frames, png_bytes, with_texture
from conftest import need
from layeranim_rs import FormatError, TriMesh
from layeranim_rs.io.gltf_export import export_glb, split_seams
from layeranim_rs.io.pc2 import HEADER_SIZE, PC2Writer, read_pc2, read_pc2_header, write_pc2
from layeranim_rs.io.texture import Texture

pygltflib = pytest.importorskip("pygltflib")


def textured(tmp_path: Path) -> tuple[TriMesh, Path]:
    """A cylinder whose texture file exists beside a (virtual) mesh file."""
    src = tmp_path / "src"
    src.mkdir()
    (src / "skin.png").write_bytes(png_bytes())
    return cylinder(4, 6, texture="skin.png"), src / "mesh.obj"


def listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# ------------------------------------------------------------------ PC2


def test_pc2_round_trip_exact(tmp_path: Path) -> None:
    m = cylinder()
    fr = frames(m, 5)
    p = tmp_path / "a.pc2"
    assert write_pc2(p, fr, start_frame=3.0, sample_rate=0.5) == 5
    data = p.read_bytes()
    # the header, field by field (little-endian)
    assert data[:12] == b"POINTCACHE2\0"
    assert struct.unpack_from("<iiffi", data, 12) == (1, m.n_vertices, 3.0, 0.5, 5)
    assert len(data) == 32 + 5 * m.n_vertices * 12
    pc = read_pc2(p)
    assert (pc.n_samples, pc.n_points, pc.start_frame, pc.sample_rate) == (5, 24, 3.0, 0.5)
    assert pc.frames.dtype == np.float32
    np.testing.assert_array_equal(pc.frames, fr)
    np.testing.assert_array_equal(read_pc2(p, mmap=True).frames, fr)


def test_pc2_streaming_writer(tmp_path: Path) -> None:
    m = cylinder()
    p = tmp_path / "s.pc2"
    with PC2Writer(p, m.n_vertices) as w:
        for k in range(7):
            w.write_frame(frame(m, k).astype(np.float64))  # converted to float32
            assert not p.exists()  # appears only at close
    assert read_pc2_header(p) == (24, 0.0, 1.0, 7)
    np.testing.assert_array_equal(read_pc2(p).frames[6], frame(m, 6))


def test_pc2_exception_or_interrupt_leaves_nothing(tmp_path: Path) -> None:
    m = cylinder()
    (tmp_path / "keep.pc2").write_bytes(b"old")
    for exc in (RuntimeError, KeyboardInterrupt):
        with pytest.raises(exc), PC2Writer(tmp_path / "keep.pc2", m.n_vertices) as w:
            w.write_frame(frame(m, 0))
            raise exc()
    assert listing(tmp_path) == ["keep.pc2"]
    assert (tmp_path / "keep.pc2").read_bytes() == b"old"
    with pytest.raises(ValueError, match=r"frame 1 has shape \(3, 3\)"):
        write_pc2(tmp_path / "bad.pc2", [frame(m, 0), np.zeros((3, 3))])
    nan = frame(m, 0)
    nan[4, 1] = np.nan
    with pytest.raises(ValueError, match="frame 0 row 4 is not finite"):
        write_pc2(tmp_path / "bad.pc2", [nan])
    assert listing(tmp_path) == ["keep.pc2"]


def test_pc2_reader_rejects_bad_files(tmp_path: Path) -> None:
    m = cylinder()
    good = tmp_path / "g.pc2"
    write_pc2(good, frames(m, 3))
    data = good.read_bytes()
    cases = {
        "short.pc2": (data[:20], r"byte 20: file ends inside the 32-byte PC2 header"),
        "magic.pc2": (b"POINTCACHE3\0" + data[12:], r"byte 0: expected the PC2 signature"),
        "version.pc2": (data[:12] + struct.pack("<i", 2) + data[16:], r"byte 12: .*version 2"),
        "trunc.pc2": (data[:-5], rf"byte {len(data) - 5}: file truncated: header declares 3"),
        "trail.pc2": (data + b"xx", rf"byte {len(data)}: file has trailing bytes"),
        "count.pc2": (data[:28] + struct.pack("<i", -1) + data[32:], r"byte 28: negative"),
    }
    for name, (blob, msg) in cases.items():
        (tmp_path / name).write_bytes(blob)
        with pytest.raises(FormatError, match=msg) as ei:
            read_pc2(tmp_path / name)
        assert name in str(ei.value)
    assert HEADER_SIZE == 32


# ------------------------------------------------------------------ glTF


def load_glb(path: Path) -> tuple[Any, Any]:
    """Load with pygltflib, run its validator and the structural checks of the spec
    (aligned views inside the buffer, sampler key counts); return (gltf, accessor
    decoder)."""
    from pygltflib.validator import validate

    g = pygltflib.GLTF2().load(str(path))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "provisional function"
        assert validate(g, warning=True) == []
    blob = g.binary_blob()
    assert len(g.buffers) == 1 and 0 <= len(blob) - g.buffers[0].byteLength < 4
    for bv in g.bufferViews:
        assert bv.byteOffset % 4 == 0 and bv.byteOffset + bv.byteLength <= len(blob)
    for anim in g.animations:
        for s in anim.samplers:
            n_in, n_out = g.accessors[s.input].count, g.accessors[s.output].count
            assert g.accessors[s.input].min and g.accessors[s.input].max
            assert n_out % n_in == 0

    def view(bv_index: int, offset: int, dt: str, count: int) -> np.ndarray:
        bv = g.bufferViews[bv_index]
        off = (bv.byteOffset or 0) + (offset or 0)
        assert off % 4 == 0
        assert off + count * 4 <= (bv.byteOffset or 0) + bv.byteLength
        return np.frombuffer(blob, dtype=dt, count=count, offset=off)

    def acc(i: int) -> np.ndarray:
        a = g.accessors[i]
        ncomp = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[a.type]
        dt = {5126: "<f4", 5125: "<u4"}[a.componentType]
        if a.bufferView is None:  # zeros unless sparse says otherwise (spec 3.6.2.3)
            out = np.zeros(a.count * ncomp, dtype=dt)
        else:
            out = view(a.bufferView, a.byteOffset, dt, a.count * ncomp).copy()
        if a.sparse is not None:
            sp = a.sparse
            assert sp.indices.componentType == 5125
            idx = view(sp.indices.bufferView, sp.indices.byteOffset, "<u4", sp.count)
            vals = view(sp.values.bufferView, sp.values.byteOffset, dt, sp.count * ncomp)
            assert (np.diff(idx.astype(np.int64)) > 0).all()  # strictly increasing
            out.reshape(a.count, ncomp)[idx] = vals.reshape(sp.count, ncomp)
        return out.reshape(a.count, ncomp)

    return g, acc


def check_bounds(g: Any, acc: Any) -> int:
    """Every accessor with min/max has exactly the bounds of its data; POSITION
    accessors must have them. Returns how many were checked."""
    positions = set()
    for m in g.meshes:
        for p in m.primitives:
            positions.add(p.attributes.POSITION)
            for t in p.targets or []:
                positions.add(t["POSITION"])
    checked = 0
    for i, a in enumerate(g.accessors):
        if i in positions:
            assert a.min and a.max, f"POSITION accessor {i} lacks bounds"
        if a.min:
            d = acc(i)
            assert a.min == [float(x) for x in d.min(axis=0)]
            assert a.max == [float(x) for x in d.max(axis=0)]
            checked += 1
    return checked


def test_split_seams_is_consistent() -> None:
    m = cylinder(4, 6)
    vmap, uvmap, faces = split_seams(m)
    assert uvmap is not None
    # the seam column: 4 rings × 1 extra vertex
    assert len(vmap) == m.n_vertices + 4
    np.testing.assert_array_equal(vmap[faces], m.faces)
    np.testing.assert_array_equal(uvmap[faces], m.uv_faces)
    plain = TriMesh(m.vertices, m.faces)
    pv, pu, pf = split_seams(plain)
    assert pu is None
    np.testing.assert_array_equal(pv, np.arange(m.n_vertices))
    np.testing.assert_array_equal(pf, m.faces)


@pytest.mark.parametrize(
    ("interpolation", "sparse"), [("LINEAR", False), ("STEP", False), ("LINEAR", True)]
)
def test_glb_morph_targets_decode_to_the_frames(
    tmp_path: Path, interpolation: str, sparse: bool
) -> None:
    mesh, mesh_path = textured(tmp_path)
    fr = frames(mesh, 6)
    out = tmp_path / "anim.glb"
    stats = export_glb(
        out, mesh, fr, fps=12.0, mesh_path=mesh_path, interpolation=interpolation,
        sparse_weights=sparse, progress=False,
    )  # fmt: skip
    assert stats.frames == 6 and stats.bytes == out.stat().st_size
    raw = out.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", raw)
    assert (magic, version, length) == (b"glTF", 2, len(raw))
    js_len, js_tag = struct.unpack_from("<I4s", raw, 12)
    assert js_tag == b"JSON" and js_len % 4 == 0
    bin_len, bin_tag = struct.unpack_from("<I4s", raw, 20 + js_len)
    assert bin_tag == b"BIN\0" and bin_len % 4 == 0 and 28 + js_len + bin_len == len(raw)
    json.loads(raw[20 : 20 + js_len])

    g, acc = load_glb(out)
    assert g.asset.version == "2.0"
    assert check_bounds(g, acc) >= 7  # base + 6 targets (+ times)
    vmap, uvmap, faces = split_seams(mesh)
    prim = g.meshes[0].primitives[0]
    base = acc(prim.attributes.POSITION)
    np.testing.assert_array_equal(base, mesh.vertices[vmap])
    np.testing.assert_array_equal(acc(prim.indices).reshape(-1, 3), faces)
    uv = acc(prim.attributes.TEXCOORD_0)
    np.testing.assert_allclose(uv[:, 0], mesh.uvs[uvmap, 0])
    np.testing.assert_allclose(uv[:, 1], 1.0 - mesh.uvs[uvmap, 1], atol=1e-7)
    normals = acc(prim.attributes.NORMAL)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)
    assert len(prim.targets) == 6
    for k, t in enumerate(prim.targets):
        pos = base + acc(t["POSITION"])
        np.testing.assert_allclose(pos, fr[k][vmap], atol=1e-6)
        n_k = mesh.with_vertices(fr[k]).vertex_normals()[vmap]
        np.testing.assert_allclose(normals + acc(t["NORMAL"]), n_k, atol=1e-6)
    assert g.meshes[0].extras["targetNames"][0] == "frame_0001"
    # animation: key k at k/fps, weight 1 on target k
    (anim,) = g.animations
    s = anim.samplers[0]
    assert s.interpolation == interpolation
    assert anim.channels[0].target.path == "weights" and anim.channels[0].target.node == 0
    np.testing.assert_allclose(acc(s.input).ravel(), np.arange(6) / 12.0, rtol=1e-7)
    np.testing.assert_array_equal(acc(s.output).reshape(6, 6), np.eye(6))
    assert (g.accessors[s.output].sparse is not None) == sparse
    # the texture is embedded, with a material using it
    img = g.images[0]
    assert img.mimeType == "image/png"
    bv = g.bufferViews[img.bufferView]
    blob = g.binary_blob()
    assert blob[bv.byteOffset : bv.byteOffset + bv.byteLength] == png_bytes()
    mat = g.materials[prim.material]
    assert mat.pbrMetallicRoughness.baseColorTexture.index == 0


def test_glb_nodes_mode(tmp_path: Path) -> None:
    mesh = cylinder(4, 6)
    fr = frames(mesh, 4)
    out = tmp_path / "nodes.glb"
    export_glb(out, mesh, iter(list(fr)), mode="nodes", fps=2.0, progress=False)
    g, acc = load_glb(out)
    check_bounds(g, acc)
    vmap, _, _ = split_seams(mesh)
    assert len(g.meshes) == 4 and g.nodes[0].children == [1, 2, 3, 4]
    for k in range(4):
        prim = g.meshes[g.nodes[k + 1].mesh].primitives[0]
        np.testing.assert_array_equal(acc(prim.attributes.POSITION), fr[k][vmap])
    (anim,) = g.animations
    # node k is shown (scale 1) from k/fps until (k+1)/fps, hidden otherwise
    for k, ch in enumerate(anim.channels):
        assert ch.target.path == "scale" and ch.target.node == k + 1
        s = anim.samplers[ch.sampler]
        t, v = acc(s.input).ravel(), acc(s.output)[:, 0]
        assert s.interpolation == "STEP"
        shown = [float(v[np.searchsorted(t, q, side="right") - 1]) for q in (k / 2.0 + 0.1,)]
        assert shown == [1.0]
        if k > 0:
            assert v[0] == 0.0 and t[0] == 0.0
        if k < 3:
            assert v[-1] == 0.0 and t[-1] == pytest.approx((k + 1) / 2.0)


def test_glb_guards_and_atomicity(tmp_path: Path) -> None:
    mesh = cylinder()
    with pytest.raises(ValueError, match="over the limit"):
        export_glb(tmp_path / "big.glb", mesh, frames(mesh, 50), max_bytes=10_000)
    with pytest.raises(ValueError, match="max_frames"):
        export_glb(tmp_path / "big.glb", mesh, frames(mesh, 5), max_frames=4)

    def interrupted() -> Iterator[np.ndarray]:
        yield frame(mesh, 0)
        yield frame(mesh, 1)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        export_glb(tmp_path / "x.glb", mesh, interrupted(), progress=False)
    with pytest.raises(ValueError, match="frame 1 has shape"):
        export_glb(tmp_path / "x.glb", mesh, [frame(mesh, 0), np.zeros((2, 3))])
    with pytest.raises(ValueError, match="neither PNG nor JPEG"):
        export_glb(tmp_path / "x.glb", mesh, [frame(mesh, 0)], texture=Texture("a.bmp", b"BM.."))
    assert listing(tmp_path) == []


# ------------------------------------------------------------------ OBJ


def obj_io_available() -> None:
    try:
        import layeranim_rs.io.obj  # noqa: F401
    except ImportError as e:
        pytest.skip(f"OBJ I/O not available: {e}")


def test_obj_sequence_round_trip(tmp_path: Path) -> None:
    obj_io_available()
    from layeranim_rs import load_mesh
    from layeranim_rs.io.obj_sequence import export_obj_sequence

    mesh, mesh_path = textured(tmp_path)
    fr = frames(mesh, 3)
    out = tmp_path / "seq"
    out.mkdir()
    paths = export_obj_sequence(out, mesh, fr, name="walk", mesh_path=mesh_path, progress=False)
    assert [p.name for p in paths] == ["walk_0001.obj", "walk_0002.obj", "walk_0003.obj"]
    assert listing(out) == ["skin.png", "walk.mtl", *[p.name for p in paths]]
    assert (out / "skin.png").read_bytes() == png_bytes()
    assert "map_Kd skin.png" in (out / "walk.mtl").read_text()
    for k, p in enumerate(paths):
        got = load_mesh(p)
        np.testing.assert_array_equal(got.vertices, fr[k])
        np.testing.assert_array_equal(got.faces, mesh.faces)
        np.testing.assert_array_equal(got.uvs, mesh.uvs)
        np.testing.assert_array_equal(got.uv_faces, mesh.uv_faces)
        assert got.material_library == "walk.mtl" and got.texture == "skin.png"


def test_obj_sequence_interrupted_leaves_nothing(tmp_path: Path) -> None:
    obj_io_available()
    from layeranim_rs.io.obj_sequence import export_obj_sequence

    mesh, mesh_path = textured(tmp_path)
    out = tmp_path / "seq"
    out.mkdir()

    def interrupted() -> Iterator[np.ndarray]:
        yield frame(mesh, 0)
        yield frame(mesh, 1)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        export_obj_sequence(out, mesh, interrupted(), mesh_path=mesh_path, progress=False)
    assert listing(out) == []
    # a folder the export created is removed again
    with pytest.raises(KeyboardInterrupt):
        export_obj_sequence(out / "new", mesh, interrupted(), mesh_path=mesh_path)
    assert listing(out) == []
    paths = export_obj_sequence(out / "new", mesh, frames(mesh, 2), mesh_path=mesh_path)
    assert [p.parent.name for p in paths] == ["new", "new"]


def test_pc2_with_rest_obj_reproduces_the_frames(tmp_path: Path) -> None:
    obj_io_available()
    from layeranim_rs import load_mesh
    from layeranim_rs.io.obj_sequence import export_pc2_with_obj

    mesh, mesh_path = textured(tmp_path)
    fr = frames(mesh, 4)
    out = tmp_path / "out"
    out.mkdir()
    obj, pc2 = export_pc2_with_obj(out / "walk.pc2", mesh, fr, mesh_path=mesh_path)
    assert listing(out) == ["skin.png", "walk.mtl", "walk.obj", "walk.pc2"]
    rest = load_mesh(obj)
    np.testing.assert_array_equal(rest.vertices, mesh.vertices)
    np.testing.assert_array_equal(rest.uvs, mesh.uvs)
    cache = read_pc2(pc2)
    assert cache.n_points == rest.n_vertices and cache.start_frame == 1.0
    for k in range(4):
        # what Blender's Mesh Cache does: the OBJ's vertices replaced by sample k
        np.testing.assert_array_equal(rest.with_vertices(cache.frames[k]).vertices, fr[k])


# ------------------------------------------------------------------ USD


def test_usd_time_sampled_points(tmp_path: Path) -> None:
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom

    from layeranim_rs.io.usd_export import export_usd

    mesh, mesh_path = textured(tmp_path)
    fr = frames(mesh, 3)
    out = tmp_path / "out"
    out.mkdir()
    for suffix in (".usda", ".usdc"):
        p = out / f"anim{suffix}"
        assert export_usd(p, mesh, fr, fps=30.0, mesh_path=mesh_path, progress=False) == 3
        stage = Usd.Stage.Open(str(p))
        assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 3.0)
        assert stage.GetTimeCodesPerSecond() == 30.0
        geom = UsdGeom.Mesh(stage.GetPrimAtPath("/root/mesh"))
        for k in range(3):
            pts = np.array(geom.GetPointsAttr().Get(Usd.TimeCode(1 + k)), dtype=np.float32)
            np.testing.assert_array_equal(pts, fr[k])
        idx = np.array(geom.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        np.testing.assert_array_equal(idx, mesh.faces)
        st = UsdGeom.PrimvarsAPI(geom).GetPrimvar("st")
        np.testing.assert_array_equal(np.array(st.Get(), dtype=np.float32), mesh.uvs)
        np.testing.assert_array_equal(np.array(st.GetIndices()).reshape(-1, 3), mesh.uv_faces)
    assert listing(out) == ["anim.usda", "anim.usdc", "skin.png"]


def test_usd_stage_metadata(tmp_path: Path) -> None:
    """The stage says its unit, up axis and rate, so Blender and other importers
    neither shrink the figure 100× (USD's default is centimetres) nor retime it;
    the primvar reader's varname is typed as the UsdPreviewSurface schema says."""
    pytest.importorskip("pxr")
    from pxr import Sdf, Usd, UsdGeom

    from layeranim_rs.io.usd_export import export_usd

    mesh, mesh_path = textured(tmp_path)
    p = tmp_path / "m.usda"
    export_usd(p, mesh, frames(mesh, 2), fps=24.0, mesh_path=mesh_path, progress=False)
    stage = Usd.Stage.Open(str(p))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.HasAuthoredMetadata("metersPerUnit")
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert stage.GetTimeCodesPerSecond() == 24.0
    assert stage.GetFramesPerSecond() == 24.0
    reader = stage.GetPrimAtPath("/root/material/st_reader")
    assert reader.GetAttribute("inputs:varname").GetTypeName() == Sdf.ValueTypeNames.String
    q = tmp_path / "mm.usdc"
    export_usd(
        q,
        mesh,
        frames(mesh, 2),
        mesh_path=mesh_path,
        meters_per_unit=0.001,
        up_axis="z",
        progress=False,
    )
    stage = Usd.Stage.Open(str(q))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.001
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    for bad in ({"meters_per_unit": 0.0}, {"meters_per_unit": float("nan")}, {"up_axis": "x"}):
        with pytest.raises(ValueError):
            export_usd(
                tmp_path / "bad.usda", cylinder(), frames(cylinder(), 2), progress=False, **bad
            )
    assert not (tmp_path / "bad.usda").exists()
    # OpenUSD's own validators (the ones behind usdchecker) find nothing to flag
    validation = pytest.importorskip("pxr.UsdValidation")
    ctx = validation.ValidationContext(validation.ValidationRegistry().GetOrLoadAllValidators())
    assert [e.GetName() for e in ctx.Validate(Usd.Stage.Open(str(p)))] == []


def test_usd_bad_input(tmp_path: Path) -> None:
    from layeranim_rs.io.usd_export import export_usd, usd_available

    if not usd_available():
        pytest.skip("usd-core is not installed")
    mesh = cylinder()
    with pytest.raises(ValueError, match="suffix"):
        export_usd(tmp_path / "a.abc", mesh, frames(mesh, 2))
    with pytest.raises(ValueError, match="frame 1"):
        export_usd(tmp_path / "a.usda", mesh, [frame(mesh, 0), np.zeros((2, 3))])
    assert listing(tmp_path) == []


# ------------------------------------------------------------------ real data


def test_spot_keeps_texture_through_glb(shared_data: Path, tmp_path: Path) -> None:
    obj_io_available()
    from layeranim_rs import load_mesh

    spot_path = need(shared_data / "spot" / "spot_triangulated.obj")
    spot = with_texture(load_mesh(spot_path), "spot_texture.png")  # no .mtl upstream
    assert spot.uvs is not None
    fr = frames(spot, 3)
    out = tmp_path / "spot.glb"
    export_glb(out, spot, fr, mesh_path=spot_path, progress=False)
    g, acc = load_glb(out)
    check_bounds(g, acc)
    vmap, uvmap, _ = split_seams(spot)
    prim = g.meshes[0].primitives[0]
    assert acc(prim.attributes.POSITION).shape[0] == len(vmap) > spot.n_vertices
    uv = acc(prim.attributes.TEXCOORD_0)
    np.testing.assert_allclose(uv[:, 1], 1.0 - spot.uvs[uvmap, 1], atol=1e-6)
    img = g.images[0]
    bv = g.bufferViews[img.bufferView]
    png = (shared_data / "spot" / "spot_texture.png").read_bytes()
    assert g.binary_blob()[bv.byteOffset : bv.byteOffset + bv.byteLength] == png
    for k, t in enumerate(prim.targets):
        np.testing.assert_allclose(
            acc(prim.attributes.POSITION) + acc(t["POSITION"]), fr[k][vmap], atol=1e-6
        )


def test_spot_keeps_texture_through_pc2_and_obj(shared_data: Path, tmp_path: Path) -> None:
    obj_io_available()
    from layeranim_rs import load_mesh
    from layeranim_rs.io.obj_sequence import export_obj_sequence, export_pc2_with_obj

    spot_path = need(shared_data / "spot" / "spot_triangulated.obj")
    spot = with_texture(load_mesh(spot_path), "spot_texture.png")
    png = (shared_data / "spot" / "spot_texture.png").read_bytes()
    fr = frames(spot, 2)
    obj, pc2 = export_pc2_with_obj(tmp_path / "spot", spot, fr, mesh_path=spot_path)
    (seq,) = export_obj_sequence(tmp_path, spot, fr[1:], name="seq", mesh_path=spot_path)
    assert (tmp_path / "spot_texture.png").read_bytes() == png
    for p in (obj, seq):
        got = load_mesh(p)
        assert got.texture == "spot_texture.png"
        np.testing.assert_array_equal(got.uvs, spot.uvs)
        np.testing.assert_array_equal(got.uv_faces, spot.uv_faces)
    rest = load_mesh(obj)
    cache = read_pc2(pc2)
    for k in range(2):
        np.testing.assert_array_equal(rest.with_vertices(cache.frames[k]).vertices, fr[k])
    np.testing.assert_array_equal(load_mesh(seq).vertices, fr[1])


# ------------------------------------------------------------------ dispatch and CLI


def test_save_animation_by_suffix(tmp_path: Path) -> None:
    obj_io_available()
    from layeranim_rs.io.animation import save_animation

    mesh, mesh_path = textured(tmp_path)
    fr = frames(mesh, 3)
    out = tmp_path / "out"
    out.mkdir()
    (glb,) = save_animation(out / "a.glb", mesh, fr, fps=10.0, mesh_path=mesh_path)
    assert load_glb(glb)[0].extras["fps"] == 10.0
    pc2, obj = save_animation(out / "b.pc2", mesh, fr, fps=10.0, mesh_path=mesh_path)
    assert (pc2.name, obj.name) == ("b.pc2", "b.obj")
    seq = save_animation(f"{out / 'seq'}/", mesh, fr, mesh_path=mesh_path, progress=False)
    assert [p.name for p in seq] == ["frame_0001.obj", "frame_0002.obj", "frame_0003.obj"]
    with pytest.raises(ValueError, match=r"unknown animation format '\.fbx'"):
        save_animation(out / "a.fbx", mesh, fr)
    with pytest.raises(TypeError):
        save_animation(out / "c.glb", mesh, fr, colour="red")


def test_cli_convert_pc2_to_glb(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    obj_io_available()
    from layeranim_rs.cli import main
    from layeranim_rs.io.obj_sequence import export_pc2_with_obj

    mesh, mesh_path = textured(tmp_path)
    fr = frames(mesh, 4)
    obj, pc2 = export_pc2_with_obj(tmp_path / "walk", mesh, fr, mesh_path=mesh_path)
    out = tmp_path / "walk.glb"
    assert main(["convert", str(obj), str(pc2), "-o", str(out), "--fps", "8"]) == 0
    assert "wrote 4 frames" in capsys.readouterr().out
    g, acc = load_glb(out)
    vmap, _, _ = split_seams(mesh)
    prim = g.meshes[0].primitives[0]
    for k in range(4):
        pos = acc(prim.attributes.POSITION) + acc(prim.targets[k]["POSITION"])
        np.testing.assert_allclose(pos, fr[k][vmap], atol=1e-6)
    assert g.images[0].mimeType == "image/png"  # texture carried via the rest OBJ's .mtl
    # a cache that does not match the mesh is refused with both counts named
    write_pc2(tmp_path / "short.pc2", np.zeros((2, 5, 3)))
    assert main(["convert", str(obj), str(tmp_path / "short.pc2"), "-o", str(out)]) == 1
    assert "5 points per sample" in capsys.readouterr().err


# ------------------------------------------------------------------ properties


@settings(max_examples=40, deadline=None)
@given(
    arrays(
        np.float32,
        st.tuples(st.integers(0, 5), st.integers(0, 7), st.just(3)),
        elements=st.floats(-1e6, 1e6, width=32),
    ),
    st.floats(-1024, 1024, width=32),
    st.floats(0.125, 8, width=32),
)
def test_pc2_round_trip_property(a: np.ndarray, start: float, rate: float) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "p.pc2"
        with PC2Writer(p, a.shape[1], start, rate) as w:
            for v in a:
                w.write_frame(v)
        pc = read_pc2(p)
        assert pc.frames.shape == a.shape
        np.testing.assert_array_equal(pc.frames, a)
        assert (pc.start_frame, pc.sample_rate) == (start, rate)


def test_glb_long_animations_get_sparse_weights(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from layeranim_rs.io import gltf_export

    monkeypatch.setattr(gltf_export, "SPARSE_WEIGHTS_FROM", 3)
    mesh = cylinder()
    export_glb(tmp_path / "a.glb", mesh, frames(mesh, 3), progress=False)
    export_glb(tmp_path / "b.glb", mesh, frames(mesh, 4), progress=False)
    for name, sparse, n in (("a.glb", False, 3), ("b.glb", True, 4)):
        g, acc = load_glb(tmp_path / name)
        out = g.animations[0].samplers[0].output
        assert (g.accessors[out].sparse is not None) == sparse
        np.testing.assert_array_equal(acc(out).reshape(n, n), np.eye(n))


def test_usd_without_usd_core(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    from layeranim_rs.io.usd_export import export_usd, usd_available

    monkeypatch.setitem(sys.modules, "pxr", None)  # import pxr now raises ImportError
    assert not usd_available()
    mesh = cylinder()
    with pytest.raises(ImportError, match="pip install usd-core"):
        export_usd(tmp_path / "a.usda", mesh, frames(mesh, 2))
    assert listing(tmp_path) == []
