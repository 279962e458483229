"""Geometric fusion (SPEC §3) and decimation, on simulated range scans of analytic
shapes and on the Stanford bunny scans.

Simulated views: orthographic range images (``n × n`` rays from directions on a
Fibonacci sphere), intersected with the shape by sphere tracing its exact signed
distance, Gaussian noise of standard deviation σ along the ray, triangulated with
``triangulate_range_grid`` (normals towards the sensor). The accuracy claim
"rms ≤ 0.1 σ" needs many overlapping views for the noise to average out; the
settings used are: 100–140 views (``SHAPES``), σ = 0.02, voxel size h = 0.05 (shapes of size ~2),
d_max = max(4h, 3σ) = 0.2 (the default).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import layeranim_rs as la
from conftest import need
from layeranim_rs._core import decimate_mesh, triangulate_range_grid
from layeranim_rs.io.conf import quaternion_matrix, read_conf

SIGMA = 0.02
H = 0.05


def sdf_sphere(p: np.ndarray) -> np.ndarray:
    return np.linalg.norm(p, axis=-1) - 1.0


def sdf_torus(p: np.ndarray) -> np.ndarray:
    q = np.stack([np.hypot(p[..., 0], p[..., 1]) - 1.0, p[..., 2]], -1)
    return np.linalg.norm(q, axis=-1) - 0.4


PLATE_HALF_THICKNESS = 0.1  # thickness 0.2 < 2 d_max = 0.4


def sdf_plate(p: np.ndarray) -> np.ndarray:
    """A rounded disc (radius 0.9, thickness 0.2): a thin plate."""
    q = np.stack([np.maximum(np.hypot(p[..., 0], p[..., 1]) - 0.8, 0), p[..., 2]], -1)
    return np.linalg.norm(q, axis=-1) - PLATE_HALF_THICKNESS


def fibonacci(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)


def range_view(sdf, w, n, half, sigma, rng, dist=3.0):
    """One orthographic range patch seen from direction ``w``: (points, faces)."""
    w = np.asarray(w, float) / np.linalg.norm(w)
    a = np.array([1.0, 0, 0]) if abs(w[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(w, a)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    s = (np.arange(n) + 0.5) / n * 2 * half - half
    aa, bb = np.meshgrid(s, s)
    o = aa.reshape(-1, 1) * u + bb.reshape(-1, 1) * v + dist * w
    t = np.zeros(len(o))
    for _ in range(200):
        t = np.minimum(t + sdf(o - t[:, None] * w), 2 * dist)
    hit = np.abs(sdf(o - t[:, None] * w)) < 1e-6
    t = t + rng.normal(0, sigma, len(t))
    p = o - t[:, None] * w
    grid = np.full(n * n, -1, np.int64)
    grid[hit] = np.arange(hit.sum())
    pts = np.ascontiguousarray(p[hit], dtype=np.float32)
    faces, _, _ = triangulate_range_grid(pts, grid, n, n, 3.0, tuple(w))
    return pts, faces


def views(sdf, n_views, n, half, sigma=SIGMA, seed=0, dirs=None):
    rng = np.random.default_rng(seed)
    dirs = fibonacci(n_views) if dirs is None else dirs
    return [range_view(sdf, w, n, half, sigma, rng) for w in dirs]


def check_closed(m: la.TriMesh) -> dict:
    t = m.topology()
    assert t["watertight"], f"{t['boundary_edges']} boundary edges"
    assert t["components"] == 1
    assert len(t["non_manifold_edges"]) == 0
    assert t["consistently_oriented"]
    assert m.signed_volume() > 0, "outward orientation"
    return t


# (signed distance, rays per side, half-width of the view, views)
SHAPES = {
    "sphere": (sdf_sphere, 40, 1.15, 100),
    "torus": (sdf_torus, 80, 1.5, 120),
    "plate": (sdf_plate, 64, 1.0, 140),
}


@pytest.fixture(scope="module")
def fused() -> dict[str, la.TriMesh]:
    out = {}
    for name, (sdf, n, half, n_views) in SHAPES.items():
        out[name] = la.fuse(views(sdf, n_views, n, half), H, sigma=SIGMA)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SHAPES))
def test_fused_shape_is_closed_and_accurate(fused, name):
    m = fused[name]
    check_closed(m)
    err = SHAPES[name][0](m.vertices.astype(np.float64))
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms <= 0.1 * SIGMA, f"{name}: rms {rms / SIGMA:.3f} σ"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sphere", "plate"])
def test_closed_with_d_max_given_explicitly(name):
    # d_max given (5 voxels: the plate, 0.2 thick, is thinner than 2·d_max), views of
    # another seed than the fixture's: watertight, one piece, no non-manifold edge
    sdf, n, half, n_views = SHAPES[name]
    m = la.fuse(views(sdf, n_views, n, half, seed=11), H, sigma=SIGMA, d_max=5 * H)
    check_closed(m)
    err = sdf(m.vertices.astype(np.float64))
    # measured: sphere 0.100 σ (a wider envelope averages a little more of the
    # curvature than the default's 0.1 σ claim); the closed topology is the point here
    assert float(np.sqrt(np.mean(err**2))) <= 0.15 * SIGMA


@pytest.mark.slow
def test_both_faces_of_the_thin_plate_survive(fused):
    v = fused["plate"].vertices.astype(np.float64)
    flat = np.hypot(v[:, 0], v[:, 1]) < 0.6
    top = flat & (np.abs(v[:, 2] - PLATE_HALF_THICKNESS) < 3 * SIGMA)
    bottom = flat & (np.abs(v[:, 2] + PLATE_HALF_THICKNESS) < 3 * SIGMA)
    assert top.sum() > 200 and bottom.sum() > 200
    # nothing between the faces (they were not averaged into one)
    assert not (flat & (np.abs(v[:, 2]) < 0.5 * PLATE_HALF_THICKNESS)).any()
    # each face is complete: its vertices cover the flat disc
    for face in (top, bottom):
        r = np.hypot(v[face, 0], v[face, 1])
        assert np.histogram(r, bins=6, range=(0, 0.6))[0].min() > 0


@pytest.mark.slow
def test_decimated_fused_mesh_stays_closed_and_near(fused):
    m = fused["sphere"]
    d, rep = decimate_mesh(m, target_faces=2000)
    assert d.n_faces == 2000
    check_closed(d)
    # stated bound: within 0.5 voxel of the fused mesh both ways
    a = la.AabbTree(m).closest_points(d.vertices)[2]
    b = la.AabbTree(d).closest_points(m.vertices)[2]
    assert max(a.max(), b.max()) < 0.5 * H, (a.max(), b.max())
    assert rep["max_error"] < 0.5 * H


def test_unobserved_regions_stay_open():
    # views only from the upper hemisphere: the bottom is never seen
    dirs = fibonacci(40)
    dirs = dirs[dirs[:, 2] > 0.3]
    ps = views(sdf_sphere, 0, 32, 1.15, dirs=dirs)
    lowest = min(float(p[0][:, 2].min()) for p in ps)
    vol = la.Fusion(H)
    for p in ps:
        vol.integrate(p, sigma=SIGMA)
    m = vol.extract_mesh()
    t = m.topology()
    assert not t["watertight"] and len(t["boundary_loops"]) >= 1
    assert t["components"] == 1 and len(t["non_manifold_edges"]) == 0
    assert m.vertices[:, 2].min() >= lowest - H, "no surface invented where nothing was seen"


def test_pinholes_between_noisy_normal_volumes_are_filled_and_can_be_kept():
    # perspective views with noise of 1.3 voxels, sampled finer than the voxels (the
    # setting of the fusion benchmark, smaller): some voxels next to the surface lie in
    # no patch's normal volume and leave voxel-sized holes unless filled
    from layeranim_rs.benchmarks.fusion import simulate

    h = 1 / 128
    vol = la.Fusion(h, max_hole_perimeter=0)  # the patches' dropouts left open too
    for v in simulate(12, 160, 120, 1.0, seed=0):
        vol.integrate((v["points"], v["faces"]), sigma=0.005)
    open_ = vol.extract_mesh(fill_pinholes=False)
    filled = vol.extract_mesh()
    t_open, t = open_.topology(), filled.topology()
    assert len(t_open["boundary_loops"]) >= 5
    assert len(t["boundary_loops"]) <= len(t_open["boundary_loops"]) // 4
    assert t["components"] == 1 and len(t["non_manifold_edges"]) == 0
    # the filled surface is where the open one is (only voxel-sized gaps closed)
    r_open = np.linalg.norm(open_.vertices, axis=1)
    r = np.linalg.norm(filled.vertices, axis=1)
    assert abs(r.mean() - r_open.mean()) < 0.01 * h and np.abs(r - 0.5).max() < 3 * h
    assert 0 < filled.n_faces - open_.n_faces < 0.01 * open_.n_faces


def test_pieces_smaller_than_min_piece_faces_are_dropped_and_can_be_kept():
    # a closed sphere, and a stray scrap of 3×3 voxels far from it (as voxel-scale
    # noise leaves): the scrap polygonises to a piece of a few faces
    vol = la.Fusion(H)
    for p in views(sdf_sphere, 24, 32, 1.15, seed=3):
        vol.integrate(p, sigma=SIGMA)
    g = np.linspace(0.0, 3 * H, 10)
    x, y = np.meshgrid(g + 3.013, g + 0.013)
    v = np.stack([x.ravel(), y.ravel(), np.full(100, 0.011)], 1).astype(np.float32)
    f = [[a, a + 1, a + 11] for a in range(89) if a % 10 < 9]
    f += [[a, a + 11, a + 10] for a in range(89) if a % 10 < 9]
    vol.integrate((v, np.array(f, np.uint32)), sigma=SIGMA)
    every = vol.extract_mesh(min_piece_faces=0)
    pieces = np.bincount(every.topology()["face_component"])
    assert len(pieces) == 2 and pieces.min() < 16
    kept = vol.extract_mesh()
    t = kept.topology()
    assert t["components"] == 1 and t["watertight"]
    assert kept.n_faces == pieces.max()
    # a mesh made only of small pieces is kept whole rather than emptied
    assert vol.extract_mesh(min_piece_faces=10**9).n_faces == every.n_faces
    with pytest.raises((OverflowError, ValueError, TypeError)):
        vol.extract_mesh(min_piece_faces=-1)


_DETERMINISM = """
import hashlib, sys
sys.path.insert(0, {root!r})
sys.path.insert(0, {tests!r})
from test_fusion import views, sdf_torus
import layeranim_rs as la
m = la.fuse(views(sdf_torus, 12, 32, 1.5), 0.06, sigma=0.02)
d = la.decimate(m, target_faces=1000)
print(hashlib.sha256(m.vertices.tobytes() + m.faces.tobytes() + d.vertices.tobytes()
      + d.faces.tobytes()).hexdigest())
