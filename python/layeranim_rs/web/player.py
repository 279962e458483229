"""Frames of a clip for the viewer, computed on demand by the core and packed as
binary arrays: the server deforms, the browser draws.

A *frame record* is little-endian float32: the skeleton's world joint positions
``(joints, 3)``, then the vertices ``(n, 3)`` of each moving layer, in the order of
:attr:`Player.moving`. A chunk (``GET api/frames?from=a&count=k&step=s``) is the
records of frames ``a, a+s, …`` back to back, nothing else: the page knows the
layout from ``api/scene``.

Memory: nothing is kept per frame. A chunk is computed into one buffer of at most
:data:`CHUNK_BYTES` (or one frame, when a frame alone is larger), written to the
socket and dropped, and at most :data:`CONCURRENT_CHUNKS` chunks are computed at
once; so the frames in memory never exceed
``CONCURRENT_CHUNKS · max(CHUNK_BYTES, bytes_per_frame)`` whatever the clip's
length. What grows with the clip is only the clip itself (its rotations,
``frames · joints · 32`` bytes, plus root translations), which the caller loaded.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

F32 = npt.NDArray[np.float32]

#: upper bound of one chunk's frame buffer (bytes); a chunk holds at least one frame
CHUNK_BYTES = 8 << 20
#: chunks computed at the same time (the rest wait): bounds the frame memory
CONCURRENT_CHUNKS = 2
#: frames of the clip sampled to find the box the animation moves through
BOUND_SAMPLES = 32


@dataclass(frozen=True)
class MovingLayer:
    """A layer whose vertices change per frame: ``name``, ``n_vertices`` and
    ``into(frames, out)``, which writes the layer's vertices of the frame numbers
    ``frames`` into ``out`` ``(len(frames), n, 3)`` float32 views; it may read the
    rows already written for earlier layers of the same frame (``earlier``)."""

    name: str
    n_vertices: int
    into: Callable[[int, F32, dict[str, F32]], None]


class Player:
    """A clip's frames on demand: the skeleton (``names``, ``parents``), ``fps``,
    ``n_frames``, the moving layers, and :meth:`chunk`."""

    def __init__(
        self,
        names: Sequence[str],
        parents: Sequence[int],
        fps: float,
        n_frames: int,
        joints: Callable[[npt.NDArray[np.int64]], npt.NDArray[Any]],
        moving: Sequence[MovingLayer] = (),
        rest_root: Sequence[float] | None = None,
    ) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number; got {fps!r}")
        if n_frames < 1:
            raise ValueError("a clip needs at least one frame")
        if len(names) != len(parents):
            raise ValueError(f"{len(names)} joint names but {len(parents)} parents")
        self.names = [str(n) for n in names]
        self.parents = [int(p) for p in parents]
        self.fps = float(fps)
        self.n_frames = int(n_frames)
        self._joints = joints
        self.moving = list(moving)
        # where the root is in the meshes' rest shape (the page's camera follows the
        # root's move away from it); default: the root at frame 0
        if rest_root is None:
            rest_root = self.joints(np.zeros(1, np.int64))[0, self.parents.index(-1)]
        self.rest_root = [float(x) for x in rest_root]
        self._slots = threading.BoundedSemaphore(CONCURRENT_CHUNKS)

    # ------------------------------------------------------------ layout

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def floats_per_frame(self) -> int:
        return 3 * (self.n_joints + sum(m.n_vertices for m in self.moving))

    @property
    def bytes_per_frame(self) -> int:
        return 4 * self.floats_per_frame

    @property
    def max_chunk_frames(self) -> int:
        """Frames one chunk may hold (at least one)."""
        return max(1, CHUNK_BYTES // self.bytes_per_frame)

    @property
    def memory_bound(self) -> int:
        """Bytes of frame data the server may hold at once, for any clip length."""
        return CONCURRENT_CHUNKS * max(CHUNK_BYTES, self.bytes_per_frame)

    def layout(self) -> dict[str, Any]:
        """The frame record's layout, for the page (``api/scene``)."""
        return {
            "joints": self.n_joints,
            "moving": [{"name": m.name, "vertices": m.n_vertices} for m in self.moving],
            "floats_per_frame": self.floats_per_frame,
            "max_chunk_frames": self.max_chunk_frames,
        }

    # ------------------------------------------------------------ frames

    def frame_numbers(self, start: int, count: int, step: int = 1) -> npt.NDArray[np.int64]:
        """The frames a chunk request names, checked: ``start`` in the clip, ``count``
        ≥ 1 (cut at the clip's end and at :attr:`max_chunk_frames`), ``step`` ≥ 1."""
        if not 0 <= start < self.n_frames:
            raise ValueError(f"frame {start} is not in the clip (0..{self.n_frames - 1})")
        if count < 1 or step < 1:
            raise ValueError("count and step must be at least 1")
        count = min(count, self.max_chunk_frames)
        return np.arange(start, min(self.n_frames, start + count * step), step, dtype=np.int64)

    def joints(self, frames: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        """World joint positions ``(len(frames), joints, 3)``."""
        return np.asarray(self._joints(frames), dtype=np.float64).reshape(len(frames), -1, 3)

    def chunk(self, start: int, count: int, step: int = 1) -> tuple[F32, int]:
        """``(buffer, frames)``: the records of ``frames`` frames from ``start`` by
        ``step``, as one flat float32 array (see the module docs). Blocks while
        :data:`CONCURRENT_CHUNKS` other chunks are being computed; call
        :meth:`release` when the buffer has been sent."""
        frames = self.frame_numbers(start, count, step)
        self._slots.acquire()
        try:
            out = np.empty(len(frames) * self.floats_per_frame, dtype=np.float32)
            rec = out.reshape(len(frames), self.floats_per_frame)
            j3 = 3 * self.n_joints
            rec[:, :j3] = self.joints(frames).reshape(len(frames), j3)
            for k, f in enumerate(frames):
                o = j3
                done: dict[str, F32] = {}
                for m in self.moving:
                    view = rec[k, o : o + 3 * m.n_vertices].reshape(m.n_vertices, 3)
                    m.into(int(f), view, done)
                    done[m.name] = view
                    o += 3 * m.n_vertices
        except BaseException:
            self._slots.release()
            raise
        return out, len(frames)

    def release(self) -> None:
        """Free the slot taken by :meth:`chunk`."""
        self._slots.release()

    def bounds(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """The box the joints and moving layers pass through, from
        :data:`BOUND_SAMPLES` frames spread over the clip."""
        frames = np.unique(
            np.linspace(0, self.n_frames - 1, BOUND_SAMPLES).round().astype(np.int64)
        )
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        for f in frames:
            buf, _ = self.chunk(int(f), 1)
            self.release()
            p = buf.reshape(-1, 3)
            lo, hi = np.minimum(lo, p.min(axis=0)), np.maximum(hi, p.max(axis=0))
        return lo, hi


# ------------------------------------------------------------ constructors


def _fk_joints(motion: Any) -> Callable[[npt.NDArray[np.int64]], npt.NDArray[Any]]:
    """World joint positions of some frames of ``motion`` by forward kinematics of
    those frames only (nothing per frame is kept)."""
    sk = motion.skeleton
    rot, root, local = motion.local_rotations, motion.root_translations, motion.local_translations

    def joints(frames: npt.NDArray[np.int64]) -> npt.NDArray[Any]:
        lt = None if local is None else np.ascontiguousarray(local[frames])
        pos, _ = sk.fk_clip(
            np.ascontiguousarray(rot[frames]), np.ascontiguousarray(root[frames]), lt
        )
        return pos

    return joints


def from_motion(motion: Any) -> Player:
    """The skeleton of a :class:`layeranim_rs.motion.Motion` alone (the meshes stay
    still): joint positions by forward kinematics, chunk by chunk."""
    sk = motion.skeleton
    return Player(list(sk.names), list(sk.parents), motion.fps, motion.frames, _fk_joints(motion))


def from_model(model: Any, motion: Any) -> Player:
    """The layered model (:class:`layeranim_rs.pipeline.layered.LayeredModel`) played by
    ``motion`` (on the model's skeleton: see ``LayeredModel.prepare_motion``): the
    skeleton by forward kinematics, the control model by its deformer, the high-res
    mesh by the surface binding from the control vertices of the same frame."""
    sk = model.skeleton
    if list(motion.skeleton.names) != list(sk.names):
        raise ValueError("the motion is not on the model's skeleton (retarget it first)")
    deformer = model.control_deformer()
    binding = model.surface_binding

    def control(f: int, out: F32, _done: dict[str, F32]) -> None:
        deformer.deform_into(motion.pose(f), out)

    def highres(f: int, out: F32, done: dict[str, F32]) -> None:
        binding.deform_into(done["control"], out)

    return Player(
        list(sk.names),
        list(sk.parents),
        motion.fps,
        motion.frames,
        _fk_joints(motion),
        [
            MovingLayer("control", model.control.n_vertices, control),
            MovingLayer("high-res", model.highres.n_vertices, highres),
        ],
        rest_root=sk.rest_positions()[sk.root],
    )


def from_positions(
    names: Sequence[str],
    parents: Sequence[int],
    fps: float,
    positions: npt.ArrayLike,
    animate: dict[str, tuple[int, Callable[[int], npt.ArrayLike]]] | None = None,
) -> Player:
    """A clip given as world joint positions ``(frames, joints, 3)``; ``animate``:
    layer name → ``(n_vertices, function(frame) → (n, 3))`` for layers that move."""
    pos = np.ascontiguousarray(np.asarray(positions, dtype=np.float32))
    if pos.ndim != 3 or pos.shape[1:] != (len(names), 3):
        raise ValueError(f"positions must be (frames, {len(names)}, 3); got {pos.shape}")
    if not np.isfinite(pos).all():
        raise ValueError("joint positions must be finite")

    def moving(name: str, n: int, fn: Callable[[int], npt.ArrayLike]) -> MovingLayer:
        def into(f: int, out: F32, _done: dict[str, F32]) -> None:
            out[...] = np.asarray(fn(f), dtype=np.float32).reshape(n, 3)

        return MovingLayer(name, n, into)

    return Player(
        names,
        parents,
        fps,
        len(pos),
        lambda frames: pos[frames],
        [moving(k, n, fn) for k, (n, fn) in (animate or {}).items()],
    )


#: colour of the high-res faces with a vertex bound by the Euclidean fallback
FALLBACK_RGB = (225, 40, 40)
#: colour of the other faces in that picture
PLAIN_RGB = (200, 202, 210)


def paper_colorings(model: Any) -> dict[str, dict[str, npt.NDArray[np.uint8]]]:
    """The paper's diagnostic figures of a layered model as per-face RGB, layer →
    kind: ``high-res/fig9`` (fig. 9: each face in the colour of the control triangle
    its vertices map to, black where they map to different ones —
    ``SurfaceBinding.face_colours``, the picture ``layeranim map`` writes),
    ``high-res/fallback`` (faces with a vertex outside every normal volume, bound by
    the Euclidean fallback, in red), ``control/segments`` (the control model by the
    skeleton segment of its vertices — :func:`layeranim_rs.render.segment_colors`)."""
    from layeranim_rs.render import segment_colors

    hr, sb = model.highres, model.surface_binding
    fallback = np.zeros(hr.n_vertices, dtype=bool)
    fallback[np.asarray(sb.fallback_vertices, dtype=np.int64)] = True
    marked = np.asarray(fallback[np.asarray(hr.faces, dtype=np.int64)].any(axis=1))
    fb = np.where(
        marked[:, None], np.array(FALLBACK_RGB, np.uint8), np.array(PLAIN_RGB, np.uint8)
    ).astype(np.uint8)
    return {
        "high-res": {"fig9": np.asarray(sb.face_colours(hr), dtype=np.uint8), "fallback": fb},
        "control": {
            "segments": segment_colors(model.control, model.skeleton_binding.segments),
        },
    }
