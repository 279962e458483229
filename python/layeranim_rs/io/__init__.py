"""File formats: one module per format, one table choosing them (:mod:`.registry`).

``load_mesh(path)`` / ``save_mesh(mesh, path)``, ``load_skeleton`` / ``save_skeleton``,
``save_animation`` and (in :mod:`layeranim_rs.motion`) ``load_motion`` / ``save_motion``
pick the format from the suffix; ``registry.suffixes(kind, verb)`` lists what each kind
supports. Every reader rejects bad input with a :class:`~layeranim_rs.FormatError`
naming the file and the line or byte offset; every writer is atomic (a temporary file
in the same folder, then a rename), so a failed write leaves nothing behind.
"""

from layeranim_rs.io.notes import FormatWarning
from layeranim_rs.io.registry import (
    SKELETON_FORMATS,
    animation_formats,
    load_mesh,
    load_skeleton,
    mesh_formats,
    save_animation,
    save_mesh,
    save_skeleton,
)

__all__ = [
    "SKELETON_FORMATS",
    "FormatWarning",
    "animation_formats",
    "load_mesh",
    "load_skeleton",
    "mesh_formats",
    "save_animation",
    "save_mesh",
    "save_skeleton",
]
