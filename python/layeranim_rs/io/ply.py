"""Stanford PLY: read and write, ascii and binary (little- and big-endian).

Reading maps the ``vertex`` element to positions (``x y z``), the ``normal``
attribute (``nx ny nz``), the ``color`` attribute (``red green blue [alpha]``, uint8),
per-vertex texture coordinates (``s t``, ``u v``, ``texture_u texture_v``) and any
other scalar property to a float attribute of its name (``confidence``,
``intensity``; ``name_0 … name_k`` columns are joined into one ``(n, k+1)``
attribute). ``face`` lists (``vertex_indices`` / ``vertex_index``) are
fan-triangulated; a face ``texcoord`` list (MeshLab style) gives per-corner UVs.
``comment TextureFile x.png`` names the texture. Stanford range scans, which have no
faces but a ``range_grid`` element, are triangulated (SPEC §4). Other elements are
skipped. Everything is vectorised with numpy; see ``docs/formats.md``.

Bad files raise :class:`~layeranim_rs.FormatError` naming the file and the line
(header, ascii body) or byte offset (binary body).
"""

from __future__ import annotations

import os
import re
import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import FormatError, TriMesh, parse_ascii_numbers, triangulate_range_grid
from layeranim_rs.io.atomic import atomic_open
from layeranim_rs.io.notes import FormatWarning

# PLY type names → numpy type codes (without byte order).
_TYPES: dict[str, str] = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_STRUCT = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I"}
_ENCODINGS = ("ascii", "binary_little_endian", "binary_big_endian")
_UV_NAMES = (("s", "t"), ("u", "v"), ("texture_u", "texture_v"), ("texture_s", "texture_t"))

# The view direction (towards the scanner, in the scan's own frame) that makes
# Stanford range-grid triangles face outward; checked on bun000 against the normals
# of the zippered reconstruction (tests/test_io_ply.py).
RANGE_GRID_VIEW = (0.0, 0.0, 1.0)

# Largest element count a header may declare. Counts are also checked against the
# bytes the body really has before any array is made (binary: each instance needs
# at least its fixed-size fields; ascii: the reader counts the body's lines first),
# so a lying header ("element face 99999999999") is an error, not
# a 745 GiB allocation. Raise it (``layeranim_rs.io.ply.MAX_ELEMENT_COUNT = …``) for
# files of more than four billion vertices.
MAX_ELEMENT_COUNT = 2**32 - 1

_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


@dataclass
class _Prop:
    name: str
    code: str  # numpy type code of the value (items, for a list)
    count_code: str | None = None  # numpy type code of a list's count


@dataclass
class _Element:
    name: str
    count: int
    line: int  # header line of the element statement
    props: list[_Prop] = field(default_factory=list)


@dataclass
class _Header:
    encoding: str
    elements: list[_Element]
    comments: list[str]
    obj_info: dict[str, str]
    data_start: int  # byte offset of the body
    lines: int  # number of header lines


@dataclass
class _List:
    """A list property of ``n`` instances: ``counts (n,)`` and flat ``values``."""

    counts: npt.NDArray[np.int64]
    values: npt.NDArray[Any]

    def fixed(self) -> npt.NDArray[Any] | None:
        """``(n, c)`` when every instance has the same count ``c``."""
        n = len(self.counts)
        if n == 0:
            return self.values.reshape(0, 0)
        c = int(self.counts[0])
        if np.all(self.counts == c):
            return self.values.reshape(n, c)
        return None


@dataclass
class _Data:
    """One element's values, and where each instance is in the file."""

    element: _Element
    scalars: dict[str, npt.NDArray[Any]]
    lists: dict[str, _List]
    first: int  # first line (ascii) or byte offset (binary) of the element
    starts: npt.NDArray[np.int64] | None  # per-instance byte offsets (binary, variable)
    stride: int  # bytes per instance (binary, fixed layout), 0 otherwise
    ascii: bool

    def where(self, i: int) -> str:
        """Position of instance ``i`` for a message."""
        if self.ascii:
            return f"line {self.first + i}"
        if self.starts is not None:
            return f"byte {int(self.starts[i])}"
        return f"byte {self.first + i * self.stride}"


def _num(x: Any) -> str:
    f = float(x)
    return str(int(f)) if f.is_integer() else repr(f)


