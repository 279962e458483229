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
    inputs: PathLike | Sequence[PathLike], read_ahead: bool = True, skip_missing: bool = False
) -> Iterator[tuple[str, TriMesh]]:
    """Yield ``(name, mesh)`` for every patch named by ``inputs``: mesh files, folders
    of mesh files (sorted by name) and Stanford ``.conf`` scan sets (each scan moved
    into the world frame). A folder that holds a ``.conf`` is that scan set (see
    :func:`_folder`).

    A scan a ``.conf`` lists that does not exist (Stanford's own sets list scans they
    do not distribute) is a ``FileNotFoundError`` naming it, raised here, before any
    patch is read; with ``skip_missing`` those scans are left out and one
    ``UserWarning`` lists them.

    With ``read_ahead`` the next patch is read in a worker thread while the caller
    works on the current one (integration releases the GIL, so reading and fusing
    overlap); a reading error is raised at the patch it concerns, as without."""
    _check_missing(inputs, skip_missing)
    it = _iter_patches(inputs, skip_missing)
    return _read_ahead(it) if read_ahead else it


def _confs(inputs: PathLike | Sequence[PathLike]) -> list[Path]:
    """The ``.conf`` files ``inputs`` name, directly or as the scan set of a folder."""
    items = [inputs] if isinstance(inputs, (str, os.PathLike)) else list(inputs)
    out: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            out += _folder(p, warn=False)[0]
        elif p.suffix.lower() == ".conf":
            out.append(p)
    return out


def _check_missing(inputs: PathLike | Sequence[PathLike], skip_missing: bool) -> int:
    """Raise (or, with ``skip_missing``, warn once) for the scans the ``.conf`` inputs
    list that do not exist; returns how many are skipped."""
    import warnings

    from layeranim_rs.io.conf import missing_message, missing_scans

    lines = [missing_message(c, m) for c in _confs(inputs) if (m := missing_scans(c))]
    if not lines:
        return 0
    if not skip_missing:
        raise FileNotFoundError(
            "; ".join(lines) + " — pass --skip-missing (fuse(skip_missing=True)) to fuse "
            "the scans that are there"
        )
    warnings.warn("skipped: " + "; ".join(lines), stacklevel=3)
    return len(lines)


def _read_ahead(it: Iterator[Any], depth: int = 2) -> Iterator[Any]:
    """The items of ``it``, the next ``depth`` fetched in one worker thread meanwhile
    (two: patches are integrated two at a time, see :func:`integrate_patches`)."""
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    end = object()
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="layeranim-read") as pool:
        pending = deque(pool.submit(next, it, end) for _ in range(depth))
        while True:
            item = pending.popleft().result()  # re-raises what reading raised
            if item is end:
                return
            pending.append(pool.submit(next, it, end))
            yield item


def integrate_patches(
    vol: Fusion,
    patches: Iterable[tuple[str, Patch]],
    sigma: float | None = None,
    callback: Callable[[int, str, Patch, dict[str, Any]], None] | None = None,
) -> int:
    """Integrate named patches ``(name, patch)`` into ``vol`` in order, two at a time
    with :meth:`Fusion.integrate_many` (the same result as one at a time, faster).
    ``callback(i, name, patch, report)`` follows each patch. Returns the count. An
    error names the patch it concerns; the patches before it stay integrated, also
    when reading a later patch fails."""
    it = iter(patches)
    n = 0
    while True:
        batch: list[tuple[str, Patch]] = []
        try:
            for _ in range(2):
                item = next(it, None)
                if item is None:
                    break
                batch.append(item)
        except BaseException:
            n = _integrate_batch(vol, batch, sigma, callback, n)
            raise
        if not batch:
            return n
        n = _integrate_batch(vol, batch, sigma, callback, n)


def _integrate_batch(
    vol: Fusion,
    batch: list[tuple[str, Patch]],
    sigma: float | None,
    callback: Callable[[int, str, Patch, dict[str, Any]], None] | None,
    n: int,
) -> int:
    ready: list[Patch] = []
    failure: Exception | None = None
    for name, p in batch:
        try:
            ready.append(_as_patch(p))
        except TypeError as e:
            failure = TypeError(f"{name}: {e}")
            break
    if ready:
        try:
            reports = vol.integrate_many(ready, sigma=sigma)
        except Exception as e:
            if not hasattr(e, "patch"):
                raise
            # the patches before the failing one are integrated: report them, name it
            n = _reported(batch, e.reports, callback, n)
            raise type(e)(f"{batch[e.patch][0]}: {e.reason}") from None
        n = _reported(batch, reports, callback, n)
    if failure is not None:
        raise failure
    return n


def _reported(
    batch: list[tuple[str, Patch]],
    reports: list[dict[str, Any]],
    callback: Callable[[int, str, Patch, dict[str, Any]], None] | None,
    n: int,
) -> int:
    for (name, patch), rep in zip(batch, reports, strict=False):
        if callback is not None:
            callback(n, name, patch, rep)
        n += 1
    return n


def _iter_patches(
    inputs: PathLike | Sequence[PathLike], skip_missing: bool = False
) -> Iterator[tuple[str, TriMesh]]:
    from layeranim_rs.io.conf import load_conf
    from layeranim_rs.io.registry import load_mesh

    items = [inputs] if isinstance(inputs, (str, os.PathLike)) else list(inputs)
    for item in items:
        p = Path(item)
        if p.is_dir():
            confs, files = _folder(p)
            for c in confs:
                for scan, mesh in load_conf(c, skip_missing):
                    yield str(scan.path), mesh
            for f in files:
                yield str(f), load_mesh(f)
        elif p.suffix.lower() == ".conf":
            for scan, mesh in load_conf(p, skip_missing):
                yield str(scan.path), mesh
        else:
            yield str(p), load_mesh(p)


