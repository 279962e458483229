"""SurfaceBinding: the normal-volume point-to-surface mapping (SPEC §2.2) and the
high-res deformation of eq. 11 (SPEC §2.3), its file format and ``layeranim map``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import layeranim_rs as la
from conftest import need
from layeranim_rs import FormatError, InvalidInputError, SurfaceBinding, TriMesh
from layeranim_rs.cli import main as cli_main
from layeranim_rs.mapping import fig9_mesh, load_binding, save_binding

# ---------------------------------------------------------------- generated meshes


def icosphere(radius: float = 1.0, levels: int = 2) -> TriMesh:
    t = (1 + 5**0.5) / 2
    v = [
        [-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
        [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1],
    ]  # fmt: skip
    f = [
        [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
        [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
        [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
    ]  # fmt: skip
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    for _ in range(levels):
        mid: dict[tuple[int, int], int] = {}
        nf = []
        for a, b, c in f:
            m = []
            for x, y in ((a, b), (b, c), (c, a)):
                key = (min(x, y), max(x, y))
                if key not in mid:
                    p = verts[x] + verts[y]
                    verts.append(p / np.linalg.norm(p))
                    mid[key] = len(verts) - 1
                m.append(mid[key])
            nf += [[a, m[0], m[2]], [b, m[1], m[0]], [c, m[2], m[1]], m]
        f = nf
    return TriMesh(
        np.ascontiguousarray(np.array(verts) * radius, dtype=np.float32),
        np.array(f, dtype=np.uint32),
    )


def bumpy(mesh: TriMesh) -> TriMesh:
    v = mesh.vertices.astype(np.float64)
    w = 1 + 0.05 * np.sin(7 * v[:, 0]) * np.cos(5 * v[:, 1]) + 0.03 * np.sin(9 * v[:, 2])
    return mesh.with_vertices(np.ascontiguousarray(v * w[:, None], dtype=np.float32))


def cube_around(points: np.ndarray, margin: float = 1.1) -> TriMesh:
    """The paper's head-on-a-cube control mesh: 12 outward triangles, centred at the
    points' centroid, enclosing them."""
    c = points.astype(np.float64).mean(axis=0)
    h = np.abs(points - c).max() * margin
    corners = [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    v = np.ascontiguousarray(c + h * np.array(corners), dtype=np.float32)
    f = [
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
        [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
    ]  # fmt: skip
    return TriMesh(v, np.array(f, dtype=np.uint32))


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def max_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a.astype(np.float64) - b.astype(np.float64), axis=1).max())


@pytest.fixture(scope="module")
def sphere_case() -> tuple[TriMesh, TriMesh, SurfaceBinding]:
    control = icosphere(1.0, 2)
    high = bumpy(icosphere(1.0, 4))
    return control, high, SurfaceBinding.bind(high, control)


# ---------------------------------------------------------------- the mapping


def test_flat_triangle_gives_signed_distance_to_its_plane() -> None:
    tri = TriMesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), np.array([[0, 1, 2]]))
    pts = np.array([[0.2, 0.3, 0.25], [0.1, 0.1, -0.6], [0.5, 0.25, 0.0]], np.float32)
    b = SurfaceBinding.bind(TriMesh(pts, np.zeros((0, 3), np.uint32)), tri)
    np.testing.assert_allclose(b.offsets, [0.25, -0.6, 0.0], atol=1e-7)
    ab = b.alpha_beta
    np.testing.assert_allclose(ab[:, 1], pts[:, 0], atol=1e-7)  # β is the weight of (1,0,0)
    r = b.report()
    assert (r["inside"], r["fallback"], r["control_boundary_edges"]) == (3, 0, 3)


