"""Fusion benchmark: layeranim's normal-volume fusion against Open3D's tensor
``VoxelBlockGrid`` (TSDF from depth images) and screened Poisson reconstruction
(points with normals), on the same simulated views in the same run.

Scenes (``--shapes``): a sphere of diameter ``size``; ``plate``, a thin rounded disc
(radius 0.4, thickness 0.03 — thinner than 2·d_max at 5 voxels of 1/256); ``slab``, a
thin box with sharp edges (0.7 × 0.5 × 0.03, turned off the voxel axes). Data:
``views`` pinhole range images (``width × height``) from viewpoints on a Fibonacci
sphere at distance 1.5·size, Gaussian noise σ = 0.5 % of the size along each ray.
Each ``--seeds`` value draws its own noise and a random rotation of the viewpoints
(seed 0: the unrotated views of earlier tables), so the table shows views the
project's tests never saw. Voxels at ``size / voxels`` (1/256 by default); layeranim
runs at each ``--d-max-voxels`` (the default ``max(4h, 3σ)`` and/or given), and
VoxelBlockGrid's truncation follows it. Every method gets the same samples:
layeranim as range-grid triangulated patches, VoxelBlockGrid as z-depth images with
the camera poses, Poisson as the points with their patch normals.

Columns: integration and extraction time (wall), output triangles, Chamfer distance
(the mean of the two mean distances: output vertices → true surface, and 200k
samples of the true surface → output; in σ), accuracy (mean and rms distance of the
output vertices to the true surface, in σ), holes (boundary loops), pieces
(connected components) and non-manifold edges. A second table decimates layeranim's
fused sphere to ``--decimate`` faces with layeranim and with Open3D's
``simplify_quadric_decimation`` (same mesh, same run).

Open3D must not be installed into the project's environment (its dependencies break
the test suite's ``filterwarnings=error``): install it into another one and name its
Python, e.g. ``python3 -m venv .peers && .peers/bin/pip install open3d`` then
``python -m layeranim_rs.benchmarks.fusion --peer-python .peers/bin/python``; the
peers then run there as a subprocess (``fusion_peers.py``) on the same views.
Peers that are not available are reported as such.
``python -m layeranim_rs.benchmarks.fusion [--quick] [--seeds 1,2,3]``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

import layeranim_rs as la
from layeranim_rs._core import triangulate_range_grid


def camera(eye: np.ndarray) -> np.ndarray:
    """Camera-to-world rotation (columns x right, y down, z forward to the origin)."""
    z = -eye / np.linalg.norm(eye)
    a = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], 1)


PLATE_HALF_THICKNESS = 0.015  # of a size-1 scene: thickness 0.03 < 2·d_max at 5 voxels of 1/256


def sdf_sphere(p: np.ndarray, size: float = 1.0) -> np.ndarray:
    """Signed distance to the sphere of diameter ``size`` at the origin."""
    return np.linalg.norm(p, axis=-1) - 0.5 * size


def sdf_plate(p: np.ndarray, size: float = 1.0) -> np.ndarray:
    """Signed distance to a thin rounded disc in the xy-plane: radius 0.4·size,
    thickness 0.03·size (thinner than 2·d_max at the benchmark's voxel and
    ``d_max`` = 5 voxels), its rim a half-round."""
    t = PLATE_HALF_THICKNESS * size
    q = np.stack([np.maximum(np.hypot(p[..., 0], p[..., 1]) - (0.4 * size - t), 0), p[..., 2]], -1)
    return np.linalg.norm(q, axis=-1) - t


def sdf_slab(p: np.ndarray, size: float = 1.0) -> np.ndarray:
    """Signed distance to a thin box with sharp edges and corners: 0.7 × 0.5 ×
    0.03 (times ``size``), turned 30° about z and 20° about x so that no face or edge
    lies along the voxel axes."""
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    q = p @ (rz @ rx)  # into the box's frame
    half = np.array([0.35, 0.25, PLATE_HALF_THICKNESS]) * size
    d = np.abs(q) - half
    outside = np.linalg.norm(np.maximum(d, 0), axis=-1)
    return outside + np.minimum(d.max(-1), 0)


SHAPES = {"sphere": sdf_sphere, "plate": sdf_plate, "slab": sdf_slab}


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix (QR of a Gaussian matrix, signs fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def simulate(
    views: int,
    width: int,
    height: int,
    size: float,
    seed: int = 0,
    shape: str = "sphere",
    rotate: bool = False,
) -> list[dict]:
    """``views`` pinhole range images of ``shape`` (``SHAPES``) from a Fibonacci
    sphere of viewpoints at distance 1.5·size, noise σ = 0.5 % of the size along each
    ray, drawn from ``seed``. With ``rotate`` the viewpoints are turned by a random
    rotation drawn from the same seed, so each seed sees the object from other
    places (the benchmark's seeds; the tests use fixed views)."""
    rng = np.random.default_rng(seed)
    r = 0.5 * size
    sigma = 0.005 * size
    dist = 1.5 * size
    fov = 2.4 * np.arcsin(r / dist)  # the sphere fills ~80 % of the width
    fx = width / 2 / np.tan(fov / 2)
    cx, cy = width / 2, height / 2
    sdf = SHAPES[shape]
    out = []
    i = np.arange(views) + 0.5
    zz = 1 - 2 * i / views
    phi = np.pi * (1 + 5**0.5) * i
    eyes = np.stack([np.sqrt(1 - zz * zz) * np.cos(phi), np.sqrt(1 - zz * zz) * np.sin(phi), zz], 1)
    if rotate:
        eyes = eyes @ random_rotation(rng).T
    for e in eyes * dist:
        rot = camera(e)
        u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
        dc = np.stack([(u - cx) / fx, (v - cy) / fx, np.ones_like(u)], -1).reshape(-1, 3)
        dw = dc @ rot.T
        a = (dw * dw).sum(1)
        if shape == "sphere":
            b = 2 * dw @ e
            c = e @ e - r * r
            disc = b * b - 4 * a * c
            hit = disc > 0
            t = np.where(hit, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), 0.0)
        else:
            t, hit = _trace(lambda q: sdf(q, size), e, dw / np.sqrt(a)[:, None], 3 * size)
            t = t / np.sqrt(a)  # in units of dw
        t = t + rng.normal(0, sigma, len(t)) / np.sqrt(a)  # σ along the ray
        depth = np.where(hit, t, 0.0).reshape(height, width).astype(np.float32)
        pts = (e + t[:, None] * dw)[hit].astype(np.float32)
        grid = np.full(width * height, -1, np.int64)
        grid[hit] = np.arange(hit.sum())
        faces, _, _ = triangulate_range_grid(pts, grid, width, height, 3.0, tuple(e / dist))
        ext = np.eye(4)
        ext[:3, :3] = rot.T
        ext[:3, 3] = -rot.T @ e
        out.append(dict(points=pts, faces=faces, depth=depth, extrinsic=ext, fx=fx, cx=cx, cy=cy))
    return out


