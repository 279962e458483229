"""Humanoid bone mapping by meaning: which joint of a skeleton is the hips, the left
knee, the right hand… (canonical names: the VRM 1.0 humanoid bones).

The structure is found from the hierarchy and the geometry of a standing pose, not
from a table of namings, so a skeleton in any naming — or with no names at all
(``j0…jN``) — maps the same way:

- the feet are the lowest leaves of two different legs, the head top is the highest
  leaf near the vertical through the feet; the **hips** are the joint where the
  paths to both feet and to the head part (their lowest common ancestor);
- the hands are the leaves farthest sideways from the hips, outside the legs, on
  branches leaving the path to the head; the joint where an arm leaves that path is
  the top of the spine (``upperChest`` when there are three spine joints or more);
- along a leg: the **ankle** (``Foot``) ends the steep downward run (the foot goes
  forward); the thigh/shin split is the pair of joints whose two segments are
  closest to equal lengths (thigh ≈ shin); along an arm the **wrist** (``Hand``) is
  where the fingers branch (else where the short hand segments start), and
  upper arm / forearm is the split closest to 1.15 : 1 — so a collar bone or a hip
  joint in front of the limb is never taken for it, whatever it is called. A bone is
  the joint at the start of the segment it rotates (where joints coincide, the
  deepest);
- left and right are told by position: forward is the direction the feet point
  (ankle → toe tip; +Z when there are no toes), left = up × forward, up = +Y.

Names are then checked against this structure: a joint whose name says what it is
(side markers ``Left/L/l_/_L/.L/Lf/左…``, part words and synonyms) is preferred for
that bone when it lies where the geometry allows that bone (on the same chain, in
order). Names never override the side or the chain geometry found.

A skeleton whose rest pose is not a standing figure (e.g. Bandai-Namco BVH files,
whose zero pose lays every bone along its local x) is mapped on the first of the
frames at 0, ¼, ½, ¾ of the clip where it stands (:func:`humanoid_map` on a
:class:`~layeranim_rs.motion.Motion`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import numpy as np

from layeranim_rs._core import InvalidInputError, Skeleton

SIDED = [
    "UpperLeg",
    "LowerLeg",
    "Foot",
    "Toes",
    "Shoulder",
    "UpperArm",
    "LowerArm",
    "Hand",
]
CENTRE = ["hips", "spine", "chest", "upperChest", "neck", "head"]
#: Every canonical (VRM 1.0) bone this module maps, in hierarchy-friendly order.
BONES: list[str] = CENTRE + [f"{s}{p}" for p in SIDED for s in ("left", "right")]
#: The bones a clip must drive (VRM 1.0 required humanoid bones).
REQUIRED: list[str] = ["hips", "spine", "head"] + [
    f"{s}{p}"
    for s in ("left", "right")
    for p in ("UpperLeg", "LowerLeg", "Foot", "UpperArm", "LowerArm", "Hand")
]

UP = np.array([0.0, 1.0, 0.0])


class MappingError(InvalidInputError):
    """A required humanoid bone could not be found."""


# ----------------------------------------------------------------------- names

# part words → canonical part; "shoulder" alone is the collar in most namings
# (Mixamo, CMU); where a skeleton also has a collar word, geometry decides
_PART_WORDS: list[tuple[str, str]] = [
    (r"up(per)?leg|thigh|femur|hip(?!s)", "UpperLeg"),
    (r"(low(er)?|fore)?leg|shin|calf|knee|tibia|crus", "LowerLeg"),
    (r"toe|ball", "Toes"),
    (r"ankle|foot|feet", "Foot"),
    (r"clavicle|collar|shoulder|scapula", "Shoulder"),
    (r"fore_?arm|low(er)?arm|elbow|ulna|radius", "LowerArm"),
    (r"up(per)?arm|humerus|arm", "UpperArm"),
    (r"hand|wrist|palm|carpal", "Hand"),
]
_CENTRE_WORDS: list[tuple[str, str]] = [
    (r"hips|pelvis|root", "hips"),
    (r"upper_?chest|chest2|spine2|spine1", "upperChest"),
    (r"chest|spine1|thorax", "chest"),
    (r"spine|lowerback|abdomen|waist|torso|belly", "spine"),
    (r"neck", "neck"),
    (r"head|skull", "head"),
]
_END = re.compile(r"(end|tip|top|nub|site|leaf)\d*$", re.I)
_FINGER = re.compile(r"finger|thumb|index|middle|ring|pinky|little|metacarpal", re.I)


def _side(name: str) -> str | None:
    """'left', 'right' or None from the common side markers."""
    n = name.rsplit(":", 1)[-1]
    if "左" in n:
        return "left"
    if "右" in n:
        return "right"
    low = n.lower()
    if "left" in low:
        return "left"
    if "right" in low:
        return "right"
    # L / R as a separate token: l_, _l, .l, L_, -L, LThigh, thigh.L, Lf
    if re.search(r"(^|[_.\-\s])l(f|t)?($|[_.\-\s\d])", low) or re.match(r"^L[A-Z]", n):
        return "left"
    if re.search(r"(^|[_.\-\s])r(t|gt)?($|[_.\-\s\d])", low) or re.match(r"^R[A-Z]", n):
        return "right"
    return None


def name_bone(name: str) -> str | None:
    """The canonical bone a joint's name says it is (None when it says nothing or
    names an end site or a finger). Only a hint: see the module doc."""
    n = name.rsplit(":", 1)[-1]
    n = re.sub(r"^mixamorig_?", "", n, flags=re.I)
    if _END.search(n.replace(".", "_")) or _FINGER.search(n):
        return None
    low = re.sub(r"[\s.\-]", "_", n).lower()
    side = _side(name)
    if side is not None:
        for pat, part in _PART_WORDS:
            if re.search(pat, low):
                return f"{side}{part}"
        return None
    for pat, part in _CENTRE_WORDS:
        if re.search(pat, low):
            return part
    return None


# -------------------------------------------------------------------- geometry


@dataclass
class _Tree:
    parents: list[int]
    pos: np.ndarray
    kids: list[list[int]] = field(default_factory=list)
    depth: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = len(self.parents)
        self.kids = [[] for _ in range(n)]
        for j, p in enumerate(self.parents):
            if p >= 0:
                self.kids[p].append(j)
        self.depth = [0] * n
        for j in range(n):
            d, k = 0, j
            while self.parents[k] >= 0:
                k = self.parents[k]
                d += 1
            self.depth[j] = d

    def path(self, a: int, b: int) -> list[int]:
        """Joints from ancestor ``a`` down to ``b`` (both included)."""
        out = [b]
        while out[-1] != a:
            p = self.parents[out[-1]]
            if p < 0:
                raise ValueError("not an ancestor")
            out.append(p)
        return out[::-1]

    def lca(self, a: int, b: int) -> int:
        while self.depth[a] > self.depth[b]:
            a = self.parents[a]
        while self.depth[b] > self.depth[a]:
            b = self.parents[b]
        while a != b:
            a, b = self.parents[a], self.parents[b]
        return a

    def under(self, anc: int, j: int) -> bool:
        while j >= 0:
            if j == anc:
                return True
            j = self.parents[j]
        return False


def _seg(t: _Tree, a: int, b: int) -> float:
    return float(np.linalg.norm(t.pos[b] - t.pos[a]))


#: Consecutive segments turning less than this are one straight piece of a limb.
STRAIGHT_DEG = 15.0


def _runs(t: _Tree, chain: list[int], w: int) -> list[tuple[int, int, float]]:
    """Straight pieces of ``chain[0..w]``: (start index, end index, length). Zero-length
    segments are looked through; a piece's start is the deepest joint where it starts
    (the joint that rotates it)."""
    runs: list[tuple[int, int, float]] = []
    prev = None
    cos = np.cos(np.radians(STRAIGHT_DEG))
    for k in range(1, w + 1):
        d = t.pos[chain[k]] - t.pos[chain[k - 1]]
        ln = float(np.linalg.norm(d))
        if ln == 0.0:
            continue
        u = d / ln
        if prev is not None and float(np.dot(u, prev)) >= cos:
            s0, _, l0 = runs[-1]
            runs[-1] = (s0, k, l0 + ln)
        else:
            runs.append((k - 1, k, ln))
        prev = u
    return runs


def _limb_split(t: _Tree, chain: list[int], w: int, ratio: float) -> tuple[int, int] | None:
    """(upper, lower) indices into ``chain`` of the upper limb and the mid-limb joint
    (knee, elbow) before ``chain[w]``. The last straight piece ends at the limb end:
    when it is much longer than the piece before it (a hip joint, a collar bone), the
    limb is straight and the piece holds both bones, split where their lengths come
    closest to ``ratio`` : 1; else the limb is bent at rest and the two pieces are the
    two bones."""
    runs = _runs(t, chain, w)
    if not runs:
        return None
    s_last, _, l_last = runs[-1]
    prev = runs[-2] if len(runs) >= 2 else None
    interior = [k for k in range(s_last + 1, w) if _seg(t, chain[k], chain[w]) > 0 and k >= 1]
    straight = prev is None or l_last >= 1.5 * prev[2]
    if straight and interior:
        # both bones inside the straight piece (a collar bone or hip bone in line with
        # the limb may be in it too): the split closest to ratio : 1 that covers most
        # of the piece (twist joints halve a bone: covering only half a limb loses)
        start = max(s_last, 1)
        best: tuple[float, int, int] | None = None
        for i in range(start, w - 1):
            for j in range(i + 1, w):
                a, b = _seg(t, chain[i], chain[j]), _seg(t, chain[j], chain[w])
                if a <= 0 or b <= 0:
                    continue
                score = abs(np.log(a / b) - np.log(ratio)) + (1 - (a + b) / l_last)
                if best is None or score < best[0] - 1e-12:
                    best = (score, i, j)
        if best is not None:
            return _deepest_at(t, chain, best[1]), _deepest_at(t, chain, best[2])
    if prev is not None and prev[0] >= 1:
        return _deepest_at(t, chain, prev[0]), _deepest_at(t, chain, s_last)
    return None


def _limb_end(t: _Tree, chain: list[int]) -> int:
    """Index of the ankle or wrist in ``chain`` (from the limb's start to its tip leaf):
    the first joint past half the chain's length where several branches start (toes,
    fingers), else where the short segments at the tip (end sites, toes, fingers)
    begin: walking back while a segment is under 0.6 × the longest and the tip so
    far stays under 0.9 × the longest (a hand or foot is shorter than a forearm or
    shin)."""
    lens = [_seg(t, a, b) for a, b in pairwise(chain)]
    total = sum(lens)
    acc = 0.0
    for k in range(1, len(chain) - 1):
        acc += lens[k - 1]
        if acc >= 0.5 * total and len([c for c in t.kids[chain[k]] if t.kids[c]]) >= 2:
            return k
    longest = max(lens) if lens else 0.0
    k = len(chain) - 1
    tip = 0.0
    while k > 1 and lens[k - 1] < 0.6 * longest and tip + lens[k - 1] <= 0.9 * longest:
        tip += lens[k - 1]
        k -= 1
    return k


def _deepest_at(t: _Tree, chain: list[int], i: int) -> int:
    """The deepest chain joint at the position of ``chain[i]`` (the rotator of the
    segment that starts there)."""
    while i + 1 < len(chain) - 1 and _seg(t, chain[i], chain[i + 1]) == 0.0:
        i += 1
    return i


@dataclass
class _Found:
    bones: dict[str, int]
    problems: list[str]


def _structure(t: _Tree) -> _Found:
    pos = t.pos
    n = len(t.parents)
    problems: list[str] = []
    bones: dict[str, int] = {}
    leaves = [j for j in range(n) if not t.kids[j]]
    if len(leaves) < 5 or n < 10:
        return _Found({}, ["fewer than 5 limb ends (head, 2 hands, 2 feet)"])
    y = pos[:, 1]
    lo, hi = float(y.min()), float(y.max())
    height = hi - lo
    if height <= 0:
        return _Found({}, ["the pose has no height (+Y up)"])
    # feet: lowest leaves of two legs that part above the lowest 30% of the height
    f1 = min(leaves, key=lambda j: (y[j], j))
    split = lo + 0.3 * height
    others = [j for j in leaves if y[t.lca(f1, j)] >= split]
    if not others:
        return _Found({}, ["only one leg found (no second low limb end)"])
    f2 = min(others, key=lambda j: (y[j], j))
    legs_lca = t.lca(f1, f2)

    def hdist(j: int, c: np.ndarray) -> float:
        d = pos[j] - c
        return float(np.hypot(d[0], d[2]))

    centre = (pos[f1] + pos[f2]) / 2
    in_leg = [
        t.lca(j, f1) != t.lca(f2, f1) and t.under(t.lca(j, f1), f1) and y[t.lca(j, f1)] < split
        for j in range(n)
    ]
    tops = [j for j in leaves if j not in (f1, f2) and not in_leg[j]]
    top = max(tops, key=lambda j: (y[j] - 2.0 * hdist(j, centre), -j))
    hips = t.lca(legs_lca, top)
    spine_path = t.path(hips, top)
    on_spine = set(spine_path)
    # hands: leaves leaving the spine path above the hips, farthest sideways
    arm_leaves = [
        j
        for j in leaves
        if j != top and t.lca(j, top) in on_spine and t.lca(j, top) != hips and not in_leg[j]
    ]
    if len(arm_leaves) < 2:
        return _Found({}, ["no two arms leave the spine"])
    h1 = max(arm_leaves, key=lambda j: (hdist(j, pos[hips]), -j))
    rest = [j for j in arm_leaves if t.lca(j, h1) in on_spine]
    if not rest:
        return _Found({}, ["only one arm found"])
    h2 = max(rest, key=lambda j: (hdist(j, pos[hips]), -j))
    # a standing figure: legs go down from the hips, the spine goes up
    for f in (f1, f2):
        run = sum(_seg(t, a, b) for a, b in pairwise(t.path(hips, f)))
        if run <= 0 or y[hips] - y[f] < 0.5 * run:
            return _Found({}, ["the legs do not go down from the hips (not a standing pose)"])
    run = sum(_seg(t, a, b) for a, b in pairwise(spine_path))
    if run <= 0 or y[top] - y[hips] < 0.5 * run:
        return _Found({}, ["the spine does not go up from the hips (not a standing pose)"])
    bones["hips"] = hips

    legs = [(t.path(hips, f), _limb_end(t, t.path(hips, f))) for f in (f1, f2)]
    arms = []
    for h in (h1, h2):
        chain = t.path(t.lca(h, top), h)
        arms.append((chain, _limb_end(t, chain)))
    for _chain, w in legs + arms:
        if w < 2:
            return _Found({}, ["a limb has no joint between its start and its end"])
    # forward from the feet (ankle → toe tip; +Z without toes), left = up × forward
    fwd = np.zeros(3)
    for chain, w in legs:
        d = pos[chain[-1]] - pos[chain[w]]
        fwd += np.array([d[0], 0.0, d[2]])
    if np.linalg.norm(fwd) < 1e-6 * height:
        fwd = np.array([0.0, 0.0, 1.0])
    fwd /= np.linalg.norm(fwd)
    left = np.cross(UP, fwd)

    def sides(a: float, b: float) -> tuple[str, str]:
        return ("left", "right") if a >= b else ("right", "left")

    la, lb = (float(np.dot(pos[c[w]] - pos[hips], left)) for c, w in legs)
    for side, (chain, w) in zip(sides(la, lb), legs, strict=True):
        sp = _limb_split(t, chain, w, 1.0)
        if sp is None:
            problems.append(f"{side} leg: no thigh/shin split")
            continue
        i, j = sp
        bones[f"{side}UpperLeg"] = chain[i]
        bones[f"{side}LowerLeg"] = chain[j]
        bones[f"{side}Foot"] = chain[w]
        ankle = chain[w]
        if len(t.kids[ankle]) == 1 and w + 1 < len(chain) - 1:
            toe = chain[_deepest_at(t, chain, w + 1)]
            if toe != chain[-1] and t.kids[toe]:
                bones[f"{side}Toes"] = toe
    la, lb = (float(np.dot(pos[c[w]] - pos[c[0]], left)) for c, w in arms)
    branch = []
    for side, (chain, w) in zip(sides(la, lb), arms, strict=True):
        branch.append(chain[0])
        sp = _limb_split(t, chain, w, 1.15)
        if sp is None:
            problems.append(f"{side} arm: no upper arm/forearm split")
            continue
        i, j = sp
        bones[f"{side}UpperArm"] = chain[i]
        bones[f"{side}LowerArm"] = chain[j]
        bones[f"{side}Hand"] = chain[w]
        k = _deepest_at(t, chain, 1)
        if k < i:
            bones[f"{side}Shoulder"] = chain[k]
    # spine: the path joints above the hips up to where the arms leave it
    ia = min(spine_path.index(a) for a in branch) if branch else len(spine_path) - 1
    ib = max(spine_path.index(a) for a in branch) if branch else ia
    torso = spine_path[1 : ia + 1]
    if torso:
        bones["spine"] = torso[0]
        if len(torso) >= 3:
            bones["upperChest"] = torso[-1]
            mid = (y[torso[0]] + y[torso[-1]]) / 2
            bones["chest"] = min(torso[1:-1], key=lambda j: (abs(y[j] - mid), j))
        elif len(torso) == 2:
            bones["chest"] = torso[1]
    else:
        problems.append("no spine joint between the hips and the arms")
    neck_head = [j for j in spine_path[ib + 1 :] if j != top]
    if top != spine_path[ib] and t.parents[top] == spine_path[ib]:
        neck_head = []
    if neck_head:
        # the head is where the face's joints branch (jaw, eyes…), else the last joint
        # before the head's top
        forks = [j for j in neck_head if len(t.kids[j]) >= 2]
        bones["head"] = forks[0] if forks else neck_head[-1]
        k = neck_head.index(bones["head"])
        if k >= 1:
            bones["neck"] = neck_head[0]
    elif top != spine_path[ib]:
        bones["head"] = top
    return _Found(bones, problems)


def _names_check(names: list[str], t: _Tree, bones: dict[str, int]) -> dict[str, int]:
    """Prefer a joint whose name says the bone when it lies where the geometry
    allows that bone: on the same chain, between its neighbours."""
    said: dict[str, list[int]] = {}
    for j, n in enumerate(names):
        b = name_bone(n)
        if b is not None:
            said.setdefault(b, []).append(j)
    out = dict(bones)
    chains = [["hips", "spine", "chest", "upperChest", "neck", "head"]]
    for s in ("left", "right"):
        chains.append([f"{s}UpperLeg", f"{s}LowerLeg", f"{s}Foot", f"{s}Toes"])
        chains.append([f"{s}Shoulder", f"{s}UpperArm", f"{s}LowerArm", f"{s}Hand"])
    for chain in chains:
        for k, b in enumerate(chain):
            cands = said.get(b, [])
            # several joints named alike on one line (twist bones: upperarm01, 02…):
            # the topmost is the one that rotates the bone
            top = [c for c in cands if not any(d != c and t.under(d, c) for d in cands)]
            if len(top) != 1 or b not in out or top[0] == out[b]:
                continue
            if name_bone(names[out[b]]) == b:
                continue  # the found joint's own name agrees: keep it
            c = top[0]
            if c in out.values():
                continue
            # between the previous and the next found bone of the chain, on one line
            prev = next((out[x] for x in reversed(chain[:k]) if x in out), None)
            nxt = next((out[x] for x in chain[k + 1 :] if x in out), None)
            ok = (prev is None or (t.under(prev, c) and prev != c)) and (
                nxt is None or (t.under(c, nxt) and nxt != c)
            )
            if b == "hips":
                ok = False  # the hips are where legs and spine part: fixed by the structure
            # the named joint must be on the found bone's line (its ancestor or descendant)
            if ok and (t.under(out[b], c) or t.under(c, out[b])):
                out[b] = c
    return out


def _turn_to_y(up: tuple[float, float, float]) -> np.ndarray:
    """A proper rotation taking the axis ``up`` to +Y."""
    u = np.array(up)
    if u[1] == 1:
        return np.eye(3)
    if u[1] == -1:
        return np.diag([1.0, -1.0, -1.0])
    # 90° about the horizontal axis u × Y
    a = np.cross(u, [0.0, 1.0, 0.0])
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + k + k @ k


#: Up axes tried in turn: +Y (BVH, glTF, MakeHuman meshes), then +Z (Blender and some
#: exporters write Z-up), then the rest; the first under which the figure stands wins.
_UP_TURNS = [
    _turn_to_y(u) for u in ((0, 1, 0), (0, 0, 1), (0, 0, -1), (1, 0, 0), (-1, 0, 0), (0, -1, 0))
]


def _positions(skeleton: Skeleton, positions: Any = None) -> np.ndarray:
    return np.asarray(
        skeleton.rest_positions() if positions is None else positions, dtype=np.float64
    )


def find_bones(skeleton: Skeleton, positions: Any = None) -> tuple[dict[str, int], list[str]]:
    """({canonical bone: joint index}, problems) from the hierarchy and the pose
    ``positions`` (default: the rest pose), names checked against it."""
    pos = _positions(skeleton, positions)
    first: _Found | None = None
    for turn in _UP_TURNS:
        t = _Tree(list(skeleton.parents), pos @ turn.T)
        found = _structure(t)
        if found.bones:
            return _names_check(list(skeleton.names), t, found.bones), found.problems
        first = first or found
    assert first is not None
    return {}, first.problems


def humanoid_map(skeleton: Any, positions: Any = None) -> dict[str, str]:
    """{canonical VRM bone: joint name} for a humanoid skeleton (or a
    :class:`~layeranim_rs.motion.Motion`: its rest pose, else its first frame when the
    rest is not a standing figure). Bones not found are left out; see
    :func:`require` for the check that a clip can drive a figure."""
    sk, idx, _ = resolve(skeleton, positions)
    return {b: sk.names[idx[b]] for b in BONES if b in idx}


def resolve(obj: Any, positions: Any = None) -> tuple[Skeleton, dict[str, int], list[str]]:
    """(skeleton, {bone: index}, problems) of a Skeleton or a Motion."""
    from layeranim_rs.motion import Motion

    if isinstance(obj, Motion):
        sk = obj.skeleton
        idx, problems = find_bones(sk, positions)
        if not _complete(idx) and positions is None:
            f = standing_frame(obj)
            if f is not None:
                idx, problems = find_bones(sk, obj.joint_positions()[f])
        return sk, idx, problems
    idx, problems = find_bones(obj, positions)
    return obj, idx, problems


def standing_frame(motion: Any) -> int | None:
    """The first of the frames at 0, ¼, ½ and ¾ of a clip in which every required bone
    is found (the figure stands), or None."""
    if motion.frames == 0:
        return None
    pos = motion.joint_positions()
    for f in sorted({0, motion.frames // 4, motion.frames // 2, 3 * motion.frames // 4}):
        if _complete(find_bones(motion.skeleton, pos[f])[0]):
            return f
    return None


def _complete(idx: dict[str, int]) -> bool:
    return all(b in idx for b in REQUIRED)


def missing(idx: dict[str, int]) -> list[str]:
    """The required bones not in ``idx``."""
    return [b for b in REQUIRED if b not in idx]
