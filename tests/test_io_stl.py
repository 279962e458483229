"""STL reading and writing: files written by hand (binary and ascii variants), round
trips, welding, real scans fused from STL, every bad-file case."""

from __future__ import annotations

import struct

import numpy as np
import pytest

import layeranim_rs as la
from conftest import need
from layeranim_rs import FormatError, TriMesh, load_mesh, save_mesh
from layeranim_rs.io import stl

# a unit tetrahedron, counter-clockwise seen from outside
TET_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.uint32)


def _binary(corners: np.ndarray, header: bytes = b"made by hand") -> bytes:
    out = header.ljust(80, b"\0") + struct.pack("<I", len(corners))
    for tri in corners:
        out += struct.pack("<3f", 0, 0, 0) + struct.pack("<9f", *tri.ravel()) + b"\0\0"
    return out


def _ascii(
    corners: np.ndarray, name: str = "part", newline: str = "\n", upper: bool = False
) -> str:
    lines = [f"solid {name}"]
    for tri in corners:
        lines += ["  facet normal 0 0 0", "    outer loop"]
        lines += [f"      vertex {x:.9g} {y:.9g} {z:.9g}" for x, y, z in tri]
        lines += ["    endloop", "  endfacet"]
    lines.append(f"endsolid {name}")
    text = newline.join(lines) + newline
    return text.upper() if upper else text


def _same_triangles(a: TriMesh, b: TriMesh) -> bool:
    return np.array_equal(a.vertices[a.faces], b.vertices[b.faces])


def test_hand_written_binary_and_ascii_load_welded(tmp_path):
    corners = TET_V[TET_F]
    variants = {
        "b.stl": _binary(corners),
        # a binary file whose header starts with 'solid' (some exporters do this)
        "bs.stl": _binary(corners, b"solid exported as binary"),
        "a.stl": _ascii(corners).encode(),
        "crlf.stl": _ascii(corners, name="with spaces in it", newline="\r\n").encode(),
        "upper.stl": _ascii(corners, upper=True).encode(),
        # two solids in one file
        "two.stl": (_ascii(corners[:2], "one") + _ascii(corners[2:], "two")).encode(),
    }
    for name, data in variants.items():
        (tmp_path / name).write_bytes(data)
        m = load_mesh(tmp_path / name)
        assert m.n_vertices == 4 and m.n_faces == 4, name
        # the corners welded, numbered as first seen: 0, 2, 1, 3
        assert np.array_equal(m.vertices, TET_V[[0, 2, 1, 3]]), name
        assert _same_triangles(m, TriMesh(TET_V, TET_F)), name
        assert m.signed_volume() > 0, name


def test_round_trips_keep_every_triangle(tmp_path):
    rng = np.random.default_rng(3)
    v = rng.normal(size=(200, 3)).astype(np.float32)
    f = rng.integers(0, 200, size=(300, 3)).astype(np.uint32)
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    m = TriMesh(v, f)
    for enc in ["binary", "ascii"]:
        path = tmp_path / f"r.{enc}.stl"
        save_mesh(m, path, encoding=enc)
        r = load_mesh(path)
        assert _same_triangles(r, m), enc
        assert r.n_vertices == len(np.unique(f)), enc


def test_weld_merges_equal_positions_in_first_seen_order():
    pos = np.array([[1, 2, 3], [0, -0.0, 0], [4, 5, 6], [1, 2, 3], [0, 0, 0], [4, 5, 6.5]])
    v, f = stl.weld(pos)
    assert v.tolist() == [[1, 2, 3], [0, 0, 0], [4, 5, 6], [4, 5, 6.5]]
    assert f.tolist() == [[0, 1, 2], [0, 1, 3]]
    v, f = stl.weld(np.zeros((0, 3)))
    assert v.shape == (0, 3) and f.shape == (0, 3)


def test_written_files_follow_the_format(tmp_path):
    m = TriMesh(TET_V, TET_F)
    save_mesh(m, tmp_path / "t.stl")
    data = (tmp_path / "t.stl").read_bytes()
    assert len(data) == 84 + 50 * 4 and struct.unpack_from("<I", data, 80) == (4,)
    # the facet normal is the unit normal of the corners
    n = np.frombuffer(data, "<f4", count=3, offset=84)
    assert np.allclose(n, [0, 0, -1])
    save_mesh(m, tmp_path / "t.ascii.stl", encoding="ascii")
    text = (tmp_path / "t.ascii.stl").read_text()
    assert text.startswith("solid ") and text.rstrip().split("\n")[-1].startswith("endsolid")
    assert text.count("facet normal") == 4 and text.count("vertex") == 12
    with pytest.raises(ValueError, match="encoding"):
        save_mesh(m, tmp_path / "x.stl", encoding="utf8")
    with pytest.raises(TypeError, match="encoding"):
        save_mesh(m, tmp_path / "x.stl", colours=True)
    assert not (tmp_path / "x.stl").exists()


