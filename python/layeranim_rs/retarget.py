"""Retargeting a clip onto another skeleton (SPEC §8).

Joints are matched by meaning: :func:`layeranim_rs.humanoid.humanoid_map` finds the
VRM humanoid bones (hips, spine, head, the limbs) of both skeletons from hierarchy and
geometry, names only checked against it, so any naming (or none) maps. A clip whose
skeleton lacks a required bone is refused, naming the bones. Or give a joint map (a
dict or a JSON file, see :func:`load_map`). Skeletons that are not humanoid (the
quadruped and chain library models) are matched by shared joint names through the
built-in namings below. The rotation transfer (rest-pose differences handled by
aligning rest bone directions) runs in the Rust core; root motion is scaled by the
ratio of leg lengths.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from layeranim_rs import humanoid
from layeranim_rs._core import FormatError, Pose, Skeleton, retarget_clip, two_bone_ik
from layeranim_rs.humanoid import MappingError
from layeranim_rs.io.jsonutil import fail, load_json
from layeranim_rs.motion import Motion

_SIDED = {
    "shoulder": {
        "cmu": "LeftShoulder",
        "bandai": "Shoulder_L",
        "makehuman": "clavicle.L",
        "mixamo": "LeftShoulder",
        "vrm": "leftShoulder",
        "rigify": "shoulder.L",
    },
    "upper_arm": {
        "cmu": "LeftArm",
        "bandai": "UpperArm_L",
        "makehuman": "upperarm01.L",
        "mixamo": "LeftArm",
        "vrm": "leftUpperArm",
        "rigify": "upper_arm.L",
    },
    "forearm": {
        "cmu": "LeftForeArm",
        "bandai": "LowerArm_L",
        "makehuman": "lowerarm01.L",
        "mixamo": "LeftForeArm",
        "vrm": "leftLowerArm",
        "rigify": "forearm.L",
    },
    "hand": {
        "cmu": "LeftHand",
        "bandai": "Hand_L",
        "makehuman": "wrist.L",
        "mixamo": "LeftHand",
        "vrm": "leftHand",
        "rigify": "hand.L",
    },
    "upper_leg": {
        "cmu": "LeftUpLeg",
        "bandai": "UpperLeg_L",
        "makehuman": "upperleg01.L",
        "mixamo": "LeftUpLeg",
        "vrm": "leftUpperLeg",
        "rigify": "thigh.L",
    },
    "lower_leg": {
        "cmu": "LeftLeg",
        "bandai": "LowerLeg_L",
        "makehuman": "lowerleg01.L",
        "mixamo": "LeftLeg",
        "vrm": "leftLowerLeg",
        "rigify": "shin.L",
    },
    "foot": {
        "cmu": "LeftFoot",
        "bandai": "Foot_L",
        "makehuman": "foot.L",
        "mixamo": "LeftFoot",
        "vrm": "leftFoot",
        "rigify": "foot.L",
    },
    "toe": {
        "cmu": "LeftToeBase",
        "bandai": "Toes_L",
        "mixamo": "LeftToeBase",
        "vrm": "leftToes",
        "rigify": "toe.L",
    },
}
_CENTRE = {
    "hips": {
        "cmu": "Hips",
        "bandai": "Hips",
        "makehuman": "root",
        "mixamo": "Hips",
        "vrm": "hips",
        "rigify": "hips",
    },
    "spine": {
        "cmu": "LowerBack",
        "bandai": "Spine",
        "makehuman": "spine05",
        "mixamo": "Spine",
        "vrm": "spine",
        "rigify": "spine",
    },
    "chest": {
        "cmu": "Spine",
        "bandai": "Chest",
        "makehuman": "spine03",
        "mixamo": "Spine1",
        "vrm": "chest",
        "rigify": "chest",
    },
    "upper_chest": {
        "cmu": "Spine1",
        "makehuman": "spine01",
        "mixamo": "Spine2",
        "vrm": "upperChest",
        "rigify": "upper_chest",
    },
    "neck": {
        "cmu": "Neck",
        "bandai": "Neck",
        "makehuman": "neck01",
        "mixamo": "Neck",
        "vrm": "neck",
        "rigify": "neck",
    },
    "head": {
        "cmu": "Head",
        "bandai": "Head",
        "makehuman": "head",
        "mixamo": "Head",
        "vrm": "head",
        "rigify": "head",
    },
}


def _right(name: str) -> str:
    for a, b in (("Left", "Right"), ("left", "right"), ("_L", "_R"), (".L", ".R")):
        if a in name:
            return name.replace(a, b)
    raise AssertionError(name)


def _build() -> dict[str, dict[str, str]]:
    table: dict[str, dict[str, str]] = {}
    for canon, names in _CENTRE.items():
        for conv, n in names.items():
            table.setdefault(conv, {})[canon] = n
    for part, names in _SIDED.items():
        for conv, n in names.items():
            table.setdefault(conv, {})[f"left_{part}"] = n
            table[conv][f"right_{part}"] = _right(n)
    return table


#: Built-in namings: convention → {canonical part → joint name}.
NAMINGS: dict[str, dict[str, str]] = _build()
#: The canonical body parts, in hierarchy-friendly order.
PARTS: list[str] = list(_CENTRE) + [f"{s}_{p}" for p in _SIDED for s in ("left", "right")]


def normalise(name: str) -> str:
    """Compare names without case, namespace prefixes (``mixamorig:``) or separators."""
    name = name.rsplit(":", 1)[-1]
    name = re.sub(r"^mixamorig_?", "", name, flags=re.I)
    return re.sub(r"[\s_.\-]", "", name).lower()


def canonical_joints(skeleton: Skeleton) -> tuple[str | None, dict[str, int]]:
    """(detected naming, {canonical part: joint index}) for a skeleton."""
    by_norm: dict[str, int] = {}
    for i, n in enumerate(skeleton.names):
        by_norm.setdefault(normalise(n), i)
    best, best_hits = None, 0
    for conv, table in NAMINGS.items():
        hits = sum(normalise(n) in by_norm for n in table.values())
        if hits > best_hits:
            best, best_hits = conv, hits
    found: dict[str, int] = {}
    order = [best] + [c for c in NAMINGS if c != best] if best else list(NAMINGS)
    for part in PARTS:
        for conv in order:
            assert conv is not None
            n = NAMINGS[conv].get(part)
            if n is not None and normalise(n) in by_norm:
                found[part] = by_norm[normalise(n)]
                break
    return best, found


def name_map(source: Skeleton, target: Skeleton) -> dict[str, str]:
    """{target joint: source joint} through the built-in namings' parts both skeletons
    have, plus every other joint whose (normalised) name both share (for skeletons
    that are not humanoid: the quadruped and chain library models)."""
    _, s = canonical_joints(source)
    _, t = canonical_joints(target)
    m = {target.names[t[p]]: source.names[s[p]] for p in PARTS if p in s and p in t}
    used = set(m.values())
    by_norm = {normalise(n): n for n in source.names}
    for n in target.names:
        k = by_norm.get(normalise(n))
        if n not in m and k is not None and k not in used:
            m[n] = k
            used.add(k)
    return m


MAP_HELP = (
    "give a map with --map FILE: JSON {canonical bone: joint of the clip} "
    '(e.g. {"leftHand": "LWrist"}, canonical = VRM humanoid names, see '
    "`layeranim motion map CLIP`) or {target joint: source joint}"
)


def _refuse(what: str, skeleton: Skeleton, idx: dict[str, int], problems: list[str]) -> None:
    miss = humanoid.missing(idx)
    why = f" ({'; '.join(problems)})" if problems else ""
    raise MappingError(
        f"{what} ({skeleton.n_joints} joints) has no joint for the required humanoid "
        f"bone{'s' if len(miss) > 1 else ''} {', '.join(miss)}{why}; {MAP_HELP}"
    )


def auto_map(source: Skeleton | Motion, target: Skeleton) -> dict[str, str]:
    """{target joint: source joint}: the humanoid bones of both (found by
    :func:`layeranim_rs.humanoid.humanoid_map`), plus joints outside them (fingers…)
    that share a name and whose parents are mapped onto each other. When the target
    is not a humanoid figure, by shared names (:func:`name_map`). Raises
    :class:`~layeranim_rs.humanoid.MappingError` naming the required bones the
    source lacks when the target is humanoid."""
    src_sk = source.skeleton if isinstance(source, Motion) else source
    _, tidx, _ = humanoid.resolve(target)
    if humanoid.missing(tidx):
        return name_map(src_sk, target)
    _, sidx, problems = humanoid.resolve(source)
    if humanoid.missing(sidx):
        _refuse("the clip's skeleton", src_sk, sidx, problems)
    return _bone_pairs(src_sk, sidx, target, tidx)


def _bone_pairs(
    source: Skeleton, sidx: dict[str, int], target: Skeleton, tidx: dict[str, int]
) -> dict[str, str]:
    pairs = {tidx[b]: sidx[b] for b in humanoid.BONES if b in sidx and b in tidx}
    # the single leaf under a mapped joint (an end site: the head's top, a toe tip)
    # gives that last bone its direction: mapped by structure, whatever its name
    for t, s in list(pairs.items()):
        tk, sk = target.children(t), source.children(s)
        leaves = len(tk) == 1 and len(sk) == 1 and not target.children(tk[0])
        free = leaves and tk[0] not in pairs and sk[0] not in pairs.values()
        if free and not source.children(sk[0]):
            pairs[tk[0]] = sk[0]
    m = {target.names[t]: source.names[s] for t, s in pairs.items()}
    used = set(m.values())
    by_name = {normalise(n): i for i, n in enumerate(source.names)}
    for t in target.order():
        n = target.names[t]
        k = by_name.get(normalise(n))
        tp = target.parents[t]
        if n in m or k is None or source.names[k] in used or tp < 0:
            continue
        sp = source.parents[k]
        if sp >= 0 and m.get(target.names[tp]) == source.names[sp]:
            m[n] = source.names[k]
            used.add(source.names[k])
    return m


def load_map(
    path: str | os.PathLike[str], source: Skeleton | Motion, target: Skeleton
) -> dict[str, str]:
    """Read a JSON joint map. Either canonical bones → joints (keys are VRM humanoid
    bone names such as ``"leftUpperLeg"``; values are joints of the clip, or of the
    target when they all are target joints; the other skeleton's bones are found
    automatically), or joint → joint pairs ``{target joint: source joint}``
    (``{source joint: target joint}`` is recognised when only that reading names
    existing joints). Unknown joints are errors naming the line and token."""
    p = Path(path)
    obj, text = load_json(p)
    if not isinstance(obj, dict) or not all(isinstance(v, str) for v in obj.values()):
        raise fail(p, text, "{", "a joint map must be a JSON object of joint names")
    return resolve_map(obj, source, target, p, text)


def resolve_map(
    m: dict[str, str],
    source: Skeleton | Motion,
    target: Skeleton,
    path: Path | None = None,
    text: str = "",
) -> dict[str, str]:
    """A user's map (see :func:`load_map`) as {target joint: source joint}."""
    src = source.skeleton if isinstance(source, Motion) else source
    canon = {b.lower(): b for b in humanoid.BONES}
    sn, tn = set(src.names), set(target.names)
    if m and all(k.lower() in canon and k not in sn | tn for k in m):
        on_target = all(v in tn for v in m.values()) and not all(v in sn for v in m.values())
        sk = target if on_target else src
        names = set(sk.names)
        for v in m.values():
            if v not in names:
                msg = f"unknown joint {v!r} of the {'target' if on_target else 'clip'} in the map"
                if path is not None:
                    raise fail(path, text, v, msg)
                raise FormatError(msg)
        given = {canon[k.lower()]: sk.index(v) for k, v in m.items()}
        if on_target:
            _, sidx, problems = humanoid.resolve(source)
            tidx = {**humanoid.resolve(target)[1], **given}
        else:
            sidx = {**humanoid.resolve(source)[1], **given}
            problems = []
            tidx = humanoid.resolve(target)[1]
        if humanoid.missing(sidx):
            _refuse("the clip's skeleton", src, sidx, problems)
        if humanoid.missing(tidx):
            _refuse("the target skeleton", target, tidx, [])
        return _bone_pairs(src, sidx, target, tidx)
    forward = all(k in tn for k in m) and all(v in sn for v in m.values())
    backward = all(k in sn for k in m) and all(v in tn for v in m.values())
    if backward and not forward:
        m = {v: k for k, v in m.items()}
    return check_map(m, src, target, path, text)