def test_concentric_spheres_give_the_radius_difference() -> None:
    control = icosphere(1.0, 4)
    for radius in (1.1, 0.93):
        high = icosphere(radius, 5)
        b = SurfaceBinding.bind(high, control)
        assert b.report()["fallback"] == 0
        # the chords lie up to ~1e-3 inside the unit sphere, and |N| < 1 inside a face
        np.testing.assert_allclose(b.offsets, radius - 1.0, atol=2e-3)


def test_rest_pose_identity_and_compact_storage(sphere_case) -> None:
    control, high, b = sphere_case
    assert b.bytes_per_vertex == 16
    assert b.report()["fallback"] == 0
    out = b.deform(control.vertices)
    assert out.dtype == np.float32 and out.shape == (high.n_vertices, 3)
    assert max_err(out, high.vertices) <= 1e-6 * high.diagonal()


def test_rigid_motion_moves_the_mesh_rigidly(sphere_case) -> None:
    control, high, b = sphere_case
    r = rotation(np.array([1.0, 2.0, -0.5]), 0.9)
    t = np.array([0.3, -1.2, 2.0])
    moved = control.vertices.astype(np.float64) @ r.T + t
    out = b.deform(np.ascontiguousarray(moved))
    want = high.vertices.astype(np.float64) @ r.T + t
    assert max_err(out, want) <= 1e-5 * high.diagonal()


def test_points_on_both_sides_of_a_control_edge_map_continuously() -> None:
    control = icosphere(1.0, 1)
    v = control.vertices.astype(np.float64)
    a, b_, c = control.faces[0]
    mid = (v[a] + v[b_]) / 2
    across = v[c] - mid
    across /= np.linalg.norm(across)
    s = np.linspace(-1e-3, 1e-3, 21)
    pts = (mid * 1.08)[None, :] + s[:, None] * across[None, :]
    b = SurfaceBinding.bind(TriMesh(pts.astype(np.float32), np.zeros((0, 3), np.uint32)), control)
    assert len(set(b.faces.tolist())) >= 2, "the points straddle the edge"
    assert np.abs(np.diff(b.offsets)).max() < 1e-4
    # a non-rigid control deformation keeps neighbouring points neighbours
    moved = v * [1.3, 0.8, 1.0] + np.stack([0 * v[:, 0], 0.2 * v[:, 0] ** 2, 0 * v[:, 0]], 1)
    out = b.deform(np.ascontiguousarray(moved, dtype=np.float32)).astype(np.float64)
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert steps.max() < 3 * np.median(steps)


_THREADS_SCRIPT = """
import hashlib, sys, numpy as np, layeranim_rs as la
sys.path.insert(0, {tests!r})
from test_mapping import bumpy, icosphere
c = icosphere(1.0, 2)
h = bumpy(icosphere(1.0, 4))
b = la.SurfaceBinding.bind(h, c)
m = np.ascontiguousarray(c.vertices * np.float32(1.2) + np.float32(0.1))
parts = [b.faces, b.alpha_beta, b.offsets, b.fallback_vertices, b.deform(m)]
print(hashlib.sha256(b"".join(p.tobytes() for p in parts)).hexdigest())
"""


