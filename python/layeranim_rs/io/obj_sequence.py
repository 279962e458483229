"""OBJ sequences and the PC2 + rest-pose OBJ pair.

- :func:`export_obj_sequence` writes ``name_0001.obj``, ``name_0002.obj`` … (one per
  frame, with the mesh's UVs), all pointing at one shared ``name.mtl`` that names the
  texture, copied beside them when it lives elsewhere.
- :func:`export_pc2_with_obj` writes ``name.obj`` (the rest pose, with UVs and
  material) and ``name.pc2`` (the frames as a point cache, in the same vertex order)
  for Blender's *Mesh Cache* modifier.

The OBJ text itself comes from the Rust core (``obj_dumps``, as ``save_mesh``
uses). Each
file is written atomically; if the export fails or is interrupted (Ctrl-C), the
files it had already written are removed again.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from layeranim_rs._core import TriMesh, obj_dumps
from layeranim_rs.io.atomic import write_bytes
from layeranim_rs.io.pc2 import PC2Writer
from layeranim_rs.io.registry import save_mesh
from layeranim_rs.io.texture import Texture, texture_of

__all__ = ["export_obj_sequence", "export_pc2_with_obj", "frame_mesh_template"]


def _check_name(name: str) -> str:
    if not name or Path(name).name != name or name in {".", ".."}:
        raise ValueError(f"name must be a plain file stem, got {name!r}")
    return name


def frame_mesh_template(mesh: TriMesh, mtl: str, texture: Texture | None) -> TriMesh:
    """``mesh`` pointing at material library ``mtl`` and the texture file name, with
    stale per-vertex normals dropped (they do not follow the animation)."""
    attrs = {k: v for k, v in mesh.attributes.items() if k != "normal"}
    return TriMesh(
        mesh.vertices,
        mesh.faces,
        uvs=mesh.uvs,
        uv_faces=mesh.uv_faces,
        face_groups=mesh.face_groups,
        group_names=mesh.group_names,
        attributes=attrs,
        material_library=mtl,
        material_name=mesh.material_name or "material_0",
        texture=None if texture is None else texture.name,
    )


def _place_texture(folder: Path, tex: Texture | None, created: list[Path]) -> None:
    if tex is None:
        return
    dest = folder / tex.name
    if dest.exists():
        if dest.read_bytes() != tex.data:
            raise FileExistsError(
                f"{dest}: a different file is already there; not overwriting the texture"
            )
        return
    write_bytes(dest, tex.data)
    created.append(dest)


@contextmanager
def _cleanup_on_failure(folder: Path | None = None) -> Iterator[list[Path]]:
    """Yield a list to record created files; on failure remove them (and ``folder``,
    the output folder when this export created it and it is empty again)."""
    created: list[Path] = []
    try:
        yield created
    except BaseException:
        for p in reversed(created):
            p.unlink(missing_ok=True)
        if folder is not None:
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise


def _frames(frames: Any, n: int) -> tuple[Iterable[Any], int | None]:
    if isinstance(frames, np.ndarray) and (frames.ndim != 3 or frames.shape[1:] != (n, 3)):
        raise ValueError(f"frames must be (F, {n}, 3); got {frames.shape}")
    try:
        return frames, len(frames)
    except TypeError:
        return frames, None


def export_obj_sequence(
    folder: str | os.PathLike[str],
    mesh: TriMesh,
    frames: Any,
    *,
    name: str = "frame",
    start: int = 1,
    digits: int = 4,
    texture: Texture | str | os.PathLike[str] | None = None,
    mesh_path: str | os.PathLike[str] | None = None,
    progress: bool | None = None,
) -> list[Path]:
    """Write one OBJ per frame into ``folder`` (created when missing); returns the OBJ
    paths in order.

    frames: ``(F, #V, 3)`` or an iterable of ``(#V, 3)`` positions in the mesh's
    vertex order. Files: ``{name}_{start:0{digits}d}.obj`` …, ``{name}.mtl`` and the
    texture (see :func:`~layeranim_rs.io.texture.texture_of` for ``texture`` and
    ``mesh_path``). ``progress``: None shows a bar when stderr is a terminal."""
    out = Path(folder)
    _check_name(name)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out}: exists and is not a folder")
    if not out.parent.is_dir():
        raise FileNotFoundError(f"{out}: parent folder {out.parent} does not exist")
    tex = texture_of(mesh, mesh_path, texture)
    template = frame_mesh_template(mesh, f"{name}.mtl", tex)
    it, total = _frames(frames, mesh.n_vertices)
    show = sys.stderr.isatty() if progress is None else progress
    paths: list[Path] = []
    made_folder = not out.exists()
    out.mkdir(exist_ok=True)
    with (
        _cleanup_on_failure(out if made_folder else None) as created,
        tqdm(total=total, disable=not show, unit="frame", desc="obj") as bar,
    ):
        _place_texture(out, tex, created)
        mtl = out / f"{name}.mtl"
        for k, v in enumerate(it):
            p = out / f"{name}_{start + k:0{digits}d}.obj"
            m = template.with_vertices(np.ascontiguousarray(v, dtype=np.float32))
            obj_text, mtl_text = obj_dumps(m, mtl.name, template.texture)
            if k == 0 and mtl_text is not None:
                # one shared material library, written once
                if not mtl.exists():
                    created.append(mtl)
                write_bytes(mtl, mtl_text.encode())
            write_bytes(p, obj_text.encode())
            created.append(p)
            paths.append(p)
            bar.update()
    return paths


def export_pc2_with_obj(
    path: str | os.PathLike[str],
    mesh: TriMesh,
    frames: Any,
    *,
    start_frame: float = 1.0,
    sample_rate: float = 1.0,
    texture: Texture | str | os.PathLike[str] | None = None,
    mesh_path: str | os.PathLike[str] | None = None,
    progress: bool | None = None,
) -> tuple[Path, Path]:
    """Write the rest pose ``X.obj`` (+ ``X.mtl`` and texture) and the point cache
    ``X.pc2`` for ``path`` = ``X.pc2`` (or ``X``); returns ``(obj, pc2)``.

    The PC2 holds the frames in the mesh's vertex order, which is the OBJ's ``v``
    order: in Blender import the OBJ (keeping vertex order), add a *Mesh Cache*
    modifier, format PC2, and pick the ``.pc2``."""
    base = Path(path)
    if base.suffix.lower() == ".pc2":
        base = base.with_suffix("")
    folder = base.parent if str(base.parent) else Path(".")
    name = _check_name(base.name)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: folder does not exist")
    tex = texture_of(mesh, mesh_path, texture)
    obj, pc2 = folder / f"{name}.obj", folder / f"{name}.pc2"
    it, total = _frames(frames, mesh.n_vertices)
    show = sys.stderr.isatty() if progress is None else progress
    with _cleanup_on_failure() as created:
        with (
            PC2Writer(pc2, mesh.n_vertices, start_frame, sample_rate) as w,
            tqdm(total=total, disable=not show, unit="frame", desc="pc2") as bar,
        ):
            for v in it:
                w.write_frame(v)
                bar.update()
        created.append(pc2)
        _place_texture(folder, tex, created)
        mtl = folder / f"{name}.mtl"
        mtl_existed = mtl.exists()
        save_mesh(frame_mesh_template(mesh, mtl.name, tex), obj)
        created.append(obj)
        if not mtl_existed and mtl.exists():
            created.append(mtl)
    return obj, pc2


# The registry's writers (io/registry.py). OBJ and PC2 store frame numbers only, so an
# ``fps`` option (which the other animation formats take) is accepted and dropped: the
# rate is the player's.


def save_pc2_animation(
    mesh: TriMesh, frames: Any, path: str | os.PathLike[str], **options: Any
) -> list[Path]:
    """:func:`export_pc2_with_obj`, returning ``[pc2, obj]`` (main file first)."""
    options.pop("fps", None)
    obj, pc2 = export_pc2_with_obj(path, mesh, frames, **options)
    return [pc2, obj]


def save_obj_animation(
    mesh: TriMesh, frames: Any, folder: str | os.PathLike[str], **options: Any
) -> list[Path]:
    """:func:`export_obj_sequence`: the OBJ files in order."""
    options.pop("fps", None)
    return export_obj_sequence(folder, mesh, frames, **options)