def check_map(
    m: dict[str, str],
    source: Skeleton,
    target: Skeleton,
    path: Path | None = None,
    text: str = "",
) -> dict[str, str]:
    """Validate a map's joint names against both skeletons."""
    sn, tn = set(source.names), set(target.names)
    for t, s in m.items():
        for name, known, side in ((t, tn, "target"), (s, sn, "source")):
            if not isinstance(name, str) or name not in known:
                msg = f"unknown {side} joint {name!r} in the joint map"
                if path is not None:
                    raise fail(path, text, name, msg)
                raise FormatError(msg)
    return dict(m)


def _bones(obj: Skeleton | Motion) -> dict[str, int]:
    """Humanoid bones (index) of a skeleton or clip; the built-in namings' legs and
    feet when it is not humanoid."""
    idx = humanoid.resolve(obj)[1]
    if not humanoid.missing(idx):
        return idx
    sk = obj.skeleton if isinstance(obj, Motion) else obj
    _, parts = canonical_joints(sk)
    out = {}
    for side in ("left", "right"):
        for old, new in (("upper_leg", "UpperLeg"), ("lower_leg", "LowerLeg"), ("foot", "Foot")):
            if f"{side}_{old}" in parts:
                out[f"{side}{new}"] = parts[f"{side}_{old}"]
        if f"{side}_toe" in parts:
            out[f"{side}Toes"] = parts[f"{side}_toe"]
    return out


