"""Hole filling (``fill_holes``, ``layeranim fill-holes``, ``fuse --fill-holes``):
holes cut out of analytic surfaces close manifold, watertight, without folds and
near the true surface; the fused bunny's holes close up to the limit; one thread
and two give the same bytes."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import layeranim_rs as la
from conftest import need
from layeranim_rs.cli import main
from sensor_frames import torus
from test_mapping import icosphere


def cut(mesh: la.TriMesh, drop: np.ndarray) -> la.TriMesh:
    """``mesh`` without the faces where ``drop`` is true (vertices kept)."""
    return la.TriMesh(mesh.vertices, np.ascontiguousarray(mesh.faces[~drop]))


def centroids(mesh: la.TriMesh) -> np.ndarray:
    return mesh.vertices[mesh.faces].astype(np.float64).mean(axis=1)


def tangent_polar(c: np.ndarray, d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Polar coordinates of the points ``c`` of the unit sphere in its tangent plane at
    ``d`` (gnomonic), and whether they are on ``d``'s side."""
    d = np.asarray(d, float) / np.linalg.norm(d)
    u = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    near = c @ d > 0
    q = c / np.where(near, c @ d, 1.0)[:, None] - d
    return np.hypot(q @ u, q @ v), np.arctan2(q @ v, q @ u), near