def test_one_thread_and_two_give_identical_bytes() -> None:
    script = _THREADS_SCRIPT.format(tests=str(Path(__file__).parent))
    digests = []
    for n in ("1", "2"):
        env = {**os.environ, "RAYON_NUM_THREADS": n}
        out = subprocess.run(
            [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True
        )
        digests.append(out.stdout.strip())
    assert digests[0] == digests[1] and len(digests[0]) == 64


def test_deform_into_writes_the_callers_buffer(sphere_case) -> None:
    control, high, b = sphere_case
    moved = np.ascontiguousarray(control.vertices * np.float32(1.5))
    out = np.full((high.n_vertices, 3), np.nan, dtype=np.float32)
    ptr = out.ctypes.data
    assert b.deform_into(moved, out) is None
    assert out.ctypes.data == ptr
    np.testing.assert_array_equal(out, b.deform(moved))
    with pytest.raises(TypeError, match="float32"):
        b.deform_into(moved, out.astype(np.float64))
    with pytest.raises(ValueError, match="shape"):
        b.deform_into(moved, out[:-1])
    with pytest.raises(ValueError, match="C-contiguous"):
        b.deform_into(moved, np.asfortranarray(out))
    ro = out.copy()
    ro.flags.writeable = False
    with pytest.raises(ValueError, match="writeable"):
        b.deform_into(moved, ro)


# ---------------------------------------------------------------- real data


def test_spot_rest_pose_identity(shared_data: Path) -> None:
    d = shared_data / "spot"
    control = la.load_mesh(need(d / "spot_control_mesh.obj"))  # quads: triangulated
    high = la.load_mesh(need(d / "spot_triangulated.obj"))
    b = SurfaceBinding.bind(high, control)
    r = b.report()
    assert r["fallback"] == 0 and r["inside"] == high.n_vertices
    assert max_err(b.deform(control.vertices), high.vertices) <= 1e-6 * high.diagonal()
    # a rigid motion of the cage moves the cow rigidly
    rot = rotation(np.array([0.2, 1.0, 0.3]), 2.1)
    moved = control.vertices.astype(np.float64) @ rot.T + [1.0, -2.0, 0.5]
    want = high.vertices.astype(np.float64) @ rot.T + [1.0, -2.0, 0.5]
    assert max_err(b.deform(np.ascontiguousarray(moved)), want) <= 1e-5 * high.diagonal()


def test_bunny_on_a_12_triangle_cube_has_no_fallback(shared_data: Path) -> None:
    bunny = la.load_mesh(need(shared_data / "bunny_reference" / "bun_zipper.ply"))
    cube = cube_around(bunny.vertices)
    assert cube.n_faces == 12 and cube.topology()["watertight"] and cube.signed_volume() > 0
    b = SurfaceBinding.bind(bunny, cube)
    r = b.report()
    assert r["fallback"] == 0 and r["inside"] == bunny.n_vertices
    assert (r["per_triangle"] > 0).all()  # the head-on-cube case uses every face
    assert max_err(b.deform(cube.vertices), bunny.vertices) <= 1e-6 * bunny.diagonal()


# ---------------------------------------------------------------- bad input


def test_bad_input_is_a_clear_error_or_a_counted_fallback() -> None:
    control = icosphere(1.0, 1)
    empty = TriMesh(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32))
    with pytest.raises(InvalidInputError, match="control mesh"):
        SurfaceBinding.bind(control, empty)
    with pytest.raises(InvalidInputError, match="high-res"):
        SurfaceBinding.bind(empty, control)
    with pytest.raises(InvalidInputError, match="eps"):
        SurfaceBinding.bind(control, control, eps=float("nan"))
    with pytest.raises(InvalidInputError, match="window"):
        SurfaceBinding.bind(control, control, window=-1.0)
    b = SurfaceBinding.bind(bumpy(icosphere(1.0, 2)), control)
    bad = control.vertices.copy()
    bad[5, 2] = np.inf
    with pytest.raises(InvalidInputError, match=r"control vertices\[5\]"):
        b.deform(bad)
    with pytest.raises(InvalidInputError, match="rows"):
        b.deform(control.vertices[:-1])
    with pytest.raises(TypeError):
        b.deform(control.vertices.astype(np.int32))
    # a collapsed control mesh (every face degenerate) deforms without NaN
    assert np.isfinite(b.deform(np.zeros_like(control.vertices))).all()
    # the face colours need the high-res mesh the binding was made for
    with pytest.raises(ValueError, match="vertices"):
        b.face_colours(control)


