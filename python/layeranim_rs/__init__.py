"""layeranim: turn a 3D scan into an animatable layered model, and animate it.

After W. Sun, A. Hilton, R. Smith, J. Illingworth, "Layered animation of captured
data", The Visual Computer (2001). The heavy work is in the compiled Rust core
(``layeranim_rs._core``); this package adds file formats, the sensor stack, the
pipeline and the ``layeranim`` command line.
"""

from layeranim_rs._core import (
    AabbTree,
    FormatError,
    Fusion,
    InvalidInputError,
    LayeranimError,
    TriMesh,
    __version__,
)
from layeranim_rs.fusion import decimate, fuse
from layeranim_rs.io import load_mesh, save_mesh

__all__ = [
    "AabbTree",
    "FormatError",
    "Fusion",
    "InvalidInputError",
    "LayeranimError",
    "TriMesh",
    "__version__",
    "decimate",
    "fuse",
    "load_mesh",
    "save_mesh",
]
