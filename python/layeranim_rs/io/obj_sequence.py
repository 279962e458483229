"""OBJ sequences and the PC2 + rest-pose OBJ pair.

- :func:`export_obj_sequence` writes ``name_0001.obj``, ``name_0002.obj`` … (one per
  frame, with the mesh's UVs), all pointing at one shared ``name.mtl`` that names the
  texture, copied beside them when it lives elsewhere.
- :func:`export_pc2_with_obj` writes ``name.obj`` (the rest pose, with UVs and
  material) and ``name.pc2`` (the frames as a point cache, in the same vertex order)
  for Blender's *Mesh Cache* modifier.

The OBJ text itself comes from the Rust core (``obj_dumps``, as ``save_mesh``
uses). Each
export is one all-or-nothing file set (:func:`layeranim_rs.io.atomic.file_set`):
every part is written to a temporary beside its target and all are moved into
place only when all are complete, so a failure, Ctrl-C, a full disk or a kill
leaves the old output whole (or, killed during the final renames, the new one
finished by the next run). Re-exporting a shorter sequence over a longer one
removes the old extra frames of the same name once the new sequence is in place.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from layeranim_rs._core import TriMesh, obj_dumps
from layeranim_rs.io.atomic import file_set, write_bytes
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


def _place_texture(folder: Path, tex: Texture | None) -> None:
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


def _old_frames(folder: Path, name: str, digits: int, keep: set[Path]) -> list[Path]:
    """Frames of an earlier, longer sequence of the same name in ``folder``: they
    would mix with the new one, so they go when the new sequence is in place."""
    pat = re.compile(rf"^{re.escape(name)}_\d{{{digits},}}\.obj$")
    return sorted(p for p in folder.iterdir() if pat.match(p.name) and p not in keep)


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
    # one set: every frame, the .mtl and the texture appear together or not at all
    with (
        file_set() as fs,
        tqdm(total=total, disable=not show, unit="frame", desc="obj") as bar,
    ):
        out.mkdir(exist_ok=True)
        if made_folder:
            fs.made_folder(out)
        _place_texture(out, tex)
        mtl = out / f"{name}.mtl"
        for k, v in enumerate(it):
            p = out / f"{name}_{start + k:0{digits}d}.obj"
            m = template.with_vertices(np.ascontiguousarray(v, dtype=np.float32))
            obj_text, mtl_text = obj_dumps(m, mtl.name, template.texture)
            if k == 0 and mtl_text is not None:
                # one shared material library, written once
                write_bytes(mtl, mtl_text.encode())
            write_bytes(p, obj_text.encode())
            paths.append(p)
            bar.update()
        fs.remove_on_commit(_old_frames(out, name, digits, set(paths)))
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
    # one set: the .pc2, the rest .obj, its .mtl and texture are moved into place
    # together, after all are complete; an old pair is never split
    with file_set():
        with (
            PC2Writer(pc2, mesh.n_vertices, start_frame, sample_rate) as w,
            tqdm(total=total, disable=not show, unit="frame", desc="pc2") as bar,
        ):
            for v in it:
                w.write_frame(v)
                bar.update()
        _place_texture(folder, tex)
        mtl = folder / f"{name}.mtl"
        save_mesh(frame_mesh_template(mesh, mtl.name, tex), obj)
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
