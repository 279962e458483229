"""Files an asset names (glTF buffers and images, a ``.mhskel``'s ``base.obj``):
read only inside the asset's folder, only regular files, with a size cap.

A reference is taken from a file someone else wrote, so it is not trusted: an
absolute path, ``..``, a URL scheme, a symlink leading out of the folder, a device
(``/dev/zero`` reads forever) or a file larger than the cap is refused with a
:class:`~layeranim_rs.FormatError` naming the asset and the reference. Callers that
mean to reach elsewhere pass ``allow_outside=True`` (the cap and the regular-file
rule still hold). ``data:`` URIs are parsed strictly (base64 only, valid alphabet).

The same rules for OBJ material libraries are in the Rust core
(``rust/src/io/obj.rs``, ``read_side_file``).
"""

from __future__ import annotations

import base64
import binascii
import os
import re
import stat
import urllib.parse
from pathlib import Path

from layeranim_rs._core import FormatError

__all__ = ["MAX_SIDE_FILE_BYTES", "decode_data_uri", "read_side_file", "resolve_side_file"]

# Largest side file read (a glTF buffer holds a whole character: hundreds of MB at
# most). Raise it (``layeranim_rs.io.sidefile.MAX_SIDE_FILE_BYTES = …``) for more.
MAX_SIDE_FILE_BYTES = 2 << 30

_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
_DATA = re.compile(r"^data:(?P<type>[^,;]*)(?P<params>(;[^,;]*)*),(?P<payload>.*)$", re.DOTALL)


def resolve_side_file(
    asset: Path, ref: str, *, allow_outside: bool = False, what: str = "file"
) -> Path:
    """The path ``ref`` (relative, as written in ``asset``, percent-encoding allowed
    when it is a URI) names, checked against the rules above."""
    if not isinstance(ref, str) or not ref:
        raise FormatError(f"{asset}: {what} reference {ref!r} is not a file name")
    if "\x00" in ref:
        raise FormatError(f"{asset}: {what} reference {ref!r} holds a NUL character")
    name = urllib.parse.unquote(ref)
    if _SCHEME.match(name) and not (len(name) > 1 and name[1] == ":" and os.name == "nt"):
        raise FormatError(f"{asset}: {what} {ref!r} is a URL; only files beside the asset")
    rel = Path(name)
    folder = asset.parent if str(asset.parent) else Path(".")
    if not allow_outside:
        if rel.is_absolute() or name.startswith(("/", "\\")):
            raise FormatError(f"{asset}: {what} {ref!r} is an absolute path (not allowed)")
        if ".." in rel.parts:
            raise FormatError(f"{asset}: {what} {ref!r} leads out of the asset's folder (..)")
    full = folder / rel
    try:
        real = full.resolve(strict=True)
    except (OSError, RuntimeError) as e:
        raise FormatError(f"{asset}: {what} {ref!r} cannot be opened: {e}") from None
    if not allow_outside:
        root = folder.resolve()
        if real != root and root not in real.parents:
            raise FormatError(
                f"{asset}: {what} {ref!r} leads out of the asset's folder (through a link)"
            )
    return real


def read_side_file(
    asset: Path,
    ref: str,
    *,
    allow_outside: bool = False,
    what: str = "file",
    cap: int | None = None,
) -> bytes:
    """The bytes of the side file ``ref`` of ``asset`` (see :func:`resolve_side_file`),
    a regular file of at most ``cap`` (default :data:`MAX_SIDE_FILE_BYTES`) bytes."""
    limit = MAX_SIDE_FILE_BYTES if cap is None else cap
    real = resolve_side_file(asset, ref, allow_outside=allow_outside, what=what)
    try:
        with open(real, "rb") as f:
            st = os.fstat(f.fileno())
            if not stat.S_ISREG(st.st_mode):
                raise FormatError(f"{asset}: {what} {ref!r} is not a regular file")
            if st.st_size > limit:
                raise FormatError(
                    f"{asset}: {what} {ref!r} is {st.st_size} bytes, more than the "
                    f"{limit}-byte limit (MAX_SIDE_FILE_BYTES)"
                )
            data = f.read(limit + 1)  # bounded even if the file grows meanwhile
    except OSError as e:
        raise FormatError(f"{asset}: {what} {ref!r} cannot be read: {e}") from None
    if len(data) > limit:
        raise FormatError(f"{asset}: {what} {ref!r} is more than the {limit}-byte limit")
    return data


def decode_data_uri(
    asset: Path, uri: str, *, what: str = "buffer", cap: int | None = None
) -> bytes:
    """The bytes of a ``data:[type][;base64],payload`` URI: base64 only (binary
    payloads are never percent-encoded in glTF), strict alphabet and padding."""
    limit = MAX_SIDE_FILE_BYTES if cap is None else cap
    m = _DATA.match(uri)
    if m is None:
        raise FormatError(f"{asset}: {what} data URI is malformed (no ',' after 'data:')")
    params = [x.strip().lower() for x in m.group("params").split(";") if x.strip()]
    if "base64" not in params:
        raise FormatError(f"{asset}: {what} data URI is not base64 (only base64 is read)")
    payload = m.group("payload")
    if len(payload) // 4 * 3 > limit:
        raise FormatError(f"{asset}: {what} data URI is larger than the {limit}-byte limit")
    try:
        return base64.b64decode(payload, validate=True)
    except (binascii.Error, ValueError) as e:
        raise FormatError(f"{asset}: {what} data URI holds invalid base64: {e}") from None
