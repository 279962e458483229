"""STL meshes (``.stl``): binary and ascii, read and written.

STL stores each triangle on its own (three corners and a facet normal), so a mesh
read from it is welded: corners at exactly the same position become one vertex, in
the order they first appear (``-0.0`` and ``0.0`` are the same position). Without
that every edge would be a boundary — fusion would taper every weight to zero, and
decimation could not collapse anything. The facet normals are not kept (normals
are recomputed from the corners, which STL orders counter-clockwise seen from
outside).

Binary: an 80-byte header, a little-endian ``uint32`` triangle count, then 50 bytes
per triangle (normal, three corners as ``float32``, a 2-byte attribute). A file is
read as binary when its size is exactly what its count needs, else as ascii when it
starts with ``solid`` and holds no NUL byte (binary headers may start with ``solid``
too). Ascii: one or
more ``solid NAME … endsolid NAME`` blocks of ``facet normal nx ny nz / outer loop /
vertex x y z`` ×3 ``/ endloop / endfacet``. Errors name the file and the byte
(binary) or line (ascii) and say what was expected.
"""

from __future__ import annotations

import os
import re
import struct
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import FormatError, TriMesh, parse_ascii_numbers
from layeranim_rs.io.atomic import atomic_open

_RECORD = np.dtype([("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])
assert _RECORD.itemsize == 50

# one facet of an ascii STL as tokens: keywords (by column) and number columns
_FACET = [b"facet", b"normal", None, None, None, b"outer", b"loop"]
_FACET += [b"vertex", None, None, None] * 3 + [b"endloop", b"endfacet"]
_KEYWORDS = {i: k for i, k in enumerate(_FACET) if k is not None}
_NUMBERS = [i for i, k in enumerate(_FACET) if k is None]
_ENCODINGS = ("binary", "ascii")


def _fail(path: Path, where: str, message: str) -> FormatError:
    return FormatError(f"{path}: {where}: {message}")


def load(path: str | os.PathLike[str], **options: Any) -> TriMesh:
    """Read a binary or ascii STL file, its coincident corners welded."""
    if options:
        raise TypeError(f"STL load takes no options; got {sorted(options)}")
    path = Path(path)
    data = path.read_bytes()
    if not data:
        raise _fail(path, "byte 0", "the file is empty")
    corners = _read_binary(path, data) if _is_binary(data) else _read_ascii(path, data)
    vertices, faces = weld(corners.reshape(-1, 3))
    return TriMesh(vertices, faces)


def _is_binary(data: bytes) -> bool:
    if len(data) >= 84:
        (count,) = struct.unpack_from("<I", data, 80)
        if len(data) == 84 + 50 * count:
            return True
    # ascii STL is text: a NUL byte means binary (e.g. a truncated one whose header
    # starts with 'solid')
    return data[:4096].lstrip()[:5].lower() != b"solid" or b"\0" in data


def _read_binary(path: Path, data: bytes) -> npt.NDArray[np.float32]:
    if len(data) < 84:
        raise _fail(
            path,
            f"byte {len(data)}",
            "the file ends inside the 84-byte header of a binary STL "
            "(80 bytes, then the triangle count); an ascii STL starts with 'solid'",
        )
    (count,) = struct.unpack_from("<I", data, 80)
    need = 84 + 50 * count
    if len(data) != need:
        raise _fail(
            path,
            "byte 80",
            f"the header counts {count:,} triangles, which need 84 + 50 × {count:,} = "
            f"{need:,} bytes; the file has {len(data):,} (truncated, or not a binary STL)",
        )
    rec = np.frombuffer(data, _RECORD, count=count, offset=84)
    corners = np.ascontiguousarray(rec["v"], dtype=np.float32)
    bad = np.flatnonzero(~np.isfinite(corners).all(axis=(1, 2)))
    if len(bad):
        i = int(bad[0])
        raise _fail(path, f"triangle {i} (byte {84 + 50 * i})", "a corner coordinate is not finite")
    return corners


def _read_ascii(path: Path, data: bytes) -> npt.NDArray[np.float32]:
    # the solid / endsolid lines (free-text names) are blanked in place, so that
    # token positions still give line numbers
    blanked = _blank_solid_lines(data)
    tokens = blanked.split()
    width = len(_FACET)
    n = len(tokens) // width
    whole = n * width
    bad_at = None  # token index of the first keyword out of place
    for col, word in _KEYWORDS.items():
        column = tokens[col:whole:width]
        if column.count(word) != len(column):  # (other cases are rare: a Python loop)
            for f, tok in enumerate(column):
                if tok != word and tok.lower() != word:
                    k = f * width + col
                    bad_at = k if bad_at is None else min(bad_at, k)
                    break
    if bad_at is None:
        # the tokens after the last whole facet: a facet cut short
        for col, tok in enumerate(tokens[whole:]):
            want = _FACET[col]
            if want is not None and tok.lower() != want:
                bad_at = whole + col
                break
        else:
            if len(tokens) > whole:
                bad_at = len(tokens)
    if bad_at is not None:
        f, col = divmod(bad_at, width)
        want = _FACET[col]
        expect = repr(want.decode()) if want is not None else "a number"
        got = repr(tokens[bad_at][:40].decode("latin-1")) if bad_at < len(tokens) else "the end"
        raise _fail(
            path,
            f"line {_line_of_token(blanked, bad_at)}",
            f"facet {f}: expected {expect}, got {got}",
        )
    # each number column (normal, then the corners) parsed in Rust; the first bad
    # number (lowest facet, then column) is reported
    columns = []
    first_bad: tuple[int, int] | None = None
    for col in _NUMBERS:
        text = b" ".join(tokens[col:whole:width])
        values, _, bad = parse_ascii_numbers(text)
        if bad is not None:
            at = (text.count(b" ", 0, bad[0]), col)
            first_bad = at if first_bad is None else min(first_bad, at)
        columns.append(values)
    if first_bad is not None:
        f, col = first_bad
        raise _fail(
            path,
            f"line {_line_of_token(blanked, f * width + col)}",
            f"facet {f}: {tokens[f * width + col][:40].decode('latin-1')!r} is not a number",
        )
    corners = np.stack(columns[3:], axis=1).reshape(n, 3, 3).astype(np.float32)
    bad_facets = np.flatnonzero(~np.isfinite(corners).all(axis=(1, 2)))
    if len(bad_facets):
        f = int(bad_facets[0])
        raise _fail(
            path,
            f"line {_line_of_token(blanked, f * width)}",
            f"facet {f}: a corner coordinate is not finite",
        )
    return corners


def _blank_solid_lines(data: bytes) -> bytes:
    """``data`` with its ``solid …`` and ``endsolid …`` lines (free-text names)
    replaced by spaces of the same length."""
    out = bytearray(data)
    low = data.lower()
    i = low.find(b"solid")
    while i >= 0:
        start = low.rfind(b"\n", 0, i) + 1
        after = low[i + 5 : i + 6]
        if low[start:i].strip() in (b"", b"end") and (not after or after.isspace()):
            end = low.find(b"\n", i)
            end = len(data) if end < 0 else end
            out[start:end] = b" " * (end - start)
            i = end
        i = low.find(b"solid", i + 1)
    return bytes(out)


def _line_of_token(text: bytes, k: int) -> int:
    """1-based line of the k-th whitespace-separated token (or of the end)."""
    pos = len(text)
    for i, m in enumerate(re.finditer(rb"\S+", text)):
        if i == k:
            pos = m.start()
            break
    return text.count(b"\n", 0, pos) + 1


def weld(
    positions: npt.NDArray[np.floating],
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]]:
    """Corners ``(3n, 3)`` → ``(vertices, faces)``: exactly equal positions are one
    vertex (``-0.0`` = ``0.0``), numbered in the order they first appear."""
    v = np.ascontiguousarray(positions, dtype=np.float32) + np.float32(0.0)
    n = len(v)
    if n == 0:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    bits = v.view(np.uint32)
    order = np.lexsort((bits[:, 2], bits[:, 1], bits[:, 0]))  # stable: ties by index
    sb = bits[order]
    starts = np.ones(n, bool)
    starts[1:] = (sb[1:] != sb[:-1]).any(axis=1)
    group_sorted = np.cumsum(starts) - 1
    first = order[starts]  # each group's first corner (the sort is stable)
    by_first = np.argsort(first, kind="stable")
    rank = np.empty(len(first), np.int64)
    rank[by_first] = np.arange(len(first))
    group = np.empty(n, np.int64)
    group[order] = group_sorted
    vertices = np.ascontiguousarray(v[first[by_first]])
    faces = rank[group].reshape(-1, 3).astype(np.uint32)
    return vertices, faces


def save(
    mesh: TriMesh, path: str | os.PathLike[str], *, encoding: str = "binary", **options: Any
) -> None:
    """Write ``mesh`` as STL (``encoding`` = ``"binary"`` (default) or ``"ascii"``),
    atomically, with each facet's unit normal. Only positions and triangles are
    stored: STL has no UVs, colours or attributes."""
    if options:
        raise TypeError(f"STL save takes 'encoding' only; got {sorted(options)}")
    if encoding not in _ENCODINGS:
        raise ValueError(f"encoding must be one of {_ENCODINGS}, got {encoding!r}")
    v = np.asarray(mesh.vertices, np.float32)
    f = np.asarray(mesh.faces, np.int64)
    corners = v[f]  # (F, 3, 3)
    n = mesh.face_normals()  # unit, zero for degenerate faces
    out: BinaryIO
    with atomic_open(path) as out:
        if encoding == "binary":
            head = b"binary STL written by layeranim"
            out.write(head.ljust(80, b" ") + struct.pack("<I", len(f)))
            rec = np.zeros(len(f), _RECORD)
            rec["n"] = n
            rec["v"] = corners
            out.write(rec.tobytes())
        else:
            out.write(b"solid layeranim\n")
            rows = np.concatenate([n, corners.reshape(-1, 9)], axis=1)
            g = "{:.9g}"  # 9 significant digits give every float32 back exactly
            fmt = (
                f"facet normal {g} {g} {g}\n outer loop\n  vertex {g} {g} {g}\n"
                f"  vertex {g} {g} {g}\n  vertex {g} {g} {g}\n endloop\nendfacet\n"
            )
            for r in rows.tolist():
                out.write(fmt.format(*r).encode())
            out.write(b"endsolid layeranim\n")
