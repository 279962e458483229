"""The peers of the fusion benchmark (Open3D's ``VoxelBlockGrid`` and screened
Poisson), importing only numpy and open3d, so that they can run in another Python
environment: Open3D pulls in dependencies the project's own environment must not
have. ``python fusion_peers.py IN.npz OUT.npz`` reads the views written by
:func:`layeranim_rs.benchmarks.fusion.run_peers` and writes each peer's mesh and
times; the same functions are called directly when open3d imports here.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np


def run_vbg(views: list[dict], h: float, size: float, trunc_voxels: float) -> dict[str, Any]:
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
        coords = vbg.compute_unique_block_coordinates(
            depth,
            k,
            ext,
            depth_scale=1.0,
            depth_max=3.0 * size,
            trunc_voxel_multiplier=trunc_voxels,
        )
        vbg.integrate(coords, depth, k, ext, 1.0, 3.0 * size, trunc_voxels)
    t1 = time.perf_counter()
    mesh = vbg.extract_triangle_mesh(weight_threshold=1.0)  # observed once, like ours
    t2 = time.perf_counter()
    return dict(
        integrate=t1 - t0,
        extract=t2 - t1,
        mesh=(mesh.vertex.positions.numpy(), mesh.triangle.indices.numpy()),
        note=f"TSDF, truncation {trunc_voxels:g} voxels (= our d_max)",
    )


def run_poisson(points: np.ndarray, normals: np.ndarray, depth: int = 8) -> dict[str, Any]:
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    pcd.normals = o3d.utility.Vector3dVector(normals.astype(np.float64))
    t0 = time.perf_counter()
    mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=depth)
    t1 = time.perf_counter()
    return dict(
        integrate=t1 - t0,
        extract=0.0,
        mesh=(np.asarray(mesh.vertices), np.asarray(mesh.triangles)),
        note=f"screened Poisson, depth {depth}",
    )


def main(src: str, dst: str) -> None:
    z = np.load(src)
    n = int(z["n_views"])
    views = [{k: z[f"{i}_{k}"] for k in ("depth", "extrinsic", "fx", "cx", "cy")} for i in range(n)]
    h, size, trunc = float(z["h"]), float(z["size"]), float(z["trunc"])
    out: dict[str, Any] = {}
    for name, r in (
        ("vbg", run_vbg(views, h, size, trunc)),
        ("poisson", run_poisson(z["points"], z["normals"])),
    ):
        out[f"{name}_vertices"], out[f"{name}_faces"] = r["mesh"]
        out[f"{name}_times"] = np.array([r["integrate"], r["extract"]])
        out[f"{name}_note"] = np.array(r["note"])
    np.savez(dst, **out)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