def _fail(path: Path, where: str, message: str) -> FormatError:
    return FormatError(f"{path}: {where}: {message}")


# ----------------------------------------------------------------------------- header


def _parse_header(path: Path, data: bytes) -> _Header:
    if not data:
        raise _fail(path, "byte 0", "the file is empty")
    if not data.startswith(b"ply") or data[3:4] not in (b"\n", b"\r"):
        raise _fail(path, "line 1", "not a PLY file: the first line must be 'ply'")
    m = re.search(rb"^end_header[ \t]*\r?\n", data, re.MULTILINE)
    if m is None:
        tail = data.endswith(b"end_header") or data.endswith(b"end_header\r")
        end = len(data) if tail else -1
        if end < 0:
            raise _fail(path, "header", "no 'end_header' line: truncated or not a PLY file")
        data_start = end
    else:
        data_start = m.end()
    text = data[: m.start() if m else data_start].decode("latin-1")
    encoding: str | None = None
    elements: list[_Element] = []
    comments: list[str] = []
    obj_info: dict[str, str] = {}
    lines = text.splitlines()
    for i, raw in enumerate(lines[1:], start=2):
        words = raw.split()
        if not words:
            continue
        key = words[0]
        where = f"line {i}"
        if key == "format":
            if len(words) != 3 or words[1] not in _ENCODINGS:
                raise _fail(
                    path, where, f"bad format line {raw.strip()!r}; expected one of {_ENCODINGS}"
                )
            encoding = words[1]
        elif key == "comment":
            comments.append(raw.strip()[len("comment") :].strip())
        elif key == "obj_info":
            rest = raw.strip()[len("obj_info") :].split(None, 1)
            if rest:
                obj_info[rest[0]] = rest[1].strip() if len(rest) > 1 else ""
        elif key == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise _fail(
                    path, where, f"bad element line {raw.strip()!r}; expected 'element NAME COUNT'"
                )
            elements.append(_Element(words[1], int(words[2]), i))
        elif key == "property":
            if not elements:
                raise _fail(path, where, "property before any element")
            if len(words) == 3:
                code = _TYPES.get(words[1])
                if code is None:
                    raise _fail(
                        path,
                        where,
                        f"unknown property type {words[1]!r}; PLY types: {', '.join(_TYPES)}",
                    )
                elements[-1].props.append(_Prop(words[2], code))
            elif len(words) == 5 and words[1] == "list":
                cc, vc = _TYPES.get(words[2]), _TYPES.get(words[3])
                if cc is None or vc is None:
                    bad = words[2] if cc is None else words[3]
                    raise _fail(
                        path,
                        where,
                        f"unknown property type {bad!r}; PLY types: {', '.join(_TYPES)}",
                    )
                if cc.startswith("f"):
                    raise _fail(
                        path, where, f"a list count must be an integer type, not {words[2]!r}"
                    )
                elements[-1].props.append(_Prop(words[4], vc, cc))
            else:
                raise _fail(path, where, f"bad property line {raw.strip()!r}")
        else:
            raise _fail(path, where, f"unknown header keyword {key!r}")
    if encoding is None:
        raise _fail(path, "header", "no 'format' line")
    _check_counts(path, encoding, elements, len(data) - data_start)
    return _Header(encoding, elements, comments, obj_info, data_start, len(lines) + 1)


def _check_counts(path: Path, encoding: str, elements: list[_Element], avail: int) -> None:
    """Every declared count fits in the body the file really has (before any array
    is made for it)."""
    need = 0
    for el in elements:
        if el.count > MAX_ELEMENT_COUNT:
            raise _fail(
                path,
                f"line {el.line}",
                f"element {el.name!r} declares {el.count} instances, more than the limit "
                f"MAX_ELEMENT_COUNT = {MAX_ELEMENT_COUNT}",
            )
        if encoding == "ascii":
            continue  # the ascii reader counts the body's lines before it allocates
        each = sum(np.dtype(p.count_code or p.code).itemsize for p in el.props)
        need += el.count * each
        if need > avail:
            raise _fail(
                path,
                f"line {el.line}",
                f"element {el.name!r} declares {el.count} instances, which need at least "
                f"{el.count * each} bytes, but the body has {avail} bytes in all "
                "(a wrong count in the header, or a truncated file)",
            )