def _bad(tmp_path, name: str, data: bytes) -> str:
    (tmp_path / name).write_bytes(data)
    with pytest.raises(FormatError) as e:
        load_mesh(tmp_path / name)
    assert str(tmp_path / name) in str(e.value)
    return str(e.value)


def test_bad_files_name_file_and_position(tmp_path):
    corners = TET_V[TET_F]
    assert "empty" in _bad(tmp_path, "empty.stl", b"")
    assert "84-byte header" in _bad(tmp_path, "short.stl", b"\0" * 40)
    msg = _bad(tmp_path, "trunc.stl", _binary(corners)[:-7])
    assert "byte 80" in msg and "4 triangles" in msg and "284 bytes" in msg
    # the same cut short, with a header that starts with 'solid'
    msg = _bad(tmp_path, "trunc2.stl", _binary(corners, b"solid binary")[:-7])
    assert "byte 80" in msg and "284 bytes" in msg
    text = _ascii(corners)
    lines = text.split("\n")
    # a misspelt keyword: the first facet's endloop, line 7
    assert lines[6].strip() == "endloop"
    msg = _bad(tmp_path, "kw.stl", text.replace("endloop", "end_loop", 1).encode())
    assert "line 7" in msg and "facet 0" in msg and "'endloop'" in msg and "'end_loop'" in msg
    msg = _bad(tmp_path, "num.stl", text.replace("vertex 1 0 0", "vertex 1 zero 0", 1).encode())
    assert "line" in msg and "'zero' is not a number" in msg
    line = 1 + next(i for i, s in enumerate(lines) if "zero" in s.replace("1 0 0", "1 zero 0"))
    assert f"line {line}" in msg
    # cut inside the last facet
    cut = text[: text.rindex("endloop")]
    msg = _bad(tmp_path, "cut.stl", cut.encode())
    assert "facet 3" in msg and "expected 'endloop', got the end" in msg
    # a missing coordinate shifts the keywords: the first one out of place is named
    msg = _bad(tmp_path, "missing.stl", text.replace("vertex 0 1 0", "vertex 0 1", 1).encode())
    assert "expected" in msg and "line" in msg
    nan = corners.copy()
    nan[2, 1, 0] = np.nan
    msg = _bad(tmp_path, "nan.stl", _binary(nan))
    assert "triangle 2" in msg and f"byte {84 + 100}" in msg and "not finite" in msg
    msg = _bad(tmp_path, "nan.ascii.stl", _ascii(nan).encode())
    assert "line 16" in msg and "facet 2" in msg and "not finite" in msg


def test_a_triangle_soup_cannot_fuse_unwelded_but_can_welded(tmp_path):
    # a sphere patch as separate triangles (what an STL stores)
    u, w = np.meshgrid(np.linspace(0.2, 1.2, 40), np.linspace(0.2, 1.2, 40))
    pts = np.stack([np.cos(u) * np.sin(w), np.sin(u) * np.sin(w), np.cos(w)], -1).reshape(-1, 3)
    i = np.arange(1600).reshape(40, 40)
    a, b, c, d = i[:-1, :-1], i[:-1, 1:], i[1:, :-1], i[1:, 1:]
    faces = np.concatenate([np.stack([a, d, b], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)
    mesh = TriMesh(pts.astype(np.float32), faces.astype(np.uint32))
    if mesh.signed_volume() < 0:
        mesh = TriMesh(mesh.vertices, mesh.faces[:, ::-1].copy())
    soup = mesh.vertices[mesh.faces].reshape(-1, 3)
    vol = la.Fusion(0.02)
    vol.integrate((soup, np.arange(len(soup), dtype=np.uint32).reshape(-1, 3)))
    with pytest.raises(la.InvalidInputError, match="weld"):
        vol.extract_mesh()
    save_mesh(mesh, tmp_path / "patch.stl")
    fused = la.fuse(tmp_path / "patch.stl", voxel_size=0.02)
    direct = la.fuse([mesh], voxel_size=0.02)
    assert fused.n_faces > 1000 and abs(fused.n_faces - direct.n_faces) <= 0.01 * direct.n_faces


@pytest.mark.slow
def test_bunny_scans_fuse_the_same_from_stl(tmp_path, shared_data):
    conf = need(shared_data / "bunny_scans" / "bun.conf")
    from layeranim_rs.fusion import iter_patches

    patches = [m for _, m in iter_patches(conf)][:3]
    for k, m in enumerate(patches):
        save_mesh(m, tmp_path / f"scan{k}.stl")
        r = load_mesh(tmp_path / f"scan{k}.stl")
        assert _same_triangles(r, m) and r.n_vertices == len(np.unique(m.faces))
    from_stl = la.fuse(tmp_path, voxel_size=0.001)
    direct = la.fuse(patches, voxel_size=0.001)
    assert abs(from_stl.n_faces - direct.n_faces) <= 0.002 * direct.n_faces
    d = la.AabbTree(direct).closest_points(from_stl.vertices)[2]
    assert np.percentile(d, 99) < 1e-5
