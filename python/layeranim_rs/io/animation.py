"""Animation export by file suffix: one call for every animated format.

``save_animation(path, mesh, frames)`` (like ``save_mesh``) picks the writer from the suffix:

- ``.glb``            glTF binary, morph-target animation (:mod:`.gltf_export`)
- ``.pc2``            PC2 point cache + rest-pose ``.obj`` beside it (:mod:`.obj_sequence`)
- ``.usda`` ``.usdc`` ``.usd``   USD time-sampled points (:mod:`.usd_export`, needs usd-core)
- a folder (existing, or a path ending in ``/``)   an OBJ sequence

Options not understood by the chosen writer are an error (TypeError).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from layeranim_rs._core import TriMesh

__all__ = ["animation_formats", "save_animation"]

_SUFFIXES = {".glb": "glb", ".pc2": "pc2", ".usda": "usd", ".usdc": "usd", ".usd": "usd"}


def animation_formats() -> list[str]:
    """The suffixes ``save_animation`` understands (plus a folder for OBJ sequences)."""
    return sorted(_SUFFIXES)


def save_animation(
    path: str | os.PathLike[str], mesh: TriMesh, frames: Any, **options: Any
) -> list[Path]:
    """Export ``mesh`` animated by ``frames`` (``(F, #V, 3)`` or an iterable of
    ``(#V, 3)``); returns the files written (main file first). Common options:
    ``fps`` (glb, usd), ``texture``, ``mesh_path``, ``progress``."""
    p = Path(path)
    is_dir = p.is_dir() or str(path).endswith(("/", os.sep))
    kind = "obj" if is_dir else _SUFFIXES.get(p.suffix.lower())
    if kind is None:
        known = ", ".join(animation_formats())
        raise ValueError(
            f"{p}: unknown animation format {p.suffix or '(no suffix)'!r}; known: {known}, "
            "or a folder for an OBJ sequence"
        )
    if kind == "glb":
        from layeranim_rs.io.gltf_export import export_glb

        return [export_glb(p, mesh, frames, **options).path]
    if kind == "usd":
        from layeranim_rs.io.usd_export import export_usd

        export_usd(p, mesh, frames, **options)
        return [p]
    from layeranim_rs.io.obj_sequence import export_obj_sequence, export_pc2_with_obj

    options.pop("fps", None)  # frame numbers only: the rate is the player's
    if kind == "pc2":
        obj, pc2 = export_pc2_with_obj(p, mesh, frames, **options)
        return [pc2, obj]
    return export_obj_sequence(p, mesh, frames, **options)
