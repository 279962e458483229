"""Key-frame JSON: per-joint rotation tracks and a root translation track at given
times, interpolated (slerp / linear) and resampled to a frame rate (``docs/skeleton.md``).

```json
{"format": "layeranim.keyframes", "version": 1, "fps": 30,
 "skeleton": {...skeleton JSON...} or "skeleton": "rig.json" (path relative to this file),
 "root": {"times": [0, 1], "translations": [[0, 0.9, 0], [0.5, 0.9, 0]]},
 "tracks": {"LeftArm": {"times": [0, 0.5, 1], "rotations": [[x, y, z, w], ...]},
            "Head": {"times": [0, 1], "euler": [[0, 10, 0], [0, -10, 0]], "order": "ZYX"}},
 "translations": {"Hips": {"times": [...], "values": [[x, y, z], ...]}}}
```

Joints without a track keep their rest rotation; the root without a track stays at its
rest offset. The clip runs from t = 0 to the last key time.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from layeranim_rs._core import (
    InvalidInputError,
    Skeleton,
    euler_to_quat,
    sample_rotation_track,
    sample_vector_track,
)
from layeranim_rs.io import skeleton_json
from layeranim_rs.io.atomic import write_bytes
from layeranim_rs.io.jsonutil import fail, finite_number, load_json, numbers

FORMAT = "layeranim.keyframes"
VERSION = 1

# The clip is resampled to ``fps`` at load; its span × fps is checked against these
# before anything is allocated (``"fps": 1e9`` once asked for 23 GB). A million
# frames is over two hours at 120 fps; raise them (module attributes) for more.
MAX_FRAMES = 1_000_000
MAX_JOINT_FRAMES = 60_000_000  # frames × joints: 4 float64 each, 1.9 GB of rotations


def _times(p: Path, text: str, track: Any, what: str) -> list[float]:
    if not isinstance(track, dict) or "times" not in track:
        raise fail(p, text, what, f"track {what!r} must be an object with 'times'")
    t = numbers(
        p,
        text,
        [[v] for v in track["times"]] if isinstance(track["times"], list) else track["times"],
        1,
        f"{what} times",
        what,
    )
    return [r[0] for r in t]


def load(path: str | os.PathLike[str], scale: float = 1.0) -> dict[str, Any]:
    """Read a key-frame JSON file into the arrays of a
    :class:`~layeranim_rs.motion.Motion` (the keys of :func:`layeranim_rs.io.bvh.read`)."""
    from layeranim_rs.io.registry import load_skeleton

    p = Path(path)
    obj, text = load_json(p)
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise fail(
            p,
            text,
            obj.get("format") if isinstance(obj, dict) else "{",
            f"format must be {FORMAT!r}",
        )
    ver = obj.get("version")
    if not isinstance(ver, int) or not 1 <= ver <= VERSION:
        raise fail(p, text, ver, f"unsupported key-frame version {ver!r} (this reads 1)")
    fps = finite_number(obj.get("fps", 30))
    if fps is None or not fps > 0:
        raise fail(
            p, text, obj.get("fps"), f"fps must be a positive number, got {obj.get('fps')!r}"
        )
    sk = obj.get("skeleton")
    if isinstance(sk, str):
        skel = load_skeleton(p.parent / sk, scale=scale)
    elif isinstance(sk, dict):
        skel = skeleton_json.from_object(sk, p, text, scale)
    else:
        raise fail(p, text, "skeleton", "'skeleton' must be a skeleton object or a file name")
    names = skel.names
    index = {n: i for i, n in enumerate(names)}
    tracks = obj.get("tracks", {})
    if not isinstance(tracks, dict):
        raise fail(p, text, "tracks", "'tracks' must be an object {joint: track}")
    root = obj.get("root")
    end = 0.0
    parsed: dict[int, tuple[list[float], np.ndarray]] = {}
    for name, tr in tracks.items():
        if name not in index:
            raise fail(p, text, name, f"track for unknown joint {name!r}")
        t = _times(p, text, tr, name)
        if "rotations" in tr:
            q = np.array(numbers(p, text, tr["rotations"], 4, f"{name} rotations", name))
        elif "euler" in tr:
            order = tr.get("order", "ZYX")
            e = np.array(numbers(p, text, tr["euler"], 3, f"{name} euler", name))
            try:
                q = euler_to_quat(np.ascontiguousarray(e), str(order))
            except InvalidInputError as err:
                raise fail(p, text, order, str(err)) from None
        else:
            raise fail(p, text, name, f"track {name!r} needs 'rotations' or 'euler'")
        if len(t) != len(q):
            raise fail(p, text, name, f"track {name!r}: {len(t)} times but {len(q)} keys")
        parsed[index[name]] = (t, q)
        end = max(end, t[-1] if t else 0.0)
    root_track = None
    if root is not None:
        t = _times(p, text, root, "root")
        v = np.array(numbers(p, text, root.get("translations"), 3, "root translations", "root"))
        if len(t) != len(v):
            raise fail(p, text, "root", f"root: {len(t)} times but {len(v)} translations")
        root_track = (t, v * scale)
        end = max(end, t[-1] if t else 0.0)
    trans = obj.get("translations", {})
    if not isinstance(trans, dict):
        raise fail(p, text, "translations", "'translations' must be an object {joint: track}")
    ptrans: dict[int, tuple[list[float], np.ndarray]] = {}
    for name, tr in trans.items():
        if name not in index:
            raise fail(p, text, name, f"translation track for unknown joint {name!r}")
        t = _times(p, text, tr, name)
        v = np.array(numbers(p, text, tr.get("values"), 3, f"{name} values", name))
        ptrans[index[name]] = (t, v * scale)
        end = max(end, t[-1] if t else 0.0)
    span = end * fps
    if not span < MAX_FRAMES or not span * max(len(names), 1) < MAX_JOINT_FRAMES:
        raise fail(
            p,
            text,
            obj.get("fps"),
            f"{end:g} s at {fps:g} fps is {span:.4g} frames × {len(names)} joints, more than "
            f"the limits MAX_FRAMES = {MAX_FRAMES:,} / MAX_JOINT_FRAMES = {MAX_JOINT_FRAMES:,} "
            "(layeranim_rs.io.keyframes; raise them for longer clips)",
        )
    n = int(np.floor(span + 1e-9)) + 1
    at = (np.arange(n) / fps).tolist()
    rot = np.repeat(skel.rest_rotations[None], n, axis=0)
    try:
        for j, (t, q) in parsed.items():
            rot[:, j] = sample_rotation_track(t, np.ascontiguousarray(q), at)
        rt = np.repeat(skel.rest_offsets[skel.root][None], n, axis=0)
        if root_track is not None:
            rt = sample_vector_track(root_track[0], np.ascontiguousarray(root_track[1]), at)
        lt = None
        if ptrans:
            lt = np.repeat(skel.rest_offsets[None], n, axis=0)
            for j, (t, v) in ptrans.items():
                lt[:, j] = sample_vector_track(t, np.ascontiguousarray(v), at)
    except InvalidInputError as err:
        raise fail(p, text, "times", str(err)) from None
    return {
        "skeleton": skel,
        "frame_time": 1.0 / fps,
        "local_rotations": rot,
        "root_translations": rt,
        "local_translations": lt,
    }


def to_object(motion: Any, scale: float = 1.0) -> dict[str, Any]:
    """Every frame as a key (lossless). ``motion``: a :class:`~layeranim_rs.motion.Motion`
    or anything with its ``skeleton``, ``frame_time``, ``local_rotations``,
    ``root_translations`` and ``local_translations``."""
    skel: Skeleton = motion.skeleton
    times = [i * motion.frame_time for i in range(len(motion.local_rotations))]
    obj: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "fps": 1.0 / motion.frame_time,
        "skeleton": skeleton_json.to_object(skel, scale=scale),
        "root": {"times": times, "translations": (motion.root_translations / scale).tolist()},
        "tracks": {
            name: {"times": times, "rotations": motion.local_rotations[:, j].tolist()}
            for j, name in enumerate(skel.names)
        },
    }
    if motion.local_translations is not None:
        obj["translations"] = {
            name: {"times": times, "values": (motion.local_translations[:, j] / scale).tolist()}
            for j, name in enumerate(skel.names)
            if j != skel.root
        }
    return obj


def save(motion: Any, path: str | os.PathLike[str], scale: float = 1.0) -> None:
    """Write a key-frame JSON file atomically (every frame a key)."""
    write_bytes(path, (json.dumps(to_object(motion, scale)) + "\n").encode())
