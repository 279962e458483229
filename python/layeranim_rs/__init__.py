"""layeranim: turn a 3D scan into an animatable layered model, and animate it.

After W. Sun, A. Hilton, R. Smith, J. Illingworth, "Layered animation of captured
data", The Visual Computer (2001). The heavy work is in the compiled Rust core
(``layeranim_rs._core``); this package adds file formats, the sensor stack, the
pipeline and the ``layeranim`` command line.
"""

from layeranim_rs._core import (
    AabbTree,
    DualQuaternionSkinning,
    FormatError,
    Fusion,
    InvalidInputError,
    LayeranimError,
    LinearBlendSkinning,
    Pose,
    Skeleton,
    SkeletonBinding,
    SurfaceBinding,
    TriMesh,
    __version__,
    euler_to_quat,
    fill_holes,
    quat_to_euler,
    two_bone_ik,
)
from layeranim_rs.fusion import decimate, fuse
from layeranim_rs.humanoid import MappingError, humanoid_map
from layeranim_rs.io import load_mesh, load_skeleton, save_mesh, save_skeleton
from layeranim_rs.mapping import load_binding, save_binding
from layeranim_rs.motion import Motion, load_motion, save_motion
from layeranim_rs.pipeline.autoskel import auto_skeleton
from layeranim_rs.retarget import retarget
from layeranim_rs.segments import save_segment_ply, segment_colours

__all__ = [
    "AabbTree",
    "DualQuaternionSkinning",
    "FormatError",
    "Fusion",
    "InvalidInputError",
    "LayeranimError",
    "LinearBlendSkinning",
    "MappingError",
    "Motion",
    "Pose",
    "Skeleton",
    "SkeletonBinding",
    "SurfaceBinding",
    "TriMesh",
    "__version__",
    "auto_skeleton",
    "decimate",
    "euler_to_quat",
    "fill_holes",
    "fuse",
    "humanoid_map",
    "load_binding",
    "load_mesh",
    "load_motion",
    "load_skeleton",
    "quat_to_euler",
    "retarget",
    "save_binding",
    "save_mesh",
    "save_motion",
    "save_segment_ply",
    "save_skeleton",
    "segment_colours",
    "two_bone_ik",
]
