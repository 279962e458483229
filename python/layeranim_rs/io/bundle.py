"""The layered model bundle (``.lam``): one file holding everything an animation needs.

A ``.lam`` is a zip archive of ``.npy`` arrays, JSON documents and raw bytes (the
texture image), described by ``manifest.json`` — never pickle. See ``docs/bundle.md``
for the member list and the versioning rules.

Saving is atomic. Loading validates everything before it builds a mesh, and each kind
of damage raises a :class:`BundleError` (a :class:`~layeranim_rs.FormatError`) whose
``kind`` and message say what is wrong:

===============  ================================================================
kind             damage
===============  ================================================================
``not-zip``      truncated file, or not a zip at all
``unsafe-name``  a member name that could escape the archive (zip slip)
``duplicate``    the same member name twice
``no-manifest``  no ``manifest.json``
``manifest``     manifest unreadable or malformed
``not-bundle``   a zip, but not a layeranim bundle
``version``      a format version this layeranim cannot read
``missing``      a member the manifest lists is not in the archive (or a required
                 member is not listed)
``unlisted``     a member in the archive that the manifest does not list
``too-large``    declared sizes beyond the limits (zip bomb guard)
``size``         a member's size differs from the manifest's
``corrupt``      a member fails to decompress or its zip CRC is wrong
``checksum``     a member's SHA-256 differs from the manifest's (tampered)
``pickle``       an array that would need pickle (object dtype)
``dtype``        an array's dtype differs from the manifest's or the format's
``shape``        an array's shape differs from the manifest's or the format's
``json``         a JSON member that does not parse, or has the wrong type
``length``       arrays whose lengths disagree (e.g. a binding per high-res vertex)
``index``        an index out of range (faces, UV faces, binding triangles)
``non-finite``   NaN or infinity in a float array
``unsupported``  a member encrypted or compressed other than stored/deflate
``skeleton``     skeleton.json is not a valid skeleton (cycle, several roots, …)
===============  ================================================================
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import io
import json
import os
import re
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import FormatError, LayeranimError, TriMesh, __version__
from layeranim_rs.io.atomic import atomic_open
from layeranim_rs.io.texture import Texture

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "SURFACE_FACE_KEYS",
    "Bundle",
    "BundleError",
    "is_vertex_list",
    "load_bundle",
    "save_bundle",
]

FORMAT = "layeranim-bundle"
FORMAT_VERSION = 1
#: the control-model deformers a bundle may name (the layered model runs each)
DEFORMERS = ("joint_plane", "lbs", "dqs")
SUPPORTED_VERSIONS = frozenset({1})
MANIFEST = "manifest.json"
MAX_MANIFEST_BYTES = 16 << 20
#: default bound on the sum of the declared (uncompressed) member sizes
MAX_TOTAL_BYTES = 4 << 30
MAX_MEMBERS = 10_000
#: bound on one member's unpacked size (a member is read whole into memory)
MAX_MEMBER_BYTES = 2 << 30
#: bound on a member's unpacked : packed ratio, for members above
#: RATIO_FLOOR_BYTES unpacked: float arrays deflate about 1.1-3 : 1, JSON 5-10 : 1,
#: a zip bomb (3.5 GiB of zeros in 4.5 MB) 800 : 1. Pass max_ratio= to allow more.
MAX_RATIO = 200
RATIO_FLOOR_BYTES = 1 << 20
#: surface-binding arrays with these names hold control-model triangle indices
SURFACE_FACE_KEYS = frozenset({"face", "faces", "triangle", "triangles", "tri"})


def is_vertex_list(key: str) -> bool:
    """Binding arrays named ``fallback`` or ``*_vertices`` are lists of row (vertex)
    indices of any length, e.g. the vertices bound by the Euclidean fallback; every
    other binding array has one row per bound vertex."""
    return key == "fallback" or key.endswith("_vertices")


_ALLOWED_DTYPES = frozenset(
    {"<f4", "<f8", "|u1", "<u2", "<u4", "<u8", "|i1", "<i2", "<i4", "<i8", "|b1"}
)
_KEY = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}$")
_MESH_ARRAYS = ("vertices", "faces", "uvs", "uv_faces", "face_groups")


class BundleError(FormatError):
    """A damaged or invalid bundle. ``kind`` names the damage (see module docs)."""

    def __init__(self, path: str | os.PathLike[str], kind: str, message: str) -> None:
        super().__init__(f"{path}: {message}")
        self.kind = kind
        self.path = str(path)


@dataclass(eq=False)
class Bundle:
    """The layered model. Sections other than ``highres`` are optional.

    - ``highres``: the high-resolution mesh (vertices, faces, UVs, uv_faces, groups,
      attributes, material and texture reference) and ``texture`` its image.
    - ``control``: the low-resolution control model.
    - ``skeleton``: the skeleton as a JSON object (stored as is).
    - ``surface_binding``: arrays with one row per high-res vertex (point-to-surface
      mapping onto ``control``; integer arrays named in :data:`SURFACE_FACE_KEYS`
      hold control triangle indices), or vertex lists (:func:`is_vertex_list`).
    - ``skeleton_binding``: arrays with one row per control vertex (point-to-line
      mapping onto the skeleton), or vertex lists.
    - ``deformer``: the deformer choice ("joint_plane", "lbs", "dqs", …).
    - ``units``, ``provenance`` (JSON: where the data came from, the steps and their
      parameters) and free ``metadata`` (JSON).
    """

    highres: TriMesh
    texture: Texture | None = None
    control: TriMesh | None = None
    skeleton: dict[str, Any] | None = None
    surface_binding: dict[str, npt.NDArray[Any]] = field(default_factory=dict)
    skeleton_binding: dict[str, npt.NDArray[Any]] = field(default_factory=dict)
    deformer: str | None = None
    units: str = "unknown"
    provenance: dict[str, Any] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)
    #: filled by ``load_bundle``: the manifest as read
    manifest: dict[str, Any] | None = field(default=None, compare=False, repr=False)


# --------------------------------------------------------------------------- save


def _npy(a: npt.NDArray[Any]) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, a, allow_pickle=False)
    return buf.getvalue()


def _canon(a: npt.NDArray[Any], what: str) -> npt.NDArray[Any]:
    """Little-endian, C-ordered, one of the allowed dtypes; refuse anything else."""
    a = np.asarray(a)
    if a.dtype.hasobject or a.dtype.fields is not None:
        raise ValueError(f"{what}: dtype {a.dtype} cannot be stored (numbers only)")
    a = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))
    if a.dtype.str not in _ALLOWED_DTYPES:
        raise ValueError(f"{what}: dtype {a.dtype} cannot be stored; use {_ALLOWED_DTYPES}")
    return a


class _Writer:
    def __init__(self, zf: zipfile.ZipFile) -> None:
        self.zf = zf
        self.members: list[dict[str, Any]] = []

    def _put(self, name: str, data: bytes, entry: dict[str, Any], compress: bool) -> None:
        info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
        info.external_attr = 0o644 << 16
        self.zf.writestr(info, data)
        entry.update(name=name, size=len(data), sha256=hashlib.sha256(data).hexdigest())
        self.members.append(entry)

    def array(self, name: str, a: npt.NDArray[Any]) -> None:
        a = _canon(a, name)
        self._put(
            name, _npy(a), {"kind": "array", "dtype": a.dtype.str, "shape": list(a.shape)}, True
        )

    def json(self, name: str, obj: Any) -> None:
        data = json.dumps(obj, indent=1, sort_keys=True, allow_nan=False).encode()
        self._put(name, data, {"kind": "json"}, True)

    def bytes(self, name: str, data: bytes) -> None:
        self._put(name, data, {"kind": "bytes"}, False)


def _check_key(key: str, what: str) -> str:
    if not isinstance(key, str) or not _KEY.match(key):
        raise ValueError(f"{what} name {key!r} must match {_KEY.pattern}")
    return key


def _write_mesh(w: _Writer, prefix: str, mesh: TriMesh, texture: Texture | None) -> None:
    for name in _MESH_ARRAYS:
        a = getattr(mesh, name)
        if a is not None:
            w.array(f"{prefix}/{name}.npy", a)
    attrs = mesh.attributes
    for k in sorted(attrs):
        w.array(f"{prefix}/attributes/{_check_key(k, 'attribute')}.npy", attrs[k])
    doc: dict[str, Any] = {
        "n_vertices": mesh.n_vertices,
        "n_faces": mesh.n_faces,
        "group_names": mesh.group_names,
        "material_library": mesh.material_library,
        "material_name": mesh.material_name,
        "texture": mesh.texture,
        "attributes": sorted(attrs),
        "texture_file": None,
    }
    if texture is not None:
        doc["texture_file"] = f"{prefix}/texture/{texture.name}"
        w.bytes(doc["texture_file"], texture.data)
    w.json(f"{prefix}/mesh.json", doc)


def _created() -> str:
    """The manifest's creation time: now, or ``SOURCE_DATE_EPOCH`` when set (the
    reproducible-builds convention), so the same inputs can give the same bytes."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is not None:
        try:
            when = _dt.datetime.fromtimestamp(int(epoch), _dt.UTC)
        except (ValueError, OverflowError, OSError):
            raise ValueError(f"SOURCE_DATE_EPOCH must be whole seconds, got {epoch!r}") from None
    else:
        when = _dt.datetime.now(_dt.UTC)
    return when.isoformat(timespec="seconds")