def leg_length(skeleton: Skeleton | Motion) -> float | None:
    """Mean over sides of upper-leg → lower-leg → foot bone lengths (None if unknown)."""
    parts = _bones(skeleton)
    sk = skeleton.skeleton if isinstance(skeleton, Motion) else skeleton
    pos = sk.rest_positions()
    out = []
    for side in ("left", "right"):
        keys = [f"{side}UpperLeg", f"{side}LowerLeg", f"{side}Foot"]
        if all(k in parts for k in keys):
            a, b, c = (pos[parts[k]] for k in keys)
            out.append(float(np.linalg.norm(b - a) + np.linalg.norm(c - b)))
    return float(np.mean(out)) if out and np.mean(out) > 0 else None


def reference_skeleton(motion: Motion) -> Skeleton:
    """The clip's skeleton with a standing rest pose: as is when its rest pose is a
    standing figure, else with the rotations (and joint translations) of the frame
    :func:`layeranim_rs.humanoid.standing_frame` finds as its rest. Rotations are
    transferred relative to each rig's rest, so a rest that is no pose at all
    (Bandai-Namco files lay every bone along its local x at zero rotation) would twist
    every limb about its bone."""
    sk = motion.skeleton
    if not humanoid.missing(humanoid.find_bones(sk)[0]):
        return sk
    f = humanoid.standing_frame(motion)
    if f is None:
        return sk
    off = sk.rest_offsets.copy()
    if motion.local_translations is not None:
        off[:] = motion.local_translations[f]
        off[sk.root] = sk.rest_offsets[sk.root]
    return Skeleton(sk.names, sk.parents, off, motion.local_rotations[f])


