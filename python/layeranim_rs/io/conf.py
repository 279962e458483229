"""Stanford-style range-scan alignment files (``.conf``, as in ``bun.conf``).

Format, one record per line::

    camera tx ty tz qx qy qz qw          (the viewer's camera; ignored)
    bmesh FILE tx ty tz qx qy qz qw      (a scan and its rigid alignment)
    mesh FILE tx ty tz qx qy qz qw       (the same: Stanford's own files, e.g.
                                          dragonStandRight.conf, write 'mesh')

Blank lines and lines starting with ``#`` are skipped. The quaternion is written
scalar last. Convention (verified on the Stanford bunny, see
``shared/data/bunny_scans/SOURCES.md``): ``p_world = R(q)ᵀ · p_scan + t`` with
``R(q)`` the usual rotation matrix of the unit quaternion ``(x, y, z, w)`` — i.e.
the rotation is the conjugate of the one the numbers denote.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import FormatError, TriMesh


@dataclass(frozen=True)
class ConfScan:
    """One ``bmesh`` (or ``mesh``) line: the scan file (resolved against the .conf's folder), its
    translation ``t`` (3,) and quaternion ``q = (x, y, z, w)`` as written."""

    path: Path
    translation: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    line: int

    def rotation(self) -> npt.NDArray[np.float64]:
        """The 3×3 matrix ``M`` with ``p_world = M · p_scan + t`` (``M = R(q)ᵀ``)."""
        return quaternion_matrix(self.quaternion).T

    def to_world(self, points: npt.NDArray[np.floating]) -> npt.NDArray[np.float64]:
        """Scan-frame points ``(n, 3)`` → world frame ``(n, 3)`` float64."""
        p = np.asarray(points, dtype=np.float64)
        # rows: (M p)ᵀ = pᵀ Mᵀ = pᵀ R(q)
        out: npt.NDArray[np.float64] = p @ quaternion_matrix(self.quaternion) + np.asarray(
            self.translation
        )
        return out


def quaternion_matrix(q: tuple[float, float, float, float]) -> npt.NDArray[np.float64]:
    """Rotation matrix of the quaternion ``(x, y, z, w)`` (normalised first)."""
    x, y, z, w = (float(c) for c in q)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0:
        raise ValueError("zero quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def read_conf(path: str | os.PathLike[str]) -> list[ConfScan]:
    """Parse a ``.conf`` file; errors name the file and line."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise FormatError(f"{p}: not a text file ({e})") from None
    scans: list[ConfScan] = []
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        words = line.split()
        kind = words[0]
        if kind == "camera":
            if len(words) != 8:
                raise FormatError(
                    f"{p}:{no}: 'camera' needs 7 numbers (tx ty tz qx qy qz qw), "
                    f"got {len(words) - 1}"
                )
            _numbers(words[1:], p, no)
            continue
        # scanalyze writes 'bmesh' for its binary scans and 'mesh' for others; both
        # name a scan file and its alignment in the same fields
        if kind not in ("bmesh", "mesh"):
            raise FormatError(f"{p}:{no}: expected 'camera', 'bmesh' or 'mesh', got {kind!r}")
        if len(words) != 9:
            raise FormatError(
                f"{p}:{no}: {kind!r} needs a file name and 7 numbers "
                f"(tx ty tz qx qy qz qw), got {len(words) - 1} fields"
            )
        v = _numbers(words[2:], p, no)
        if not any(v[3:]):
            raise FormatError(f"{p}:{no}: the quaternion is zero")
        scans.append(
            ConfScan(
                path=p.parent / words[1],
                translation=(v[0], v[1], v[2]),
                quaternion=(v[3], v[4], v[5], v[6]),
                line=no,
            )
        )
    if not scans:
        raise FormatError(
            f"{p}: no 'bmesh' or 'mesh' line (a .conf lists its scans as 'bmesh FILE ...')"
        )
    return scans


def _numbers(words: list[str], p: Path, no: int) -> list[float]:
    out = []
    for w in words:
        try:
            x = float(w)
        except ValueError:
            raise FormatError(f"{p}:{no}: expected a number, got {w!r}") from None
        if not np.isfinite(x):
            raise FormatError(f"{p}:{no}: {w!r} is not finite")
        out.append(x)
    return out


def missing_scans(path: str | os.PathLike[str]) -> list[ConfScan]:
    """The scans a ``.conf`` lists whose files do not exist (Stanford's sets list
    scans they do not distribute)."""
    return [s for s in read_conf(path) if not s.path.is_file()]


def missing_message(path: str | os.PathLike[str], missing: list[ConfScan]) -> str:
    """One line naming the missing scans of ``path`` (file and .conf line)."""
    names = ", ".join(f"{s.path.name} (line {s.line})" for s in missing[:5])
    more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
    return f"{path}: {len(missing)} scan file(s) it lists do not exist: {names}{more}"


def load_conf(
    path: str | os.PathLike[str], skip_missing: bool = False
) -> Iterator[tuple[ConfScan, TriMesh]]:
    """Yield ``(scan, mesh)`` for every ``bmesh``/``mesh`` line, the mesh read with
    :func:`layeranim_rs.load_mesh` and moved into the world frame.

    A scan file that does not exist is an error naming it, raised before any scan
    is read; with ``skip_missing`` such scans are left out (the caller warns, see
    :func:`layeranim_rs.fusion.iter_patches`)."""
    from layeranim_rs.io.registry import load_mesh

    scans = read_conf(path)
    missing = [s for s in scans if not s.path.is_file()]
    if missing and not skip_missing:
        raise FileNotFoundError(
            missing_message(path, missing)
            + "; pass skip_missing=True (CLI: --skip-missing) to fuse the others"
        )
    for scan in scans:
        if scan in missing:
            continue
        mesh = load_mesh(scan.path)
        world = scan.to_world(mesh.vertices).astype(np.float32)
        yield scan, mesh.with_vertices(np.ascontiguousarray(world))
