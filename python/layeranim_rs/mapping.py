"""Surface bindings on disk: ``.npz`` of plain arrays plus a JSON metadata array.

A :class:`~layeranim_rs.SurfaceBinding` (SPEC §2.2–2.3) is saved with
``binding.save(path)`` / :func:`save_binding` and read back with
``SurfaceBinding.load(path, control)`` / :func:`load_binding`. The file holds

=============  ==========  ===============================================
``faces``      (n,) u4     control triangle of every high-res vertex
``alpha_beta`` (n, 2) f4   barycentric weights of its first two corners
``offsets``    (n,) f4     offset d along the interpolated normal
``fallback``   (k,) u4     vertices bound by the Euclidean fallback
``meta``       0-d str     JSON: format, version, counts, control checksum
=============  ==========  ===============================================

It is written atomically and read with ``allow_pickle=False``. Loading checks the
arrays (names, dtypes, lengths), that the control mesh given is the one the binding
was made for (vertex and face counts, a CRC-32 of its faces) and, in the core, every
index and value; anything wrong raises :class:`~layeranim_rs.FormatError` naming the
file.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from layeranim_rs._core import FormatError, InvalidInputError, SurfaceBinding, TriMesh
from layeranim_rs.io.atomic import atomic_open

FORMAT = "layeranim.surface_binding"
VERSION = 1

_ARRAYS: dict[str, tuple[np.dtype[Any], int]] = {
    "faces": (np.dtype(np.uint32), 1),
    "alpha_beta": (np.dtype(np.float32), 2),
    "offsets": (np.dtype(np.float32), 1),
    "fallback": (np.dtype(np.uint32), 1),
}


def control_checksum(control: TriMesh) -> int:
    """CRC-32 of the control mesh's faces (uint32, little-endian, row-major)."""
    return zlib.crc32(np.ascontiguousarray(control.faces, dtype="<u4").tobytes())


def save_binding(binding: SurfaceBinding, path: str | os.PathLike[str]) -> None:
    """Write ``binding`` to ``path`` (``.npz``, atomic)."""
    control = binding.control
    report = binding.report()
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "n_vertices": binding.n_vertices,
        "n_control_vertices": control.n_vertices,
        "n_control_faces": control.n_faces,
        "control_faces_crc32": control_checksum(control),
        "max_fallback_residual": report["max_fallback_residual"],
    }
    with atomic_open(path) as f:
        np.savez(
            f,
            faces=binding.faces,
            alpha_beta=binding.alpha_beta,
            offsets=binding.offsets,
            fallback=binding.fallback_vertices,
            meta=np.array(json.dumps(meta)),
        )


def _fail(path: Path, message: str) -> FormatError:
    return FormatError(f"{path}: {message}")


def load_binding(path: str | os.PathLike[str], control: TriMesh) -> SurfaceBinding:
    """Read a binding saved by :func:`save_binding`, for the control mesh ``control``."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such file")
    try:
        npz = np.load(p, allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile) as e:
        raise _fail(p, f"not a surface binding (.npz) file: {e}") from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise _fail(p, "not a surface binding (.npz) file: it holds a single array")
    with npz:
        missing = sorted({*_ARRAYS, "meta"} - set(npz.files))
        if missing:
            raise _fail(p, f"missing array(s) {', '.join(missing)}; is this a surface binding?")
        try:
            meta = json.loads(str(npz["meta"][()]))
        except (ValueError, TypeError) as e:
            raise _fail(p, f"'meta' is not a JSON string: {e}") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise _fail(p, f"'meta' does not describe a {FORMAT} file")
        if meta.get("version") != VERSION:
            raise _fail(p, f"format version {meta.get('version')!r}; this reader knows {VERSION}")
        arrays: dict[str, np.ndarray[Any, Any]] = {}
        for name, (dtype, ndim) in _ARRAYS.items():
            try:
                a = npz[name]
            except ValueError as e:  # object arrays need pickle: refused
                raise _fail(p, f"array '{name}': {e}") from None
            if a.dtype != dtype or a.ndim != ndim or (ndim == 2 and a.shape[1] != 2):
                want = f"({'n' if name != 'fallback' else 'k'}{', 2' if ndim == 2 else ',)'}"
                raise _fail(
                    p, f"array '{name}' must be {dtype} of shape {want}; got {a.dtype} {a.shape}"
                )
            arrays[name] = np.ascontiguousarray(a)
    n = arrays["faces"].shape[0]
    if meta.get("n_vertices") != n:
        raise _fail(p, f"meta says {meta.get('n_vertices')} vertices but 'faces' has {n} rows")
    for name in ("alpha_beta", "offsets"):
        if arrays[name].shape[0] != n:
            raise _fail(p, f"array '{name}' has {arrays[name].shape[0]} rows; expected {n}")
    for key, have in (
        ("n_control_vertices", control.n_vertices),
        ("n_control_faces", control.n_faces),
    ):
        if meta.get(key) != have:
            raise _fail(
                p,
                f"made for a control mesh with {key[10:]} = {meta.get(key)}, "
                f"but the control mesh given has {have}",
            )
    if meta.get("control_faces_crc32") != control_checksum(control):
        raise _fail(p, "made for a control mesh with different faces (CRC-32 differs)")
    residual = meta.get("max_fallback_residual", 0.0)
    if not isinstance(residual, int | float):
        raise _fail(p, "meta 'max_fallback_residual' is not a number")
    try:
        return SurfaceBinding.from_arrays(
            control,
            arrays["faces"],
            arrays["alpha_beta"],
            arrays["offsets"],
            arrays["fallback"],
            float(residual),
        )
    except InvalidInputError as e:
        raise _fail(p, str(e)) from None


def fig9_mesh(binding: SurfaceBinding, highres: TriMesh) -> TriMesh:
    """The paper's fig. 9 diagnostic as an unwelded mesh (three vertices per face)
    whose vertex attribute ``color`` ((3m, 3) uint8) is the face's colour: that of its
    control triangle, black where its vertices map to different control triangles."""
    colours = binding.face_colours(highres)
    faces = highres.faces
    vertices = np.ascontiguousarray(highres.vertices[faces.reshape(-1)])
    corners = np.arange(3 * len(faces), dtype=np.uint32).reshape(-1, 3)
    return TriMesh(
        vertices,
        corners,
        attributes={"color": np.ascontiguousarray(np.repeat(colours, 3, axis=0))},
    )


__all__ = ["FORMAT", "VERSION", "control_checksum", "fig9_mesh", "load_binding", "save_binding"]