# ------------------------------------------------------------------------ ascii body


def _ragged_index(
    starts: npt.NDArray[np.int64], counts: npt.NDArray[np.int64]
) -> npt.NDArray[np.int64]:
    """Flat indices ``starts[i] + 0..counts[i]`` for all ``i``, concatenated."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    rel = np.arange(total, dtype=np.int64)
    before = np.cumsum(counts) - counts
    return rel + np.repeat(starts - before, counts)


def _short(path: Path, el: _Element, first: int, cursor: Any, end: Any, ntok: Any) -> None:
    bad = np.flatnonzero(cursor > end)
    if len(bad):
        i = int(bad[0])
        raise _fail(
            path,
            f"line {first + i}",
            f"too few values for element {el.name!r} ({int(ntok[i])} on the line)",
        )


def _integral(path: Path, el: _Element, p: _Prop, first: int, col: Any) -> None:
    info = np.iinfo(p.code)
    bad = np.flatnonzero((col != np.floor(col)) | (col < info.min) | (col > info.max))
    if len(bad):
        i = int(bad[0])
        raise _fail(
            path,
            f"line {first + i}",
            f"{el.name} property {p.name!r} ({p.code}) cannot hold {_num(col[i])}",
        )


def _read_ascii(path: Path, data: bytes, h: _Header) -> list[_Data]:
    # every token as a float64 and the token count of every line, parsed in Rust
    tokens, counts, bad = parse_ascii_numbers(data, h.data_start)
    if bad is not None:
        at = h.data_start + bad[0]
        line = h.lines + 1 + data.count(b"\n", h.data_start, at)
        raise _fail(
            path,
            f"line {line}",
            f"{data[at : at + bad[1]].decode('latin-1')!r} is not a number",
        )
    per_line = counts.astype(np.int64)
    nlines = len(per_line)
    token_line_start = np.concatenate(([0], np.cumsum(per_line))).astype(np.int64)
    out: list[_Data] = []
    line = 0
    for el in h.elements:
        n = el.count
        first = h.lines + 1 + line
        if line + n > nlines:
            raise _fail(
                path,
                f"line {h.lines + nlines}",
                f"file ends early: element {el.name!r} needs {n} lines from line {first} "
                f"(the header's count), only {max(nlines - line, 0)} are there",
            )
        off = token_line_start[line : line + n]
        ntok = per_line[line : line + n]
        end = off + ntok
        cursor = off.copy()
        scalars: dict[str, npt.NDArray[Any]] = {}
        lists: dict[str, _List] = {}

        last = max(len(tokens) - 1, 0)
        for p in el.props:
            if p.count_code is None:
                cursor += 1
                _short(path, el, first, cursor, end, ntok)
                col = tokens[np.minimum(cursor - 1, last)] if n else np.zeros(0)
                if p.code[0] in "iu":
                    _integral(path, el, p, first, col)
                scalars[p.name] = col.astype(p.code)
            else:
                cursor += 1
                _short(path, el, first, cursor, end, ntok)
                counts_f = tokens[np.minimum(cursor - 1, last)] if n else np.zeros(0)
                counts = counts_f.astype(np.int64)
                bad = np.flatnonzero((counts != counts_f) | (counts < 0))
                if len(bad):
                    i = int(bad[0])
                    raise _fail(
                        path,
                        f"line {first + i}",
                        f"list {p.name!r}: count {_num(counts_f[i])} is not a non-negative integer",
                    )
                start = cursor.copy()
                cursor += counts
                _short(path, el, first, cursor, end, ntok)
                lists[p.name] = _List(counts, tokens[_ragged_index(start, counts)])
        bad = np.flatnonzero(cursor != end)
        if len(bad):
            i = int(bad[0])
            raise _fail(
                path,
                f"line {first + i}",
                f"{int(ntok[i])} values for element {el.name!r}, "
                f"expected {int(cursor[i] - off[i])}",
            )
        out.append(_Data(el, scalars, lists, first, None, 0, True))
        line += n
    rest = np.flatnonzero(per_line[line:])
    if len(rest):
        raise _fail(
            path,
            f"line {h.lines + 1 + line + int(rest[0])}",
            "data after the last element (do the header's element counts match the body?)",
        )
    return out


# ----------------------------------------------------------------------- binary body


def _read_binary(path: Path, data: bytes, h: _Header) -> list[_Data]:
    bo = "<" if h.encoding == "binary_little_endian" else ">"
    pos = h.data_start
    out: list[_Data] = []
    size = len(data)

    def truncated(el: _Element, need: int, at: int) -> FormatError:
        return _fail(
            path,
            f"byte {at}",
            f"file ends early (truncated?): element {el.name!r} needs {need} more bytes "
            f"from byte {at}, the file has {size - at}",
        )

    for el in h.elements:
        n = el.count
        first = pos
        scalars: dict[str, npt.NDArray[Any]] = {}
        lists: dict[str, _List] = {}
        # layout of the first instance decides a fixed structured dtype
        fields: list[tuple[str, str] | tuple[str, str, tuple[int]]] = []
        p0 = pos
        ok = True
        for j, p in enumerate(el.props):
            if p.count_code is None:
                fields.append((f"f{j}", bo + p.code))
                p0 += np.dtype(p.code).itemsize
            else:
                cs = np.dtype(p.count_code).itemsize
                if n == 0 or p0 + cs > size:
                    ok = False
                    break
                c = int(np.frombuffer(data, bo + p.count_code, 1, p0)[0])
                if c < 0:
                    raise _fail(path, f"byte {p0}", f"list {p.name!r}: negative count {c}")
                fields.append((f"c{j}", bo + p.count_code))
                fields.append((f"f{j}", bo + p.code, (c,)))
                p0 += cs + c * np.dtype(p.code).itemsize
        starts = None
        stride = 0
        if ok:
            dt = np.dtype(fields) if fields else np.dtype([])
            stride = dt.itemsize
            need = n * stride
            if pos + need <= size or not lists_in(el):
                if pos + need > size:
                    raise truncated(el, need, pos)
                rec = np.frombuffer(data, dt, n, pos) if n and stride else np.zeros(n, dt)
                same = True
                for j, p in enumerate(el.props):
                    if p.count_code is not None and not np.all(rec[f"c{j}"] == rec[f"c{j}"][0]):
                        same = False
                        break
                if same:
                    for j, p in enumerate(el.props):
                        if p.count_code is None:
                            scalars[p.name] = rec[f"f{j}"]
                        else:
                            v = rec[f"f{j}"]
                            lists[p.name] = _List(
                                np.full(n, v.shape[1] if v.ndim == 2 else 0, np.int64),
                                np.ascontiguousarray(v).reshape(-1),
                            )
                    out.append(_Data(el, scalars, lists, first, None, stride, False))
                    pos += need
                    continue
        # variable layout: walk the instances (counts only), then gather with numpy
        stride = 0
        offs = {j: np.zeros(n, np.int64) for j in range(len(el.props))}
        cnts = {j: np.zeros(n, np.int64) for j, p in enumerate(el.props) if p.count_code}
        starts = np.zeros(n, np.int64)
        unpack = {
            j: struct.Struct(bo + _STRUCT[p.count_code]).unpack_from
            for j, p in enumerate(el.props)
            if p.count_code
        }
        sizes = [np.dtype(p.code).itemsize for p in el.props]
        csizes = [np.dtype(p.count_code).itemsize if p.count_code else 0 for p in el.props]
        for i in range(n):
            starts[i] = pos
            for j, p in enumerate(el.props):
                if p.count_code is None:
                    offs[j][i] = pos
                    pos += sizes[j]
                else:
                    if pos + csizes[j] > size:
                        raise truncated(el, csizes[j], pos)
                    (c,) = unpack[j](data, pos)
                    if c < 0:
                        raise _fail(path, f"byte {pos}", f"list {p.name!r}: negative count {c}")
                    pos += csizes[j]
                    offs[j][i] = pos
                    cnts[j][i] = c
                    pos += c * sizes[j]
            if pos > size:
                raise truncated(el, pos - int(starts[i]), int(starts[i]))
        raw = np.frombuffer(data, np.uint8)
        for j, p in enumerate(el.props):
            dt1 = np.dtype(bo + p.code)
            if p.count_code is None:
                idx = _ragged_index(offs[j], np.full(n, sizes[j], np.int64))
                scalars[p.name] = raw[idx].view(dt1)
            else:
                idx = _ragged_index(offs[j], cnts[j] * sizes[j])
                lists[p.name] = _List(cnts[j], raw[idx].view(dt1))
        out.append(_Data(el, scalars, lists, first, starts, 0, False))
    if pos < size:
        raise _fail(
            path,
            f"byte {pos}",
            f"{size - pos} bytes after the last element (do the header's element counts match?)",
        )
    return out


def lists_in(el: _Element) -> bool:
    return any(p.count_code for p in el.props)


# ------------------------------------------------------------------------ semantics


def _fan(lst: _List) -> tuple[npt.NDArray[Any], npt.NDArray[np.int64]]:
    """Triangles ``(m, 3)`` of the polygons of a face list, and each one's polygon."""
    fixed = lst.fixed()
    n = len(lst.counts)
    if fixed is not None and fixed.shape[1] == 3:
        return fixed, np.arange(n)
    counts = lst.counts
    ntri = np.maximum(counts - 2, 0)
    poly = np.repeat(np.arange(n), ntri)
    start = np.cumsum(counts) - counts
    k = np.arange(len(poly)) - np.repeat(np.cumsum(ntri) - ntri, ntri)  # triangle within polygon
    s = start[poly]
    tri = np.stack([lst.values[s], lst.values[s + k + 1], lst.values[s + k + 2]], axis=1)
    return tri, poly


