"""Geometric fusion of overlapping scans (SPEC §3) and mesh decimation: the
convenience layer over ``layeranim_rs._core.Fusion`` and ``decimate_mesh``.

>>> vol = Fusion(voxel_size=0.002)            # doctest: +SKIP
>>> for patch in patches:                     # TriMesh or (vertices, faces)
...     vol.integrate(patch, sigma=0.0005)
>>> mesh = vol.extract_mesh()
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import Fusion, TriMesh, decimate_mesh

Patch = TriMesh | tuple[npt.NDArray[Any], npt.NDArray[Any]]
PathLike = str | os.PathLike[str]


def iter_patches(
    inputs: PathLike | Sequence[PathLike], read_ahead: bool = True
) -> Iterator[tuple[str, TriMesh]]:
    """Yield ``(name, mesh)`` for every patch named by ``inputs``: mesh files, folders
    of mesh files (sorted by name) and Stanford ``.conf`` scan sets (each scan moved
    into the world frame).

    With ``read_ahead`` the next patch is read in a worker thread while the caller
    works on the current one (integration releases the GIL, so reading and fusing
    overlap); a reading error is raised at the patch it concerns, as without."""
    it = _iter_patches(inputs)
    return _read_ahead(it) if read_ahead else it


def _read_ahead(it: Iterator[Any]) -> Iterator[Any]:
    """The items of ``it``, each next one fetched in one worker thread meanwhile."""
    from concurrent.futures import ThreadPoolExecutor

    end = object()
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="layeranim-read") as pool:
        pending = pool.submit(next, it, end)
        while True:
            item = pending.result()  # re-raises what reading raised
            if item is end:
                return
            pending = pool.submit(next, it, end)
            yield item


def _iter_patches(inputs: PathLike | Sequence[PathLike]) -> Iterator[tuple[str, TriMesh]]:
    from layeranim_rs.io.conf import load_conf
    from layeranim_rs.io.registry import load_mesh, mesh_formats

    items = [inputs] if isinstance(inputs, (str, os.PathLike)) else list(inputs)
    for item in items:
        p = Path(item)
        if p.is_dir():
            files = sorted(f for f in p.iterdir() if f.suffix.lower() in mesh_formats())
            if not files:
                raise ValueError(f"{p}: folder holds no mesh file ({', '.join(mesh_formats())})")
            for f in files:
                yield str(f), load_mesh(f)
        elif p.suffix.lower() == ".conf":
            for scan, mesh in load_conf(p):
                yield str(scan.path), mesh
        else:
            yield str(p), load_mesh(p)


def count_patches(inputs: PathLike | Sequence[PathLike]) -> int:
    """How many patches :func:`iter_patches` will yield (without reading meshes)."""
    from layeranim_rs.io.conf import read_conf
    from layeranim_rs.io.registry import mesh_formats

    items = [inputs] if isinstance(inputs, (str, os.PathLike)) else list(inputs)
    n = 0
    for item in items:
        p = Path(item)
        if p.is_dir():
            n += sum(1 for f in p.iterdir() if f.suffix.lower() in mesh_formats())
        elif p.suffix.lower() == ".conf":
            n += len(read_conf(p))
        else:
            n += 1
    return n


def fuse(
    patches: Iterable[Patch] | PathLike | Sequence[PathLike],
    voxel_size: float,
    d_max: float | None = None,
    normal_agreement: float = 0.5,
    sigma: float | None = None,
    min_weight: float = 0.0,
    min_piece_faces: int = 16,
    callback: Callable[[int, dict[str, Any]], None] | None = None,
    fill_pinholes: bool = True,
    max_hole_perimeter: float | None = None,
) -> TriMesh:
    """Fuse overlapping patches into one mesh in one call.

    ``patches``: TriMesh objects or ``(vertices (n,3), faces (m,3))`` pairs, or paths
    (mesh files, folders of patches, ``.conf`` scan sets). Patch normals must face the
    sensor (outward). ``sigma`` is the measurement error of every patch (weight
    ``1/σ²``; sets ``d_max = max(4·voxel_size, 3σ)`` unless ``d_max`` is given).
    ``min_weight``, ``min_piece_faces`` and ``fill_pinholes`` are passed to
    ``Fusion.extract_mesh``. ``max_hole_perimeter`` (default ``4·d_max``; ``0``: none)
    is passed to ``Fusion``: each patch's holes up to that perimeter are closed first.
    ``callback(i, report)`` is called after each patch.
    """
    vol = Fusion(
        voxel_size,
        d_max=d_max,
        normal_agreement=normal_agreement,
        max_hole_perimeter=max_hole_perimeter,
    )
    source: Iterable[Any]
    if isinstance(patches, (str, os.PathLike)) or (
        isinstance(patches, (list, tuple))
        and patches
        and all(isinstance(p, (str, os.PathLike)) for p in patches)
    ):
        source = (m for _, m in iter_patches(patches))  # type: ignore[arg-type]
    else:
        source = patches  # type: ignore[assignment]
    n = 0
    for i, patch in enumerate(source):
        rep = vol.integrate(_as_patch(patch), sigma=sigma)
        n += 1
        if callback is not None:
            callback(i, rep)
    if n == 0:
        raise ValueError("fuse: no patches were given")
    return vol.extract_mesh(
        min_weight=min_weight, min_piece_faces=min_piece_faces, fill_pinholes=fill_pinholes
    )


def _as_patch(p: Any) -> Patch:
    if isinstance(p, TriMesh):
        return p
    if isinstance(p, (tuple, list)) and len(p) == 2:
        v = np.ascontiguousarray(p[0], dtype=np.float32)
        f = np.ascontiguousarray(p[1])
        if f.dtype.kind not in "iu":
            raise TypeError(f"patch faces must be an integer array, got {f.dtype}")
        return (v, f)
    raise TypeError(
        f"a patch must be a TriMesh or a (vertices, faces) pair, got {type(p).__name__}"
    )


def decimate(
    mesh: TriMesh, target_faces: int | None = None, max_error: float | None = None
) -> TriMesh:
    """Quadric-error decimation to at most ``target_faces`` faces and/or until the next
    collapse would move the surface by more than ``max_error`` (rms distance to the
    original faces' planes, mesh units). Open boundaries and UV seams are kept, a
    closed manifold stays closed and manifold, UVs are carried."""
    out, _ = decimate_mesh(mesh, target_faces=target_faces, max_error=max_error)
    return out


__all__ = ["Fusion", "count_patches", "decimate", "fuse", "iter_patches"]
