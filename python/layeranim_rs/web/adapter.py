"""The simple JSON forms the pages exchange, and the adapters to them.

Skeleton (world rest positions)::

    {"names": ["root", "spine", ...], "parents": [-1, 0, ...],
     "positions": [[x, y, z], ...]}

Motion (world joint positions per frame)::

    {"fps": 30.0, "names": [...], "parents": [...],
     "frames": [[[x, y, z], ...], ...]}

``skeleton_to_simple`` accepts this dict or any object with ``names``/``parents`` and
``positions`` (or ``rest_positions()``), so the project's ``Skeleton`` plugs in
without changing the pages.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from layeranim_rs.io.atomic import write_bytes

SimpleSkeleton = dict[str, Any]
SimpleMotion = dict[str, Any]


def _value(obj: Any, name: str) -> Any:
    v = getattr(obj, name)
    return v() if callable(v) else v


def validate_skeleton(d: Any, where: str = "skeleton") -> SimpleSkeleton:
    """Check a simple skeleton dict; return a clean copy. Errors name the field/row."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a JSON object with names, parents, positions")
    for key in ("names", "parents", "positions"):
        if key not in d:
            raise ValueError(f"{where}: missing {key!r}")
    names, parents, positions = d["names"], d["parents"], d["positions"]
    if not (isinstance(names, list) and isinstance(parents, list) and isinstance(positions, list)):
        raise ValueError(f"{where}: names, parents and positions must be lists")
    n = len(names)
    if len(parents) != n or len(positions) != n:
        raise ValueError(
            f"{where}: {n} names, {len(parents)} parents, {len(positions)} positions; "
            "all three must have one entry per joint"
        )
    clean_pos = []
    for i in range(n):
        if not isinstance(names[i], str) or not names[i]:
            raise ValueError(f"{where}: names[{i}] must be a non-empty string")
        p = parents[i]
        if not isinstance(p, int) or isinstance(p, bool) or not -1 <= p < i:
            raise ValueError(
                f"{where}: parents[{i}] = {p!r}; must be -1 (root) or the index of an "
                f"earlier joint (0..{i - 1}), so joints are in hierarchy order"
            )
        q = positions[i]
        if (
            not isinstance(q, list)
            or len(q) != 3
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in q)
            or not all(math.isfinite(x) for x in q)
        ):
            raise ValueError(f"{where}: positions[{i}] must be three finite numbers; got {q!r}")
        clean_pos.append([float(x) for x in q])
    if len(set(names)) != n:
        raise ValueError(f"{where}: joint names must be unique")
    return {"names": list(names), "parents": list(parents), "positions": clean_pos}


def skeleton_to_simple(skeleton: Any) -> SimpleSkeleton:
    """The simple dict of a skeleton (dict or object with names/parents/positions)."""
    if isinstance(skeleton, dict):
        return validate_skeleton(skeleton)
    pos = None
    for attr in ("positions", "rest_positions", "world_positions"):
        if hasattr(skeleton, attr):
            pos = _value(skeleton, attr)
            break
    if pos is None:
        raise TypeError(f"cannot read joint positions from {type(skeleton).__name__}")
    d = {
        "names": [str(x) for x in _value(skeleton, "names")],
        "parents": [int(x) for x in _value(skeleton, "parents")],
        "positions": [[float(c) for c in row] for row in pos],
    }
    return validate_skeleton(d)


def load_skeleton(path: str | os.PathLike[str]) -> SimpleSkeleton:
    """Read a simple skeleton JSON file."""
    p = Path(path)
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise ValueError(f"{p}:{e.lineno}: not JSON ({e.msg})") from None
    return validate_skeleton(d, str(p))


def save_skeleton(skeleton: Any, path: str | os.PathLike[str]) -> SimpleSkeleton:
    """Write a skeleton as simple JSON, atomically; returns what was written."""
    d = skeleton_to_simple(skeleton)
    write_bytes(path, (json.dumps(d, indent=1) + "\n").encode("utf-8"))
    return d


def validate_motion(d: Any, where: str = "motion") -> SimpleMotion:
    """Check a simple motion dict (see the module docs)."""
    if not isinstance(d, dict) or "frames" not in d:
        raise ValueError(f"{where}: expected a JSON object with fps, parents and frames")
    fps = d.get("fps", 30.0)
    if not isinstance(fps, int | float) or not math.isfinite(fps) or fps <= 0:
        raise ValueError(f"{where}: fps must be a positive number; got {fps!r}")
    frames = d["frames"]
    if not isinstance(frames, list) or not frames:
        raise ValueError(f"{where}: frames must be a non-empty list")
    k = len(frames[0])
    parents = d.get("parents", [-1, *list(range(k - 1))])
    names = d.get("names", [f"joint{i}" for i in range(k)])
    skel = validate_skeleton(
        {"names": names, "parents": parents, "positions": frames[0]}, f"{where} frame 0"
    )
    out = []
    for i, f in enumerate(frames):
        if not isinstance(f, list) or len(f) != k:
            raise ValueError(f"{where}: frames[{i}] must hold {k} joint positions")
        out.append(
            validate_skeleton(
                {"names": names, "parents": parents, "positions": f}, f"{where} frame {i}"
            )["positions"]
        )
    return {"fps": float(fps), "names": skel["names"], "parents": skel["parents"], "frames": out}


