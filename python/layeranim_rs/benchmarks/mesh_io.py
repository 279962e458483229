"""Mesh I/O and normals against trimesh, measured in the same run.

Rows: loading a binary PLY, an ascii PLY, binary and ascii STL and an OBJ of 1M
triangles (generated in a temporary folder) and the vertex normals of a mesh of 1M
vertices. trimesh is optional (``pip install
trimesh``); without it the peer column says so. Best of a few repetitions.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from layeranim_rs import TriMesh, load_mesh, save_mesh


def grid_mesh(n_side: int) -> TriMesh:
    """A wavy ``n_side × n_side`` grid: ``n_side²`` vertices, ``2 (n_side-1)²`` faces."""
    u, v = np.meshgrid(np.linspace(0, 1, n_side), np.linspace(0, 1, n_side))
    z = 0.05 * np.sin(12 * u) * np.cos(9 * v)
    verts = np.stack([u, v, z], axis=-1).reshape(-1, 3).astype(np.float32)
    i = np.arange(n_side * n_side).reshape(n_side, n_side)
    a, b, c, d = i[:-1, :-1], i[:-1, 1:], i[1:, :-1], i[1:, 1:]
    faces = np.concatenate(
        [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
    ).astype(np.uint32)
    return TriMesh(verts, faces)


def best(fn: Callable[[], Any], repeat: int = 3) -> float:
    t = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t = min(t, time.perf_counter() - t0)
    return t


def main() -> None:
    try:
        import trimesh
    except ImportError:
        trimesh = None
    rows: list[tuple[str, float, float | None]] = []
    with tempfile.TemporaryDirectory() as tmp:
        big = grid_mesh(709)  # 502,681 vertices, 1,002,528 faces
        path = Path(tmp) / "big.ply"
        save_mesh(big, path)
        ours = best(lambda: load_mesh(path))
        peer = None
        if trimesh is not None:
            peer = best(lambda: trimesh.load(path, process=False, force="mesh"))
        rows.append((f"load binary PLY, {big.n_faces:,} triangles", ours, peer))
        path = Path(tmp) / "big.ascii.ply"
        save_mesh(big, path, encoding="ascii")
        ours = best(lambda: load_mesh(path), repeat=2)
        peer = None
        if trimesh is not None:
            peer = best(lambda: trimesh.load(path, process=False, force="mesh"), repeat=2)
        rows.append((f"load ascii PLY, {big.n_faces:,} triangles", ours, peer))
        for enc in ["binary", "ascii"]:
            path = Path(tmp) / f"big.{enc}.stl"
            save_mesh(big, path, encoding=enc)
            ours = best(lambda p=path: load_mesh(p), repeat=2)
            peer = None
            if trimesh is not None:
                # trimesh merges vertices by default, as load_mesh welds STL corners
                peer = best(lambda p=path: trimesh.load(p, force="mesh"), repeat=2)
            rows.append((f"load {enc} STL + weld, {big.n_faces:,} triangles", ours, peer))
        path = Path(tmp) / "big.obj"
        save_mesh(big, path)
        ours = best(lambda: load_mesh(path), repeat=2)
        peer = None
        if trimesh is not None:
            peer = best(lambda: trimesh.load(path, process=False, force="mesh"), repeat=2)
        rows.append((f"load OBJ, {big.n_faces:,} triangles", ours, peer))
    m = grid_mesh(1000)  # 1,000,000 vertices
    ours = best(m.vertex_normals)
    peer = None
    if trimesh is not None:
        t = trimesh.Trimesh(m.vertices, m.faces, process=False)

        def peer_normals() -> None:
            t._cache.clear()
            _ = t.vertex_normals

        peer = best(peer_normals)
    rows.append((f"vertex normals, {m.n_vertices:,} vertices", ours, peer))

    note = "" if trimesh is None else f" {trimesh.__version__}"
    print(f"| task | layeranim (s) | trimesh{note} (s) | trimesh / layeranim |")
    print("|---|---:|---:|---:|")
    for name, a, b in rows:
        if b is None:
            print(f"| {name} | {a:.4f} | – | – |")
        else:
            print(f"| {name} | {a:.4f} | {b:.4f} | {b / a:.2f}× |")
    if trimesh is None:
        print("\n(trimesh is not installed: `pip install trimesh` for the peer column)")
    else:
        print(
            "\n(best of 3 (ascii PLY, STL, OBJ: 2) in one process; both compute angle-weighted "
            "normals; trimesh loads with process=False (STL: with its default vertex merge, "
            "as load_mesh welds) and uses scipy.sparse when installed)"
        )