def retarget(
    motion: Motion,
    target: Skeleton,
    joint_map: dict[str, str] | str | os.PathLike[str] | None = None,
    root_scale: float | None = None,
    keep_ground: bool = True,
) -> Motion:
    """Retarget ``motion`` onto ``target``. ``joint_map``: None (the humanoid bones of
    both, :func:`auto_map`; refused with the missing bones named when the clip lacks
    one), a dict or a JSON file (see :func:`load_map`). ``root_scale`` defaults to the
    ratio of leg lengths target/source (else of skeleton sizes). With ``keep_ground``
    the root height is shifted by one constant so that the target's lowest foot
    height over the clip is the source's times ``root_scale`` (the skeletons' hips sit
    at different heights above their hip joints; +Y up). A layered model then puts
    its mesh on its floor where the source's feet are planted
    (:func:`settle_on_floor`)."""
    src = motion.skeleton
    if joint_map is None:
        m = auto_map(motion, target)
        if not m:
            raise MappingError(
                "the target is not a humanoid figure and shares no joint names with the "
                f"clip through the built-in namings ({', '.join(NAMINGS)}); {MAP_HELP}"
            )
    elif isinstance(joint_map, dict):
        m = resolve_map(joint_map, motion, target)
    else:
        m = load_map(joint_map, motion, target)
    if root_scale is None:
        ls, lt = leg_length(motion), leg_length(target)
        root_scale = lt / ls if ls and lt else target.size() / max(src.size(), 1e-300)
    pairs = [(target.index(t), src.index(s)) for t, s in m.items()]
    rot, rt = retarget_clip(
        reference_skeleton(motion),
        motion.local_rotations,
        motion.root_translations,
        motion.local_translations,
        target,
        pairs,
        float(root_scale),
    )
    out = Motion(target, rot, rt, motion.frame_time, source=motion.source)
    if keep_ground:
        # toes when both have them, else ankles: the same joint on both sides
        toes = all(f"{s}Toes" in _bones(x) for x in (motion, target) for s in ("left", "right"))
        fs, ft = _lowest_feet(motion, toes), _lowest_feet(out, toes)
        if fs is not None and ft is not None:
            rt = rt.copy()
            rt[:, 1] += root_scale * fs - ft
            out = Motion(target, rot, rt, motion.frame_time, source=motion.source)
    return out


