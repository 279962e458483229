"""What the pictures and pages show, from a mesh file or a layered-model bundle
(``.lam``): the high-res mesh, its texture, the control model and the skeleton."""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import TriMesh


@dataclass
class Source:
    """``highres`` mesh; ``texture`` RGBA ``(h, w, 4)`` uint8 or None; ``control``
    mesh or None; ``skeleton`` (:class:`layeranim_rs.Skeleton`) or None;
    ``bundle``: whether it came from a ``.lam``."""

    highres: TriMesh
    texture: npt.NDArray[np.uint8] | None = None
    control: TriMesh | None = None
    skeleton: Any = None
    bundle: bool = False


def _decode(data: bytes) -> npt.NDArray[np.uint8]:
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        return np.ascontiguousarray(np.asarray(im.convert("RGBA"), dtype=np.uint8))


def open_source(path: str | os.PathLike[str]) -> Source:
    """A mesh file (any format ``load_mesh`` reads; its texture when the file it
    names exists) or a ``.lam`` bundle (its high-res mesh, texture, control model
    and skeleton)."""
    p = Path(path)
    if p.suffix.lower() == ".lam":
        from layeranim_rs.io import skeleton_json
        from layeranim_rs.io.bundle import load_bundle

        b = load_bundle(p)
        sk = skeleton_json.from_object(b.skeleton, p, "") if b.skeleton is not None else None
        tex = _decode(b.texture.data) if b.texture is not None else None
        return Source(b.highres, tex, b.control, sk, bundle=True)
    from layeranim_rs.io import load_mesh
    from layeranim_rs.render import load_texture

    mesh = load_mesh(p)
    tex = None
    if mesh.texture and mesh.uvs is not None:
        t = Path(mesh.texture)
        t = t if t.is_absolute() else p.parent / t
        if t.is_file():
            tex = load_texture(t)
    return Source(mesh, tex)
