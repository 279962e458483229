"""Retargeting a clip onto another skeleton by joint names (SPEC §8).

Joint names are matched through canonical body parts (``hips``, ``left_upper_leg``…)
with built-in namings for CMU, Bandai-Namco, MakeHuman, Mixamo / common glTF, VRM and
Rigify; or give an explicit map ``{target joint: source joint}`` (a dict or a JSON
file). The rotation transfer (rest-pose differences handled by aligning rest bone
directions) runs in the Rust core; root motion is scaled by the ratio of leg lengths.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from layeranim_rs._core import FormatError, Skeleton, retarget_clip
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


def auto_map(source: Skeleton, target: Skeleton) -> dict[str, str]:
    """{target joint: source joint} through the canonical parts both skeletons have,
    plus every other joint whose (normalised) name both skeletons share."""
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


def load_map(path: str | os.PathLike[str], source: Skeleton, target: Skeleton) -> dict[str, str]:
    """Read a JSON joint map ``{target joint: source joint}``; unknown joints are
    errors naming the line and token."""
    p = Path(path)
    obj, text = load_json(p)
    if not isinstance(obj, dict):
        raise fail(p, text, "{", "a joint map must be a JSON object {target: source}")
    return check_map(obj, source, target, p, text)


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


def leg_length(skeleton: Skeleton) -> float | None:
    """Mean over sides of upper-leg → lower-leg → foot bone lengths (None if unknown)."""
    _, parts = canonical_joints(skeleton)
    pos = skeleton.rest_positions()
    out = []
    for side in ("left", "right"):
        keys = [f"{side}_upper_leg", f"{side}_lower_leg", f"{side}_foot"]
        if all(k in parts for k in keys):
            a, b, c = (pos[parts[k]] for k in keys)
            out.append(float(np.linalg.norm(b - a) + np.linalg.norm(c - b)))
    return float(np.mean(out)) if out and np.mean(out) > 0 else None


def retarget(
    motion: Motion,
    target: Skeleton,
    joint_map: dict[str, str] | str | os.PathLike[str] | None = None,
    root_scale: float | None = None,
    keep_ground: bool = True,
) -> Motion:
    """Retarget ``motion`` onto ``target``. ``joint_map``: {target: source} names, a JSON
    file of that, or None for the built-in namings. ``root_scale`` defaults to the
    ratio of leg lengths target/source (else of skeleton sizes). With ``keep_ground``
    the root height is shifted by one constant so that the target's lowest foot
    height over the clip is the source's times ``root_scale`` (the skeletons' hips sit
    at different heights above their hip joints; +Y up)."""
    src = motion.skeleton
    if joint_map is None:
        m = auto_map(src, target)
        if not m:
            raise FormatError(
                "no joint names in common through the built-in namings "
                f"({', '.join(NAMINGS)}); give a joint map"
            )
    elif isinstance(joint_map, dict):
        m = check_map(joint_map, src, target)
    else:
        m = load_map(joint_map, src, target)
    if root_scale is None:
        ls, lt = leg_length(src), leg_length(target)
        root_scale = lt / ls if ls and lt else target.size() / max(src.size(), 1e-300)
    pairs = [(target.index(t), src.index(s)) for t, s in m.items()]
    rot, rt = retarget_clip(
        src,
        motion.local_rotations,
        motion.root_translations,
        motion.local_translations,
        target,
        pairs,
        float(root_scale),
    )
    out = Motion(target, rot, rt, motion.frame_time, source=motion.source)
    if keep_ground:
        fs, ft = _lowest_feet(motion), _lowest_feet(out)
        if fs is not None and ft is not None:
            rt = rt.copy()
            rt[:, 1] += root_scale * fs - ft
            out = Motion(target, rot, rt, motion.frame_time, source=motion.source)
    return out


def _foot_joints(skeleton: Skeleton) -> list[int]:
    _, parts = canonical_joints(skeleton)
    out = []
    for side in ("left", "right"):
        k = parts.get(f"{side}_toe", parts.get(f"{side}_foot"))
        if k is not None:
            out.append(k)
    return out


def _lowest_feet(motion: Motion) -> float | None:
    feet = _foot_joints(motion.skeleton)
    if not feet or motion.frames == 0:
        return None
    return float(motion.joint_positions()[:, feet, 1].min())


def foot_report(motion: Motion, contact: float = 0.05) -> dict[str, float]:
    """Foot facts of a clip: per foot the lowest height (y, up) and the mean horizontal
    speed while in contact (height within ``contact`` × leg length of its lowest) — the
    foot sliding. Lengths in the clip's units, speeds per second."""
    _, parts = canonical_joints(motion.skeleton)
    pos = motion.joint_positions()
    leg = leg_length(motion.skeleton) or motion.skeleton.size()
    out: dict[str, float] = {}
    for side in ("left", "right"):
        k = parts.get(f"{side}_toe", parts.get(f"{side}_foot"))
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
