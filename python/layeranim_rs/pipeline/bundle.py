"""The ``.lam`` bundle moved to :mod:`layeranim_rs.io.bundle` (it is a file format);
this module keeps the old import path."""

from layeranim_rs.io.bundle import (
    FORMAT,
    FORMAT_VERSION,
    MAX_TOTAL_BYTES,
    SURFACE_FACE_KEYS,
    Bundle,
    BundleError,
    Texture,
    is_vertex_list,
    load_bundle,
    save_bundle,
)

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MAX_TOTAL_BYTES",
    "SURFACE_FACE_KEYS",
    "Bundle",
    "BundleError",
    "Texture",
    "is_vertex_list",
    "load_bundle",
    "save_bundle",
]
