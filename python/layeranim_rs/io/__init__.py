"""File formats: one module per format, dispatched by file suffix.

``load_mesh(path)`` and ``save_mesh(mesh, path)`` pick the format from the suffix
(``.ply``, ``.obj``). Every reader rejects bad input with a
:class:`~layeranim_rs.FormatError` naming the file and the line or byte offset;
every writer is atomic (a temporary file in the same folder, then a rename), so a
failed write leaves nothing behind.
"""

from layeranim_rs.io.notes import FormatWarning
from layeranim_rs.io.registry import load_mesh, mesh_formats, save_mesh
from layeranim_rs.io.skeletons import SKELETON_FORMATS, load_skeleton, save_skeleton

__all__ = [
    "SKELETON_FORMATS",
    "FormatWarning",
    "load_mesh",
    "load_skeleton",
    "mesh_formats",
    "save_mesh",
    "save_skeleton",
]