def _finite(path: Path, d: _Data, name: str, col: npt.NDArray[Any]) -> None:
    if col.dtype.kind == "f":
        bad = np.flatnonzero(~np.isfinite(col))
        if len(bad):
            i = int(bad[0])
            raise _fail(
                path,
                d.where(i),
                f"{d.element.name} {i}: property {name!r} is {_num(col[i])} (not finite)",
            )


def load(
    path: str | os.PathLike[str],
    *,
    max_edge_factor: float = 3.0,
    view: tuple[float, float, float] = RANGE_GRID_VIEW,
    **options: Any,
) -> TriMesh:
    """Read a PLY file. ``max_edge_factor`` and ``view`` control the triangulation
    of range grids (SPEC §4): neighbours farther apart than ``max_edge_factor`` ×
    the sampling resolution are not joined; triangles face ``view``."""
    if options:
        raise TypeError(f"PLY load options are max_edge_factor and view; got {sorted(options)}")
    path = Path(path)
    data = path.read_bytes()
    h = _parse_header(path, data)
    read = _read_ascii if h.encoding == "ascii" else _read_binary
    elements = read(path, data, h)
    by_name = {d.element.name: d for d in elements}
    vd = by_name.get("vertex")
    if vd is None:
        raise _fail(path, "header", "no 'vertex' element")
    sc = vd.scalars
    for c in ("x", "y", "z"):
        if c not in sc:
            raise _fail(path, f"line {vd.element.line}", f"element 'vertex' has no property {c!r}")
    nv = vd.element.count
    for name, col in sc.items():
        _finite(path, vd, name, col)
    vertices = np.empty((nv, 3), np.float32)
    for k, c in enumerate("xyz"):
        vertices[:, k] = sc[c]
    used = {"x", "y", "z"}
    attributes: dict[str, npt.NDArray[Any]] = {}
    if all(c in sc for c in ("nx", "ny", "nz")):
        nrm = np.empty((nv, 3), np.float32)
        for k, c in enumerate(("nx", "ny", "nz")):
            nrm[:, k] = sc[c]
        attributes["normal"] = nrm
        used |= {"nx", "ny", "nz"}
    cnames = ["red", "green", "blue"] + (["alpha"] if "alpha" in sc else [])
    if all(c in sc for c in cnames[:3]):
        col = np.empty((nv, len(cnames)), np.uint8)
        for k, c in enumerate(cnames):
            v = sc[c]
            if v.dtype.kind == "f":
                v = np.rint(np.clip(v, 0.0, 1.0) * 255.0)
            col[:, k] = np.clip(v, 0, 255)
        attributes["color"] = col
        used |= set(cnames)
    vertex_uv = None
    for a, b in _UV_NAMES:
        if a in sc and b in sc:
            vertex_uv = np.ascontiguousarray(np.stack([sc[a], sc[b]], axis=1), dtype=np.float32)
            used |= {a, b}
            break
    extra = [n for n in sc if n not in used]
    groups: dict[str, list[str]] = {}
    for name in extra:
        m = re.fullmatch(r"(.+)_(\d+)", name)
        if m:
            groups.setdefault(m.group(1), []).append(name)
    for base, cols in groups.items():
        if len(cols) >= 2 and cols == [f"{base}_{i}" for i in range(len(cols))] and base not in sc:
            attributes[base] = np.ascontiguousarray(
                np.stack([sc[c] for c in cols], axis=1), dtype=np.float32
            )
            used |= set(cols)
    for name in extra:
        if name not in used:
            attributes[name] = np.ascontiguousarray(sc[name], dtype=np.float32)
    if vd.lists:
        warnings.warn(
            f"{path}: vertex list properties {sorted(vd.lists)} ignored",
            FormatWarning,
            stacklevel=2,
        )

    texture = None
    for c in h.comments:
        w = c.split(None, 1)
        if len(w) == 2 and w[0] == "TextureFile":
            texture = w[1].strip()
    uvs = uv_faces = None
    fd = by_name.get("face")
    faces: npt.NDArray[Any]
    if fd is not None and fd.element.count > 0:
        lst = fd.lists.get("vertex_indices") or fd.lists.get("vertex_index")
        if lst is None:
            raise _fail(
                path,
                f"line {fd.element.line}",
                "element 'face' has no list property 'vertex_indices' (or 'vertex_index')",
            )
        flat = lst.values
        bad = np.flatnonzero((flat < 0) | (flat >= nv) | (flat != np.floor(flat)))
        if len(bad):
            k = int(bad[0])
            poly = int(np.searchsorted(np.cumsum(lst.counts), k, side="right"))
            raise _fail(
                path,
                fd.where(poly),
                f"face {poly} refers to vertex {_num(flat[k])}, but there are {nv} vertices "
                f"(valid: 0..{nv - 1})",
            )
        small = np.flatnonzero(lst.counts < 3)
        if len(small) == len(lst.counts):
            # no polygon at all: the body does not hold what the header says (a
            # vertex count one too high reads the faces' first bytes as a vertex)
            raise _fail(
                path,
                fd.where(0),
                f"none of the {len(small)} faces has 3 or more vertices: do the header's "
                "element counts match the body?",
            )
        if len(small):
            warnings.warn(
                f"{path}: {len(small)} faces with fewer than 3 vertices ignored",
                FormatWarning,
                stacklevel=2,
            )
        tri, poly_of = _fan(lst)
        faces = np.ascontiguousarray(tri, dtype=np.uint32)
        tc = fd.lists.get("texcoord")
        if tc is not None:
            if not np.array_equal(tc.counts, 2 * lst.counts):
                i = int(np.flatnonzero(tc.counts != 2 * lst.counts)[0])
                raise _fail(
                    path,
                    fd.where(i),
                    f"face {i}: texcoord has {int(tc.counts[i])} values, "
                    f"expected {2 * int(lst.counts[i])}",
                )
            _finite(path, fd, "texcoord", tc.values)
            corner_uv = np.ascontiguousarray(tc.values.reshape(-1, 2), dtype=np.float32)
            corner = _fan(_List(lst.counts, np.arange(len(flat), dtype=np.int64)))[0]
            uvs, uv_faces = corner_uv, np.ascontiguousarray(corner, dtype=np.uint32)
        del poly_of
    elif "range_grid" in by_name:
        faces = _range_grid(path, h, by_name["range_grid"], vertices, max_edge_factor, view)
    else:
        faces = np.zeros((0, 3), np.uint32)
    if uvs is None and vertex_uv is not None:
        uvs, uv_faces = vertex_uv, faces
    try:
        return TriMesh(
            vertices,
            faces,
            uvs=uvs,
            uv_faces=uv_faces,
            attributes=attributes,
            texture=texture,
        )
    except ValueError as e:  # pragma: no cover - every check above names the position
        raise _fail(path, "data", str(e)) from e