def _foot_joints(obj: Skeleton | Motion, toes: bool = True) -> list[int]:
    parts = _bones(obj)
    out = []
    for side in ("left", "right"):
        k = parts.get(f"{side}Toes") if toes else None
        k = k if k is not None else parts.get(f"{side}Foot")
        if k is not None:
            out.append(k)
    return out


def contacts(
    motion: Motion, height: float = 0.04, speed: float = 0.6, toes: bool = True
) -> np.ndarray:
    """Frames × feet (left, right) booleans: the foot is planted — its lowest joint
    (toes, else ankle) within ``height`` × leg length of that foot's lowest height
    in the clip and moving slower than ``speed`` × leg length per second."""
    feet = _foot_joints(motion, toes)
    if not feet or motion.frames == 0:
        return np.zeros((motion.frames, 0), bool)
    leg = leg_length(motion) or motion.skeleton.size()
    p = motion.joint_positions()[:, feet]
    h = p[..., 1]
    low = np.percentile(h, 2, axis=0)
    v = np.zeros_like(h)
    if motion.frames > 1:
        d = np.linalg.norm(np.diff(p, axis=0), axis=2) / motion.frame_time
        v[1:] = d
        v[0] = d[0]
    return (h <= low + height * leg) & (v <= speed * leg)


def _lowest_feet(motion: Motion, toes: bool) -> float | None:
    feet = _foot_joints(motion, toes)
    if not feet or motion.frames == 0:
        return None
    return float(motion.joint_positions()[:, feet, 1].min())


def ankle_slide(motion: Motion, on: np.ndarray) -> float:
    """Mean horizontal speed of the ankles over the frames (pairs) where ``on``
    (frames × (left, right), e.g. the source's ankle :func:`contacts`) holds: the feet
    sliding while they should stand. Lengths per second."""
    idx = _bones(motion)
    if on.ndim != 2 or on.shape[1] != 2 or motion.frames < 2:
        return 0.0
    pos = motion.joint_positions()
    speeds = []
    for col, side in enumerate(("left", "right")):
        k = idx.get(f"{side}Foot")
        if k is None:
            continue
        both = on[1:, col] & on[:-1, col]
        v = np.linalg.norm(np.diff(pos[:, k][:, [0, 2]], axis=0), axis=1) / motion.frame_time
        speeds.extend(v[both].tolist())
    return float(np.mean(speeds)) if speeds else 0.0