def _folder(p: Path, warn: bool = True) -> tuple[list[Path], list[Path]]:
    """A folder's patches: its ``.conf`` scan sets (sorted by name), whose scans are
    aligned by them — as Stanford's downloads unpack, the scans beside their
    ``.conf`` — or, when it holds none, its mesh files (sorted by name). Mesh files
    beside a ``.conf`` that lists none of them are left out, with a warning: their
    alignment is unknown."""
    import warnings

    from layeranim_rs.io.conf import read_conf
    from layeranim_rs.io.registry import mesh_formats

    entries = sorted(p.iterdir())
    confs = [f for f in entries if f.suffix.lower() == ".conf" and f.is_file()]
    meshes = [f for f in entries if f.suffix.lower() in mesh_formats() and f.is_file()]
    if confs:
        listed = {s.path.resolve() for c in confs for s in read_conf(c)}
        left = [f.name for f in meshes if f.resolve() not in listed]
        if left and warn:
            names = ", ".join(left[:5]) + (f" and {len(left) - 5} more" if len(left) > 5 else "")
            warnings.warn(
                f"{p}: fusing the scans of {', '.join(c.name for c in confs)}; "
                f"{len(left)} mesh file(s) no .conf lists are left out ({names}): "
                "name them as inputs to fuse them as they are",
                stacklevel=3,
            )
        return confs, []
    if not meshes:
        raise ValueError(
            f"{p}: folder holds no mesh file ({', '.join(mesh_formats())}) and no .conf"
        )
    return [], meshes


def count_patches(inputs: PathLike | Sequence[PathLike], skip_missing: bool = False) -> int:
    """How many patches :func:`iter_patches` will yield (without reading meshes);
    with ``skip_missing`` the scans whose files do not exist are not counted."""
    from layeranim_rs.io.conf import read_conf

    def listed(c: Path) -> int:
        return sum(1 for s in read_conf(c) if not skip_missing or s.path.is_file())

    items = [inputs] if isinstance(inputs, (str, os.PathLike)) else list(inputs)
    n = 0
    for item in items:
        p = Path(item)
        if p.is_dir():
            confs, files = _folder(p, warn=False)
            n += sum(listed(c) for c in confs) + len(files)
        elif p.suffix.lower() == ".conf":
            n += listed(p)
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
    max_memory: float | None = None,
    skip_missing: bool = False,
    fix_winding: bool = False,
) -> TriMesh:
    """Fuse overlapping patches into one mesh in one call.

    ``patches``: TriMesh objects or ``(vertices (n,3), faces (m,3))`` pairs, or paths
    (mesh files, folders of patches, ``.conf`` scan sets). Patch normals must face the
    sensor (outward). ``sigma`` is the measurement error of every patch (weight
    ``1/σ²``; sets ``d_max = max(4·voxel_size, 3σ)`` unless ``d_max`` is given).
    ``min_weight``, ``min_piece_faces`` and ``fill_pinholes`` are passed to
    ``Fusion.extract_mesh``. ``max_hole_perimeter`` (default ``4·d_max``; ``0``: none)
    is passed to ``Fusion``: each patch's holes up to that perimeter are closed first.
    ``max_memory`` (bytes; default: what the system has available, ``inf``: no check)
    is passed to ``Fusion``: a patch that would not fit is refused before anything of
    it is allocated, and the error names the voxel size that would fit.
    ``skip_missing``: scans a ``.conf`` lists whose files do not exist are left out
    with a warning listing them (by default they are an error naming them).
    Patches wound the wrong way (normals into the object), found by the consensus
    of the patches overlapping them (see :mod:`layeranim_rs.winding`), are named in a
    warning after fusing; with ``fix_winding`` they are flipped before fusing (the
    patches are then read twice: once to decide, once to fuse).
    ``callback(i, report)`` is called after each patch.
    """
    import warnings

    from layeranim_rs.winding import WindingCheck, flipped

    vol = Fusion(
        voxel_size,
        d_max=d_max,
        normal_agreement=normal_agreement,
        max_hole_perimeter=max_hole_perimeter,
        max_memory=max_memory,
    )
    make: Callable[[], Iterable[tuple[str, Any]]]
    if isinstance(patches, (str, os.PathLike)) or (
        isinstance(patches, (list, tuple))
        and patches
        and all(isinstance(p, (str, os.PathLike)) for p in patches)
    ):
        paths: Any = patches
        make = lambda: iter_patches(paths, skip_missing=skip_missing)  # noqa: E731
    else:
        given = list(patches) if fix_winding else patches  # type: ignore[arg-type]
        make = lambda: ((f"patch {i}", p) for i, p in enumerate(given))  # noqa: E731
    check = WindingCheck(voxel_size)
    source: Iterable[tuple[str, Any]]
    if fix_winding:
        for _ in check.watch(make()):
            pass
        wrong = set(check.wrong())
        if wrong:
            warnings.warn(check.message(sorted(wrong), fixed=True), stacklevel=2)
        source = ((name, flipped(p) if i in wrong else p) for i, (name, p) in enumerate(make()))
    else:
        source = check.watch(make())
    n = integrate_patches(
        vol,
        source,
        sigma=sigma,
        callback=None if callback is None else lambda i, _n, _p, rep: callback(i, rep),
    )
    if n == 0:
        raise ValueError("fuse: no patches were given")
    if not fix_winding and (wrong_order := check.wrong()):
        warnings.warn(check.message(wrong_order, fixed=False), stacklevel=2)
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


__all__ = ["Fusion", "count_patches", "decimate", "fuse", "integrate_patches", "iter_patches"]