def _range_grid(
    path: Path,
    h: _Header,
    d: _Data,
    vertices: npt.NDArray[np.float32],
    max_edge_factor: float,
    view: tuple[float, float, float],
) -> npt.NDArray[np.uint32]:
    try:
        cols, rows = int(h.obj_info["num_cols"]), int(h.obj_info["num_rows"])
    except (KeyError, ValueError):
        raise _fail(
            path,
            f"line {d.element.line}",
            "element 'range_grid' needs 'obj_info num_cols N' and 'obj_info num_rows N' lines",
        ) from None
    if cols < 0 or rows < 0 or cols * rows != d.element.count:
        raise _fail(
            path,
            f"line {d.element.line}",
            f"range_grid has {d.element.count} entries, but num_cols × num_rows = {cols} × {rows}",
        )
    lst = d.lists.get("vertex_indices") or (next(iter(d.lists.values())) if d.lists else None)
    if lst is None:
        raise _fail(path, f"line {d.element.line}", "range_grid has no list of vertex indices")
    grid = np.full(d.element.count, -1, np.int64)
    has = lst.counts > 0
    start = np.cumsum(lst.counts) - lst.counts
    grid[has] = lst.values[start[has]].astype(np.int64)
    bad = np.flatnonzero(has & ((grid < 0) | (grid >= len(vertices))))
    if len(bad):
        i = int(bad[0])
        raise _fail(
            path,
            d.where(i),
            f"range_grid entry {i} refers to vertex {grid[i]}, there are {len(vertices)}",
        )
    faces, _res, _max = triangulate_range_grid(
        vertices, grid, cols, rows, max_edge_factor=max_edge_factor, view=list(view)
    )
    return faces


