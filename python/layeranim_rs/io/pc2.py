"""PC2 point caches: the Blender / 3ds Max "Point Cache 2" format.

Blender's *Mesh Cache* modifier reads it (format "PC2") to play back a vertex
animation on a mesh with the same vertex count and order, so a PC2 file is written
beside a rest-pose OBJ (:func:`layeranim_rs.io.obj_sequence.export_pc2_with_obj`).

Layout (little-endian, 32-byte header, then samples)::

    offset  type        field
    0       char[12]    b"POINTCACHE2\\0"
    12      int32       version (1)
    16      int32       numPoints
    20      float32     startFrame
    24      float32     sampleRate   (frames between samples; 1.0 = every frame)
    28      int32       numSamples
    32      float32[3]  x y z, numPoints per sample, numSamples samples

The writer streams: frames are appended one by one (a long animation never sits in
memory), the header's sample count is patched at the end, and the file appears only
when the writer closes without error (temporary file + rename).
"""

from __future__ import annotations

import contextlib
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import FormatError
from layeranim_rs.io import atomic

MAGIC = b"POINTCACHE2\0"
VERSION = 1
HEADER = struct.Struct("<12siiffi")
HEADER_SIZE = HEADER.size  # 32

__all__ = ["HEADER_SIZE", "PC2", "PC2Writer", "read_pc2", "read_pc2_header", "write_pc2"]


@dataclass(frozen=True)
class PC2:
    """A point cache: ``frames`` is ``(numSamples, numPoints, 3)`` float32."""

    frames: npt.NDArray[np.float32]
    start_frame: float = 0.0
    sample_rate: float = 1.0

    @property
    def n_points(self) -> int:
        return int(self.frames.shape[1])

    @property
    def n_samples(self) -> int:
        return int(self.frames.shape[0])