def _trace(sdf: Any, eye: np.ndarray, d: np.ndarray, far: float) -> tuple[np.ndarray, np.ndarray]:
    """Sphere tracing of unit rays ``d`` from ``eye``: (distance, hit)."""
    t = np.zeros(len(d))
    live = np.ones(len(d), bool)
    hit = np.zeros(len(d), bool)
    for _ in range(400):
        idx = np.flatnonzero(live)
        if len(idx) == 0:
            break
        s = sdf(eye + t[idx, None] * d[idx])
        t[idx] += s
        done = np.abs(s) < 1e-9
        hit[idx[done]] = True
        live[idx[done | (t[idx] > far)]] = False
    return t, hit


def quality(
    vertices: np.ndarray,
    faces: np.ndarray,
    r: float,
    sigma: float,
    shape: str = "sphere",
    samples: np.ndarray | None = None,
) -> dict[str, Any]:
    """Accuracy and topology of a reconstruction of ``shape`` (size ``2r``): mean and
    rms distance of its vertices to the true surface (``|sdf|``), in σ; with
    ``samples`` (points on the true surface) also the distance from them to the
    mesh (completeness) and the Chamfer distance ``cd`` = the mean of the two means."""
    v = np.asarray(vertices, np.float64)
    err = np.abs(SHAPES[shape](v, 2 * r))
    m = la.TriMesh(
        np.ascontiguousarray(vertices, np.float32), np.ascontiguousarray(faces, np.uint32)
    )
    t = m.topology()
    out = dict(
        faces=len(faces),
        mean=err.mean() / sigma,
        rms=np.sqrt((err**2).mean()) / sigma,
        holes=len(t["boundary_loops"]),
        pieces=t["components"],
        watertight=t["watertight"],
        non_manifold=len(t["non_manifold_edges"]),
    )
    if samples is not None and len(faces):
        comp = la.AabbTree(m).closest_points(np.ascontiguousarray(samples, np.float32))[2]
        out["completeness"] = float(np.mean(comp)) / sigma
        out["cd"] = 0.5 * (out["mean"] + out["completeness"])
    return out