# ---------------------------------------------------------------------------- writer


def _columns(mesh: TriMesh) -> tuple[list[tuple[str, str]], list[npt.NDArray[Any]], bool]:
    """Vertex property (name, numpy code) pairs and their columns; whether UVs are
    per vertex."""
    v = mesh.vertices
    names: list[tuple[str, str]] = [("x", "f4"), ("y", "f4"), ("z", "f4")]
    cols = [v[:, 0], v[:, 1], v[:, 2]]
    attrs = mesh.attributes
    nrm = attrs.get("normal")
    if nrm is not None and nrm.ndim == 2 and nrm.shape[1] == 3 and nrm.dtype == np.float32:
        names += [("nx", "f4"), ("ny", "f4"), ("nz", "f4")]
        cols += [nrm[:, 0], nrm[:, 1], nrm[:, 2]]
    else:
        nrm = None
    col = attrs.get("color")
    if col is not None and col.dtype == np.uint8 and col.ndim == 2 and col.shape[1] in (3, 4):
        cn = ["red", "green", "blue", "alpha"][: col.shape[1]]
        names += [(c, "u1") for c in cn]
        cols += [col[:, k] for k in range(col.shape[1])]
    else:
        col = None
    uvs, uvf = mesh.uvs, mesh.uv_faces
    per_vertex_uv = (
        uvs is not None
        and uvf is not None
        and len(uvs) == len(v)
        and np.array_equal(uvf, mesh.faces)
    )
    if per_vertex_uv:
        assert uvs is not None
        names += [("s", "f4"), ("t", "f4")]
        cols += [uvs[:, 0], uvs[:, 1]]
    for name, a in attrs.items():
        if (name == "normal" and nrm is not None) or (name == "color" and col is not None):
            continue
        if not re.fullmatch(r"[^\s]+", name):
            raise ValueError(f"attribute name {name!r} cannot be a PLY property name")
        code = "u1" if a.dtype == np.uint8 else "f4"
        if a.ndim == 1:
            names.append((name, code))
            cols.append(a)
        else:
            for k in range(a.shape[1]):
                names.append((f"{name}_{k}", code))
                cols.append(a[:, k])
    return names, cols, per_vertex_uv