class PC2Writer:
    """Stream frames into a PC2 file; use as a context manager.

    >>> with PC2Writer("walk.pc2", n_points=mesh.n_vertices) as w:   # doctest: +SKIP
    ...     for v in frames:
    ...         w.write_frame(v)                                      # (n_points, 3)

    The file exists only after a successful ``close()`` (end of the ``with`` block);
    an exception or Ctrl-C inside the block removes the temporary file and leaves
    ``path`` untouched.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        n_points: int,
        start_frame: float = 0.0,
        sample_rate: float = 1.0,
    ) -> None:
        if n_points < 0 or n_points > 2**31 - 1:
            raise ValueError(f"n_points must be in [0, 2^31), got {n_points}")
        if not (np.isfinite(start_frame) and np.isfinite(sample_rate) and sample_rate > 0):
            raise ValueError(
                f"start_frame must be finite and sample_rate finite and > 0, got "
                f"{start_frame}, {sample_rate}"
            )
        self.path = Path(path)
        self.n_points = int(n_points)
        self.start_frame = float(start_frame)
        self.sample_rate = float(sample_rate)
        self.n_samples = 0
        f, self._tmp = atomic.begin(self.path)
        self._f: BinaryIO | None = f
        try:
            f.write(self._header(0))
        except BaseException:
            self.abort()
            raise

    def _header(self, n_samples: int) -> bytes:
        return HEADER.pack(
            MAGIC, VERSION, self.n_points, self.start_frame, self.sample_rate, n_samples
        )

    def write_frame(self, vertices: npt.ArrayLike) -> None:
        """Append one sample: ``(n_points, 3)`` positions (converted to float32)."""
        if self._f is None:
            raise ValueError(f"{self.path}: writer is closed")
        v = np.asarray(vertices)
        if v.shape != (self.n_points, 3):
            raise ValueError(
                f"{self.path}: frame {self.n_samples} has shape {v.shape}, expected "
                f"({self.n_points}, 3)"
            )
        if not np.isfinite(v).all():
            row = int(np.nonzero(~np.isfinite(v).all(axis=1))[0][0])
            raise ValueError(f"{self.path}: frame {self.n_samples} row {row} is not finite")
        if self.n_samples >= 2**31 - 1:
            raise ValueError(f"{self.path}: too many samples for PC2 (int32 count)")
        self._f.write(np.ascontiguousarray(v, dtype="<f4").tobytes())
        self.n_samples += 1

    def close(self) -> None:
        """Patch the sample count, flush, and move the file into place."""
        if self._f is None:
            return
        f, self._f = self._f, None
        try:
            f.seek(0)
            f.write(self._header(self.n_samples))
        except BaseException:
            atomic.discard(f, self._tmp)
            raise
        # moved into place now, or with the rest of an open file_set
        atomic.finish(f, self._tmp, self.path)

    def abort(self) -> None:
        """Discard everything written; ``path`` is left untouched."""
        if self._f is None:
            return
        f, self._f = self._f, None
        atomic.discard(f, self._tmp)

    def __enter__(self) -> PC2Writer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def __del__(self) -> None:
        # A writer dropped without close() (e.g. interpreter shutdown) leaves nothing.
        with contextlib.suppress(Exception):
            self.abort()


def write_pc2(
    path: str | os.PathLike[str],
    frames: Any,
    start_frame: float = 0.0,
    sample_rate: float = 1.0,
    n_points: int | None = None,
) -> int:
    """Write ``frames`` (an ``(S, N, 3)`` array or an iterable of ``(N, 3)`` arrays)
    atomically; returns the number of samples written."""
    it = iter(frames)
    first = None
    if n_points is None:
        try:
            first = np.asarray(next(it))
        except StopIteration:
            raise ValueError(f"{path}: no frames and no n_points given") from None
        if first.ndim != 2:
            raise ValueError(f"{path}: frame 0 has shape {first.shape}, expected (N, 3)")
        n_points = int(first.shape[0])
    with PC2Writer(path, n_points, start_frame, sample_rate) as w:
        if first is not None:
            w.write_frame(first)
        for v in it:
            w.write_frame(v)
        return w.n_samples


def read_pc2_header(path: str | os.PathLike[str]) -> tuple[int, float, float, int]:
    """``(n_points, start_frame, sample_rate, n_samples)``, validated against the file
    size. Raises :class:`FormatError` naming the byte offset of the problem."""
    p = Path(path)
    size = p.stat().st_size
    with open(p, "rb") as f:
        head = f.read(HEADER_SIZE)
    return _parse_header(p, head, size)


def _parse_header(p: Path, head: bytes, size: int) -> tuple[int, float, float, int]:
    if len(head) < HEADER_SIZE:
        raise FormatError(
            f"{p}: byte {len(head)}: file ends inside the {HEADER_SIZE}-byte PC2 header"
        )
    magic, version, n_points, start, rate, n_samples = HEADER.unpack(head)
    if magic != MAGIC:
        raise FormatError(f"{p}: byte 0: expected the PC2 signature {MAGIC!r}, got {magic!r}")
    if version != VERSION:
        raise FormatError(f"{p}: byte 12: unsupported PC2 version {version} (expected 1)")
    if n_points < 0:
        raise FormatError(f"{p}: byte 16: negative point count {n_points}")
    if not (np.isfinite(start) and np.isfinite(rate)):
        raise FormatError(f"{p}: byte 20: start frame / sample rate not finite")
    if n_samples < 0:
        raise FormatError(f"{p}: byte 28: negative sample count {n_samples}")
    expected = HEADER_SIZE + 12 * n_points * n_samples
    if size != expected:
        what = "truncated" if size < expected else "has trailing bytes"
        raise FormatError(
            f"{p}: byte {min(size, expected)}: file {what}: header declares {n_samples} "
            f"samples × {n_points} points = {expected} bytes, file has {size}"
        )
    return int(n_points), float(start), float(rate), int(n_samples)


def read_pc2(path: str | os.PathLike[str], mmap: bool = False) -> PC2:
    """Read a PC2 file. ``mmap=True`` maps the samples read-only instead of loading
    them (for caches larger than memory)."""
    p = Path(path)
    n_points, start, rate, n_samples = read_pc2_header(p)
    shape = (n_samples, n_points, 3)
    if mmap and n_samples * n_points > 0:
        frames: Any = np.memmap(p, dtype="<f4", mode="r", offset=HEADER_SIZE, shape=shape)
    else:
        with open(p, "rb") as f:
            f.seek(HEADER_SIZE)
            data = f.read()
        frames = np.frombuffer(data, dtype="<f4").reshape(shape).astype(np.float32)
    return PC2(frames=frames, start_frame=start, sample_rate=rate)
