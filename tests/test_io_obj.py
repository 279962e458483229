"""OBJ reading and writing (Rust/tobj core, atomic files from Python)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from conftest import need
from layeranim_rs import FormatError, TriMesh, load_mesh, save_mesh
from layeranim_rs.cli import main
from layeranim_rs.io import obj
from layeranim_rs.io.notes import FormatWarning

BUNDLED = Path(obj.__file__).resolve().parents[1] / "data" / "spot_control.obj"


def textured(tmp_path: Path) -> TriMesh:
    rng = np.random.default_rng(3)
    v = rng.normal(size=(5, 3)).astype(np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 2]], np.uint32)
    return TriMesh(
        v,
        f,
        uvs=rng.random((7, 2)).astype(np.float32),
        uv_faces=np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]], np.uint32),
        face_groups=np.array([1, 1, 0], np.uint32),
        group_names=["head", "body"],
        attributes={
            "normal": rng.normal(size=(5, 3)).astype(np.float32),
            "color": rng.integers(0, 256, size=(5, 3)).astype(np.uint8),
        },
        material_library="skin.mtl",
        material_name="skin",
        texture="skin.png",
    )


def test_spot_control_mesh(shared_data):
    m = load_mesh(need(shared_data / "spot" / "spot_control_mesh.obj"))
    assert m.n_vertices == 188
    assert len(m.uvs) == 267
    assert m.n_faces == 372  # 180 triangles, quads and pentagons, fanned
    t = m.topology()
    assert t["watertight"] and t["euler_characteristic"] == 2


@pytest.mark.parametrize("name", ["spot_quadrangulated.obj", "spot_triangulated.obj"])
def test_spot_tessellations(shared_data, name):
    m = load_mesh(need(shared_data / "spot" / name))
    assert (m.n_vertices, len(m.uvs), m.n_faces) == (2930, 3225, 5856)
    assert m.topology()["boundary_edges"] == 0
    assert m.signed_volume() > 0


def test_makehuman_keeps_vertex_order_and_groups(shared_data):
    path = need(shared_data / "makehuman" / "base.obj")
    m = load_mesh(path)
    assert (m.n_vertices, len(m.uvs), m.n_faces) == (19158, 21334, 2 * 18486)
    assert len(m.group_names) == 139
    # vertex order is the file's (skin weights refer to it)
    first = [ln for ln in path.read_text().splitlines() if ln.startswith("v ")][:3]
    assert np.array_equal(m.vertices[:3], np.array([ln.split()[1:] for ln in first], np.float32))
    body = m.select_group("body")
    assert body.n_faces == 2 * 13378
    t = body.topology()
    assert t["boundary_edges"] == 0 and len(t["non_manifold_edges"]) == 0


def test_round_trip_is_exact(tmp_path):
    m = textured(tmp_path)
    save_mesh(m, tmp_path / "a.obj")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.obj", "skin.mtl"]
    mtl = (tmp_path / "skin.mtl").read_text()
    assert "newmtl skin" in mtl and "map_Kd skin.png" in mtl
    back = load_mesh(tmp_path / "a.obj")  # no warning: the .mtl is there
    assert back == m


def test_round_trip_of_real_data(tmp_path, shared_data):
    for name in ["spot/spot_control_mesh.obj", "makehuman/base.obj"]:
        m = load_mesh(need(shared_data / name))
        save_mesh(m, tmp_path / "x.obj")
        assert load_mesh(tmp_path / "x.obj") == m


def test_texture_reference_follows_the_file(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "out" / "deep"
    src.mkdir()
    dst.mkdir(parents=True)
    (src / "skin.png").write_bytes(b"png bytes")
    m = textured(tmp_path)
    save_mesh(m, dst / "a.obj", texture_base=src)
    back = load_mesh(dst / "a.obj")
    assert (dst / back.texture).resolve() == (src / "skin.png").resolve()
    assert not (dst / "skin.png").exists()
    save_mesh(m, dst / "b.obj", texture_base=src, copy_texture=True)
    assert load_mesh(dst / "b.obj").texture == "skin.png"
    assert (dst / "skin.png").read_bytes() == b"png bytes"
    # never overwrite a different texture; nothing written then
    (src / "skin.png").write_bytes(b"other")
    with pytest.raises(FileExistsError):
        save_mesh(m, dst / "c.obj", texture_base=src, copy_texture=True)
    assert not (dst / "c.obj").exists()
    assert (dst / "skin.png").read_bytes() == b"png bytes"


def test_missing_material_library_is_reported_not_fatal(tmp_path):
    p = tmp_path / "m.obj"
    p.write_text("mtllib nowhere.mtl\nusemtl x\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.warns(FormatWarning, match="nowhere.mtl"):
        m = load_mesh(p)
    assert m.n_faces == 1 and m.texture is None and m.material_name == "x"


def test_texture_from_mtl(tmp_path):
    (tmp_path / "m.mtl").write_text("newmtl a\nKd 1 1 1\nnewmtl b\nmap_Kd tex/b.png\n")
    p = tmp_path / "m.obj"
    p.write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nusemtl b\nf 1/1 2/1 3/1\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = load_mesh(p)
    assert m.material_library == "m.mtl" and m.material_name == "b"
    assert m.texture == "tex/b.png"


def test_per_face_normals_are_dropped_with_a_warning(tmp_path):
    p = tmp_path / "n.obj"
    p.write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvn 0 0 1\nvn 0 0 -1\n"
        "f 1//1 2//1 3//1\nf 2//2 4//2 3//2\n"
    )
    with pytest.warns(FormatWarning, match="normals"):
        m = load_mesh(p)
    assert "normal" not in m.attributes


def _bad(tmp_path: Path, name: str, data: bytes) -> str:
    p = tmp_path / name
    p.write_bytes(data)
    with pytest.raises(FormatError) as e:
        load_mesh(p)
    msg = str(e.value)
    assert msg.startswith(str(p)), msg
    return msg


TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\n"


def test_bad_files_name_file_and_line(tmp_path):
    assert "empty" in _bad(tmp_path, "empty.obj", b"")
    assert "no vertices" in _bad(tmp_path, "novert.obj", b"# just a comment\nf 1 2 3\n")
    msg = _bad(tmp_path, "index.obj", TRI.replace("3/1\n", "4/1\n").encode())
    assert ":5:" in msg and "vertex 4" in msg
    msg = _bad(tmp_path, "uvindex.obj", TRI.replace("3/1\n", "3/2\n").encode())
    assert ":5:" in msg and "texture coordinate 2" in msg
    msg = _bad(tmp_path, "nan.obj", TRI.replace("v 1 0 0", "v nan 0 0").encode())
    assert ":2:" in msg and "not finite" in msg
    msg = _bad(tmp_path, "word.obj", TRI.replace("v 0 1 0", "v 0 one 0").encode())
    assert ":3:" in msg
    msg = _bad(tmp_path, "face.obj", TRI.replace("2/1", "2/x").encode())
    assert ":5:" in msg
    msg = _bad(tmp_path, "trunc.obj", TRI[:-17].encode())  # cut inside the vt line
    assert ":4:" in msg
    msg = _bad(tmp_path, "trunc2.obj", TRI[:-6].encode())  # cut inside the face
    assert ":5:" in msg and "truncated" in msg
    msg = _bad(tmp_path, "binary.obj", b"v 0 0 0\n\xff\xfe\x00garbage")
    assert ":2" in msg and "byte 8" in msg and "UTF-8" in msg


def test_failed_save_leaves_nothing(tmp_path, monkeypatch):
    from layeranim_rs.io import atomic

    m = textured(tmp_path)
    real = atomic._open_temp
    calls = []

    class Boom:
        def __init__(self, f):
            self.f = f

        def write(self, b):
            self.f.write(b[: len(b) // 2])
            raise OSError("disk full")

        def __getattr__(self, name):
            return getattr(self.f, name)

    def failing(path):
        calls.append(path)
        f, tmp = real(path)
        return (Boom(f) if path.suffix == ".obj" else f), tmp  # the .obj fails half-way

    monkeypatch.setattr(atomic, "_open_temp", failing)
    with pytest.raises(OSError, match="disk full"):
        save_mesh(m, tmp_path / "a.obj")
    assert len(calls) == 2  # the .mtl was complete, and is not moved into place either
    assert list(tmp_path.iterdir()) == []


def test_bundled_sample_and_info_command(capsys):
    m = load_mesh(BUNDLED)
    assert (m.n_vertices, m.n_faces) == (188, 372)
    assert main(["info", str(BUNDLED)]) == 0
    out = capsys.readouterr().out
    assert "188" in out and "372" in out
