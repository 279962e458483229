"""Skeleton files by suffix: ``.json`` (layeranim skeleton), ``.bvh`` (hierarchy),
``.gltf``/``.glb`` (first skin), ``.mhskel`` (MakeHuman)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from layeranim_rs._core import Skeleton

SKELETON_FORMATS = (".bvh", ".glb", ".gltf", ".json", ".mhskel")


def load_skeleton(path: str | os.PathLike[str], scale: float = 1.0, **options: Any) -> Skeleton:
    """Read a skeleton, choosing the reader by suffix (:data:`SKELETON_FORMATS`).
    ``scale`` multiplies every length."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in SKELETON_FORMATS:
        raise ValueError(
            f"{p}: unknown skeleton format {suffix!r}; known: {', '.join(SKELETON_FORMATS)}"
        )
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such file")
    if suffix == ".json":
        from layeranim_rs.io import skeleton_json

        return skeleton_json.load(p, scale=scale)
    if suffix == ".bvh":
        from layeranim_rs.io import bvh

        s: Skeleton = bvh.read(p, scale=scale)["skeleton"]
        return s
    if suffix in (".gltf", ".glb"):
        from layeranim_rs.io import gltf

        return gltf.load_skeleton(p, scale=scale, **options)
    from layeranim_rs.io import mhskel

    return mhskel.load(p, scale=scale, **options)


def save_skeleton(skeleton: Skeleton, path: str | os.PathLike[str], scale: float = 1.0) -> None:
    """Write a skeleton: ``.json`` or ``.bvh`` (hierarchy with one rest frame)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".json":
        from layeranim_rs.io import skeleton_json

        skeleton_json.save(skeleton, p, scale=scale)
    elif suffix == ".bvh":
        import numpy as np

        from layeranim_rs.io import bvh

        rot = skeleton.rest_rotations[None]
        root = skeleton.rest_offsets[skeleton.root][None]
        bvh.write(
            p, skeleton, np.ascontiguousarray(rot), root, 1.0 / 30, scale=scale, root_offset=True
        )
    else:
        raise ValueError(f"{p}: skeletons are written as .json or .bvh, not {suffix!r}")