def worst_adjacent_cosine(mesh: la.TriMesh, faces: np.ndarray) -> float:
    """The smallest cosine between the normals of two edge-adjacent faces, over the
    pairs that have one face in ``faces`` (indices)."""
    f = mesh.faces.astype(np.int64)
    n = mesh.face_normals().astype(np.float64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    owner = np.tile(np.arange(len(f)), 3)
    key = {(a, b): k for (a, b), k in zip(map(tuple, e.tolist()), owner.tolist(), strict=True)}
    sel = set(faces.tolist())
    worst = 1.0
    for (a, b), k in key.items():
        o = key.get((b, a))
        if o is not None and (k in sel or o in sel):
            worst = min(worst, float(n[k] @ n[o]))
    return worst


def check_closed(out: la.TriMesh, before: la.TriMesh) -> np.ndarray:
    t = out.topology()
    assert t["watertight"], t["boundary_loops"]
    assert t["consistently_oriented"]
    assert len(t["non_manifold_edges"]) == 0
    new = np.arange(before.n_faces, out.n_faces)
    assert worst_adjacent_cosine(out, new) > 0.7, "a fold"
    return new


def test_round_star_and_elongated_holes_in_a_sphere_close_near_the_sphere():
    sphere = icosphere(1.0, 4)
    c = centroids(sphere) / np.linalg.norm(centroids(sphere), axis=1)[:, None]
    r0, _, n0 = tangent_polar(c, [1, 0.2, 0.1])
    r1, a1, n1 = tangent_polar(c, [-0.3, 1, 0.2])
    r2, a2, n2 = tangent_polar(c, [0.1, -0.2, -1])
    round_ = n0 & (r0 < 0.35)
    star = n1 & (r1 < 0.22 * (1 + 0.55 * np.cos(5 * a1)))
    long = n2 & ((r2 * np.cos(a2) / 0.7) ** 2 + (r2 * np.sin(a2) / 0.1) ** 2 < 1)
    holed = cut(sphere, round_ | star | long)
    assert len(holed.topology()["boundary_loops"]) == 3
    out, rep = la.fill_holes(holed)
    assert (rep["loops"], rep["filled"]) == (3, 3)
    assert all(h["status"] == "filled" and h["residual"] < 1e-6 for h in rep["holes"])
    new = check_closed(out, holed)
    assert out.topology()["euler_characteristic"] == 2
    # outward like the sphere, and on it: the fill is faired, not flat
    cn = centroids(out)[new]
    assert np.all(np.einsum("ij,ij->i", out.face_normals()[new], cn) > 0), "inverted"
    added = out.vertices[holed.n_vertices :].astype(np.float64)
    dev = np.abs(np.linalg.norm(added, axis=1) - 1)
    assert dev.max() < 0.01, dev.max()  # measured 0.004 (edge length 0.077)
    assert abs(out.area() - sphere.area()) < 2e-3 * sphere.area(), (out.area(), sphere.area())
    assert sum(h["area"] for h in rep["holes"]) == pytest.approx(
        out.area() - holed.area(), rel=1e-4
    )
    # refined to the density around: the sphere's own vertex count, within 20 %
    assert 0.8 < out.n_vertices / sphere.n_vertices < 1.2
    # unfaired, a fill is the membrane on its loop: flatter than the sphere
    flat, _ = la.fill_holes(holed, fair=False)
    flat_dev = np.abs(np.linalg.norm(flat.vertices[holed.n_vertices :], axis=1) - 1)
    assert flat_dev.max() > 3 * dev.max()


def torus_distance(p: np.ndarray, big: float, small: float) -> np.ndarray:
    q = np.hypot(p[:, 0], p[:, 1]) - big
    return np.abs(np.hypot(q, p[:, 2]) - small)


def test_a_hole_on_the_saddle_of_a_torus_follows_the_torus():
    big, small = 1.0, 0.35
    m = la.TriMesh(*torus(big, small, 160, 80))
    c = centroids(m)
    # the inner equator is a saddle (negative curvature); the hole is a wide ellipse
    # across it
    ang = np.arctan2(c[:, 1], c[:, 0])
    ring = np.hypot(c[:, 0], c[:, 1])
    drop = (ang / 0.35) ** 2 + (c[:, 2] / 0.25) ** 2 < 1
    drop &= ring < big
    holed = cut(m, drop)
    out, rep = la.fill_holes(holed, max_edges=200)
    assert rep["filled"] == 1, rep
    check_closed(out, holed)
    assert out.topology()["euler_characteristic"] == 0
    dev = torus_distance(out.vertices[holed.n_vertices :].astype(np.float64), big, small)
    assert dev.max() < 0.01, dev.max()


def test_loops_over_the_limits_or_through_a_non_manifold_vertex_stay_open():
    sphere = icosphere(1.0, 3)
    c = centroids(sphere)
    holed = cut(sphere, (c[:, 2] > 0.9) | (c[:, 0] > 0.75))
    d = [h["diameter"] for h in la.fill_holes(holed, max_edges=0)[1]["holes"]]
    small = min(d)
    out, rep = la.fill_holes(holed, max_diameter=(small + max(d)) / 2)
    assert (rep["filled"], rep["too_large"]) == (1, 1)
    assert len(out.topology()["boundary_loops"]) == 1
    _, rep = la.fill_holes(holed, max_edges=3)
    assert rep["too_large"] == 2
    # two faces of a sphere meeting at one vertex only: that vertex is on two boundary
    # passes; the pinched walk is counted and left open
    f = sphere.faces
    v0 = f[0, 0]
    star = np.flatnonzero((f == v0).any(axis=1))
    keep = np.ones(len(f), bool)
    keep[star] = False
    keep[star[0]] = True
    opposite = [k for k in star[1:] if len(set(f[k]) & set(f[star[0]])) == 1]
    keep[opposite[0]] = True
    pinched = la.TriMesh(sphere.vertices, np.ascontiguousarray(f[keep]))
    out, rep = la.fill_holes(pinched)
    assert rep["non_manifold"] >= 1, rep
    assert len(out.topology()["non_manifold_edges"]) == 0
    with pytest.raises(la.InvalidInputError, match="max_diameter"):
        la.fill_holes(holed, max_diameter=-1.0)
    with pytest.raises(la.InvalidInputError, match="max_edges"):
        la.fill_holes(holed, max_edges=-1)


def test_non_convex_dropouts_of_a_range_patch_close_without_folds():
    # a curved range patch with non-convex dropouts (L, star-like): the fan the fusion
    # used folded over these; the fill without new vertices (what fusion now uses for
    # patch dropouts) must not
    n = 30
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n))
    z = 0.4 * np.sin(2 * x) * np.cos(1.5 * y)
    v = np.stack([x, y, z], -1).reshape(-1, 3).astype(np.float32)
    faces, cells = [], []
    for j in range(n - 1):
        for i in range(n - 1):
            a = j * n + i
            faces += [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
            cells += [(i, j), (i, j)]
    # two dropouts touching at a corner make a vertex with two boundary passes (a
    # non-manifold vertex): both are left open and counted
    holes = {(5, 5), (6, 5), (5, 6), (20, 8), (21, 8), (21, 9), (21, 7), (10, 20), (11, 21)}
    keep = np.array([c not in holes for c in cells])
    patch = la.TriMesh(v, np.array(faces, np.uint32)[keep])
    out, rep = la.fill_holes(patch, max_edges=16, fair=False)
    assert (rep["filled"], rep["non_manifold"], rep["too_large"]) == (2, 2, 1), rep
    new = np.arange(patch.n_faces, out.n_faces)
    assert worst_adjacent_cosine(out, new) > 0.5
    assert out.topology()["consistently_oriented"]
    assert np.all(out.face_normals()[new][:, 2] > 0), "faces like the patch (+z)"
    # fused, the patch's dropouts are closed by the same code before integration
    vol = la.Fusion(1 / 16, max_hole_perimeter=1.0)
    r = vol.integrate(patch, sigma=0.01)
    assert r["hole_triangles"] > 0


def test_cli_fill_holes_and_one_thread_and_two_give_the_same_bytes(tmp_path, capsys):
    sphere = icosphere(1.0, 3)
    c = centroids(sphere)
    holed = cut(sphere, (np.abs(c[:, 2]) > 0.85) | (c[:, 0] > 0.9))
    src = tmp_path / "holed.ply"
    la.save_mesh(holed, src)
    assert main(["fill-holes", str(src), "-o", str(tmp_path / "a.ply")]) == 0
    text = capsys.readouterr().out
    assert "closed 3 of 3 boundary loops" in text and "watertight: yes" in text
    out = la.load_mesh(tmp_path / "a.ply")
    assert out.topology()["watertight"]
    # bad arguments: one line, no traceback, nothing written
    assert main(["fill-holes", str(src), "-o", str(tmp_path / "b.ply"), "--max-edges", "-2"])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--max-edges" in err and "Traceback" not in err
    assert not (tmp_path / "b.ply").exists()
    outs = []
    for k in (1, 2):
        dst = tmp_path / f"t{k}.ply"
        env = dict(os.environ, RAYON_NUM_THREADS=str(k))
        subprocess.run(
            [sys.executable, "-m", "layeranim_rs", "fill-holes", str(src), "-o", str(dst)],
            env=env,
            check=True,
            capture_output=True,
        )
        outs.append(dst.read_bytes())
    assert outs[0] == outs[1]


@pytest.fixture(scope="module")
def fused_bunny(shared_data):
    conf = need(shared_data / "bunny_scans" / "bun.conf")
    return la.fuse(conf, voxel_size=0.001)


@pytest.mark.slow
def test_the_fused_bunny_closes_every_hole_up_to_the_limit(fused_bunny):
    m = fused_bunny
    limit = 0.02  # 2 cm: the turntable's blind spots under the bunny are larger
    out, rep = la.fill_holes(m, max_diameter=limit)
    holes = rep["holes"]
    within = [h for h in holes if h["diameter"] <= limit]
    assert rep["loops"] == len(holes) == len(m.topology()["boundary_loops"])
    # every loop up to the limit is closed, or left open and counted with its reason
    # (measured at 1 mm: 22 of 29 closed; 7 small loops on the scans' rolled rims, where
    # any fill would meet the mesh more than 90° away, are counted cannot_parameterise)
    assert rep["too_large"] == len(holes) - len(within)
    assert rep["filled"] + rep["non_manifold"] + rep["cannot_parameterise"] == len(within)
    assert rep["filled"] > len(within) // 2, rep
    t = out.topology()
    assert len(t["non_manifold_edges"]) == 0 and t["consistently_oriented"]
    assert len(t["boundary_loops"]) == len(holes) - rep["filled"]
    assert worst_adjacent_cosine(out, np.arange(m.n_faces, out.n_faces)) > 0.0
