"""The triangle AABB tree against brute force on random queries."""

from __future__ import annotations

import numpy as np
import pytest

import layeranim_rs as la


def _soup(n: int, seed: int) -> la.TriMesh:
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 10, size=(n, 1, 3))
    v = (centres + rng.uniform(-0.5, 0.5, size=(n, 3, 3))).reshape(-1, 3).astype(np.float32)
    return la.TriMesh(v, np.arange(3 * n, dtype=np.uint32).reshape(n, 3))


def _brute_closest(v: np.ndarray, f: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distance from each point to each triangle by sampling-free exact projection."""
    a, b, c = (v[f[:, k]].astype(np.float64) for k in range(3))
    out = np.full(len(p), np.inf)
    for i, q in enumerate(p):
        # exact point-triangle distance: min over the face interior and the 3 edges
        ab, ac, aq = b - a, c - a, q - a
        n = np.cross(ab, ac)
        nn = np.einsum("ij,ij->i", n, n)
        t = np.einsum("ij,ij->i", aq, n) / nn
        proj = q - t[:, None] * n
        w_b = np.einsum("ij,ij->i", np.cross(proj - a, ac), n) / nn
        w_c = np.einsum("ij,ij->i", np.cross(ab, proj - a), n) / nn
        inside = (w_b >= 0) & (w_c >= 0) & (w_b + w_c <= 1)
        d = np.where(inside, np.abs(t) * np.sqrt(nn), np.inf)
        for x, y in ((a, b), (b, c), (c, a)):
            e = y - x
            s = np.clip(np.einsum("ij,ij->i", q - x, e) / np.einsum("ij,ij->i", e, e), 0, 1)
            d = np.minimum(d, np.linalg.norm(q - (x + s[:, None] * e), axis=1))
        out[i] = d.min()
    return out


def test_closest_points_agree_with_brute_force():
    mesh = _soup(800, 3)
    tree = la.AabbTree(mesh)
    assert len(tree) == 800
    rng = np.random.default_rng(4)
    q = rng.uniform(-2, 12, size=(200, 3))
    faces, pts, dist = tree.closest_points(q)
    expect = _brute_closest(mesh.vertices, mesh.faces, q)
    np.testing.assert_allclose(dist, expect, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts - q, axis=1), dist, rtol=1e-12)
    assert faces.dtype == np.uint32 and faces.max() < 800


def test_ray_cast_hits_a_plane_where_expected():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    mesh = la.TriMesh(v, np.array([[0, 1, 2], [0, 2, 3]], np.uint32))
    tree = la.AabbTree(mesh)
    o = np.array([[0.25, 0.75, 2.0], [0.75, 0.25, 2.0], [3.0, 3.0, 2.0]])
    d = np.array([[0, 0, -1.0]] * 3)
    faces, t, bary = tree.ray_cast(o, d)
    assert list(faces) == [1, 0, -1]
    np.testing.assert_allclose(t[:2], 2.0)
    assert np.isinf(t[2])
    hit = np.einsum("ik,ikj->ij", bary[:2], v[mesh.faces[faces[:2]]])
    np.testing.assert_allclose(hit, o[:2] + 2.0 * d[:2], atol=1e-12)


def test_bad_queries():
    tree = la.AabbTree(_soup(10, 1))
    with pytest.raises(ValueError, match="rows"):
        tree.ray_cast(np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(TypeError, match="float"):
        tree.closest_points(np.zeros((2, 3), np.int32))
    empty = la.AabbTree(la.TriMesh(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)))
    with pytest.raises(la.InvalidInputError, match="empty"):
        empty.closest_points(np.zeros((1, 3)))