def test_isolated_boundary_and_non_manifold_control_meshes() -> None:
    s = icosphere(1.0, 1)
    v = np.vstack([s.vertices, [[5, 5, 5], [0, 3, 0]]]).astype(np.float32)
    a = s.faces[0]
    f = np.vstack([s.faces, [[a[0], a[1], len(v) - 1]]]).astype(np.uint32)  # a fin
    weird = TriMesh(v, f)
    pts = np.random.default_rng(1).normal(size=(500, 3)).astype(np.float32) * 1.5
    cloud = TriMesh(pts, np.zeros((0, 3), np.uint32))
    b = SurfaceBinding.bind(cloud, weird)
    r = b.report()
    assert r["control_isolated_vertices"] == 1 and r["control_non_manifold_edges"] == 1
    assert r["inside"] + r["fallback"] == 500
    assert np.isfinite(b.offsets).all() and np.isfinite(b.alpha_beta).all()
    assert np.isfinite(b.deform(weird.vertices)).all()
    # an open control mesh: points beside it have no normal volume -> counted fallback
    square = TriMesh(
        np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32),
        np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
    )
    pts = np.array([[3.0, 0.5, 1.0], [0.5, 0.5, 0.2]], np.float32)
    b = SurfaceBinding.bind(TriMesh(pts, np.zeros((0, 3), np.uint32)), square)
    r = b.report()
    assert (r["fallback"], r["inside"], r["control_boundary_edges"]) == (1, 1, 4)
    assert b.fallback_vertices.tolist() == [0]
    assert r["max_fallback_residual"] == pytest.approx(2.0)


# ---------------------------------------------------------------- file format


def test_save_load_round_trip(sphere_case, tmp_path: Path) -> None:
    control, high, b = sphere_case
    p = tmp_path / "bind.npz"
    b.save(p)
    again = SurfaceBinding.load(p, control)
    for name in ("faces", "alpha_beta", "offsets", "fallback_vertices"):
        np.testing.assert_array_equal(getattr(again, name), getattr(b, name))
    np.testing.assert_array_equal(again.deform(control.vertices), b.deform(control.vertices))
    assert again.report()["max_abs_d"] == b.report()["max_abs_d"]
    save_binding(b, tmp_path / "b2.npz")
    assert load_binding(tmp_path / "b2.npz", control).n_vertices == high.n_vertices
    assert sorted(p.parent.iterdir()) == [tmp_path / "b2.npz", p]  # no temporaries left


def _rewrite(src: Path, dst: Path, **changes: object) -> None:
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            del arrays[k]
        else:
            arrays[k] = v  # type: ignore[assignment]
    np.savez(dst, **arrays)  # type: ignore[arg-type]


def test_load_validates_against_the_control_mesh_and_the_file(sphere_case, tmp_path: Path) -> None:
    control, _, b = sphere_case
    good = tmp_path / "good.npz"
    b.save(good)
    bad = tmp_path / "bad.npz"
    with pytest.raises(FormatError, match="control mesh"):
        SurfaceBinding.load(good, icosphere(1.0, 1))
    moved_faces = TriMesh(control.vertices, np.ascontiguousarray(control.faces[:, [1, 2, 0]]))
    with pytest.raises(FormatError, match="CRC"):
        SurfaceBinding.load(good, moved_faces)
    faces = b.faces.copy()
    faces[7] = control.n_faces
    _rewrite(good, bad, faces=faces)
    with pytest.raises(FormatError, match=r"bad\.npz.*binding triangle\[7\]"):
        SurfaceBinding.load(bad, control)
    d = b.offsets.copy()
    d[3] = np.nan
    _rewrite(good, bad, offsets=d)
    with pytest.raises(FormatError, match="not finite"):
        SurfaceBinding.load(bad, control)
    _rewrite(good, bad, offsets=b.offsets[:-1])
    with pytest.raises(FormatError, match="rows"):
        SurfaceBinding.load(bad, control)
    _rewrite(good, bad, offsets=b.offsets.astype(np.float64))
    with pytest.raises(FormatError, match="float32"):
        SurfaceBinding.load(bad, control)
    _rewrite(good, bad, fallback=None)
    with pytest.raises(FormatError, match="missing"):
        SurfaceBinding.load(bad, control)
    _rewrite(good, bad, faces=np.array([object()] * len(faces), dtype=object))
    with pytest.raises(FormatError, match="faces"):
        SurfaceBinding.load(bad, control)
    meta = json.loads(str(np.load(good)["meta"][()]))
    _rewrite(good, bad, meta=np.array(json.dumps({**meta, "version": 99})))
    with pytest.raises(FormatError, match="version"):
        SurfaceBinding.load(bad, control)
    bad.write_bytes(b"not a zip file")
    with pytest.raises(FormatError, match=r"bad\.npz"):
        SurfaceBinding.load(bad, control)
    with pytest.raises(FileNotFoundError):
        SurfaceBinding.load(tmp_path / "absent.npz", control)
    assert zipfile.is_zipfile(good)