def load_motion(path: str | os.PathLike[str]) -> SimpleMotion:
    """Read a simple motion JSON file (joint world positions per frame)."""
    p = Path(path)
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise ValueError(f"{p}:{e.lineno}: not JSON ({e.msg})") from None
    return validate_motion(d, str(p))


# ------------------------------------------------------------- the project's types


def _rotate(q: Any, v: Any) -> Any:
    """Rotate vectors ``v (…, 3)`` by unit quaternions ``q (…, 4)`` (x, y, z, w)."""
    import numpy as np

    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def simple_to_skeleton(simple: SimpleSkeleton, like: Any = None) -> Any:
    """A :class:`layeranim_rs.Skeleton` whose rest joints sit at the simple skeleton's
    world positions. The rest rotations are those of ``like`` (a Skeleton with the
    same joints; identity when None), and the offsets are expressed in each parent's
    rest frame, so the rest pose of the result has exactly these world positions."""
    import numpy as np

    from layeranim_rs._core import Pose, Skeleton

    d = validate_skeleton(simple)
    p = np.asarray(d["positions"], dtype=np.float64)
    n = len(p)
    if like is not None:
        if list(like.names) != d["names"] or list(like.parents) != d["parents"]:
            raise ValueError("the skeleton's joints differ from the one it replaces")
        rots = np.asarray(like.rest_rotations, dtype=np.float64)
        _, world = like.fk(Pose.rest(like))
        world = np.asarray(world, dtype=np.float64)
    else:
        rots = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        world = rots
    off = p.copy()
    for i, q in enumerate(d["parents"]):
        if q >= 0:
            inv = world[q] * np.array([-1.0, -1.0, -1.0, 1.0])
            off[i] = _rotate(inv, p[i] - p[q])
    return Skeleton(d["names"], d["parents"], np.ascontiguousarray(off), np.ascontiguousarray(rots))


def read_skeleton(path: str | os.PathLike[str]) -> tuple[SimpleSkeleton, Any]:
    """Any skeleton file → (simple form, the project's Skeleton or None).

    ``.json`` files in the simple form are read as such; every other file (the
    layeranim skeleton JSON, BVH, glTF, MakeHuman) through ``layeranim_rs.io``."""
    p = Path(path)
    if p.suffix.lower() == ".json":
        try:
            d = json.loads(p.read_text(encoding="utf-8"))
        except json.JSONDecodeError as e:
            raise ValueError(f"{p}:{e.lineno}: not JSON ({e.msg})") from None
        if isinstance(d, dict) and "positions" in d:
            return validate_skeleton(d, str(p)), None
    from layeranim_rs.io import load_skeleton as load_project_skeleton

    sk = load_project_skeleton(p)
    return skeleton_to_simple(sk), sk


def write_skeleton(
    simple: SimpleSkeleton, path: str | os.PathLike[str], like: Any = None
) -> SimpleSkeleton:
    """Write the skeleton in the project's format chosen by suffix (``.json`` =
    layeranim skeleton JSON, ``.bvh``), atomically; returns the simple form."""
    from layeranim_rs.io import save_skeleton as save_project_skeleton

    d = validate_skeleton(simple)
    save_project_skeleton(simple_to_skeleton(d, like), path)
    return d


def motion_to_simple(motion: Any) -> SimpleMotion:
    """The simple form of a :class:`layeranim_rs.motion.Motion` (or a simple dict)."""
    if isinstance(motion, dict):
        return validate_motion(motion)
    sk = motion.skeleton
    return validate_motion(
        {
            "fps": float(motion.fps),
            "names": list(sk.names),
            "parents": list(sk.parents),
            "frames": motion.joint_positions().tolist(),
        }
    )


def read_motion(
    path: str | os.PathLike[str], scale: float | str = 1.0, animation: int | str | None = None
) -> SimpleMotion:
    """Any motion file → simple form: a simple-form ``.json``, else BVH, key-frame
    JSON or a glTF animation (``animation``) through ``layeranim_rs.motion.load_motion``
    (``scale``: number or unit)."""
    p = Path(path)
    if p.suffix.lower() == ".json":
        try:
            d = json.loads(p.read_text(encoding="utf-8"))
        except json.JSONDecodeError as e:
            raise ValueError(f"{p}:{e.lineno}: not JSON ({e.msg})") from None
        if isinstance(d, dict) and isinstance(d.get("frames"), list) and "format" not in d:
            if animation is not None:
                raise ValueError(f"{p}: a joint-positions file holds one clip, no animations")
            return validate_motion(d, str(p))
    from layeranim_rs.motion import load_motion as load_project_motion

    return motion_to_simple(load_project_motion(p, scale=scale, animation=animation))