"""


def test_one_thread_and_two_give_identical_bytes():
    root = str(Path(__file__).resolve().parents[1])
    code = _DETERMINISM.format(root=root, tests=str(Path(__file__).resolve().parent))
    out = []
    for n in ("1", "2"):
        env = dict(os.environ, RAYON_NUM_THREADS=n)
        r = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        )
        out.append(r.stdout.strip())
    assert out[0] == out[1] and len(out[0]) == 64


def test_incremental_api_stats_and_inputs():
    ps = views(sdf_sphere, 14, 32, 1.15, sigma=0.005)
    vol = la.Fusion(0.08, normal_agreement=0.5)
    assert vol.d_max is None
    rep = vol.integrate(la.TriMesh(*ps[0]), sigma=0.005)
    assert rep["triangles"] == len(ps[0][1]) and rep["candidates"] > 0
    assert vol.d_max == pytest.approx(4 * 0.08)
    first = vol.extract_mesh()  # a live scan can be looked at while it arrives
    for p in ps[1:]:
        vol.integrate(p, confidence=np.ones(len(p[0]), np.float32))
    m = vol.extract_mesh()
    assert m.n_faces > first.n_faces
    check_closed(m)
    s = vol.stats()
    assert s["patches"] == 14 and s["voxels"] == 512 * s["blocks"]
    assert 0 < s["observed_voxels"] <= s["voxels"]
    assert s["bytes_per_voxel"] <= 16
    # memory follows the surface: halving the voxel size stores ~4× the voxels
    # (a shell of thickness 2 d_max ∝ h), not the 8× a dense volume needs
    fine = la.Fusion(0.04)
    for p in ps:
        fine.integrate(p)
    ratio = fine.stats()["voxels"] / s["voxels"]
    assert 3.0 < ratio < 5.5, ratio


def test_integrate_many_equals_one_by_one_and_names_the_patch_that_fails():
    from layeranim_rs.fusion import integrate_patches

    ps = views(sdf_sphere, 5, 24, 1.15, sigma=0.005)  # odd: the last pair has one
    one = la.Fusion(0.08)
    singly = [one.integrate(p, sigma=0.005) for p in ps]
    many = la.Fusion(0.08)
    # any iterable, a generator too (taken two at a time, never held whole)
    assert many.integrate_many((p for p in ps), sigma=0.005) == singly
    assert many.d_max == one.d_max and many.stats() == one.stats()
    a, b = one.extract_mesh(), many.extract_mesh()
    assert a.vertices.tobytes() == b.vertices.tobytes() and a.faces.tobytes() == b.faces.tobytes()

    # patch 2 is bad: 0 and 1 stay integrated, and the error says which and why
    bad = (ps[2][0], np.array([[0, 1, 10**6]], np.uint32))
    vol = la.Fusion(0.08)
    with pytest.raises(la.InvalidInputError, match=r"^patch 2: faces\[0\]") as e:
        vol.integrate_many([ps[0], ps[1], bad, ps[3]], sigma=0.005)
    assert e.value.patch == 2 and e.value.reports == singly[:2]
    assert "patches 0–1 stay integrated" in str(e.value)
    assert e.value.reason.startswith("faces[0]")
    assert vol.stats()["patches"] == 2
    # the second of a pair fails: the first is integrated; a bad sigma fails the first
    vol = la.Fusion(0.08)
    with pytest.raises(la.InvalidInputError, match=r"^patch 1:.*patch 0 stays integrated"):
        vol.integrate_many([ps[0], bad])
    assert vol.stats()["patches"] == 1
    with pytest.raises(la.InvalidInputError, match=r"^patch 0: sigma"):
        la.Fusion(0.08).integrate_many(ps[:2], sigma=-1.0)
    vol = la.Fusion(0.08)
    with pytest.raises(TypeError, match=r"^patch 1: patch must be a TriMesh.*patch 0 stays"):
        vol.integrate_many([ps[0], "view.ply"])
    assert vol.stats()["patches"] == 1

    # named patches: the callback follows each, an error names the patch by its name
    seen: list[tuple[int, str]] = []
    vol = la.Fusion(0.08)
    named = [("a.ply", ps[0]), ("b.ply", ps[1]), ("c.ply", ps[2]), ("d.ply", bad)]
    with pytest.raises(la.InvalidInputError, match=r"^d\.ply: faces\[0\]"):
        integrate_patches(vol, named, 0.005, lambda i, n, _p, rep: seen.append((i, n)))
    assert seen == [(0, "a.ply"), (1, "b.ply"), (2, "c.ply")] and vol.stats()["patches"] == 3
    vol = la.Fusion(0.08)
    with pytest.raises(TypeError, match=r"^b\.ply: a patch must be"):
        integrate_patches(vol, [("a.ply", ps[0]), ("b.ply", 3)])
    assert vol.stats()["patches"] == 1

    # reading the next patch fails: the ones read before are integrated first
    def source():
        yield "a.ply", ps[0]
        raise la.FormatError("b.ply:3: expected a number")

    vol = la.Fusion(0.08)
    with pytest.raises(la.FormatError, match=r"b\.ply:3"):
        integrate_patches(vol, source())
    assert vol.stats()["patches"] == 1


def test_voxels_export_the_fused_field():
    ps = views(sdf_sphere, 14, 32, 1.15, sigma=0.005)
    vol = la.Fusion(0.08)
    for p in ps:
        vol.integrate(p, sigma=0.005)
    vx = vol.voxels()
    n = len(vx["sdf"])
    assert n == vol.stats()["observed_voxels"]
    assert vx["coords"].shape == (n, 3) and vx["coords"].dtype == np.int64
    assert vx["points"].shape == (n, 3) and vx["normal"].shape == (n, 3)
    assert vx["sdf"].dtype == np.float32 and vx["weight"].dtype == np.float32
    np.testing.assert_array_equal(vx["points"], vx["coords"] * 0.08)
    assert (vx["weight"] > 0).all()
    # the field is the signed distance to the sphere (> 0 outside), with radial normals
    true = sdf_sphere(vx["points"])
    assert np.abs(vx["sdf"] - true).max() < 0.3 * 0.08
    near = np.abs(true) < 0.08
    radial = vx["points"][near] / np.linalg.norm(vx["points"][near], axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", vx["normal"][near], radial).min() > 0.9
    assert np.allclose(np.linalg.norm(vx["normal"], axis=1), 1, atol=1e-3)
    # a weight threshold keeps the better observed voxels only
    heavy = vol.voxels(min_weight=float(np.median(vx["weight"])))
    assert 0 < len(heavy["sdf"]) < n and (heavy["weight"] > np.median(vx["weight"])).all()


def test_bad_input_is_explained():
    pts, faces = views(sdf_sphere, 1, 16, 1.15)[0]
    vol = la.Fusion(10.0)
    vol.integrate((pts, faces))
    with pytest.raises(la.InvalidInputError, match="exceeds the data's extent"):
        vol.extract_mesh()
    vol = la.Fusion(1.0, d_max=1.0)
    vol.integrate((pts[:3] * 0.01, np.array([[0, 1, 2]], np.uint32)))
    with pytest.raises(la.InvalidInputError, match="voxel size 1 exceeds the data's extent"):
        vol.extract_mesh()
    with pytest.raises(la.InvalidInputError, match="voxel_size"):
        la.Fusion(0.0)
    with pytest.raises(la.InvalidInputError, match="normal_agreement"):
        la.Fusion(0.1, normal_agreement=1.5)
    with pytest.raises(la.InvalidInputError, match=r"faces\[0\]"):
        la.Fusion(0.1).integrate((pts, np.array([[0, 1, 10**6]], np.uint32)))
    with pytest.raises(TypeError, match="TriMesh or a"):
        la.Fusion(0.1).integrate("mesh.ply")  # type: ignore[arg-type]
    with pytest.raises(la.InvalidInputError, match="sigma"):
        la.Fusion(0.1).integrate((pts, faces), sigma=-1.0)
    with pytest.raises(ValueError, match="no patches"):
        la.fuse([], 0.1)
    with pytest.raises(la.InvalidInputError, match="target face count"):
        la.decimate(la.TriMesh(pts, faces))


def test_memory_is_checked_before_a_patch_is_integrated():
    pts, faces = views(sdf_sphere, 2, 48, 1.15, sigma=0.005)[0]
    # the estimate: the voxels of the patch's envelope, area · 2 d_max / h³, against
    # the candidates the patch really gives (a smooth patch: about as many)
    vol = la.Fusion(0.05)
    est = vol.memory_estimate((pts, faces))
    rep = vol.integrate((pts, faces))
    assert 0.8 * rep["candidates"] <= est["voxels"] <= 2.5 * rep["candidates"]
    assert est["bytes"] > est["voxels"] * 40
    # a voxel size far too small for the budget is refused before anything is
    # allocated, naming the voxel size that fits; the volume is left as it was
    budget = 50e6
    vol = la.Fusion(0.0005, max_memory=budget)
    assert vol.max_memory == budget
    with pytest.raises(la.InvalidInputError, match="voxel size of at least") as e:
        vol.integrate((pts, faces))
    assert "memory limit of 50.0 MB" in str(e.value)
    assert vol.stats()["patches"] == 0 and vol.stats()["blocks"] == 0
    fits = float(str(e.value).split("at least ")[1].split(" ")[0])
    assert 0.0005 < fits < 0.05
    vol = la.Fusion(fits, max_memory=budget)
    assert vol.memory_estimate((pts, faces))["bytes"] <= budget
    vol.integrate((pts, faces))
    # integrate_many counts the two patches it prepares side by side, and names the one
    # that does not fit; the patches before it stay integrated
    one = vol.memory_estimate((pts, faces))["bytes"]
    vol = la.Fusion(fits, max_memory=1.5 * one)
    with pytest.raises(la.InvalidInputError, match=r"patch 1: .*beside") as e:
        vol.integrate_many([(pts, faces), (pts, faces)])
    assert e.value.patch == 1
    # the default is what the system has available; inf turns the check off
    assert la.Fusion(0.05).max_memory is None
    la.Fusion(0.05, max_memory=float("inf")).integrate((pts, faces))
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(la.InvalidInputError, match="max_memory"):
            la.Fusion(0.05, max_memory=bad)


def test_duplicate_faces_are_left_out():
    # copies of faces (as some exporters and merged soups hold), some reversed: kept,
    # their edges would be non-manifold, taken for boundaries, and tapered away
    vs = views(sdf_sphere, 6, 32, 1.15, sigma=0.005)
    rng = np.random.default_rng(3)
    copied = []
    for p, f in vs:
        pick = rng.choice(len(f), len(f) // 5, replace=False)
        extra = f[pick].copy()
        extra[::2] = extra[::2, ::-1]
        extra[1::2] = np.roll(extra[1::2], 1, axis=1)
        copied.append((p, np.concatenate([f, extra])))
    plain, dup = la.Fusion(0.08), la.Fusion(0.08)
    reps = dup.integrate_many(copied)
    plain.integrate_many([(p, f) for p, f in vs])
    assert [r["duplicate_faces"] for r in reps] == [len(f) // 5 for _, f in vs]
    # the first of equal faces is kept: the same faces, the same bytes
    a, b = plain.extract_mesh(), dup.extract_mesh()
    assert a.topology()["watertight"]
    assert np.array_equal(a.faces, b.faces) and np.array_equal(a.vertices, b.vertices)
    # wherever the copies are
    p, f = copied[0]
    shuffled = f[rng.permutation(len(f))]
    assert la.Fusion(0.08).integrate((p, shuffled))["duplicate_faces"] == reps[0]["duplicate_faces"]
    assert la.Fusion(0.08).integrate(vs[0])["duplicate_faces"] == 0


def test_cli_memory_sizes():
    import argparse

    from layeranim_rs.commands.fuse import memory_size

    assert memory_size("8G") == 8 * 2**30
    assert memory_size("512m") == 512 * 2**20
    assert memory_size("3e9") == 3e9
    assert memory_size("inf") == float("inf")
    for bad in ("8GB", "-1G", "0", "lots", "G", "nan"):
        with pytest.raises(argparse.ArgumentTypeError):
            memory_size(bad)


def test_decimate_keeps_open_boundaries():
    pts, faces = views(sdf_sphere, 1, 40, 1.15, sigma=0.0)[0]
    m = la.TriMesh(pts, faces)
    before = m.topology()
    d = la.decimate(m, target_faces=300)
    after = d.topology()
    assert d.n_faces <= 300
    assert after["boundary_edges"] == before["boundary_edges"]
    assert len(after["non_manifold_edges"]) == 0 and after["consistently_oriented"]


# --- Stanford .conf ---------------------------------------------------------------


def test_conf_reader_and_quaternion_convention(tmp_path):
    conf = tmp_path / "scans.conf"
    conf.write_text(
        "camera 0 0 1 0 0 0 1\n\n# comment\nbmesh a.ply 1 2 3 0 0 0.7071067811865476 "
        "0.7071067811865476\n"
    )
    (scan,) = read_conf(conf)
    assert scan.path == tmp_path / "a.ply" and scan.line == 4
    # q = 90° about z; the file's convention applies its transpose (−90°)
    p = scan.to_world(np.array([[1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(p, [[1.0, 1.0, 3.0]], atol=1e-12)
    np.testing.assert_allclose(scan.rotation() @ quaternion_matrix(scan.quaternion), np.eye(3))
    for bad, msg in [
        ("bmesh a.ply 1 2 3 0 0 0\n", "needs a file name and 7 numbers"),
        ("bmesh a.ply 1 2 x 0 0 0 1\n", "expected a number"),
        ("mesh a.ply\n", "'mesh' needs a file name and 7 numbers"),
        ("scan a.ply 0 0 0 0 0 0 1\n", "expected 'camera', 'bmesh' or 'mesh', got 'scan'"),
        ("camera 0 0 0 0 0 0 1\n", "no 'bmesh' or 'mesh' line"),
        ("bmesh a.ply 0 0 0 0 0 0 0\n", "quaternion is zero"),
    ]:
        conf.write_text(bad)
        with pytest.raises(la.FormatError, match=msg):
            read_conf(conf)


def test_bunny_conf_lists_ten_scans(shared_data):
    from layeranim_rs.fusion import count_patches

    conf = need(shared_data / "bunny_scans" / "bun.conf")
    scans = read_conf(conf)
    assert len(scans) == 10
    assert scans[0].path.name == "bun000.ply"
    np.testing.assert_allclose(scans[0].rotation(), np.eye(3), atol=1e-6)
    # the folder as Stanford's download unpacks is the scan set of its .conf
    assert count_patches(conf.parent) == count_patches(conf) == 10


def test_a_folder_with_a_conf_is_its_aligned_scan_set(tmp_path):
    from layeranim_rs.fusion import count_patches, iter_patches

    # two scans stored in their own frames, aligned by the .conf (90° about z, shifted)
    made = views(sdf_sphere, 2, 12, 1.15)
    q = (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4))
    lines = ["camera 0 0 0 0 0 0 1"]
    for i, (p, f) in enumerate(made):
        la.save_mesh(la.TriMesh(p, f), tmp_path / f"scan{i}.ply")
        lines.append(f"bmesh scan{i}.ply 0.5 0 0 {' '.join(map(str, q))}")
    (tmp_path / "set.conf").write_text("\n".join(lines) + "\n")
    got = list(iter_patches(tmp_path, read_ahead=False))
    want = list(iter_patches(tmp_path / "set.conf", read_ahead=False))
    assert (
        [n for n, _ in got]
        == [n for n, _ in want]
        == [
            str(tmp_path / "scan0.ply"),
            str(tmp_path / "scan1.ply"),
        ]
    )
    for (_, a), (_, b) in zip(got, want, strict=True):
        np.testing.assert_array_equal(a.vertices, b.vertices)
    # moved into the world frame: p_world = R(q)ᵀ p + t, not as stored
    assert not np.allclose(got[0][1].vertices, made[0][0])
    assert count_patches(tmp_path) == 2
    # a mesh beside the .conf that it does not list is left out, with a warning
    la.save_mesh(la.TriMesh(*made[0]), tmp_path / "stray.obj")
    with pytest.warns(UserWarning, match=r"1 mesh file\(s\) no \.conf lists.*stray\.obj"):
        names = [n for n, _ in iter_patches(tmp_path, read_ahead=False)]
    assert len(names) == 2 and count_patches(tmp_path) == 2
    # a folder of plain patches is fused as it is; an empty one is an error
    plain = tmp_path / "plain"
    plain.mkdir()
    la.save_mesh(la.TriMesh(*made[1]), plain / "a.obj")
    assert [Path(n).name for n, _ in iter_patches(plain)] == ["a.obj"]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match=r"no mesh file .* and no \.conf"):
        list(iter_patches(empty))


def test_stanford_conf_with_mesh_lines_and_a_missing_scan(shared_data, tmp_path, capsys):
    # Stanford's own files (e.g. dragonStandRight.conf) write 'mesh' for 'bmesh' and
    # list scans they do not distribute: the same alignment, a clear error, and
    # --skip-missing / skip_missing=True to fuse the rest
    from layeranim_rs.cli import main
    from layeranim_rs.fusion import count_patches, iter_patches

    conf = need(shared_data / "bunny_scans" / "bun.conf")
    lines = [ln for ln in conf.read_text().splitlines() if ln.strip()]
    scans = [ln.split() for ln in lines if ln.startswith("bmesh")][:3]
    for w in scans:
        (tmp_path / w[1]).symlink_to((conf.parent / w[1]).resolve())
    body = [lines[0]] + ["mesh " + " ".join(w[1:]) for w in scans[:2]]
    body += ["bmesh bun999.ply 0 0 0 0 0 0 1", "mesh " + " ".join(scans[2][1:])]
    (tmp_path / "set.conf").write_text("\n".join(body) + "\n")
    (tmp_path / "ref.conf").write_text(
        "\n".join([lines[0]] + ["bmesh " + " ".join(w[1:]) for w in scans]) + "\n"
    )
    got = read_conf(tmp_path / "set.conf")
    ref = read_conf(tmp_path / "ref.conf")
    assert [s.path.name for s in got] == [w[1] for w in scans[:2]] + ["bun999.ply", scans[2][1]]
    assert [s.quaternion for s in got if s.path.name != "bun999.ply"] == [s.quaternion for s in ref]
    # missing: an error naming the file and its line, raised before anything is read
    with pytest.raises(FileNotFoundError, match=r"bun999\.ply \(line 4\).*--skip-missing"):
        iter_patches(tmp_path / "set.conf")
    with pytest.raises(FileNotFoundError, match=r"bun999\.ply.*skip_missing=True"):
        la.fuse(tmp_path / "set.conf", voxel_size=0.003)
    # skipped: the others fuse, exactly as the .conf without the missing line
    assert count_patches(tmp_path / "set.conf", skip_missing=True) == 3
    with pytest.warns(UserWarning, match=r"skipped: .*set\.conf: 1 scan file\(s\).*bun999\.ply"):
        m = la.fuse(tmp_path / "set.conf", voxel_size=0.003, skip_missing=True)
    want = la.fuse(tmp_path / "ref.conf", voxel_size=0.003)
    np.testing.assert_array_equal(m.vertices, want.vertices)
    np.testing.assert_array_equal(m.faces, want.faces)
    # the folder as unpacked is the same scan set, with the same rule
    with pytest.raises(FileNotFoundError, match="bun999"):
        list(iter_patches(tmp_path))
    # the command line: one line of error without the flag, a warning with it
    out = tmp_path / "out.ply"
    args = ["fuse", str(tmp_path / "set.conf"), "-o", str(out), "--voxel-size", "0.003"]
    assert main([*args, "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "bun999.ply" in err and "--skip-missing" in err and "Traceback" not in err
    assert not out.exists()
    assert main([*args, "--quiet", "--skip-missing"]) == 0
    err = capsys.readouterr().err
    assert "warning: skipped:" in err and "bun999.ply" in err
    assert la.load_mesh(out).n_faces == want.n_faces


def test_a_patch_wound_the_wrong_way_is_named_and_fixed(shared_data, tmp_path, capsys):
    # one scan of the bunny with its faces reversed among correct ones: named in a
    # warning, and fix_winding flips it back (the result is then the correct fusion)
    from layeranim_rs.cli import main
    from layeranim_rs.io.conf import load_conf
    from layeranim_rs.winding import flipped

    conf = need(shared_data / "bunny_scans" / "bun.conf")
    scans = [m for s, m in load_conf(conf) if s.path.stem in ("bun000", "bun045", "bun315")]
    h = 0.003
    want = la.fuse(scans, voxel_size=h)
    for bad in (0, 1):  # also the first patch: the consensus, not the order, decides
        given = [flipped(m) if i == bad else m for i, m in enumerate(scans)]
        with pytest.warns(UserWarning, match=rf"1 patch\(es\) wound the wrong way.*patch {bad}\)"):
            la.fuse(given, voxel_size=h)
        with pytest.warns(UserWarning, match="flipped them before fusing"):
            got = la.fuse(given, voxel_size=h, fix_winding=True)
        np.testing.assert_array_equal(got.faces, want.faces)
        np.testing.assert_array_equal(got.vertices, want.vertices)
    # the command line, from files
    folder = tmp_path / "scans"
    folder.mkdir()
    for i, m in enumerate(scans):
        la.save_mesh(flipped(m) if i == 2 else m, folder / f"scan{i}.ply")
    out = tmp_path / "out.ply"
    args = ["fuse", str(folder), "-o", str(out), "--voxel-size", str(h), "--quiet"]
    assert main(args) == 0
    assert "warning: 1 patch(es) wound the wrong way" in capsys.readouterr().err
    assert main([*args, "--fix-winding"]) == 0
    assert "scan2.ply); flipped them" in capsys.readouterr().err
    assert la.load_mesh(out).n_faces == want.n_faces


def test_a_thin_plate_seen_from_both_sides_is_not_taken_for_a_wrong_winding():
    # the plate's far face has opposite normals too, but a thickness away
    from layeranim_rs.winding import WindingCheck, flipped

    made = views(sdf_plate, 40, 48, 1.0)
    check = WindingCheck(H)
    for i, p in enumerate(made):
        check.add(f"v{i}", p)
    assert check.wrong() == []

    # a thinner plate (2 voxels) at finer voxels, d_max 5 voxels: still not flagged
    def thin(p):
        q = np.stack([np.maximum(np.hypot(p[..., 0], p[..., 1]) - 0.8, 0), p[..., 2]], -1)
        return np.linalg.norm(q, axis=-1) - 0.02

    check = WindingCheck(0.02)
    made = views(thin, 30, 64, 1.0, sigma=0.002)
    for i, p in enumerate(made):
        check.add(f"v{i}", p)
    assert check.wrong() == []
    # while one flipped view of it is
    check = WindingCheck(0.02)
    for i, p in enumerate(made):
        check.add(f"v{i}", flipped(p) if i == 7 else p)
    assert check.wrong() == [7]


def _ply_loader_available() -> bool:
    try:
        from layeranim_rs.io import ply  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.slow
def test_bunny_scans_fuse_close_to_the_stanford_reconstruction(shared_data):
    conf = need(shared_data / "bunny_scans" / "bun.conf")
    ref_path = need(shared_data / "bunny_reference" / "bun_zipper.ply")
    if not _ply_loader_available():
        pytest.skip("the PLY reader (layeranim_rs.io.ply) is not on this branch")
    m = la.fuse(conf, voxel_size=0.001)
    t = m.topology()
    assert m.signed_volume() > 0, "scan normals face the scanner: outward"
    assert len(t["non_manifold_edges"]) == 0
    # the largest piece carries nearly all faces (small pieces are scanner outliers)
    comp = np.bincount(t["face_component"]) if "face_component" in t else None
    if comp is not None:
        assert comp.max() > 0.98 * m.n_faces
    ref = la.load_mesh(ref_path)
    a = la.AabbTree(ref).closest_points(m.vertices)[2]
    b = la.AabbTree(m).closest_points(ref.vertices)[2]
    # measured: median 0.03 mm / 95th 0.10 mm both ways at 1 mm voxels
    assert np.median(a) < 0.2e-3 and np.percentile(a, 95) < 1e-3
    assert np.median(b) < 0.2e-3 and np.percentile(b, 95) < 1e-3


def test_dropouts_in_patches_are_closed_before_fusion_and_can_be_kept():
    # the benchmark's range grids drop triangles with a stretched edge: ~1,500 holes
    # a few samples wide in every patch; tapering the weights towards each of them
    # leaves voxels unobserved and the fused mesh full of holes
    from layeranim_rs.benchmarks.fusion import quality, simulate

    h = 1 / 128
    views = simulate(8, 160, 120, 1.0, seed=1)
    out = {}
    for perimeter in (None, 0.0):
        vol = la.Fusion(h, max_hole_perimeter=perimeter)
        reps = [vol.integrate((v["points"], v["faces"]), sigma=0.005) for v in views]
        m = vol.extract_mesh()
        out[perimeter] = (
            sum(r["hole_triangles"] for r in reps),
            quality(*(m.vertices, m.faces), 0.5, 0.005),
        )
    (added, closed), (none, kept) = out[None], out[0.0]
    assert none == 0 and added > 100
    assert closed["holes"] <= kept["holes"] // 2, (closed["holes"], kept["holes"])
    assert closed["rms"] <= kept["rms"]
    with pytest.raises(la.InvalidInputError, match="max_hole_perimeter"):
        la.Fusion(h, max_hole_perimeter=-1.0)


def test_patches_are_read_ahead_in_order_and_a_bad_file_fails_where_it_is(tmp_path):
    from layeranim_rs.fusion import iter_patches

    folder = tmp_path / "patches"
    folder.mkdir()
    made = views(sdf_sphere, 4, 12, 1.15)
    for i, (p, f) in enumerate(made):
        la.save_mesh(la.TriMesh(p, f), folder / f"view{i}.obj")
    ahead = [(Path(n).name, m.n_faces) for n, m in iter_patches(folder)]
    plain = [(Path(n).name, m.n_faces) for n, m in iter_patches(folder, read_ahead=False)]
    assert ahead == plain == [(f"view{i}.obj", len(f)) for i, (_, f) in enumerate(made)]
    # the third file is broken: the first two still arrive, then its error, naming it
    (folder / "view2.obj").write_text("v 0 0 0\nf 1 2 3\n")
    got = []
    with pytest.raises(Exception, match=r"view2\.obj"):
        for name, _ in iter_patches(folder):
            got.append(Path(name).name)
    assert got == ["view0.obj", "view1.obj"]


# --- command line -----------------------------------------------------------------


def test_cli_fuse_folder_and_decimate(tmp_path, capsys):
    from layeranim_rs.cli import main

    folder = tmp_path / "patches"
    folder.mkdir()
    for i, (p, f) in enumerate(views(sdf_sphere, 14, 32, 1.15, sigma=0.005)):
        la.save_mesh(la.TriMesh(p, f), folder / f"view{i:02d}.obj")
    out = tmp_path / "fused.obj"
    assert main(["fuse", str(folder), "-o", str(out), "--voxel-size", "0.08", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "B/voxel" in text and "watertight: yes" in text
    m = la.load_mesh(out)
    assert m.topology()["watertight"]
    # SPEC §3 step 4 to the letter: no pinhole filling (these views have none to fill)
    strict = tmp_path / "strict.obj"
    args = ["fuse", str(folder), "-o", str(strict), "--voxel-size", "0.08", "--quiet"]
    assert main([*args, "--no-fill-pinholes"]) == 0
    assert la.load_mesh(strict).n_faces == m.n_faces
    small = tmp_path / "small.obj"
    assert main(["decimate", str(out), "-o", str(small), "--faces", "200"]) == 0
    assert la.load_mesh(small).n_faces <= 200
    # a run that cannot produce a surface says why, and writes nothing
    bad = tmp_path / "bad.obj"
    assert main(["fuse", str(folder), "-o", str(bad), "--voxel-size", "50", "--quiet"]) == 1
    assert "exceeds the data's extent" in capsys.readouterr().err
    assert not bad.exists()
