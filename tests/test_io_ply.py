"""PLY reading and writing: real Stanford data, round trips, every bad-file case."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

import layeranim_rs as la
from conftest import need
from layeranim_rs import FormatError, TriMesh, load_mesh, save_mesh
from layeranim_rs._core import triangulate_range_grid
from layeranim_rs.io import ply

ENCODINGS = ["ascii", "binary_little_endian", "binary_big_endian"]


def rich_mesh(per_vertex_uv: bool = True) -> TriMesh:
    rng = np.random.default_rng(7)
    v = rng.normal(size=(6, 3)).astype(np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3], [3, 4, 5], [1, 5, 4]], np.uint32)
    attrs = {
        "normal": rng.normal(size=(6, 3)).astype(np.float32),
        "color": rng.integers(0, 256, size=(6, 4)).astype(np.uint8),
        "confidence": rng.random(6).astype(np.float32),
        "feature": rng.random((6, 2)).astype(np.float32),
    }
    if per_vertex_uv:
        uvs, uvf = rng.random((6, 2)).astype(np.float32), f
    else:
        uvs = rng.random((12, 2)).astype(np.float32)
        uvf = np.arange(12, dtype=np.uint32).reshape(4, 3)
    return TriMesh(v, f, uvs=uvs, uv_faces=uvf, attributes=attrs, texture="skin.png")


@pytest.mark.parametrize(
    ("name", "nv", "nf"),
    [
        ("bun_zipper.ply", 35947, 69451),
        ("bun_zipper_res2.ply", 8171, 16301),
        ("bun_zipper_res3.ply", 1889, 3851),
        ("bun_zipper_res4.ply", 453, 948),
    ],
)
def test_stanford_reconstructions_load_with_the_stated_counts(shared_data, name, nv, nf):
    m = load_mesh(need(shared_data / "bunny_reference" / name))
    assert (m.n_vertices, m.n_faces) == (nv, nf)
    assert sorted(m.attributes) == ["confidence", "intensity"]
    assert m.attributes["confidence"].shape == (nv,)


def test_bun_zipper_boundary_matches_sources(shared_data):
    m = load_mesh(need(shared_data / "bunny_reference" / "bun_zipper.ply"))
    t = m.topology()
    assert t["boundary_edges"] == 223
    assert len(t["non_manifold_edges"]) == 0


SCANS = {
    "bun000": 40256,
    "bun045": 40097,
    "bun090": 30379,
    "bun180": 40251,
    "bun270": 31701,
    "bun315": 35336,
    "top2": 38298,
    "top3": 36023,
    "chin": 37738,
    "ear_back": 32193,
}


@pytest.mark.parametrize(("name", "nv"), sorted(SCANS.items()))
def test_range_scans_load_as_triangulated_patches(shared_data, name, nv):
    m = load_mesh(need(shared_data / "bunny_scans" / f"{name}.ply"))
    assert m.n_vertices == nv
    assert m.n_faces > nv  # about two triangles per sample
    assert m.degenerate_faces == 0


def _range_grid(path: Path) -> tuple[np.ndarray, int, int]:
    """The grid of a Stanford scan, read independently of the loader."""
    lines = path.read_text().splitlines()
    cols = int(next(x.split()[2] for x in lines if x.startswith("obj_info num_cols")))
    rows = int(next(x.split()[2] for x in lines if x.startswith("obj_info num_rows")))
    nv = int(next(x.split()[2] for x in lines if x.startswith("element vertex")))
    body = lines[lines.index("end_header") + 1 :]
    grid = np.array([int(x.split()[1]) if x.split()[0] == "1" else -1 for x in body[nv:]])
    return grid, cols, rows


def _nearest(points: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Index of the nearest ``ref`` row for each point (brute force in small chunks)."""
    out = []
    for chunk in np.array_split(points, max(1, len(points) // 64)):
        d = ((chunk[:, None, :] - ref[None, :, :]) ** 2).sum(axis=2)
        out.append(d.argmin(axis=1))
    return np.concatenate(out)


@pytest.mark.slow
def test_range_grid_edges_are_short_and_triangles_face_outward(shared_data):
    path = need(shared_data / "bunny_scans" / "bun000.ply")
    m = load_mesh(path)
    v = m.vertices.astype(np.float64)
    f = m.faces
    grid, cols, rows = _range_grid(path)
    assert (grid >= 0).sum() == m.n_vertices
    _, resolution, max_edge = triangulate_range_grid(m.vertices, grid, cols, rows)
    assert max_edge == pytest.approx(3 * resolution)
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    lengths = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    assert lengths.max() <= max_edge * (1 + 1e-6)
    # only grid neighbours are joined: index pairs are 1 column, 1 row or a diagonal apart
    cell = np.full(m.n_vertices, -1)
    cell[grid[grid >= 0]] = np.flatnonzero(grid >= 0)
    r, c = cell[edges] // cols, cell[edges] % cols
    assert np.abs(r[:, 0] - r[:, 1]).max() <= 1 and np.abs(c[:, 0] - c[:, 1]).max() <= 1
    # orientation: agree with the normals of Stanford's zippered reconstruction (same frame)
    ref = load_mesh(need(shared_data / "bunny_reference" / "bun_zipper.ply"))
    assert ref.signed_volume() > 0  # the reference itself faces outward
    rn, rv = ref.vertex_normals(), ref.vertices.astype(np.float64)
    pick = np.random.default_rng(0).choice(m.n_faces, 600, replace=False)
    centre = v[f[pick]].mean(axis=1)
    nearest = _nearest(centre, rv)
    agree = ((m.face_normals()[pick] * rn[nearest]).sum(axis=1) > 0).mean()
    assert agree > 0.9
    # the same view works for every scan in its own frame: bun045 aligned by bun.conf
    conf = {
        w[1]: [float(x) for x in w[2:]]
        for w in (ln.split() for ln in (path.parent / "bun.conf").read_text().splitlines())
        if w and w[0] == "bmesh"
    }
    other = load_mesh(path.parent / "bun045.ply")
    t, (x, y, z, w) = np.array(conf["bun045.ply"][:3]), conf["bun045.ply"][3:]
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    ov = other.vertices.astype(np.float64) @ rot + t  # p' = R(q)^T p + t (SOURCES.md)
    of = other.faces[np.random.default_rng(1).choice(other.n_faces, 600, replace=False)]
    on = np.cross(ov[of[:, 1]] - ov[of[:, 0]], ov[of[:, 2]] - ov[of[:, 0]])
    centre = ov[of].mean(axis=1)
    nearest = _nearest(centre, rv)
    assert ((on * rn[nearest]).sum(axis=1) > 0).mean() > 0.9
    flipped = ply.load(path, view=(0.0, 0.0, -1.0))
    assert np.array_equal(flipped.faces, m.faces[:, [0, 2, 1]])


SMALL_GRID = """ply
format ascii 1.0
comment a 2 x 3 range image with one hole
obj_info num_cols 3
obj_info num_rows 2
element vertex 5
property float x
property float y
property float z
element range_grid 6
property list uchar int vertex_indices
end_header
0 0 0
1 0 0
2 0 0
0 1 0
1 1 0
1 0
1 1
1 2
1 3
1 4
0
"""


def test_small_range_grid(tmp_path):
    p = tmp_path / "g.ply"
    p.write_text(SMALL_GRID)
    m = load_mesh(p)
    assert m.n_faces == 3  # two triangles in the full cell, one beside the hole
    assert (m.face_normals()[:, 2] > 0).all()
    p.write_text(SMALL_GRID.replace("obj_info num_cols 3\n", ""))
    with pytest.raises(FormatError, match="num_cols"):
        load_mesh(p)


@pytest.mark.parametrize("encoding", ENCODINGS)
@pytest.mark.parametrize("per_vertex_uv", [True, False])
def test_round_trip_is_exact(tmp_path, encoding, per_vertex_uv):
    m = rich_mesh(per_vertex_uv)
    p = tmp_path / "m.ply"
    save_mesh(m, p, encoding=encoding)
    assert p.read_bytes().startswith(f"ply\nformat {encoding} 1.0\n".encode())
    back = load_mesh(p)
    assert back == m
    assert back.texture == "skin.png"


def test_round_trip_of_real_data(tmp_path, shared_data):
    m = load_mesh(need(shared_data / "bunny_reference" / "bun_zipper_res2.ply"))
    for enc in ENCODINGS:
        save_mesh(m, tmp_path / f"{enc}.ply", encoding=enc)
        assert load_mesh(tmp_path / f"{enc}.ply") == m


HEADER = """ply
format {enc} 1.0
comment made by hand
obj_info some scanner metadata 0.5
element vertex 5
property float x
property float y
property float z
property uchar red
property uchar green
property uchar blue
property float intensity
element camera 2
property float f
property list uchar short hist
element face 2
property list uchar uint vertex_indices
property int flags
end_header
"""


def _polygon_file(enc: str) -> bytes:
    verts = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 1, 0)]
    head = HEADER.format(enc=enc).encode()
    if enc == "ascii":
        body = "".join(f"{x} {y} {z} 10 20 30 0.5\n" for x, y, z in verts)
        body += "1.5 2 7 8\n2.5 0\n4 0 1 2 3 9\n3 1 4 2 9\n"
        return head + body.encode()
    bo = "<" if enc == "binary_little_endian" else ">"
    b = b"".join(struct.pack(bo + "fffBBBf", *v, 10, 20, 30, 0.5) for v in verts)
    b += struct.pack(bo + "fBhh", 1.5, 2, 7, 8) + struct.pack(bo + "fB", 2.5, 0)
    b += struct.pack(bo + "B4Ii", 4, 0, 1, 2, 3, 9) + struct.pack(bo + "B3Ii", 3, 1, 4, 2, 9)
    return head + b


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_polygons_unknown_elements_comments_and_obj_info(tmp_path, encoding):
    p = tmp_path / "poly.ply"
    p.write_bytes(_polygon_file(encoding))
    m = load_mesh(p)
    assert m.n_vertices == 5
    # the quad is fanned from its first corner, then the triangle
    assert m.faces.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    assert m.attributes["color"].tolist() == [[10, 20, 30]] * 5
    assert m.attributes["intensity"].dtype == np.float32
    assert np.allclose(m.attributes["intensity"], 0.5)


