"""Diagnostic colouring of control vertices by the skeleton segment they are attached
to (SPEC §6): one distinct colour per segment, written as a coloured PLY."""

from __future__ import annotations

import colorsys
import os

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import SkeletonBinding, TriMesh


def segment_palette(n_joints: int) -> npt.NDArray[np.uint8]:
    """``(n_joints, 3)`` uint8: a distinct colour per segment (named by its child
    joint), golden-ratio hues so that neighbouring indices differ strongly."""
    h = (np.arange(n_joints) * 0.618033988749895) % 1.0
    rows = [colorsys.hsv_to_rgb(float(x), 0.75 if i % 2 else 0.95, 0.95) for i, x in enumerate(h)]
    return np.round(np.array(rows).reshape(n_joints, 3) * 255).astype(np.uint8)


def segment_colours(binding: SkeletonBinding) -> npt.NDArray[np.uint8]:
    """``(n, 3)`` uint8 colour of every control vertex by its segment."""
    pal = segment_palette(binding.skeleton.n_joints)
    return pal[binding.segments]


def save_segment_ply(
    binding: SkeletonBinding,
    control: TriMesh,
    path: str | os.PathLike[str],
    encoding: str = "binary_little_endian",
) -> None:
    """Write ``control`` with per-vertex colours by segment to a PLY file (atomic)."""
    from layeranim_rs.io import ply

    if control.n_vertices != binding.n_vertices:
        raise ValueError(
            f"control has {control.n_vertices} vertices but the binding {binding.n_vertices}; "
            "pass the mesh that was bound"
        )
    coloured = TriMesh(
        control.vertices, control.faces, attributes={"color": segment_colours(binding)}
    )
    ply.save(coloured, path, encoding=encoding)
