"""MakeHuman skin weights (``.mhw``, JSON): ``{"weights": {bone: [[vertex, weight], …]}}``
for the deforming bones of a MakeHuman skeleton; vertex indices are 0-based into the
base mesh (``base.obj``). Weights are given per bone; the rows returned here are
normalised per vertex by the skinning deformers.

``load`` returns the glTF-style layout the skinning deformers take: ``joints`` ``(n, k)``
uint32 and ``weights`` ``(n, k)`` float64 (zero = padding), one row per vertex of the
mesh they are used with. ``vertex_map`` maps base-mesh vertex indices to that mesh's
(``-1`` for vertices not in it, e.g. after ``TriMesh.select_group("body")``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import Skeleton
from layeranim_rs.io.jsonutil import fail, load_json


def load(
    path: str | os.PathLike[str],
    skeleton: Skeleton,
    n_vertices: int,
    vertex_map: npt.NDArray[np.integer] | None = None,
) -> tuple[npt.NDArray[np.uint32], npt.NDArray[np.float64]]:
    """Read ``path`` for ``skeleton`` (bones are matched to joints by name) and a mesh
    of ``n_vertices`` vertices. Errors (FormatError) name the line of the offending
    bone or entry: a bone that is not a joint of the skeleton, a vertex index outside
    the base mesh, a weight that is not a finite number ≥ 0."""
    p = Path(path)
    obj, text = load_json(p)
    if not isinstance(obj, dict) or not isinstance(obj.get("weights"), dict):
        raise fail(p, text, "weights", "a .mhw file needs a 'weights' object {bone: [[v, w], …]}")
    if vertex_map is not None:
        vmap = np.asarray(vertex_map, dtype=np.int64)
        n_base = len(vmap)
    else:
        vmap = None
        n_base = n_vertices
    names = {n: i for i, n in enumerate(skeleton.names)}
    rows: list[list[tuple[int, float]]] = [[] for _ in range(n_vertices)]
    for bone, entries in obj["weights"].items():
        if bone not in names:
            raise fail(p, text, bone, f"bone {bone!r} is not a joint of the skeleton")
        j = names[bone]
        if not isinstance(entries, list):
            raise fail(p, text, bone, f"weights of bone {bone!r} must be a list of [v, w] pairs")
        for e in entries:
            if (
                not isinstance(e, list)
                or len(e) != 2
                or isinstance(e[0], bool)
                or not isinstance(e[0], int)
                or isinstance(e[1], bool)
                or not isinstance(e[1], int | float)
            ):
                raise fail(p, text, bone, f"bone {bone!r}: entry {e!r} is not [vertex, weight]")
            v, w = e[0], float(e[1])
            if not 0 <= v < n_base:
                raise fail(
                    p, text, bone, f"bone {bone!r}: vertex {v} outside the mesh (0..{n_base})"
                )
            if not np.isfinite(w) or w < 0:
                raise fail(p, text, bone, f"bone {bone!r}: weight {w} must be finite and ≥ 0")
            t = int(vmap[v]) if vmap is not None else v
            if t >= n_vertices:
                raise ValueError(f"vertex_map[{v}] = {t} is not a vertex (0..{n_vertices})")
            if t >= 0 and w > 0:
                rows[t].append((j, w))
    k = max(1, max((len(r) for r in rows), default=1))
    joints = np.zeros((n_vertices, k), dtype=np.uint32)
    weights = np.zeros((n_vertices, k), dtype=np.float64)
    for i, r in enumerate(rows):
        for c, (j, w) in enumerate(r):
            joints[i, c] = j
            weights[i, c] = w
    return joints, weights
