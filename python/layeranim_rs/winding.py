"""Patches with the wrong winding: found by the consensus of the patches that
overlap them, before or while fusing (``fuse(fix_winding=)``, ``--fix-winding``).

A patch whose faces are wound clockwise seen from the sensor has its normals
pointing into the object; fused with correct patches it gives a ragged double
surface, since the orientation test of SPEC §3 keeps opposite normals apart — as it
must for the two faces of a thin plate. The two cases differ in where the surfaces
lie: a flipped copy *coincides* with the correct patches that see the same place
(``|d_i + d_j| ≈ 0`` in the voxels), while a plate's far face lies a thickness away
along the normal.

Rule. Each patch is summarised on cells of size ``cell`` (2 voxels): per cell the
mean position and the mean unit vertex normal of its vertices. Two patches that
share a cell *agree* there when their normals are within 60° (``n_i·n_j ≥ ½``), and
are *opposed* when their normals are more than 120° apart (``≤ −½``) and their
positions coincide along the normal (``|(p_i − p_j)·n_i| ≤ tol``, 1.5 voxels by
default): a surface seen with the other winding, not the other face of a part. With
``W_ij`` = agreeing − opposed cells, each patch takes the orientation ``s_i = ±1``
that the weighted majority of its overlapping patches gives it
(``sign Σ_j W_ij s_j``), starting from the orientations as given and repeated until
nothing changes; when that turns more than half of the surface (in cells), the
whole assignment is negated — the given winding of the majority is the reference.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import TriMesh


@dataclass(frozen=True)
class CellSummary:
    """One patch on cells: sorted cell keys, mean positions and mean unit normals."""

    keys: npt.NDArray[np.int64]
    points: npt.NDArray[np.float64]
    normals: npt.NDArray[np.float64]


def summarise(mesh: TriMesh, cell: float) -> CellSummary:
    """The patch's vertices binned to cells of size ``cell``: per cell their mean
    position and mean unit normal (cells whose normals cancel are left out)."""
    v = np.asarray(mesh.vertices, np.float64)
    n = np.asarray(mesh.vertex_normals(), np.float64)
    ok = np.isfinite(v).all(1) & (np.einsum("ij,ij->i", n, n) > 0.25)
    v, n = v[ok], n[ok]
    if len(v) == 0:
        e = np.zeros((0, 3))
        return CellSummary(np.zeros(0, np.int64), e, e)
    c = np.floor(v / cell).astype(np.int64)
    keys = _key(c)
    order = np.argsort(keys, kind="stable")
    keys = keys[order]
    uniq, start, count = np.unique(keys, return_index=True, return_counts=True)
    ps = np.add.reduceat(v[order], start) / count[:, None]
    ns = np.add.reduceat(n[order], start)
    length = np.linalg.norm(ns, axis=1)
    keep = length > 0.5 * count
    return CellSummary(uniq[keep], ps[keep], ns[keep] / length[keep, None])


def _key(c: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    b = c + (1 << 20)  # cells within ±2^20 of the origin have unique 21-bit fields
    return (b[:, 0] << 42) | (b[:, 1] << 21) | b[:, 2]


def overlap_votes(a: CellSummary, b: CellSummary, tol: float) -> tuple[int, int]:
    """``(agreeing, opposed)`` cells of two patches (see the module's rule)."""
    _, ia, ib = np.intersect1d(a.keys, b.keys, assume_unique=True, return_indices=True)
    if len(ia) == 0:
        return 0, 0
    dot = np.einsum("ij,ij->i", a.normals[ia], b.normals[ib])
    gap = np.abs(np.einsum("ij,ij->i", a.points[ia] - b.points[ib], a.normals[ia]))
    agree = int(np.count_nonzero(dot >= 0.5))
    opposed = int(np.count_nonzero((dot <= -0.5) & (gap <= tol)))
    return agree, opposed


def consensus(summaries: list[CellSummary], tol: float, cell: float) -> list[bool]:
    """For each patch, whether the consensus of the patches overlapping it says its
    winding is the wrong way round (``cell``: the summaries' cell size)."""
    k = len(summaries)
    w = np.zeros((k, k))
    # only pairs whose boxes of cell means come within a cell of each other can share
    # a cell (the patches of a sweep are mostly far apart: this keeps the pairwise
    # pass from doing k² cell intersections)
    lo = np.array([x.points.min(0) if len(x.keys) else np.full(3, np.inf) for x in summaries])
    hi = np.array([x.points.max(0) if len(x.keys) else np.full(3, -np.inf) for x in summaries])
    lo, hi = lo.reshape(k, 3), hi.reshape(k, 3)
    near = np.all(
        (lo[:, None, :] <= hi[None, :, :] + cell) & (lo[None, :, :] <= hi[:, None, :] + cell), -1
    )
    for i in range(k):
        for j in np.flatnonzero(near[i, i + 1 :]) + i + 1:
            agree, opposed = overlap_votes(summaries[i], summaries[j], tol)
            w[i, j] = w[j, i] = agree - opposed
    s = np.ones(k)
    for _ in range(4 * k + 4):  # majority steps; each patch in turn, in order
        changed = False
        for i in range(k):
            score = w[i] @ s
            if score != 0 and np.sign(score) != s[i]:
                s[i] = -s[i]
                changed = True
        if not changed:
            break
    size = np.array([len(x.keys) for x in summaries], float)
    if size[s < 0].sum() > size[s > 0].sum():
        s = -s
    return [bool(x < 0) for x in s]


def flipped(patch: Any) -> Any:
    """The patch (TriMesh or ``(vertices, faces)``) with its winding reversed; a
    TriMesh keeps its vertex attributes."""
    if isinstance(patch, TriMesh):
        f = np.ascontiguousarray(np.asarray(patch.faces)[:, [0, 2, 1]])
        return TriMesh(patch.vertices, f, attributes=dict(patch.attributes) or None)
    v, f = patch
    return (v, np.ascontiguousarray(np.asarray(f)[:, [0, 2, 1]]))


class WindingCheck:
    """Collects the cell summaries of named patches as they pass (:meth:`watch`),
    then names those the consensus says are wound the wrong way (:meth:`wrong`).
    Cells of 2 voxels, coincidence within 1.5 voxels (module docstring)."""

    def __init__(self, voxel_size: float) -> None:
        self.cell = 2.0 * voxel_size
        self.tol = 1.5 * voxel_size
        self.names: list[str] = []
        self.summaries: list[CellSummary] = []

    def add(self, name: str, patch: Any) -> None:
        try:
            mesh = patch if isinstance(patch, TriMesh) else TriMesh(*patch)
            summary = summarise(mesh, self.cell)
        except Exception:
            # not a valid patch: integrating it raises the error that names it
            summary = summarise(TriMesh(np.zeros((0, 3), np.float32), np.zeros((0, 3))), 1.0)
        self.names.append(name)
        self.summaries.append(summary)

    def watch(self, source: Iterable[tuple[str, Any]]) -> Iterator[tuple[str, Any]]:
        for name, patch in source:
            self.add(name, patch)
            yield name, patch

    def wrong(self) -> list[int]:
        """Indices of the patches whose winding disagrees with the consensus."""
        return [i for i, bad in enumerate(consensus(self.summaries, self.tol, self.cell)) if bad]

    def message(self, wrong: list[int], fixed: bool) -> str:
        names = ", ".join(self.names[i] for i in wrong[:5])
        more = f" and {len(wrong) - 5} more" if len(wrong) > 5 else ""
        what = (
            "flipped them before fusing"
            if fixed
            else "fuse with fix_winding=True (CLI: --fix-winding) to flip them"
        )
        return (
            f"{len(wrong)} patch(es) wound the wrong way: their normals oppose those of "
            f"the patches overlapping them where the surfaces coincide ({names}{more}); "
            f"{what}"
        )
