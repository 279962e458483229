"""The one table of file formats: (kind, suffix) → the format module's ``load``/``save``.

Kinds: ``mesh`` (:class:`~layeranim_rs.TriMesh`), ``skeleton``
(:class:`~layeranim_rs.Skeleton`), ``motion`` (plain motion arrays, see below),
``animation`` (a mesh and its frames, written only), ``skin`` (a mesh skinned to a
skeleton with joint animations, written only) and ``bundle`` (a ``.lam`` layered model).
Every public reader and writer (``load_mesh``, ``load_skeleton``,
``load_motion``, ``save_animation`` …) asks this table, so an unknown suffix is reported
in one place, listing the suffixes that kind supports for that verb.

A format module's functions take plain data and return plain data; they never import
the layers above ``io/``:

- ``load(path, **options)`` returns the object of its kind (a ``motion`` reader returns
  a dict with ``skeleton``, ``local_rotations``, ``root_translations``, ``frame_time``
  and optionally ``local_translations``, ``channels``, ``end_sites``, which
  :class:`~layeranim_rs.motion.Motion` is built from);
- ``save(*data, path, **options)``: ``data`` is the object (mesh, skeleton, bundle),
  the motion arrays (anything with the attributes above, e.g. a ``Motion``), or for an
  ``animation`` the mesh and its frames; an animation writer returns the files written.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from layeranim_rs._core import Skeleton, TriMesh

KINDS = ("mesh", "skeleton", "motion", "animation", "skin", "bundle")


@dataclass(frozen=True)
class Format:
    """One file format of one kind: its name, suffixes and the functions (names in
    ``module``) that read and write it (None when the format is not read / written).
    ``folder``: written to a folder (the OBJ sequence) rather than a file."""

    kind: str
    name: str
    suffixes: tuple[str, ...]
    module: str
    load: str | None = None
    save: str | None = None
    folder: bool = False


_IO = "layeranim_rs.io."

FORMATS: tuple[Format, ...] = (
    Format("mesh", "ply", (".ply",), _IO + "ply", "load", "save"),
    Format("mesh", "obj", (".obj",), _IO + "obj", "load", "save"),
    Format("mesh", "stl", (".stl",), _IO + "stl", "load", "save"),
    Format("mesh", "gltf", (".glb", ".gltf"), _IO + "gltf", "load_mesh"),
    Format("skeleton", "bvh", (".bvh",), _IO + "bvh", "load_skeleton", "save_skeleton"),
    Format("skeleton", "gltf", (".glb", ".gltf"), _IO + "gltf", "load_skeleton"),
    Format("skeleton", "json", (".json",), _IO + "skeleton_json", "load", "save"),
    Format("skeleton", "mhskel", (".mhskel",), _IO + "mhskel", "load"),
    Format("motion", "bvh", (".bvh",), _IO + "bvh", "load_motion", "save_motion"),
    Format("motion", "json", (".json",), _IO + "keyframes", "load", "save"),
    Format("motion", "gltf", (".glb", ".gltf"), _IO + "gltf", "load_motion"),
    Format("animation", "glb", (".glb",), _IO + "gltf_export", save="save_animation"),
    Format("animation", "pc2", (".pc2",), _IO + "obj_sequence", save="save_pc2_animation"),
    Format(
        "animation", "usd", (".usd", ".usda", ".usdc"), _IO + "usd_export", save="save_animation"
    ),
    Format("animation", "obj", (), _IO + "obj_sequence", save="save_obj_animation", folder=True),
    Format("skin", "glb", (".glb",), _IO + "gltf_skin", save="save_skin"),
    Format("skin", "usd", (".usd", ".usda", ".usdc"), _IO + "usd_skel", save="save_skin"),
    Format("bundle", "lam", (".lam",), _IO + "bundle", "load_bundle", "save_bundle"),
)


def formats(kind: str, verb: str | None = None) -> list[Format]:
    """The formats of ``kind`` (that can be ``verb``: ``"load"`` / ``"save"``)."""
    if kind not in KINDS:
        raise ValueError(f"unknown kind of file {kind!r}; known: {', '.join(KINDS)}")
    if verb not in (None, "load", "save"):
        raise ValueError(f"verb must be 'load' or 'save', got {verb!r}")
    return [f for f in FORMATS if f.kind == kind and (verb is None or getattr(f, verb))]


def suffixes(kind: str, verb: str | None = None) -> list[str]:
    """The file suffixes of ``kind`` (for ``verb``), sorted."""
    return sorted({s for f in formats(kind, verb) for s in f.suffixes})


def _is_folder(path: str | os.PathLike[str]) -> bool:
    return Path(path).is_dir() or str(path).endswith(("/", os.sep))


def find(kind: str, path: str | os.PathLike[str], verb: str, name: str | None = None) -> Format:
    """The format of ``kind`` that ``verb``s ``path``: by ``name`` when given, else by
    suffix (a folder for a folder format). Raises ValueError naming what is known."""
    cands = formats(kind, verb)
    p = Path(path)
    if name is not None:
        for f in cands:
            if f.name == name:
                return f
        known = ", ".join(f.name for f in cands)
        raise ValueError(f"{p}: unknown {kind} format {name!r}; known: {known}")
    folder = next((f for f in cands if f.folder), None)
    if folder is not None and _is_folder(path):
        return folder
    suffix = p.suffix.lower()
    for f in cands:
        if suffix in f.suffixes:
            return f
    known = ", ".join(suffixes(kind, verb))
    others = {s for f in formats(kind) for s in f.suffixes} - set(suffixes(kind, verb))
    if suffix in others:
        plural = "meshes" if kind == "mesh" else kind + "s"
        raise ValueError(f"{p}: {plural} are {verb}d as {known}, not {suffix!r}")
    extra = f", or a folder for an {folder.name.upper()} sequence" if folder is not None else ""
    raise ValueError(
        f"{p}: unknown {kind} format {suffix or '(no suffix)'!r}; known: {known}{extra}"
    )


def function(fmt: Format, verb: str) -> Callable[..., Any]:
    """The reader or writer of ``fmt`` (its module imported on first use)."""
    attr = getattr(fmt, verb)
    if attr is None:
        raise ValueError(f"{fmt.kind} format {fmt.name!r} cannot be {verb}d")
    fn: Callable[..., Any] = getattr(importlib.import_module(fmt.module), attr)
    return fn


def load(
    kind: str, path: str | os.PathLike[str], *, format: str | None = None, **options: Any
) -> Any:
    """Read ``path`` as ``kind``: the format chosen by suffix (or ``format``), then the
    file must exist; ``options`` go to the reader."""
    fmt = find(kind, path, "load", format)
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such file")
    return function(fmt, "load")(p, **options)


def save(
    kind: str, path: str | os.PathLike[str], *data: Any, format: str | None = None, **options: Any
) -> Any:
    """Write ``data`` to ``path`` as ``kind`` (atomically: every writer is); returns what
    the writer returns (the files written, for animations)."""
    fmt = find(kind, path, "save", format)
    return function(fmt, "save")(*data, Path(path), **options)


def mesh_formats() -> list[str]:
    """The mesh file suffixes that ``load_mesh`` reads and ``save_mesh`` writes (scan
    patches, exports). Rigged glTF characters are read only:
    ``suffixes("mesh", "load")`` lists every suffix ``load_mesh`` takes."""
    return sorted(set(suffixes("mesh", "load")) & set(suffixes("mesh", "save")))


def load_mesh(path: str | os.PathLike[str], **options: Any) -> TriMesh:
    """Read a mesh file, choosing the reader by suffix (``mesh_formats()``)."""
    mesh: TriMesh = load("mesh", path, **options)
    return mesh


def save_mesh(mesh: TriMesh, path: str | os.PathLike[str], **options: Any) -> None:
    """Write a mesh file atomically, choosing the writer by suffix."""
    save("mesh", path, mesh, **options)


def load_skeleton(path: str | os.PathLike[str], scale: float = 1.0, **options: Any) -> Skeleton:
    """Read a skeleton, choosing the reader by suffix (:data:`SKELETON_FORMATS`).
    ``scale`` multiplies every length."""
    skeleton: Skeleton = load("skeleton", path, scale=scale, **options)
    return skeleton


def save_skeleton(skeleton: Skeleton, path: str | os.PathLike[str], scale: float = 1.0) -> None:
    """Write a skeleton: ``.json`` or ``.bvh`` (hierarchy with one rest frame)."""
    save("skeleton", path, skeleton, scale=scale)


#: The skeleton suffixes ``load_skeleton`` reads.
SKELETON_FORMATS = tuple(suffixes("skeleton", "load"))


def animation_formats() -> list[str]:
    """The suffixes ``save_animation`` understands (plus a folder for OBJ sequences)."""
    return suffixes("animation", "save")


def animation_format_of(path: str | os.PathLike[str]) -> str:
    """The name of the animation format ``path`` is written in: by suffix, and the
    folder format (an OBJ sequence) for anything else."""
    try:
        return find("animation", path, "save").name
    except ValueError:
        return next(f.name for f in formats("animation", "save") if f.folder)


def save_animation(
    path: str | os.PathLike[str], mesh: TriMesh, frames: Any, **options: Any
) -> list[Path]:
    """Export ``mesh`` animated by ``frames`` (``(F, #V, 3)`` or an iterable of
    ``(#V, 3)``); returns the files written (main file first). Common options:
    ``fps`` (glb, usd), ``texture``, ``mesh_path``, ``progress``; ``format`` (a format
    name: glb, pc2, usd, obj) instead of the suffix."""
    written: list[Path] = save("animation", path, mesh, frames, **options)
    return written
