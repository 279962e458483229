"""Motion clips: a skeleton plus per-frame local rotations and root translation.

``load_motion(path)`` reads BVH (``.bvh``) and key-frame JSON (``.json``, see
``docs/skeleton.md``); ``save_motion(motion, path)`` writes either. Forward kinematics
and joint frames run in the Rust core, parallel over frames.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from layeranim_rs._core import Pose, Skeleton, sample_rotation_track, sample_vector_track
from layeranim_rs.io import registry

#: Length units → metres, for the ``scale`` options (``scale=UNITS["cmu"]`` converts a
#: CMU BVH to metres).
UNITS: dict[str, float] = {
    "m": 1.0,
    "dm": 0.1,
    "cm": 0.01,
    "mm": 0.001,
    "in": 0.0254,
    "ft": 0.3048,
    "cmu": 2.54 / 100 / 0.45,
}


def resolve_scale(scale: float | str) -> float:
    """A number (or its text, as a command line gives it), or a unit name from
    :data:`UNITS` (converting to metres)."""
    if isinstance(scale, str):
        if scale in UNITS:
            return UNITS[scale]
        try:
            scale = float(scale)
        except ValueError:
            raise ValueError(
                f"unknown unit {scale!r}; give a number or one of: {', '.join(UNITS)}"
            ) from None
    s = float(scale)
    if not (np.isfinite(s) and s > 0):
        raise ValueError(f"scale must be a positive number, got {scale!r}")
    return s


class Motion:
    """A clip on a skeleton.

    - ``skeleton``: :class:`~layeranim_rs.Skeleton`
    - ``frame_time``: seconds per frame
    - ``local_rotations``: ``(frames, joints, 4)`` unit quaternions x, y, z, w (they
      replace the rest rotations)
    - ``root_translations``: ``(frames, 3)`` world position of the root
    - ``local_translations``: ``(frames, joints, 3)`` or None — local translations of
      non-root joints replacing their offsets (BVH position channels)
    - ``channels``: per joint, the BVH channel names it was read with (for export)
    """

    def __init__(
        self,
        skeleton: Skeleton,
        local_rotations: np.ndarray,
        root_translations: np.ndarray,
        frame_time: float,
        local_translations: np.ndarray | None = None,
        channels: list[list[str]] | None = None,
        end_sites: list[bool] | None = None,
        source: str | None = None,
    ) -> None:
        j = len(skeleton)
        rot = np.ascontiguousarray(local_rotations, dtype=np.float64)
        rt = np.ascontiguousarray(root_translations, dtype=np.float64)
        if rot.ndim != 3 or rot.shape[1:] != (j, 4):
            raise ValueError(f"local_rotations must be (frames, {j}, 4); got {rot.shape}")
        if rt.shape != (rot.shape[0], 3):
            raise ValueError(f"root_translations must be ({rot.shape[0]}, 3); got {rt.shape}")
        if not (np.isfinite(frame_time) and frame_time > 0):
            raise ValueError(f"frame_time must be positive, got {frame_time}")
        lt = None
        if local_translations is not None:
            lt = np.ascontiguousarray(local_translations, dtype=np.float64)
            if lt.shape != (rot.shape[0], j, 3):
                raise ValueError(
                    f"local_translations must be ({rot.shape[0]}, {j}, 3); got {lt.shape}"
                )
        self.skeleton = skeleton
        self.local_rotations = rot
        self.root_translations = rt
        self.local_translations = lt
        self.frame_time = float(frame_time)
        self.channels = channels
        self.end_sites = end_sites
        self.source = source

    @classmethod
    def from_arrays(cls, arrays: dict[str, Any], source: str | None = None) -> Motion:
        """A clip from a motion reader's arrays (``io/registry.py``: ``skeleton``,
        ``local_rotations``, ``root_translations``, ``frame_time`` and optionally
        ``local_translations``, ``channels``, ``end_sites``)."""
        return cls(
            arrays["skeleton"],
            arrays["local_rotations"],
            arrays["root_translations"],
            arrays["frame_time"],
            arrays.get("local_translations"),
            arrays.get("channels"),
            arrays.get("end_sites"),
            source,
        )

    @property
    def frames(self) -> int:
        """Number of frames."""
        return int(self.local_rotations.shape[0])

    @property
    def fps(self) -> float:
        """Frames per second."""
        return 1.0 / self.frame_time

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return max(self.frames - 1, 0) * self.frame_time

    @property
    def channel_orders(self) -> list[str | None]:
        """Rotation channel order per joint (``"ZYX"`` …), None for joints without."""
        if self.channels is None:
            return [None] * len(self.skeleton)
        return ["".join(c[0] for c in ch if c.endswith("rotation")) or None for ch in self.channels]

    def fk(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions ``(frames, joints, 3)`` and rotations ``(frames, joints, 4)``."""
        return self.skeleton.fk_clip(
            self.local_rotations, self.root_translations, self.local_translations
        )

    def joint_positions(self) -> np.ndarray:
        """World joint positions ``(frames, joints, 3)`` in the order of ``skeleton.names``."""
        return self.fk()[0]

    def joint_frames(self) -> np.ndarray:
        """Joint frames of every frame ``(frames, K, 4, 3)`` (``skeleton.frame_keys()``)."""
        pos, rot = self.fk()
        return self.skeleton.clip_frames(pos, rot)

    def pose(self, frame: int) -> Pose:
        """Frame ``frame`` as a :class:`~layeranim_rs.Pose`."""
        lt = None if self.local_translations is None else self.local_translations[frame]
        return Pose(self.local_rotations[frame], self.root_translations[frame], lt)

    def resample(self, fps: float) -> Motion:
        """The clip at another frame rate (slerp for rotations, linear for translations)."""
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        times = (np.arange(self.frames) * self.frame_time).tolist()
        n = int(np.floor(self.duration * fps + 1e-9)) + 1
        at = (np.arange(n) / fps).tolist()
        rot = np.empty((n, len(self.skeleton), 4))
        for j in range(len(self.skeleton)):
            rot[:, j] = sample_rotation_track(
                times, np.ascontiguousarray(self.local_rotations[:, j]), at
            )
        rt = sample_vector_track(times, self.root_translations, at)
        lt = None
        if self.local_translations is not None:
            lt = np.empty((n, len(self.skeleton), 3))
            for j in range(len(self.skeleton)):
                lt[:, j] = sample_vector_track(
                    times, np.ascontiguousarray(self.local_translations[:, j]), at
                )
        return Motion(
            self.skeleton, rot, rt, 1.0 / fps, lt, self.channels, self.end_sites, self.source
        )

    def __repr__(self) -> str:
        return (
            f"Motion(joints={len(self.skeleton)}, frames={self.frames}, "
            f"fps={self.fps:.6g}, source={self.source!r})"
        )