def settle_on_floor(
    motion: Motion,
    planted: np.ndarray,
    lowest: Callable[[Motion], np.ndarray],
    floor: float,
    ankles_on: np.ndarray | None = None,
) -> tuple[Motion, dict[str, float]]:
    """``motion`` with its root height corrected frame by frame so the lowest point of
    the character (``lowest(motion)``: per frame, e.g. of the deformed mesh) is on
    ``floor`` in the ``planted`` frames (where the source's feet are on its floor, see
    :func:`contacts`), the correction interpolated between planted frames and never
    letting the character below the floor elsewhere. A root translation moves every
    point alike, so one pass is exact. Returns the motion and a report: the lowest
    point above the floor in planted frames (median, min) and over all frames (min),
    the correction's range and (with ``ankles_on``) :func:`ankle_slide`."""
    low = np.asarray(lowest(motion), dtype=np.float64)
    frames = np.arange(motion.frames)
    if planted.any():
        corr = np.interp(frames, frames[planted], floor - low[planted])
    else:
        corr = np.full(motion.frames, floor - float(low.min(initial=floor)))
    corr = np.maximum(corr, floor - low)
    rt = motion.root_translations.copy()
    rt[:, 1] += corr
    out = Motion(
        motion.skeleton,
        motion.local_rotations,
        rt,
        motion.frame_time,
        motion.local_translations,
        source=motion.source,
    )
    after = low + corr - floor
    some = bool(planted.any())
    rep = {
        "planted_frames": float(planted.sum()),
        "lowest_planted_median": float(np.median(after[planted])) if some else float("nan"),
        "lowest_planted_min": float(after[planted].min()) if some else float("nan"),
        "lowest_min": float(after.min(initial=np.inf)),
        "correction_min": float(corr.min(initial=np.inf)),
        "correction_max": float(corr.max(initial=-np.inf)),
        "foot_slide": ankle_slide(out, ankles_on) if ankles_on is not None else float("nan"),
    }
    return out, rep


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def _qconj(a: np.ndarray) -> np.ndarray:
    return np.array([-a[0], -a[1], -a[2], a[3]])


def _qaxis(axis: np.ndarray, angle: float) -> np.ndarray:
    h = 0.5 * angle
    return np.array([*(np.sin(h) * axis), np.cos(h)])