# ---------------------------------------------------------------- fig. 9 and the CLI


def test_fig9_colours_black_where_a_face_spans_control_triangles(sphere_case) -> None:
    _, high, b = sphere_case
    colours = b.face_colours(high)
    assert colours.shape == (high.n_faces, 3) and colours.dtype == np.uint8
    t = b.faces[high.faces]
    split = ~((t[:, 0] == t[:, 1]) & (t[:, 1] == t[:, 2]))
    assert split.any() and (~split).any()
    assert (colours[split] == 0).all()
    assert (colours[~split] >= 64).all()
    # same control triangle -> same colour
    same = ~split & (t[:, 0] == t[~split][0, 0])
    assert len(np.unique(colours[same], axis=0)) == 1
    m = fig9_mesh(b, high)
    assert m.n_vertices == 3 * high.n_faces and m.n_faces == high.n_faces
    np.testing.assert_array_equal(m.attributes["color"][::3], colours)


def test_layeranim_map_writes_the_coloured_ply(sphere_case, tmp_path: Path, capsys) -> None:
    control, high, _ = sphere_case
    la.save_mesh(high, tmp_path / "high.obj")
    la.save_mesh(control, tmp_path / "control.obj")
    out = tmp_path / "coloured.ply"
    code = cli_main(
        [
            "map",
            str(tmp_path / "high.obj"),
            str(tmp_path / "control.obj"),
            "-o",
            str(out),
            "--binding",
            str(tmp_path / "b.npz"),
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "inside a normal volume" in text and "Euclidean fallback       0" in text
    back = la.load_mesh(out)  # PLY writing must exist (meshio on main)
    assert back.n_faces == high.n_faces and back.n_vertices == 3 * high.n_faces
    col = back.attributes["color"]
    assert col.dtype == np.uint8 and col.shape == (3 * high.n_faces, 3)
    assert SurfaceBinding.load(tmp_path / "b.npz", la.load_mesh(tmp_path / "control.obj"))
    assert cli_main(["map", str(tmp_path / "absent.obj"), str(tmp_path / "control.obj")]) == 1


def test_deform_into_from_several_python_threads(sphere_case) -> None:
    from concurrent.futures import ThreadPoolExecutor

    control, high, b = sphere_case
    frames = [np.ascontiguousarray(control.vertices * np.float32(1 + k / 10)) for k in range(8)]
    outs = [np.empty((high.n_vertices, 3), np.float32) for _ in frames]
    with ThreadPoolExecutor(4) as pool:
        list(pool.map(lambda k: [b.deform_into(frames[k], outs[k]) for _ in range(20)], range(8)))
    for f, o in zip(frames, outs, strict=True):
        np.testing.assert_array_equal(o, b.deform(f))


# ---------------------------------------------------------------- defective controls


def defective(mesh: TriMesh, faces: int, holes: int = 3, flip_every: int = 9) -> TriMesh:
    """A decimated scan as a control: ``la.decimate`` to ``faces``, ``holes`` holes cut
    (the faces around evenly spaced vertices removed) and every ``flip_every``-th face
    wound the wrong way."""
    c = la.decimate(mesh, target_faces=faces)
    f = c.faces.copy()
    centres = np.linspace(0, c.n_vertices - 1, holes + 2, dtype=np.int64)[1:-1]
    keep = ~np.isin(f, centres).any(axis=1)
    f = f[keep]
    f[::flip_every] = f[::flip_every, ::-1]
    return TriMesh(c.vertices, np.ascontiguousarray(f))


def rule_bound(high: TriMesh, control: TriMesh, b: SurfaceBinding) -> np.ndarray:
    """Per vertex the validity rule's bound 2·e + h_T for its bound triangle."""
    _, closest, _ = la.AabbTree(control).closest_points(high.vertices)
    e = np.linalg.norm(high.vertices.astype(np.float64) - closest, axis=1)
    v = control.vertices.astype(np.float64)[control.faces.astype(np.int64)]
    h = np.max(np.linalg.norm(v - np.roll(v, 1, axis=1), axis=2), axis=1)
    return 2.0 * e + h[b.faces]


def test_far_roots_on_a_decimated_scan_with_holes_and_flips_are_counted(shared_data: Path) -> None:
    bunny = la.load_mesh(need(shared_data / "bunny_reference" / "bun_zipper_res2.ply"))
    control = defective(bunny, 600)
    topo = control.topology()
    assert len(topo["boundary_loops"]) >= 3
    plain = SurfaceBinding.bind(bunny, control, validity=False, seams=False)
    far = np.abs(plain.offsets) > rule_bound(bunny, control, plain) * (1 + 1e-6)
    assert far.sum() > 0  # the plain rule maps some vertices far: the test can fail
    b = SurfaceBinding.bind(bunny, control, seams=False)
    r = b.report()
    fb = np.zeros(bunny.n_vertices, bool)
    fb[b.fallback_vertices] = True
    bad = ~fb & (np.abs(b.offsets) > rule_bound(bunny, control, b) * (1 + 1e-6))
    assert not bad.any(), f"{bad.sum()} vertices break the rule without being fallbacks"
    assert r["fallback"] == fb.sum() > 0 and r["rule_rejected"] >= 1
    # rest exactness for every vertex, fallbacks included, up to the reported residual
    err = np.linalg.norm(b.deform(control.vertices) - bunny.vertices, axis=1)
    assert err[~fb].max() <= 1e-5 * bunny.diagonal()
    assert err.max() <= r["max_fallback_residual"] + 1e-5 * bunny.diagonal()
    exact = err[fb] <= 1e-5 * bunny.diagonal()
    assert exact.mean() > 0.9, f"only {exact.mean():.0%} of the fallbacks are exact at rest"


def test_seam_relabelling_is_exact_at_rest_deterministic_and_removes_seams(
    shared_data: Path,
) -> None:
    bunny = la.load_mesh(need(shared_data / "bunny_reference" / "bun_zipper_res2.ply"))
    control = defective(bunny, 300, holes=0, flip_every=10**9)
    off = SurfaceBinding.bind(bunny, control, seams=False)
    on = SurfaceBinding.bind(bunny, control, seams=True)
    r = on.report()
    assert r["seam_edges_before"] == off.report()["seam_edges_after"]
    assert r["seam_edges_after"] <= r["seam_edges_before"]
    if r["seam_edges_before"]:
        assert r["seam_relabelled"] > 0 and r["seam_edges_after"] < r["seam_edges_before"]
    assert max_err(on.deform(control.vertices), bunny.vertices) <= 1e-5 * bunny.diagonal()
    again = SurfaceBinding.bind(bunny, control, seams=True)
    np.testing.assert_array_equal(again.faces, on.faces)
    np.testing.assert_array_equal(again.offsets, on.offsets)