def load_motion(
    path: str | os.PathLike[str],
    scale: float | str = 1.0,
    animation: int | str | None = None,
    fps: float | None = None,
) -> Motion:
    """Read a clip: BVH (``.bvh``), key-frame JSON (``.json``) or a glTF animation
    (``.glb``/``.gltf``); the reader is chosen by suffix in
    :mod:`layeranim_rs.io.registry`. ``scale`` multiplies every length (a number or a
    unit name of :data:`UNITS`, giving metres).

    glTF only: ``animation`` picks one of the file's animations by index or name (default
    the first; :func:`layeranim_rs.io.gltf.animations` lists them) and ``fps`` is the
    rate its channels are sampled at (default 30)."""
    s = resolve_scale(scale)
    fmt = registry.find("motion", path, "load")
    options: dict[str, Any] = {}
    for key, value in (("animation", animation), ("fps", fps)):
        if value is None:
            continue
        if fmt.name != "gltf":
            raise ValueError(
                f"{path}: {key!r} applies to glTF animations; a {fmt.name} file holds one clip"
            )
        options[key] = value
    arrays = registry.load("motion", path, scale=s, **options)
    return Motion.from_arrays(arrays, source=str(Path(path)))


def save_motion(motion: Motion, path: str | os.PathLike[str], scale: float | str = 1.0) -> None:
    """Write a clip atomically: ``.bvh`` or key-frame ``.json``. Lengths are divided by
    ``scale`` (so ``scale`` undoes the one given to :func:`load_motion`)."""
    registry.save("motion", path, motion, scale=resolve_scale(scale))