def _header(mesh: TriMesh, encoding: str, names: list[tuple[str, str]], corner_uv: bool) -> bytes:
    inv = {"f4": "float", "u1": "uchar"}
    out = ["ply", f"format {encoding} 1.0", "comment written by layeranim"]
    if mesh.texture is not None:
        # a header line ends at a line break: a texture name holding one would
        # write header lines of its own, so control characters become "_"
        out.append(f"comment TextureFile {_CONTROL.sub('_', mesh.texture)}")
    for n, _c in names:
        if not n or _CONTROL.search(n) or any(ch.isspace() for ch in n):
            raise ValueError(
                f"attribute name {n!r} cannot be a PLY property name (one word, no spaces "
                "or control characters)"
            )
    out.append(f"element vertex {mesh.n_vertices}")
    out += [f"property {inv[c]} {n}" for n, c in names]
    out.append(f"element face {mesh.n_faces}")
    out.append("property list uchar int vertex_indices")
    if corner_uv:
        out.append("property list uchar float texcoord")
    out.append("end_header")
    return ("\n".join(out) + "\n").encode("ascii")


def _vertex_block(
    names: list[tuple[str, str]], cols: list[npt.NDArray[Any]], n: int, encoding: str
) -> bytes:
    if encoding == "ascii":
        if n == 0:
            return b""
        parts = []
        for (_, c), a in zip(names, cols, strict=True):
            parts.append(
                np.char.mod("%d", a) if c == "u1" else np.char.mod("%.9g", a.astype(np.float64))
            )
        rows = parts[0]
        for p in parts[1:]:
            rows = np.char.add(np.char.add(rows, " "), p)
        return ("\n".join(rows.tolist()) + "\n").encode("ascii")
    bo = "<" if encoding == "binary_little_endian" else ">"
    dt = np.dtype([(f"p{k}", bo + c) for k, (_, c) in enumerate(names)])
    rec = np.empty(n, dt)
    for k, a in enumerate(cols):
        rec[f"p{k}"] = a
    return rec.tobytes()


