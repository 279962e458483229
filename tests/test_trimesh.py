"""TriMesh construction, validation and queries through the binding layer."""

from __future__ import annotations

import numpy as np
import pytest

import layeranim_rs as la

TETRA_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
TETRA_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.uint32)


def test_tetrahedron_measures():
    m = la.TriMesh(TETRA_V, TETRA_F)
    assert m.n_vertices == 4 and m.n_faces == 4
    assert m.signed_volume() == pytest.approx(1 / 6)
    assert m.area() == pytest.approx(1.5 + 0.5 * np.sqrt(3), rel=1e-6)
    t = m.topology()
    assert t["watertight"] and t["consistently_oriented"]
    assert t["euler_characteristic"] == 2 and t["components"] == 1
    lo, hi = m.bounds()
    np.testing.assert_array_equal(lo, [0, 0, 0])
    np.testing.assert_array_equal(hi, [1, 1, 1])


def test_arrays_round_trip_and_int64_faces_accepted():
    m = la.TriMesh(TETRA_V.astype(np.float64), TETRA_F.astype(np.int64))
    np.testing.assert_array_equal(m.vertices, TETRA_V)
    np.testing.assert_array_equal(m.faces, TETRA_F)
    assert m.vertices.dtype == np.float32 and m.faces.dtype == np.uint32


@pytest.mark.parametrize(
    ("vertices", "faces", "exc", "words"),
    [
        (TETRA_V.astype(np.int32), TETRA_F, TypeError, "float32"),
        (TETRA_V[:, :2].copy(), TETRA_F, ValueError, "(n, 3)"),
        (TETRA_V, TETRA_F[:, :2].copy(), ValueError, "(n, 3)"),
        (TETRA_V, np.array([[0, 1, 9]]), la.InvalidInputError, "faces[0]"),
        (TETRA_V, np.array([[0, 1, -1]]), ValueError, "faces[0]"),
        (
            np.array([[0, 0, np.nan]] * 3, np.float32),
            TETRA_F[:1],
            la.InvalidInputError,
            "vertices[0]",
        ),
        (np.asfortranarray(np.tile(TETRA_V, (1, 1))), TETRA_F, ValueError, "contiguous"),
    ],
)
def test_bad_input_names_the_fix(vertices, faces, exc, words):
    if words == "contiguous":
        vertices = np.asfortranarray(np.zeros((4, 3), np.float32))
        assert not vertices.flags.c_contiguous
    with pytest.raises(exc, match=None) as info:
        la.TriMesh(vertices, faces)
    assert words in str(info.value)


def test_vertex_normals_match_independent_numpy():
    rng = np.random.default_rng(1)
    # a bumpy closed surface: a perturbed octahedron subdivided
    v = rng.normal(size=(200, 3)).astype(np.float32)
    f = rng.integers(0, 200, size=(400, 3)).astype(np.uint32)
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    m = la.TriMesh(v, f)
    got = m.vertex_normals()
    vd = v.astype(np.float64)
    acc = np.zeros_like(vd)
    for tri in f:
        p = vd[tri]
        n = np.cross(p[1] - p[0], p[2] - p[0])
        n /= np.linalg.norm(n)
        for k in range(3):
            e1, e2 = p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]
            ang = np.arctan2(np.linalg.norm(np.cross(e1, e2)), e1 @ e2)
            acc[tri[k]] += ang * n
    ln = np.linalg.norm(acc, axis=1, keepdims=True)
    expect = np.where(ln > 0, acc / np.where(ln > 0, ln, 1), 0)
    np.testing.assert_allclose(got, expect, atol=1e-5)


def test_uvs_groups_attributes_validated_and_kept():
    m = la.TriMesh(
        TETRA_V,
        TETRA_F,
        uvs=np.zeros((5, 2), np.float32),
        uv_faces=np.array([[0, 1, 2], [0, 1, 3], [0, 3, 2], [4, 2, 3]], np.uint32),
        face_groups=np.array([0, 0, 1, 1], np.uint32),
        group_names=["a", "b"],
        attributes={"confidence": np.linspace(0, 1, 4, dtype=np.float32)},
        texture="tex.png",
    )
    assert m.texture == "tex.png" and m.group_names == ["a", "b"]
    b = m.select_group("b")
    assert b.n_faces == 2 and b.group_names == ["b"]
    assert b.attributes["confidence"].shape == (b.n_vertices,)
    with pytest.raises(la.InvalidInputError, match="no group named 'c'"):
        m.select_group("c")
    with pytest.raises(la.InvalidInputError, match="uv_faces"):
        la.TriMesh(TETRA_V, TETRA_F, uvs=np.zeros((2, 2), np.float32), uv_faces=TETRA_F)
