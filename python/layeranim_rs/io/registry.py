"""Suffix → format module. A format module provides ``load(path, **options)``
returning a :class:`~layeranim_rs.TriMesh` and ``save(mesh, path, **options)``."""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from types import ModuleType
from typing import Any

from layeranim_rs._core import TriMesh

_MESH_FORMATS: dict[str, str] = {
    ".ply": "layeranim_rs.io.ply",
    ".obj": "layeranim_rs.io.obj",
    ".stl": "layeranim_rs.io.stl",
}


def mesh_formats() -> list[str]:
    """The mesh file suffixes that ``load_mesh`` and ``save_mesh`` understand."""
    return sorted(_MESH_FORMATS)


def _module(path: Path) -> ModuleType:
    suffix = path.suffix.lower()
    name = _MESH_FORMATS.get(suffix)
    if name is None:
        known = ", ".join(mesh_formats())
        raise ValueError(f"{path}: unknown mesh format {suffix or '(no suffix)'!r}; known: {known}")
    return importlib.import_module(name)


def load_mesh(path: str | os.PathLike[str], **options: Any) -> TriMesh:
    """Read a mesh file, choosing the reader by suffix (``mesh_formats()``)."""
    p = Path(path)
    mod = _module(p)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such file")
    mesh: TriMesh = mod.load(p, **options)
    return mesh


def save_mesh(mesh: TriMesh, path: str | os.PathLike[str], **options: Any) -> None:
    """Write a mesh file atomically, choosing the writer by suffix."""
    p = Path(path)
    _module(p).save(mesh, p, **options)