def save_bundle(bundle: Bundle, path: str | os.PathLike[str]) -> None:
    """Write ``bundle`` to ``path`` (``.lam``) atomically."""
    b = bundle
    if not isinstance(b.highres, TriMesh):
        raise TypeError("bundle.highres must be a TriMesh")
    n_high = b.highres.n_vertices
    for key, a in b.surface_binding.items():
        if not is_vertex_list(key) and np.shape(a)[:1] != (n_high,):
            raise ValueError(
                f"surface_binding[{key!r}] has shape {np.shape(a)}; expected {n_high} rows "
                "(one per high-res vertex)"
            )
    if b.control is not None:
        for key, a in b.skeleton_binding.items():
            if not is_vertex_list(key) and np.shape(a)[:1] != (b.control.n_vertices,):
                raise ValueError(
                    f"skeleton_binding[{key!r}] has shape {np.shape(a)}; expected "
                    f"{b.control.n_vertices} rows (one per control vertex)"
                )
    if b.surface_binding and b.control is None:
        raise ValueError("surface_binding needs the control model it maps onto")
    with atomic_open(path) as f, zipfile.ZipFile(f, "w") as zf:
        w = _Writer(zf)
        _write_mesh(w, "highres", b.highres, b.texture)
        if b.control is not None:
            _write_mesh(w, "control", b.control, None)
        if b.skeleton is not None:
            if not isinstance(b.skeleton, dict):
                raise TypeError("bundle.skeleton must be a JSON object (dict)")
            w.json("skeleton.json", b.skeleton)
        for section, arrays in (
            ("surface_binding", b.surface_binding),
            ("skeleton_binding", b.skeleton_binding),
        ):
            for key in sorted(arrays):
                w.array(f"{section}/{_check_key(key, section)}.npy", arrays[key])
        w.json("metadata.json", b.metadata)
        manifest = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "layeranim_version": __version__,
            "numpy_version": np.__version__,
            "created": _created(),
            "units": b.units,
            "deformer": b.deformer,
            "provenance": b.provenance,
            "sections": {
                "highres": True,
                "texture": b.texture is not None,
                "control": b.control is not None,
                "skeleton": b.skeleton is not None,
                "surface_binding": sorted(b.surface_binding),
                "skeleton_binding": sorted(b.skeleton_binding),
            },
            "members": w.members,
        }
        info = zipfile.ZipInfo(MANIFEST, date_time=(1980, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        zf.writestr(info, json.dumps(manifest, indent=1, allow_nan=False).encode())


# --------------------------------------------------------------------------- load


def _unsafe(name: str) -> str | None:
    """Why ``name`` is not a safe member name, or None."""
    if not name:
        return "empty name"
    if "\\" in name:
        return "backslash in name"
    if "\0" in name:
        return "NUL byte in name"
    if name.startswith("/") or re.match(r"^[A-Za-z]:", name):
        return "absolute path"
    parts = PurePosixPath(name).parts
    if any(p == ".." for p in name.split("/")):
        return "'..' in path"
    if any(p in {"", "."} for p in name.split("/")) or not parts:
        return "empty or '.' path component"
    return None


class _Reader:
    def __init__(self, path: Path, max_total_bytes: int, max_ratio: float = MAX_RATIO) -> None:
        self.path = path
        self.max_total = max_total_bytes
        self.max_ratio = max_ratio

    def err(self, kind: str, message: str) -> BundleError:
        return BundleError(self.path, kind, message)

    def read_member(self, zf: zipfile.ZipFile, info: zipfile.ZipInfo, size: int) -> bytes:
        """Read exactly ``size`` bytes, never more (a lying header cannot inflate us)."""
        if info.flag_bits & 0x1:
            raise self.err("unsupported", f"member {info.filename} is encrypted")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise self.err(
                "unsupported",
                f"member {info.filename} uses zip compression method {info.compress_type} "
                "(bundles use stored or deflate)",
            )
        if size > MAX_MEMBER_BYTES:
            raise self.err(
                "too-large",
                f"member {info.filename} unpacks to {size} bytes (limit MAX_MEMBER_BYTES = "
                f"{MAX_MEMBER_BYTES})",
            )
        if size > RATIO_FLOOR_BYTES and size > self.max_ratio * max(info.compress_size, 1):
            raise self.err(
                "too-large",
                f"member {info.filename} unpacks {info.compress_size} bytes to {size} "
                f"(ratio above {self.max_ratio}: a zip bomb? pass max_ratio= to allow)",
            )
        try:
            with zf.open(info) as f:
                data = f.read(size + 1)
        except (
            zipfile.BadZipFile,
            zlib.error,
            EOFError,
            OSError,
            ValueError,
            NotImplementedError,
            RuntimeError,
        ) as e:
            raise self.err("corrupt", f"member {info.filename} is corrupt ({e})") from e
        if len(data) != size:
            how = "fewer" if len(data) < size else "more"
            raise self.err(
                "size", f"member {info.filename} holds {how} bytes than the {size} declared"
            )
        return data

    def manifest(self, zf: zipfile.ZipFile, infos: dict[str, zipfile.ZipInfo]) -> dict[str, Any]:
        info = infos.get(MANIFEST)
        if info is None:
            raise self.err("no-manifest", f"no {MANIFEST}: not a layeranim bundle")
        if info.file_size > MAX_MANIFEST_BYTES:
            raise self.err(
                "too-large",
                f"{MANIFEST} declares {info.file_size} bytes (limit {MAX_MANIFEST_BYTES})",
            )
        raw = self.read_member(zf, info, info.file_size)
        try:
            m = json.loads(raw)
        except (UnicodeDecodeError, ValueError, RecursionError) as err:
            # ValueError: bad JSON, or an integer of more than 4300 digits
            raise self.err("manifest", f"{MANIFEST} is not valid JSON ({err})") from None
        if not isinstance(m, dict):
            raise self.err("manifest", f"{MANIFEST} must be a JSON object")
        if m.get("format") != FORMAT:
            raise self.err(
                "not-bundle", f"{MANIFEST} format is {m.get('format')!r}, expected {FORMAT!r}"
            )
        v = m.get("format_version")
        if v not in SUPPORTED_VERSIONS or isinstance(v, bool):
            raise self.err(
                "version",
                f"bundle format version {v!r} is not supported by layeranim {__version__} "
                f"(reads versions {sorted(SUPPORTED_VERSIONS)}); upgrade layeranim",
            )
        members = m.get("members")
        if not isinstance(members, list) or len(members) > MAX_MEMBERS:
            raise self.err("manifest", f"{MANIFEST} 'members' must be a list of ≤ {MAX_MEMBERS}")
        for i, e in enumerate(members):
            ok = (
                isinstance(e, dict)
                and isinstance(e.get("name"), str)
                and e.get("kind") in {"array", "json", "bytes"}
                and isinstance(e.get("size"), int)
                and e["size"] >= 0
                and isinstance(e.get("sha256"), str)
                and (
                    e.get("kind") != "array"
                    or (
                        isinstance(e.get("dtype"), str)
                        and isinstance(e.get("shape"), list)
                        and all(isinstance(s, int) and s >= 0 for s in e["shape"])
                    )
                )
            )
            if not ok:
                raise self.err("manifest", f"{MANIFEST} member entry {i} is malformed: {e!r}")
        return m


def _npy_header_size(data: bytes) -> int:
    buf = io.BytesIO(data)
    major, _minor = np.lib.format.read_magic(buf)
    if major == 1:
        np.lib.format.read_array_header_1_0(buf)
    else:
        np.lib.format.read_array_header_2_0(buf)
    return buf.tell()


def _npy_header(data: bytes) -> tuple[np.dtype[Any], tuple[int, ...], bool]:
    buf = io.BytesIO(data)
    major, _minor = np.lib.format.read_magic(buf)
    if major == 1:
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(buf)
    else:
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(buf)
    return dtype, tuple(shape), fortran


def load_bundle(
    path: str | os.PathLike[str],
    max_total_bytes: int = MAX_TOTAL_BYTES,
    max_ratio: float = MAX_RATIO,
) -> Bundle:
    """Read and validate a ``.lam`` bundle; raises :class:`BundleError` on damage."""
    p = Path(path)
    r = _Reader(p, max_total_bytes, max_ratio)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such file")
    try:
        zf = zipfile.ZipFile(p, "r")
    except NotImplementedError as err:  # a zip feature (version, method) not supported
        raise r.err("unsupported", f"unsupported zip archive ({err})") from None
    except (zipfile.BadZipFile, EOFError, ValueError, OSError) as err:
        if isinstance(err, FileNotFoundError | PermissionError):
            raise
        raise r.err("not-zip", f"truncated or not a zip ({err})") from err
    with zf:
        infos: dict[str, zipfile.ZipInfo] = {}
        for info in zf.infolist():
            why = _unsafe(info.filename)
            if why is not None:
                raise r.err(
                    "unsafe-name",
                    f"unsafe member name {info.filename!r} ({why}): it could escape the archive",
                )
            if info.filename in infos:
                raise r.err("duplicate", f"member {info.filename} appears twice in the archive")
            infos[info.filename] = info
        if len(infos) > MAX_MEMBERS + 1:
            raise r.err("too-large", f"{len(infos)} members (limit {MAX_MEMBERS})")
        m = r.manifest(zf, infos)
        declared: dict[str, dict[str, Any]] = {}
        for e in m["members"]:
            why = _unsafe(e["name"])
            if why is not None or e["name"] == MANIFEST:
                raise r.err(
                    "unsafe-name",
                    f"unsafe member name {e['name']!r} in {MANIFEST} ({why or 'reserved'})",
                )
            if e["name"] in declared:
                raise r.err("duplicate", f"member {e['name']} listed twice in {MANIFEST}")
            declared[e["name"]] = e
        for name in declared:
            if name not in infos:
                raise r.err("missing", f"member {name} is listed in {MANIFEST} but missing")
        for name in infos:
            if name != MANIFEST and name not in declared:
                raise r.err("unlisted", f"member {name} is in the archive but not in {MANIFEST}")
        total = sum(e["size"] for e in declared.values())
        if total > max_total_bytes:
            raise r.err(
                "too-large",
                f"members declare {total} bytes in all (limit {max_total_bytes}; "
                "pass max_total_bytes= to allow more)",
            )
        for name, e in declared.items():
            if infos[name].file_size != e["size"]:
                raise r.err(
                    "size",
                    f"member {name} is {infos[name].file_size} bytes in the archive; "
                    f"the manifest declares {e['size']}",
                )
        values: dict[str, Any] = {}
        for name, e in declared.items():
            data = r.read_member(zf, infos[name], e["size"])
            digest = hashlib.sha256(data).hexdigest()
            if digest != e["sha256"]:
                raise r.err(
                    "checksum",
                    f"member {name} was modified: SHA-256 {digest[:16]}… differs from the "
                    f"manifest's {e['sha256'][:16]}…",
                )
            values[name] = _decode(r, name, e, data)
    try:
        return _assemble(r, m, values)
    except LayeranimError:
        raise
    except (TypeError, KeyError, IndexError, AttributeError, ValueError) as err:
        # a manifest or member of the wrong shape in a place not checked above
        raise r.err("manifest", f"wrongly typed content ({type(err).__name__}: {err})") from None


def _decode(r: _Reader, name: str, e: dict[str, Any], data: bytes) -> Any:
    kind = e["kind"]
    if kind == "bytes":
        return data
    if kind == "json":
        try:
            return json.loads(data)
        except (UnicodeDecodeError, ValueError, RecursionError) as err:
            raise r.err("json", f"member {name} is not valid JSON ({err})") from None
    try:
        dtype, shape, _fortran = _npy_header(data)
    except ValueError as err:
        raise r.err("corrupt", f"member {name} is not a valid .npy array ({err})") from err
    if dtype.hasobject:
        raise r.err("pickle", f"member {name} holds Python objects (would need pickle); refused")
    if e["dtype"] not in _ALLOWED_DTYPES:
        allowed = ", ".join(sorted(_ALLOWED_DTYPES))
        raise r.err("dtype", f"member {name} declares dtype {e['dtype']!r}; allowed: {allowed}")
    if dtype.str != e["dtype"]:
        raise r.err(
            "dtype", f"member {name} has dtype {dtype.str}; the manifest declares {e['dtype']}"
        )
    if list(shape) != e["shape"]:
        raise r.err(
            "shape", f"member {name} has shape {list(shape)}; the manifest declares {e['shape']}"
        )
    # bounds before allocation: the header's shape must be the bytes that follow it
    # (a header claiming (1e12, 3) once asked numpy for 10.9 TiB)
    body = len(data) - _npy_header_size(data)
    need = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if need != body:
        raise r.err(
            "shape",
            f"member {name}: shape {list(shape)} of {dtype.str} needs {need} bytes, the "
            f"member holds {body} after its header",
        )
    try:
        a = np.load(io.BytesIO(data), allow_pickle=False)
    except ValueError as err:
        raise r.err("corrupt", f"member {name} is not a valid .npy array ({err})") from err
    return np.ascontiguousarray(a)


def _finite(r: _Reader, name: str, a: npt.NDArray[Any]) -> None:
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        bad = np.argwhere(~np.isfinite(a))[0]
        raise r.err("non-finite", f"member {name} has a NaN or infinity at row {int(bad[0])}")


def _indices(r: _Reader, name: str, a: npt.NDArray[Any], bound: int, what: str) -> None:
    if a.size == 0:
        return
    if a.dtype.kind not in "iu":
        raise r.err("dtype", f"member {name} must hold integer indices, got {a.dtype}")
    flat = a.reshape(len(a), -1)
    bad = (flat < 0) | (flat >= bound)
    if bad.any():
        row, col = (int(x) for x in np.argwhere(bad)[0])
        raise r.err(
            "index",
            f"member {name} row {row} has index {int(flat[row, col])}, out of range for "
            f"{bound} {what}",
        )


def _expect(
    r: _Reader, name: str, a: npt.NDArray[Any], kinds: str, cols: int | None
) -> npt.NDArray[Any]:
    if a.dtype.kind not in kinds:
        raise r.err("dtype", f"member {name} has dtype {a.dtype}; expected kind {kinds!r}")
    if cols is None:
        if a.ndim != 1:
            raise r.err("shape", f"member {name} has shape {a.shape}; expected (n,)")
    elif a.ndim != 2 or a.shape[1] != cols:
        raise r.err("shape", f"member {name} has shape {a.shape}; expected (n, {cols})")
    return a


def _mesh(r: _Reader, prefix: str, values: dict[str, Any]) -> tuple[TriMesh, Texture | None]:
    doc_name = f"{prefix}/mesh.json"
    doc = values.get(doc_name)
    if doc is None:
        raise r.err("missing", f"required member {doc_name} is not in the bundle")
    if not isinstance(doc, dict):
        raise r.err("json", f"member {doc_name} must be a JSON object")

    def arr(key: str, required: bool) -> npt.NDArray[Any] | None:
        name = f"{prefix}/{key}.npy"
        if name not in values:
            if required:
                raise r.err("missing", f"required member {name} is not in the bundle")
            return None
        a = values[name]
        if not isinstance(a, np.ndarray):
            raise r.err("manifest", f"member {name} must be an array")
        return a

    v = _expect(r, f"{prefix}/vertices.npy", arr("vertices", True), "f", 3)  # type: ignore[arg-type]
    f = _expect(r, f"{prefix}/faces.npy", arr("faces", True), "iu", 3)  # type: ignore[arg-type]
    _finite(r, f"{prefix}/vertices.npy", v)
    _indices(r, f"{prefix}/faces.npy", f, len(v), "vertices")
    for key, want in (("n_vertices", len(v)), ("n_faces", len(f))):
        if doc.get(key) != want:
            raise r.err(
                "length", f"{doc_name} says {key}={doc.get(key)!r} but the arrays have {want}"
            )
    uvs, uvf = arr("uvs", False), arr("uv_faces", False)
    if (uvs is None) != (uvf is None):
        raise r.err("missing", f"{prefix}: uvs.npy and uv_faces.npy go together; one is missing")
    if uvs is not None and uvf is not None:
        _expect(r, f"{prefix}/uvs.npy", uvs, "f", 2)
        _expect(r, f"{prefix}/uv_faces.npy", uvf, "iu", 3)
        _finite(r, f"{prefix}/uvs.npy", uvs)
        if len(uvf) != len(f):
            raise r.err(
                "length", f"{prefix}/uv_faces.npy has {len(uvf)} rows; faces.npy has {len(f)}"
            )
        _indices(r, f"{prefix}/uv_faces.npy", uvf, len(uvs), "texture coordinates")
    groups = arr("face_groups", False)
    names = doc.get("group_names", [])
    if not isinstance(names, list) or not all(isinstance(s, str) for s in names):
        raise r.err("json", f"{doc_name} group_names must be a list of strings")
    if groups is not None:
        _expect(r, f"{prefix}/face_groups.npy", groups, "iu", None)
        if len(groups) != len(f):
            raise r.err(
                "length", f"{prefix}/face_groups.npy has {len(groups)} rows; faces.npy has {len(f)}"
            )
        _indices(r, f"{prefix}/face_groups.npy", groups, len(names), "group names")
    attrs: dict[str, npt.NDArray[Any]] = {}
    attr_names = doc.get("attributes", [])
    if not isinstance(attr_names, list):
        raise r.err("json", f"{doc_name} attributes must be a list of names")
    for k in attr_names:
        if not isinstance(k, str) or not _KEY.match(k):
            raise r.err("json", f"{doc_name} lists a bad attribute name {k!r}")
        a = arr(f"attributes/{k}", True)
        assert a is not None
        if len(a) != len(v):
            raise r.err(
                "length",
                f"{prefix}/attributes/{k}.npy has {len(a)} rows; the mesh has {len(v)} vertices",
            )
        _finite(r, f"{prefix}/attributes/{k}.npy", a)
        attrs[k] = a
    strings = {}
    for key in ("material_library", "material_name", "texture", "texture_file"):
        s = doc.get(key)
        if s is not None and not isinstance(s, str):
            raise r.err("json", f"{doc_name} {key} must be a string or null")
        strings[key] = s
    texture = None
    if strings["texture_file"] is not None:
        data = values.get(strings["texture_file"])
        if not isinstance(data, bytes):
            raise r.err("missing", f"texture member {strings['texture_file']} is not in the bundle")
        texture = Texture(PurePosixPath(strings["texture_file"]).name, data)
    try:
        mesh = TriMesh(
            v,
            f.astype(np.uint32),
            uvs=uvs,
            uv_faces=None if uvf is None else uvf.astype(np.uint32),
            face_groups=None if groups is None else groups.astype(np.uint32),
            group_names=names,
            attributes=attrs,
            material_library=strings["material_library"],
            material_name=strings["material_name"],
            texture=strings["texture"],
        )
    except (LayeranimError, TypeError, ValueError) as e:
        raise r.err("invalid", f"{prefix} mesh is invalid: {e}") from e
    return mesh, texture


def _binding(
    r: _Reader, section: str, keys: Any, values: dict[str, Any], n_rows: int, what: str
) -> dict[str, npt.NDArray[Any]]:
    if not isinstance(keys, list):
        raise r.err("manifest", f"{MANIFEST} sections.{section} must be a list")
    out = {}
    for k in keys:
        if not isinstance(k, str) or not _KEY.match(k):
            raise r.err("manifest", f"{MANIFEST} sections.{section} has a bad name {k!r}")
        name = f"{section}/{k}.npy"
        a = values.get(name)
        if not isinstance(a, np.ndarray):
            raise r.err("missing", f"required member {name} is not in the bundle")
        if is_vertex_list(k):
            if a.ndim != 1:
                raise r.err("shape", f"member {name} has shape {a.shape}; expected (k,)")
            _indices(r, name, a, n_rows, f"{what}s")
        elif a.ndim == 0 or len(a) != n_rows:
            raise r.err(
                "length",
                f"member {name} has {a.shape[0] if a.ndim else 0} rows; expected {n_rows} "
                f"(one per {what})",
            )
        _finite(r, name, a)
        out[k] = a
    return out


def _assemble(r: _Reader, m: dict[str, Any], values: dict[str, Any]) -> Bundle:
    sections = m.get("sections")
    if not isinstance(sections, dict):
        raise r.err("manifest", f"{MANIFEST} 'sections' must be an object")
    highres, texture = _mesh(r, "highres", values)
    if bool(sections.get("texture")) != (texture is not None):
        raise r.err("missing", f"{MANIFEST} and highres/mesh.json disagree about the texture")
    control = None
    if sections.get("control"):
        control, _ = _mesh(r, "control", values)
    skeleton = None
    if sections.get("skeleton"):
        skeleton = values.get("skeleton.json")
        if skeleton is None:
            raise r.err("missing", "required member skeleton.json is not in the bundle")
        if not isinstance(skeleton, dict):
            raise r.err("json", "member skeleton.json must be a JSON object")
    surface = _binding(
        r,
        "surface_binding",
        sections.get("surface_binding", []),
        values,
        highres.n_vertices,
        "high-res vertex",
    )
    if surface and control is None:
        raise r.err("missing", "surface_binding present without the control model")
    for k, a in surface.items():
        if k in SURFACE_FACE_KEYS:
            assert control is not None
            _indices(r, f"surface_binding/{k}.npy", a, control.n_faces, "control triangles")
    skel_keys = sections.get("skeleton_binding", [])
    skel_rows = control.n_vertices if control is not None else -1
    if skel_keys and control is None:
        raise r.err("missing", "skeleton_binding present without the control model")
    skel = _binding(r, "skeleton_binding", skel_keys, values, skel_rows, "control vertex")
    metadata = values.get("metadata.json", {})
    if not isinstance(metadata, dict):
        raise r.err("json", "member metadata.json must be a JSON object")
    for key, typ in (("units", str), ("provenance", dict)):
        if not isinstance(m.get(key), typ):
            raise r.err("manifest", f"{MANIFEST} '{key}' must be a {typ.__name__}")
    deformer = m.get("deformer")
    if deformer is not None and not isinstance(deformer, str):
        raise r.err("manifest", f"{MANIFEST} 'deformer' must be a string or null")
    if deformer is not None and deformer not in DEFORMERS:
        raise r.err("manifest", f"unknown deformer {deformer!r} (known: {', '.join(DEFORMERS)})")
    if skeleton is not None:
        # refused at load, not when first animated: cycles, several roots, bad values
        from layeranim_rs.io import skeleton_json

        try:
            skeleton_json.from_object(skeleton, Path(f"{r.path}!skeleton.json"), "")
        except FormatError as err:
            raise r.err("skeleton", str(err)) from None
    return Bundle(
        highres=highres,
        texture=texture,
        control=control,
        skeleton=skeleton,
        surface_binding=surface,
        skeleton_binding=skel,
        deformer=deformer,
        units=m["units"],
        provenance=m["provenance"],
        metadata=metadata,
        manifest=m,
    )