def surface_samples(shape: str, size: float, n: int, seed: int = 12345) -> np.ndarray:
    """About ``n`` points spread over the true surface of ``shape``: random points
    of the bounding box projected onto it along the distance gradient."""
    rng = np.random.default_rng(seed)
    sdf = SHAPES[shape]
    if shape == "sphere":
        p = rng.normal(size=(n, 3))
        return 0.5 * size * p / np.linalg.norm(p, axis=1, keepdims=True)
    # uniform in area: sample the faces' planes and the rim in proportion
    t = PLATE_HALF_THICKNESS * size
    rr = 0.4 * size - t
    faces_area = 2 * np.pi * rr * rr
    rim_area = np.pi * t * 2 * np.pi * rr
    k = int(n * faces_area / (faces_area + rim_area))
    rad = rr * np.sqrt(rng.random(k))
    ang = 2 * np.pi * rng.random(k)
    side = np.where(rng.random(k) < 0.5, -t, t)
    flat = np.stack([rad * np.cos(ang), rad * np.sin(ang), side], 1)
    m = n - k
    ang = 2 * np.pi * rng.random(m)
    a = np.pi * rng.random(m) - np.pi / 2  # around the half-round rim
    rim = np.stack(
        [(rr + t * np.cos(a)) * np.cos(ang), (rr + t * np.cos(a)) * np.sin(ang), t * np.sin(a)], 1
    )
    p = np.concatenate([flat, rim])
    if shape == "slab":
        # uniform in area over the six faces, moved out of the box's frame
        half = np.array([0.35, 0.25, PLATE_HALF_THICKNESS]) * size
        areas = np.array([half[1] * half[2], half[0] * half[2], half[0] * half[1]])
        axis = rng.choice(3, size=n, p=areas / areas.sum())
        q = (rng.random((n, 3)) * 2 - 1) * half
        q[np.arange(n), axis] = np.where(rng.random(n) < 0.5, -1, 1) * half[axis]
        c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
        rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
        rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        p = q @ (rz @ rx).T
    assert np.abs(sdf(p, size)).max() < 1e-9
    return p


