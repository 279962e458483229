"""Renderer throughput: one picture and a contact sheet of a 100k-vertex mesh.

``python -m layeranim_rs.benchmarks.render`` prints a Markdown table.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

import numpy as np

from layeranim_rs import TriMesh
from layeranim_rs.render import render_frames, render_image


def bumpy_sphere(rings: int = 224) -> TriMesh:
    """A UV sphere with ``(rings+1)·2·rings`` vertices (≈100k for 224), bumped so the
    shading varies."""
    th, ph = np.meshgrid(
        np.linspace(0, np.pi, rings + 1),
        np.linspace(0, 2 * np.pi, 2 * rings + 1)[:-1],
        indexing="ij",
    )
    r = 1.0 + 0.05 * np.sin(7 * th) * np.cos(9 * ph)
    v = np.stack([r * np.sin(th) * np.cos(ph), r * np.cos(th), r * np.sin(th) * np.sin(ph)], -1)
    v = v.reshape(-1, 3).astype(np.float32)
    m = 2 * rings
    i, j = np.meshgrid(np.arange(rings), np.arange(m), indexing="ij")
    a = (i * m + j).ravel()
    b = (i * m + (j + 1) % m).ravel()
    f = np.concatenate([np.stack([a, b + m, a + m], 1), np.stack([a, b, b + m], 1)])
    return TriMesh(v, np.ascontiguousarray(f, dtype=np.uint32))


def _best(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    mesh = bumpy_sphere()
    skel = {
        "names": ["a", "b", "c"],
        "parents": [-1, 0, 1],
        "positions": [[0, -1, 0], [0, 0, 0], [0.5, 1, 0]],
    }
    rows = []
    for size, ss in (((640, 480), 1), ((640, 480), 2), ((1024, 1024), 2)):
        t = _best(lambda size=size, ss=ss: render_image(mesh, size=size, supersample=ss), 3)
        rows.append((f"1 picture {size[0]}×{size[1]}, supersample {ss}", 1, t))
    n = 36
    joints = [np.asarray(skel["positions"]) + np.array([0.02 * k, 0.0, 0.0]) for k in range(n)]
    for ss in (1, 2):
        t = _best(
            lambda ss=ss: render_frames(
                mesh, joint_frames=joints, skeleton=skel, size=(320, 240), supersample=ss
            ),
            1,
        )
        rows.append((f"contact sheet {n} × 320×240, supersample {ss}", n, t))
    print(
        f"Renderer, {mesh.n_vertices:,} vertices / {mesh.n_faces:,} triangles, "
        f"{os.cpu_count()} CPUs\n"
    )
    print("| case | frames | seconds | frames/s |")
    print("|---|---:|---:|---:|")
    for name, frames, t in rows:
        print(f"| {name} | {frames} | {t:.3f} | {frames / t:.1f} |")


if __name__ == "__main__":
    main()
