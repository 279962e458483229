"""Fusion benchmark: layeranim's normal-volume fusion against Open3D's tensor
``VoxelBlockGrid`` (TSDF from depth images) and screened Poisson reconstruction
(points with normals), on the same simulated views in the same run.

Data: ``views`` pinhole range images (``width × height``) of a sphere of diameter
``size`` from viewpoints on a Fibonacci sphere at distance 1.5·size, Gaussian noise
σ = 0.5 % of the size along each ray. Voxels at ``size / voxels`` (1/256 by
default). Every method gets the same samples: layeranim as range-grid triangulated
patches, VoxelBlockGrid as z-depth images with the camera poses, Poisson as the
points with their patch normals.

Columns: integration and extraction time (wall), output triangles, accuracy
(mean and rms distance of the output vertices to the true sphere, in σ), holes
(boundary loops) and pieces (connected components). A second table decimates
layeranim's fused mesh to ``--decimate`` faces with layeranim and with Open3D's
``simplify_quadric_decimation`` (same mesh, same run): time, whether the result is
still watertight, and the mean and largest distance of its vertices from the true
sphere (in units of its radius).
Peers that are not installed are reported as such.
``python -m layeranim_rs.benchmarks.fusion [--quick]``.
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


def simulate(views: int, width: int, height: int, size: float, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    r = 0.5 * size
    sigma = 0.005 * size
    dist = 1.5 * size
    fov = 2.4 * np.arcsin(r / dist)  # the sphere fills ~80 % of the width
    fx = width / 2 / np.tan(fov / 2)
    cx, cy = width / 2, height / 2
    out = []
    i = np.arange(views) + 0.5
    zz = 1 - 2 * i / views
    phi = np.pi * (1 + 5**0.5) * i
    eyes = np.stack([np.sqrt(1 - zz * zz) * np.cos(phi), np.sqrt(1 - zz * zz) * np.sin(phi), zz], 1)
    for e in eyes * dist:
        rot = camera(e)
        u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
        dc = np.stack([(u - cx) / fx, (v - cy) / fx, np.ones_like(u)], -1).reshape(-1, 3)
        dw = dc @ rot.T
        a = (dw * dw).sum(1)
        b = 2 * dw @ e
        c = e @ e - r * r
        disc = b * b - 4 * a * c
        hit = disc > 0
        t = np.where(hit, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), 0.0)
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


def quality(vertices: np.ndarray, faces: np.ndarray, r: float, sigma: float) -> dict[str, Any]:
    err = np.abs(np.linalg.norm(vertices.astype(np.float64), axis=1) - r)
    m = la.TriMesh(
        np.ascontiguousarray(vertices, np.float32), np.ascontiguousarray(faces, np.uint32)
    )
    t = m.topology()
    return dict(
        faces=len(faces),
        mean=err.mean() / sigma,
        rms=np.sqrt((err**2).mean()) / sigma,
        holes=len(t["boundary_loops"]),
        pieces=t["components"],
        watertight=t["watertight"],
    )


def run_layeranim(views: list[dict], h: float, sigma: float, many: bool = True) -> dict[str, Any]:
    t0 = time.perf_counter()
    vol = la.Fusion(h)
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
        note=f"{s['bytes'] / 2**20:.0f} MiB grid, {s['bytes_per_voxel']:.1f} B/voxel",
    )


def run_vbg(views: list[dict], h: float, size: float, sigma: float) -> dict[str, Any]:
    import open3d as o3d
    import open3d.core as o3c

    dev = o3c.Device("CPU:0")
    vbg = o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight"),
        attr_dtypes=(o3c.float32, o3c.float32),
        attr_channels=((1), (1)),
        voxel_size=h,
        block_resolution=8,
        block_count=200_000,
        device=dev,
    )
    t0 = time.perf_counter()
    for v in views:
        k = o3c.Tensor(
            np.array([[v["fx"], 0, v["cx"]], [0, v["fx"], v["cy"]], [0, 0, 1]]), o3c.float64
        )
        ext = o3c.Tensor(v["extrinsic"], o3c.float64)
        depth = o3d.t.geometry.Image(o3c.Tensor(v["depth"])).to(dev)
        trunc = max(4.0, 3.0 * sigma / h)  # the same envelope as ours, in voxels
        coords = vbg.compute_unique_block_coordinates(
            depth, k, ext, depth_scale=1.0, depth_max=3.0 * size, trunc_voxel_multiplier=trunc
        )
        vbg.integrate(coords, depth, k, ext, 1.0, 3.0 * size, trunc)
    t1 = time.perf_counter()
    mesh = vbg.extract_triangle_mesh(weight_threshold=1.0)  # observed once, like ours
    t2 = time.perf_counter()
    return dict(
        integrate=t1 - t0,
        extract=t2 - t1,
        mesh=(mesh.vertex.positions.numpy(), mesh.triangle.indices.numpy()),
        note="TSDF, truncation max(4h, 3σ)",
    )


def run_poisson(views: list[dict], depth: int = 8) -> dict[str, Any]:
    import open3d as o3d

    pts = np.concatenate([v["points"] for v in views]).astype(np.float64)
    nrm = np.concatenate(
        [la.TriMesh(v["points"], v["faces"]).vertex_normals() for v in views]
    ).astype(np.float64)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.normals = o3d.utility.Vector3dVector(nrm)
    t0 = time.perf_counter()
    mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=depth)
    t1 = time.perf_counter()
    return dict(
        integrate=t1 - t0,
        extract=0.0,
        mesh=(np.asarray(mesh.vertices), np.asarray(mesh.triangles)),
        note=f"screened Poisson, depth {depth}",
    )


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
    ap.add_argument("--decimate", type=int, default=2000, help="decimation target faces")
    ap.add_argument("--quick", action="store_true", help="10 views of 160×120, voxels 1/128")
    a = ap.parse_args([] if argv is None else argv)
    if a.quick:
        a.views, a.width, a.height, a.voxels = 10, 160, 120, 128
    size = 1.0
    sigma = 0.005 * size
    h = size / a.voxels
    views = simulate(a.views, a.width, a.height, size)
    tris = sum(len(v["faces"]) for v in views)
    print(
        f"{a.views} views {a.width}×{a.height} of a sphere (size {size}), σ = {sigma}, "
        f"voxel {h:.5g}, {tris:,} patch triangles\n"
    )
    print(
        "| method | integrate s | extract s | M patch tri/s | faces | mean σ | rms σ "
        "| holes | pieces | note |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    runs: list[tuple[str, Any]] = [
        ("layeranim integrate_many", lambda: run_layeranim(views, h, sigma)),
        ("layeranim integrate, one by one", lambda: run_layeranim(views, h, sigma, False)),
        ("Open3D VoxelBlockGrid", lambda: run_vbg(views, h, size, sigma)),
        ("Open3D Poisson", lambda: run_poisson(views)),
    ]
    fused = None
    for name, fn in runs:
        try:
            r = fn()
        except ImportError as e:
            print(f"| {name} | – | – | – | – | – | – | – | – | not installed ({e}) |")
            continue
        if fused is None:
            fused = r["mesh"]
        q = quality(*r["mesh"], 0.5 * size, sigma)
        rate = tris / r["integrate"] / 1e6 if name != "Open3D Poisson" else float("nan")
        print(
            f"| {name} | {r['integrate']:.2f} | {r['extract']:.2f} | {rate:.2f} | "
            f"{q['faces']:,} | {q['mean']:.3f} | {q['rms']:.3f} | {q['holes']} | "
            f"{q['pieces']} | {r['note']} |"
        )
    print("\nVDBFusion: no wheels past Python 3.10; not run.")
    if fused is not None:
        decimation_table(*fused, a.decimate, 0.5 * size)


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
