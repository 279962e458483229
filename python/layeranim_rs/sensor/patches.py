"""Stripes → patches: the frames of each sweep stitched into a triangle patch with a
per-vertex ``confidence`` attribute (SPEC §4; the stitching is
``rust/src/sensor/stripes.rs``)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import TriMesh, stitch_stripes, stripes_to_world
from layeranim_rs.sensor.protocol import Frame


@dataclass
class Patch:
    """One sweep's patch."""

    sweep: int
    mesh: TriMesh  #: with a ``confidence`` vertex attribute in [0, 1]
    resolution: float  #: the sampling resolution used
    max_edge: float  #: no edge is longer


def stripe_arrays(
    frames: Sequence[Frame],
) -> tuple[
    npt.NDArray[np.float32],
    npt.NDArray[np.float32],
    npt.NDArray[np.uint32],
    npt.NDArray[np.float32],
    npt.NDArray[np.bool_],
]:
    """positions (S,3), quaternions (S,4), offsets (S+1,), points (P,3), valid (P,)."""
    if not frames:
        z = np.zeros((0, 3), np.float32)
        return z, np.zeros((0, 4), np.float32), np.zeros(1, np.uint32), z, np.zeros(0, bool)
    pos = np.ascontiguousarray([f.position for f in frames], dtype=np.float32)
    quat = np.ascontiguousarray([f.quaternion for f in frames], dtype=np.float32)
    counts = np.array([len(f.points) for f in frames])
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.uint32)
    pts = np.ascontiguousarray(np.concatenate([f.points for f in frames]), dtype=np.float32)
    valid = np.ascontiguousarray(np.concatenate([f.valid for f in frames]), dtype=bool)
    return pos, quat, offsets, pts.reshape(-1, 3), valid


def world_points(frames: Sequence[Frame]) -> npt.NDArray[np.float32]:
    """The valid points of ``frames`` in the world frame, ``(n, 3)``."""
    pos, quat, off, pts, valid = stripe_arrays(frames)
    if len(pts) == 0:
        return np.zeros((0, 3), np.float32)
    return stripes_to_world(pos, quat, off, pts)[valid]


def sweeps(frames: Sequence[Frame]) -> dict[int, list[Frame]]:
    """Frames grouped by sweep number, in stream order."""
    out: dict[int, list[Frame]] = {}
    for f in frames:
        out.setdefault(f.sweep, []).append(f)
    return out


def sweep_patches(
    frames: Sequence[Frame],
    max_edge_factor: float = 3.0,
    resolution: float | None = None,
    min_faces: int = 1,
) -> list[Patch]:
    """One patch per sweep (sweeps with fewer than ``min_faces`` triangles dropped)."""

    def one(item: tuple[int, list[Frame]]) -> Patch | None:
        k, fr = item
        pos, quat, off, pts, valid = stripe_arrays(fr)
        if valid.sum() < 3:
            return None
        mesh, _src, res, max_edge = stitch_stripes(
            pos, quat, off, pts, valid, max_edge_factor, resolution
        )
        return Patch(k, mesh, res, max_edge) if mesh.n_faces >= min_faces else None

    # the core releases the GIL: sweeps are stitched in parallel, results kept in order
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        done = list(pool.map(one, sweeps(frames).items()))
    return [p for p in done if p is not None]
