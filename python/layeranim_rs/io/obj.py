"""Wavefront OBJ (+ MTL): read and written by the Rust core (tobj), files written here.

Reading keeps the file's vertex, texture-coordinate and normal order; polygons are
fan-triangulated; ``g``/``o`` become ``face_groups``/``group_names``; the material
library, the (first) material name and its diffuse texture (``map_Kd``) are kept.
Anything dropped (per-face normals, an unreadable ``.mtl``, …) is reported as a
:class:`~layeranim_rs.io.notes.FormatWarning`, never a failure.

Writing produces the ``.obj`` and, when the mesh has a material or a texture, a
``.mtl`` beside it; both appear only if both were written (atomic). Texture images
are never written or overwritten unless ``copy_texture=True`` asks for a copy, and
even then an existing different file is an error. See ``docs/formats.md``.
"""

from __future__ import annotations

import filecmp
import os
import shutil
import warnings
from pathlib import Path
from typing import Any

from layeranim_rs._core import TriMesh, obj_dumps, obj_load
from layeranim_rs.io.atomic import atomic_open, file_set, write_bytes
from layeranim_rs.io.notes import FormatWarning


def load(path: str | os.PathLike[str], **options: Any) -> TriMesh:
    """Read an OBJ file. No options."""
    if options:
        raise TypeError(f"OBJ load takes no options; got {sorted(options)}")
    mesh, notes = obj_load(Path(path))
    for note in notes:
        warnings.warn(f"{path}: {note}", FormatWarning, stacklevel=3)
    return mesh


def _texture_reference(
    texture: str | None,
    target_dir: Path,
    texture_base: str | os.PathLike[str] | None,
    copy_texture: bool,
) -> str | None:
    """The texture path to write in the .mtl, relative to ``target_dir``."""
    if texture is None:
        return None
    tex = Path(texture)
    if texture_base is None and not tex.is_absolute():
        return texture  # relative to the mesh file already: kept as is
    source = tex if tex.is_absolute() else Path(texture_base or ".") / tex
    if copy_texture:
        dest = target_dir / tex.name
        if dest.exists():
            if not source.exists() or not filecmp.cmp(source, dest, shallow=False):
                raise FileExistsError(
                    f"{dest}: a different file is already there; not overwriting the texture"
                )
        else:
            if not source.exists():
                raise FileNotFoundError(f"{source}: texture to copy does not exist")
            with atomic_open(dest) as f, open(source, "rb") as src:
                shutil.copyfileobj(src, f)
        return tex.name
    return Path(os.path.relpath(source.resolve(), target_dir.resolve())).as_posix()


def save(
    mesh: TriMesh,
    path: str | os.PathLike[str],
    *,
    texture_base: str | os.PathLike[str] | None = None,
    copy_texture: bool = False,
    **options: Any,
) -> None:
    """Write ``mesh`` to ``path`` (``.obj``) and its material to a ``.mtl`` beside it.

    ``mesh.texture`` is a path relative to the folder of the mesh it was read from;
    pass that folder as ``texture_base`` when saving somewhere else, and the
    reference is rewritten relative to the new file (or, with ``copy_texture=True``,
    the image is copied beside it, never overwriting a different file). Without
    ``texture_base`` a relative reference is written unchanged.
    """
    if options:
        raise TypeError(f"OBJ save takes texture_base and copy_texture; got {sorted(options)}")
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    lib = mesh.material_library
    if lib is None or Path(lib).name != lib or not lib.lower().endswith(".mtl"):
        lib = target.with_suffix(".mtl").name
    # one set: the .obj and its .mtl (and a copied texture) appear together
    with file_set():
        texture = _texture_reference(mesh.texture, folder, texture_base, copy_texture)
        obj_text, mtl_text = obj_dumps(mesh, lib, texture)
        if mtl_text is not None:
            write_bytes(folder / lib, mtl_text.encode())
        write_bytes(target, obj_text.encode())