def _qarc(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Shortest rotation taking direction ``u`` to ``v``."""
    u = u / np.linalg.norm(u)
    v = v / np.linalg.norm(v)
    c = float(np.dot(u, v))
    if c < -1 + 1e-12:
        a = np.cross(u, [1.0, 0.0, 0.0])
        if np.linalg.norm(a) < 1e-6:
            a = np.cross(u, [0.0, 1.0, 0.0])
        return _qaxis(a / np.linalg.norm(a), np.pi)
    q = np.array([*np.cross(u, v), 1.0 + c])
    return q / np.linalg.norm(q)


def _leg_ik(
    sk: Skeleton, pose: Pose, hip: int, knee: int, foot: int, goal: np.ndarray
) -> np.ndarray:
    """Local rotations (all joints) with the ankle at ``goal``: the knee bends in its
    current plane to the distance, then the hip swings the leg onto it. Joints between
    hip, knee and ankle (twist joints, in line with the bones) are carried along, so
    this works where the core's two-bone IK needs parent, child and grandchild."""
    rot = np.array(pose.rotations, dtype=np.float64)
    p, w = sk.fk(pose)
    h, k, a = p[hip], p[knee], p[foot]
    la, lb = float(np.linalg.norm(k - h)), float(np.linalg.norm(a - k))
    if la == 0 or lb == 0:
        return rot
    d = float(np.clip(np.linalg.norm(goal - h), abs(la - lb) + 1e-9, la + lb - 1e-9))
    u, v = h - k, a - k
    cur = float(np.arccos(np.clip(np.dot(u, v) / (la * lb), -1, 1)))
    want = float(np.arccos(np.clip((la * la + lb * lb - d * d) / (2 * la * lb), -1, 1)))
    n = np.cross(u, v)
    if np.linalg.norm(n) < 1e-9 * la * lb:
        # a straight leg: bend forward (knees point where the hip's parent faces)
        n = np.cross(u, _qrot(w[sk.parents[hip]], np.array([0.0, 0.0, 1.0])))
    if np.linalg.norm(n) > 0:
        n = n / np.linalg.norm(n)
        turn = _qaxis(n, want - cur)  # opens the angle at the knee from cur to want
        parent = w[sk.parents[knee]]
        rot[knee] = _qmul(_qconj(parent), _qmul(turn, w[knee]))
        rot[knee] /= np.linalg.norm(rot[knee])
    p2, w2 = sk.fk(Pose(rot, pose.root_translation, pose.translations))
    if np.linalg.norm(p2[foot] - h) > 0 and np.linalg.norm(goal - h) > 0:
        swing = _qarc(p2[foot] - h, goal - h)
        parent = w2[sk.parents[hip]]
        rot[hip] = _qmul(_qconj(parent), _qmul(swing, w2[hip]))
        rot[hip] /= np.linalg.norm(rot[hip])
    return rot


def _qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    u, s = q[:3], q[3]
    return 2 * np.dot(u, v) * u + (s * s - np.dot(u, u)) * v + 2 * s * np.cross(u, v)


def lock_feet(motion: Motion, planted: np.ndarray, blend: int = 3) -> tuple[Motion, list[str]]:
    """Pin each ankle where it stands while its foot is planted (``planted``: frames ×
    (left, right), the source's :func:`contacts`), with the two-bone IK of thigh and
    shin; the pin is the ankle's mean position over the contact, and the IK fades in
    and out over ``blend`` frames at either end so the leg does not jump. Legs whose
    ankle, knee and hip are not parent-child-grandchild (twist joints between them)
    are left as they are; their names are returned."""
    sk = motion.skeleton
    idx = humanoid.resolve(sk)[1]
    rot = motion.local_rotations.copy()
    skipped: list[str] = []
    if planted.ndim != 2 or planted.shape[1] != 2:
        return motion, ["left", "right"]
    pos = motion.joint_positions()
    for col, side in enumerate(("left", "right")):
        foot, knee, hip = (idx.get(f"{side}{b}") for b in ("Foot", "LowerLeg", "UpperLeg"))
        if foot is None or knee is None or hip is None:
            skipped.append(side)
            continue
        direct = sk.parents[foot] == knee and sk.parents[knee] == hip
        on = planted[:, col]
        f = 0
        while f < motion.frames:
            if not on[f]:
                f += 1
                continue
            a = f
            while f < motion.frames and on[f]:
                f += 1
            b = f  # contact a..b-1
            pin = pos[a:b, foot].mean(axis=0)
            for g in range(max(0, a - blend), min(motion.frames, b + blend)):
                if (g < a or g >= b) and on[g]:
                    continue  # another contact's own frames
                w = 1.0
                if g < a:
                    w = (g - (a - blend) + 1) / (blend + 1)
                elif g >= b:
                    w = ((b + blend) - g) / (blend + 1)
                free = pos[g, foot]
                goal = free + w * (pin - free)
                lt = None if motion.local_translations is None else motion.local_translations[g]
                pose = Pose(rot[g], motion.root_translations[g], lt)
                if direct:
                    solved, _reached, _err = two_bone_ik(sk, pose, foot, goal)
                    r = solved.rotations
                else:
                    r = _leg_ik(sk, pose, hip, knee, foot, goal)
                    solved = Pose(r, motion.root_translations[g], lt)
                rot[g, hip], rot[g, knee] = r[hip], r[knee]
                # the foot keeps its world orientation (toes stay where they were)
                _, w_old = sk.fk(pose)
                _, w_new = sk.fk(solved)
                rot[g, foot] = _qmul(_qconj(w_new[sk.parents[foot]]), w_old[foot])
    out = Motion(
        sk,
        rot,
        motion.root_translations,
        motion.frame_time,
        motion.local_translations,
        source=motion.source,
    )
    return out, skipped


def foot_report(motion: Motion, contact: float = 0.05) -> dict[str, float]:
    """Foot facts of a clip: per foot the lowest height (y, up) and the mean horizontal
    speed while in contact (height within ``contact`` × leg length of its lowest) — the
    foot sliding. Lengths in the clip's units, speeds per second."""
    parts = _bones(motion)
    pos = motion.joint_positions()
    leg = leg_length(motion) or motion.skeleton.size()
    out: dict[str, float] = {}
    for side in ("left", "right"):
        k = parts.get(f"{side}Toes", parts.get(f"{side}Foot"))
        if k is None:
            continue
        p = pos[:, k]
        h = p[:, 1]
        low = float(h.min())
        on = h <= low + contact * leg
        v = np.linalg.norm(np.diff(p[:, [0, 2]], axis=0), axis=1) / motion.frame_time
        both = on[1:] & on[:-1]
        out[f"{side}_min_height"] = low
        out[f"{side}_sliding_speed"] = float(v[both].mean()) if both.any() else 0.0
        out[f"{side}_contact_frames"] = float(both.sum())
    return out