def _bad(tmp_path: Path, name: str, data: bytes) -> str:
    p = tmp_path / name
    p.write_bytes(data)
    with pytest.raises(FormatError) as e:
        load_mesh(p)
    msg = str(e.value)
    assert msg.startswith(str(p)), msg
    return msg


def _binary_tri(bo: str = "<", nverts: int = 3, face=(0, 1, 2), x0: float = 0.0) -> bytes:
    enc = "binary_little_endian" if bo == "<" else "binary_big_endian"
    head = (
        f"ply\nformat {enc} 1.0\nelement vertex {nverts}\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    pts = [(x0, 0, 0), (1, 0, 0), (0, 1, 0)]
    return (
        head
        + b"".join(struct.pack(bo + "fff", *q) for q in pts)
        + struct.pack(bo + "B3i", 3, *face)
    )


ASCII_TRI = (
    "ply\nformat ascii 1.0\ncomment c\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
)


def test_good_minimal_files_load(tmp_path):
    for name, data in [("a.ply", ASCII_TRI.encode()), ("b.ply", _binary_tri())]:
        (tmp_path / name).write_bytes(data)
        assert load_mesh(tmp_path / name).faces.tolist() == [[0, 1, 2]]


def test_bad_files_name_file_and_position(tmp_path):
    head_len = len(_binary_tri()) - 12 * 3 - 13
    # empty, wrong magic
    assert "empty" in _bad(tmp_path, "empty.ply", b"")
    assert "line 1" in _bad(tmp_path, "magic.ply", b"plx\nformat ascii 1.0\nend_header\n")
    assert "'ply'" in _bad(tmp_path, "obj.ply", b"v 0 0 0\n")
    # unknown property type: header line
    msg = _bad(tmp_path, "type.ply", ASCII_TRI.replace("float y", "float16 y").encode())
    assert "line 6" in msg and "float16" in msg
    # truncated: ascii (line) and binary (byte)
    msg = _bad(tmp_path, "trunc.ply", ASCII_TRI.rsplit("\n", 2)[0].encode())
    assert "line" in msg and "ends early" in msg
    msg = _bad(tmp_path, "trunc.bin.ply", _binary_tri()[:-5])
    assert f"byte {head_len + 36}" in msg
    # wrong element counts: more declared than present, fewer declared than present
    msg = _bad(tmp_path, "more.ply", ASCII_TRI.replace("vertex 3", "vertex 4").encode())
    assert "line" in msg
    msg = _bad(tmp_path, "fewer.ply", ASCII_TRI.replace("face 1", "face 0").encode())
    assert "line 14" in msg and "after the last element" in msg
    msg = _bad(tmp_path, "fewer.bin.ply", _binary_tri().replace(b"face 1", b"face 0"))
    assert "byte" in msg and "after the last element" in msg
    # index out of range
    msg = _bad(tmp_path, "index.ply", ASCII_TRI.replace("3 0 1 2", "3 0 1 3").encode())
    assert "line 14" in msg and "vertex 3" in msg
    msg = _bad(tmp_path, "index.bin.ply", _binary_tri(face=(0, 1, 7)))
    assert f"byte {head_len + 36}" in msg and "vertex 7" in msg
    msg = _bad(tmp_path, "neg.bin.ply", _binary_tri(">", face=(0, -1, 2)))
    assert "vertex -1" in msg
    # NaN
    msg = _bad(tmp_path, "nan.ply", ASCII_TRI.replace("1 0 0\n", "nan 0 0\n").encode())
    assert "line 12" in msg and "not finite" in msg
    msg = _bad(tmp_path, "nan.bin.ply", _binary_tri(x0=float("nan")))
    assert f"byte {head_len}" in msg and "not finite" in msg
    # not a number, wrong number of values on a line
    msg = _bad(tmp_path, "word.ply", ASCII_TRI.replace("0 1 0\n", "0 one 0\n").encode())
    assert "line 13" in msg and "'one'" in msg
    for word in ["0x1A", "1,5", "1e", "--1"]:
        msg = _bad(tmp_path, "word2.ply", ASCII_TRI.replace("0 1 0\n", f"0 1 {word}\n").encode())
        assert "line 13" in msg and repr(word) in msg
    msg = _bad(tmp_path, "short.ply", ASCII_TRI.replace("0 1 0\n", "0 1\n").encode())
    assert "line 13" in msg
    # no end_header
    assert "end_header" in _bad(tmp_path, "nohead.ply", b"ply\nformat ascii 1.0\n")


def test_save_is_atomic(tmp_path, monkeypatch):
    m = rich_mesh()
    target = tmp_path / "out.ply"

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(ply, "_face_block", boom)  # fails after the vertices were written
    with pytest.raises(RuntimeError):
        save_mesh(m, target)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    save_mesh(m, target)
    # a failing save never damages an existing file
    before = target.read_bytes()
    monkeypatch.setattr(ply, "_face_block", boom)
    with pytest.raises(RuntimeError):
        save_mesh(m, target, encoding="ascii")
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["out.ply"]


def test_bad_save_options(tmp_path):
    with pytest.raises(ValueError, match="encoding"):
        save_mesh(rich_mesh(), tmp_path / "x.ply", encoding="binary")
    assert not (tmp_path / "x.ply").exists()
    assert la.io.mesh_formats() == [".obj", ".ply", ".stl"]