def run_layeranim(
    views: list[dict], h: float, sigma: float, many: bool = True, d_max: float | None = None
) -> dict[str, Any]:
    t0 = time.perf_counter()
    vol = la.Fusion(h, d_max=d_max)
    if many:
        vol.integrate_many([(v["points"], v["faces"]) for v in views], sigma=sigma)
    else:
        for v in views:
            vol.integrate((v["points"], v["faces"]), sigma=sigma)
    t1 = time.perf_counter()
    m = vol.extract_mesh()
    t2 = time.perf_counter()
    s = vol.stats()
    return dict(
        integrate=t1 - t0,
        extract=t2 - t1,
        mesh=(m.vertices, m.faces),
        note=f"d_max {s['d_max'] / h:.2g} voxels, {s['bytes_per_voxel']:.1f} B/voxel",
    )


def run_peers(
    views: list[dict], h: float, size: float, trunc_voxels: float, peer_python: str | None
) -> dict[str, dict[str, Any]]:
    """VoxelBlockGrid and Poisson on the same samples: here when open3d imports, else
    in ``peer_python`` (an environment with open3d) as a subprocess; ``{}`` when
    neither is available."""
    points = np.concatenate([v["points"] for v in views]).astype(np.float64)
    normals = np.concatenate(
        [la.TriMesh(v["points"], v["faces"]).vertex_normals() for v in views]
    ).astype(np.float64)
    try:
        import open3d  # noqa: F401

        from layeranim_rs.benchmarks import fusion_peers as fp

        return {
            "vbg": fp.run_vbg(views, h, size, trunc_voxels),
            "poisson": fp.run_poisson(points, normals),
        }
    except ImportError:
        if peer_python is None:
            return {}
    import subprocess
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        arrays: dict[str, Any] = dict(
            n_views=len(views), h=h, size=size, trunc=trunc_voxels, points=points, normals=normals
        )
        for i, v in enumerate(views):
            for k in ("depth", "extrinsic", "fx", "cx", "cy"):
                arrays[f"{i}_{k}"] = v[k]
        np.savez(src, **arrays)
        script = Path(__file__).with_name("fusion_peers.py")
        subprocess.run([peer_python, str(script), str(src), str(dst)], check=True)
        z = np.load(dst)
        return {
            name: dict(
                integrate=float(z[f"{name}_times"][0]),
                extract=float(z[f"{name}_times"][1]),
                mesh=(z[f"{name}_vertices"], z[f"{name}_faces"]),
                note=str(z[f"{name}_note"]),
            )
            for name in ("vbg", "poisson")
        }


