"""Decimation says what it did (issue 19): faces reached against the target, why it
stopped, and --boundary free so an open scan still reaches a small face count."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import layeranim_rs as la
import shapes
from conftest import need
from layeranim_rs._core import decimate_mesh


def _open_scan():
    """The animal seen from one side only, with dropouts (round holes): a range scan."""
    mesh, _ = shapes.quadruped_shape()
    v = np.asarray(mesh.vertices)
    f = np.asarray(mesh.faces)
    c = v[f].mean(axis=1)
    n = mesh.face_normals()
    keep = n[:, 2] > -0.2
    rng = np.random.default_rng(3)
    for centre in c[rng.choice(np.flatnonzero(keep), 12, replace=False)]:
        keep &= np.linalg.norm(c - centre, axis=1) > 0.02
    return mesh.select_faces(np.flatnonzero(keep).astype(np.uint32))


def test_an_open_scan_reaches_2000_faces_with_free_boundaries_and_stays_manifold():
    scan = _open_scan()
    t0 = scan.topology()
    assert t0["boundary_edges"] > 1000
    locked, rl = decimate_mesh(scan, target_faces=2000)
    assert rl["stop"] == "no_collapse" and locked.n_faces > 2000
    assert rl["boundary_vertices"] > 0 and rl["refused_locked"] > 0
    free, rf = decimate_mesh(scan, target_faces=2000, boundary="free")
    assert rf["stop"] == "target" and free.n_faces <= 2000 and free.n_faces >= 1990
    t = free.topology()
    assert len(t["non_manifold_edges"]) == 0 and t["consistently_oriented"]
    # the outline keeps its shape: every scan vertex stays near the result
    _f, _p, d = la.AabbTree(free).closest_points(np.ascontiguousarray(scan.vertices, np.float64))
    assert float(np.max(d)) < 0.02 * scan.diagonal()


def test_a_closed_mesh_reports_the_target_reached_and_nothing_locked():
    mesh, _ = shapes.star_shape()
    out, rep = decimate_mesh(mesh, target_faces=1000)
    assert rep["stop"] == "target" and out.n_faces <= 1000
    assert rep["boundary_vertices"] == rep["non_manifold_vertices"] == 0
    assert out.topology()["watertight"]
    with pytest.raises(ValueError, match="boundary must be"):
        decimate_mesh(mesh, target_faces=1000, boundary="open")


def test_the_command_says_when_it_missed_the_target(tmp_path):
    src = tmp_path / "open.ply"
    la.save_mesh(_open_scan(), src)
    out = tmp_path / "out.ply"
    run = [sys.executable, "-m", "layeranim_rs", "decimate", str(src), "-o", str(out)]
    r = subprocess.run([*run, "--faces", "2000"], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert "MISSED the target 2,000" in r.stdout and "--boundary free" in r.stdout
    r = subprocess.run(
        [*run, "--faces", "2000", "--boundary", "free"], capture_output=True, text=True, check=False
    )
    assert r.returncode == 0 and "MISSED" not in r.stdout
    assert la.load_mesh(out).n_faces <= 2000


def test_a_real_range_scan_reaches_2000_faces_with_free_boundaries(shared_data):
    scan = la.load_mesh(need(shared_data / "bunny_scans" / "bun000.ply"))
    _locked, rl = decimate_mesh(scan, target_faces=2000)
    free, rf = decimate_mesh(scan, target_faces=2000, boundary="free")
    assert rl["faces_after"] > 2000 and rl["stop"] == "no_collapse"
    assert rf["stop"] == "target" and 1990 <= free.n_faces <= 2000
    assert len(free.topology()["non_manifold_edges"]) == 0