def _face_block(mesh: TriMesh, encoding: str, corner_uv: bool) -> bytes:
    f = mesh.faces
    m = len(f)
    if m and int(f.max()) > np.iinfo(np.int32).max:
        raise ValueError("more than 2^31 vertices cannot be written as PLY 'int' indices")
    tc = None
    if corner_uv:
        uvs, uvf = mesh.uvs, mesh.uv_faces
        assert uvs is not None and uvf is not None
        tc = uvs[uvf].reshape(m, 6)
    if encoding == "ascii":
        if m == 0:
            return b""
        rows = np.char.add("3 ", _int_rows(f))
        if tc is not None:
            t = np.char.mod("%.9g", tc.astype(np.float64))
            trow = t[:, 0]
            for k in range(1, 6):
                trow = np.char.add(np.char.add(trow, " "), t[:, k])
            rows = np.char.add(np.char.add(rows, " 6 "), trow)
        return ("\n".join(rows.tolist()) + "\n").encode("ascii")
    bo = "<" if encoding == "binary_little_endian" else ">"
    fields: list[Any] = [("n", "u1"), ("i", bo + "i4", (3,))]
    if tc is not None:
        fields += [("tn", "u1"), ("t", bo + "f4", (6,))]
    rec = np.empty(m, np.dtype(fields))
    rec["n"] = 3
    rec["i"] = f
    if tc is not None:
        rec["tn"] = 6
        rec["t"] = tc
    return rec.tobytes()


def _int_rows(f: npt.NDArray[Any]) -> npt.NDArray[Any]:
    s = np.char.mod("%d", f)
    return np.char.add(np.char.add(np.char.add(np.char.add(s[:, 0], " "), s[:, 1]), " "), s[:, 2])


def save(
    mesh: TriMesh,
    path: str | os.PathLike[str],
    *,
    encoding: str = "binary_little_endian",
    **options: Any,
) -> None:
    """Write ``mesh`` as PLY (``encoding`` = ``"binary_little_endian"`` (default),
    ``"binary_big_endian"`` or ``"ascii"``), atomically. Writes positions, normals,
    colours, per-vertex or per-corner (``texcoord``) UVs, other attributes and the
    texture comment; face groups and materials are not part of PLY."""
    if options:
        raise TypeError(f"PLY save takes 'encoding' only; got {sorted(options)}")
    if encoding not in _ENCODINGS:
        raise ValueError(f"encoding must be one of {_ENCODINGS}, got {encoding!r}")
    names, cols, per_vertex_uv = _columns(mesh)
    corner_uv = mesh.uvs is not None and not per_vertex_uv
    f: BinaryIO
    with atomic_open(path) as f:
        f.write(_header(mesh, encoding, names, corner_uv))
        f.write(_vertex_block(names, cols, mesh.n_vertices, encoding))
        f.write(_face_block(mesh, encoding, corner_uv))