def decimation_table(vertices: np.ndarray, faces: np.ndarray, target: int, r: float) -> None:
    """Decimate the same fused mesh with layeranim and Open3D; print a table."""
    print(f"\nDecimation of the layeranim mesh ({len(faces):,} faces) to {target:,} faces:\n")
    print("| method | seconds | faces | watertight | pieces | mean error / r | max error / r |")
    print("|---|---:|---:|---|---:|---:|---:|")
    src = la.TriMesh(
        np.ascontiguousarray(vertices, np.float32), np.ascontiguousarray(faces, np.uint32)
    )
    t0 = time.perf_counter()
    d = la.decimate(src, target_faces=target)
    rows = [("layeranim decimate", time.perf_counter() - t0, d.vertices, d.faces)]
    try:
        import open3d as o3d

        m = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(vertices.astype(np.float64)),
            o3d.utility.Vector3iVector(faces.astype(np.int32)),
        )
        t0 = time.perf_counter()
        o = m.simplify_quadric_decimation(target)
        t = time.perf_counter() - t0
        rows.append(
            (
                "Open3D simplify_quadric_decimation",
                t,
                np.asarray(o.vertices),
                np.asarray(o.triangles),
            )
        )
    except ImportError as e:
        print(f"| Open3D simplify_quadric_decimation | – | – | – | – | – | not installed ({e}) |")
    for name, t, v, f in rows:
        q = quality(v, f, r, 1.0)
        err = np.abs(np.linalg.norm(np.asarray(v, np.float64), axis=1) - r) / r
        print(
            f"| {name} | {t:.2f} | {len(f):,} | {q['watertight']} | {q['pieces']} "
            f"| {err.mean():.4f} | {err.max():.4f} |"
        )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--voxels", type=float, default=256, help="voxel size = size / VOXELS")
    ap.add_argument(
        "--shapes",
        default="sphere,plate,slab",
        help="comma-separated: sphere, plate (thin rounded disc), slab (thin box, sharp edges)",
    )
    ap.add_argument(
        "--seeds",
        default="0",
        help="comma-separated seeds; each draws its own noise and a random rotation of the "
        "viewpoints (seed 0: the unrotated views of earlier tables)",
    )
    ap.add_argument(
        "--d-max-voxels",
        default="default,5",
        help="comma-separated envelopes to run layeranim with: 'default' (max(4h, 3σ)) "
        "and/or a number of voxels; VoxelBlockGrid's truncation follows each",
    )
    ap.add_argument(
        "--peer-python",
        default=None,
        help="a Python with open3d installed (e.g. .peers/bin/python), used when open3d "
        "does not import here",
    )
    ap.add_argument("--decimate", type=int, default=2000, help="decimation target faces (0: no)")
    ap.add_argument("--quick", action="store_true", help="10 views of 160×120, voxels 1/128")
    a = ap.parse_args([] if argv is None else argv)
    if a.quick:
        a.views, a.width, a.height, a.voxels = 10, 160, 120, 128
    size = 1.0
    sigma = 0.005 * size
    h = size / a.voxels
    print(
        f"{a.views} views {a.width}×{a.height} (size {size}), σ = {sigma}, voxel {h:.5g}; "
        "CD = mean of the two mean distances (output vertices → true surface, true "
        "surface samples → output), in σ\n"
    )
    print(
        "| shape | seed | d_max | method | integrate s | extract s | M patch tri/s | faces "
        "| CD σ | mean σ | rms σ | holes | pieces | non-manifold edges | note |"
    )
    print("|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    fused = None
    for shape in a.shapes.split(","):
        samples = surface_samples(shape, size, 200_000)
        for seed in (int(x) for x in a.seeds.split(",")):
            views = simulate(a.views, a.width, a.height, size, seed, shape, rotate=seed != 0)
            tris = sum(len(v["faces"]) for v in views)
            for dm in a.d_max_voxels.split(","):
                d_max = None if dm == "default" else float(dm) * h
                trunc = (d_max if d_max is not None else max(4 * h, 3 * sigma)) / h
                rows = [("layeranim", run_layeranim(views, h, sigma, d_max=d_max))]
                peers = run_peers(views, h, size, trunc, a.peer_python)
                if "vbg" in peers:
                    rows.append(("Open3D VoxelBlockGrid", peers["vbg"]))
                if "poisson" in peers:
                    rows.append(("Open3D Poisson (depth 8)", peers["poisson"]))
                if not peers:
                    rows.append(("Open3D", None))
                for name, r in rows:
                    head = f"| {shape} | {seed} | {dm} | {name} "
                    if r is None:
                        print(head + "| – " * 11 + "| not installed (see --peer-python) |")
                        continue
                    if fused is None and shape == "sphere":
                        fused = r["mesh"]
                    q = quality(*r["mesh"], 0.5 * size, sigma, shape, samples)
                    poisson = "Poisson" in name
                    rate = "–" if poisson else f"{tris / r['integrate'] / 1e6:.2f}"
                    print(
                        head + f"| {r['integrate']:.2f} | {r['extract']:.2f} | {rate} | "
                        f"{q['faces']:,} | {q.get('cd', float('nan')):.3f} | {q['mean']:.3f} "
                        f"| {q['rms']:.3f} | {q['holes']} | {q['pieces']} | "
                        f"{q['non_manifold']} | {r['note']} |"
                    )
    print("\nVDBFusion: no wheels past Python 3.10; not run.")
    if fused is not None and a.decimate:
        decimation_table(*fused, a.decimate, 0.5 * size)


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
