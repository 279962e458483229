"""The generic model library: parametric skeletons with capsule radii, from which
control models are generated (beyond the paper, which takes its control models from
a library of generic models; here the library is generated, so it can be fitted).

A :class:`Template` is a joint hierarchy with rest world positions (metres, y up,
facing +z, the character's left on +x — the CMU/BVH convention) and, for every
segment parent→child, the body radius at both ends. Joint names follow the CMU
motion-capture naming where a joint exists there, so CMU clips retarget by name.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import TriMesh

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Template:
    """A library skeleton with body radii.

    names: joint names (#J); parents: parent index per joint (-1 for the root);
    positions: rest world positions (#J, 3); radii: (#J, 2) body radius at the parent
    end and at the joint end of the segment parent→joint (row of the root unused);
    kind: "biped", "quadruped" or "chain".
    """

    kind: str
    names: list[str]
    parents: list[int]
    positions: npt.NDArray[np.float64]
    radii: npt.NDArray[np.float64]
    # joints whose segment to the parent carries no body (e.g. hip joints inside the pelvis)
    hidden: frozenset[str] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        n = len(self.names)
        if len(self.parents) != n or self.positions.shape != (n, 3) or self.radii.shape != (n, 2):
            raise ValueError("template arrays disagree in length")
        for i, p in enumerate(self.parents):
            if not (-1 <= p < i) or (p == -1 and i != 0):
                raise ValueError(f"template joint {self.names[i]}: parent {p} must precede it")

    @property
    def offsets(self) -> npt.NDArray[np.float64]:
        """Rest offsets from each joint's parent (#J, 3); the root's is its position."""
        off = self.positions.copy()
        for i, p in enumerate(self.parents):
            if p >= 0:
                off[i] = self.positions[i] - self.positions[p]
        return off

    def index(self, name: str) -> int:
        return self.names.index(name)

    def capsules(self) -> tuple[npt.NDArray[np.float64], ...]:
        """Segments as capsules: (a (k,3), b (k,3), radii (k,2))."""
        a, b, r = [], [], []
        for i, p in enumerate(self.parents):
            if p < 0 or self.names[i] in self.hidden:
                continue
            a.append(self.positions[p])
            b.append(self.positions[i])
            r.append(self.radii[i])
        return np.array(a), np.array(b), np.array(r)

    def with_positions(
        self, positions: npt.NDArray[np.float64], radii: npt.NDArray[np.float64] | None = None
    ) -> Template:
        return Template(
            self.kind,
            list(self.names),
            list(self.parents),
            np.asarray(positions, np.float64),
            self.radii.copy() if radii is None else np.asarray(radii, np.float64),
            self.hidden,
        )


Joint = tuple[str, str | None, tuple[float, float, float], tuple[float, float]]


def _build(kind: str, joints: list[Joint], hidden: tuple[str, ...] = ()) -> Template:
    names = [j[0] for j in joints]
    parents = [names.index(j[1]) if j[1] is not None else -1 for j in joints]
    pos = np.zeros((len(joints), 3))
    for i, (_, _parent, off, _) in enumerate(joints):
        pos[i] = (pos[parents[i]] if parents[i] >= 0 else 0.0) + np.asarray(off)
    radii = np.array([j[3] for j in joints], np.float64)
    return Template(kind, names, parents, pos, radii, frozenset(hidden))


def biped() -> Template:
    """A 1.75 m humanoid in a T-pose (CMU joint names, `_end` leaves)."""
    j: list[Joint] = [
        ("Hips", None, (0.0, 0.95, 0.0), (0.0, 0.0)),
        ("LeftUpLeg", "Hips", (0.09, -0.04, 0.0), (0.10, 0.085)),
        ("LeftLeg", "LeftUpLeg", (0.0, -0.42, 0.0), (0.080, 0.055)),
        ("LeftFoot", "LeftLeg", (0.0, -0.42, 0.0), (0.052, 0.042)),
        ("LeftToeBase", "LeftFoot", (0.0, -0.055, 0.12), (0.045, 0.038)),
        ("LeftToeBase_end", "LeftToeBase", (0.0, 0.0, 0.06), (0.036, 0.030)),
        ("RightUpLeg", "Hips", (-0.09, -0.04, 0.0), (0.10, 0.085)),
        ("RightLeg", "RightUpLeg", (0.0, -0.42, 0.0), (0.080, 0.055)),
        ("RightFoot", "RightLeg", (0.0, -0.42, 0.0), (0.052, 0.042)),
        ("RightToeBase", "RightFoot", (0.0, -0.055, 0.12), (0.045, 0.038)),
        ("RightToeBase_end", "RightToeBase", (0.0, 0.0, 0.06), (0.036, 0.030)),
        ("Spine", "Hips", (0.0, 0.12, 0.0), (0.135, 0.125)),
        ("Spine1", "Spine", (0.0, 0.20, 0.0), (0.125, 0.14)),
        ("Neck", "Spine1", (0.0, 0.20, 0.0), (0.13, 0.055)),
        ("Head", "Neck", (0.0, 0.09, 0.0), (0.05, 0.08)),
        ("Head_end", "Head", (0.0, 0.17, 0.0), (0.095, 0.07)),
        ("LeftShoulder", "Spine1", (0.05, 0.16, 0.0), (0.06, 0.06)),
        ("LeftArm", "LeftShoulder", (0.12, 0.0, 0.0), (0.06, 0.05)),
        ("LeftForeArm", "LeftArm", (0.28, 0.0, 0.0), (0.048, 0.038)),
        ("LeftHand", "LeftForeArm", (0.25, 0.0, 0.0), (0.036, 0.030)),
        ("LeftHand_end", "LeftHand", (0.14, 0.0, 0.0), (0.032, 0.022)),
        ("RightShoulder", "Spine1", (-0.05, 0.16, 0.0), (0.06, 0.06)),
        ("RightArm", "RightShoulder", (-0.12, 0.0, 0.0), (0.06, 0.05)),
        ("RightForeArm", "RightArm", (-0.28, 0.0, 0.0), (0.048, 0.038)),
        ("RightHand", "RightForeArm", (-0.25, 0.0, 0.0), (0.036, 0.030)),
        ("RightHand_end", "RightHand", (-0.14, 0.0, 0.0), (0.032, 0.022)),
    ]
    inside = ("LeftUpLeg", "RightUpLeg", "LeftShoulder", "RightShoulder")
    return _build("biped", j, hidden=inside)


def quadruped() -> Template:
    """A 1 m long four-legged animal standing on +y, facing +z."""
    j: list[Joint] = [
        ("Hips", None, (0.0, 0.55, -0.3), (0.0, 0.0)),
        ("Spine", "Hips", (0.0, 0.02, 0.3), (0.15, 0.14)),
        ("Chest", "Spine", (0.0, 0.0, 0.3), (0.14, 0.15)),
        ("Neck", "Chest", (0.0, 0.15, 0.12), (0.10, 0.07)),
        ("Head", "Neck", (0.0, 0.05, 0.08), (0.08, 0.09)),
        ("Head_end", "Head", (0.0, -0.03, 0.18), (0.08, 0.05)),
        ("Tail", "Hips", (0.0, 0.0, -0.08), (0.06, 0.04)),
        ("Tail1", "Tail", (0.0, -0.08, -0.18), (0.04, 0.025)),
        ("Tail_end", "Tail1", (0.0, -0.1, -0.12), (0.025, 0.015)),
    ]
    for side, x in (("Left", 0.1), ("Right", -0.1)):
        j += [
            (f"{side}HindLeg", "Hips", (x, -0.05, 0.0), (0.08, 0.07)),
            (f"{side}HindLeg1", f"{side}HindLeg", (0.0, -0.25, -0.03), (0.06, 0.045)),
            (f"{side}HindFoot", f"{side}HindLeg1", (0.0, -0.25, 0.02), (0.04, 0.035)),
            (f"{side}HindFoot_end", f"{side}HindFoot", (0.0, -0.0, 0.08), (0.035, 0.03)),
            (f"{side}FrontLeg", "Chest", (x, -0.05, 0.0), (0.07, 0.06)),
            (f"{side}FrontLeg1", f"{side}FrontLeg", (0.0, -0.25, 0.02), (0.055, 0.045)),
            (f"{side}FrontFoot", f"{side}FrontLeg1", (0.0, -0.25, 0.0), (0.04, 0.035)),
            (f"{side}FrontFoot_end", f"{side}FrontFoot", (0.0, 0.0, 0.08), (0.035, 0.03)),
        ]
    hips = ("LeftHindLeg", "RightHindLeg", "LeftFrontLeg", "RightFrontLeg")
    return _build("quadruped", j, hidden=hips)


def chain(n_segments: int = 3, length: float = 1.0, radius: float = 0.08) -> Template:
    """A straight chain along +y (an arm, a leg, a tail): n_segments equal segments."""
    if n_segments < 1:
        raise ValueError("a chain needs at least one segment")
    step = length / n_segments
    j: list[Joint] = [("Joint0", None, (0.0, 0.0, 0.0), (0.0, 0.0))]
    for i in range(1, n_segments + 1):
        r0 = radius * (1.0 - 0.25 * (i - 1) / n_segments)
        r1 = radius * (1.0 - 0.25 * i / n_segments)
        j.append((f"Joint{i}", f"Joint{i - 1}", (0.0, step, 0.0), (r0, r1)))
    return _build("chain", j)


LIBRARY = {"biped": biped, "quadruped": quadruped, "chain": chain}


def template(kind: str) -> Template:
    """The library template named ``kind`` (``biped``, ``quadruped`` or ``chain``)."""
    try:
        return LIBRARY[kind]()
    except KeyError:
        raise ValueError(f"no library model {kind!r}; known: {', '.join(LIBRARY)}") from None


def body_mesh(
    t: Template,
    spacing: float,
    relief: tuple[float, float] | None = None,
    blend: float | None = None,
) -> TriMesh:
    """The closed surface of the template's capsules (smooth union), polygonised at
    ``spacing``; ``relief=(amplitude, frequency)`` adds surface detail."""
    from layeranim_rs._core import polygonise, sample_capsules

    if not spacing > 0:
        raise ValueError(f"spacing must be positive, got {spacing}")
    a, b, r = t.capsules()
    pad = float(r.max()) + 4 * spacing + (relief[0] if relief else 0.0)
    lo = np.minimum(a, b).min(axis=0) - pad
    hi = np.maximum(a, b).max(axis=0) + pad
    dims = np.ceil((hi - lo) / spacing).astype(int) + 1
    if int(np.prod(dims)) > 1 << 28:
        raise ValueError(f"spacing {spacing} is too fine for a body of size {hi - lo}")
    k = 0.6 * float(np.median(r[r > 0])) if blend is None else blend
    field = sample_capsules(a, b, r, tuple(lo), spacing, tuple(int(d) for d in dims), k, relief)
    return polygonise(field, tuple(lo), spacing)


def _segment_distance(
    a0: F64, a1: F64, b0: F64, b1: F64, ta: float = 0.0, tb: float = 0.0, n: int = 24
) -> float:
    """Distance between segments a0→a1 and b0→b1, from parameters ``ta``/``tb`` on."""
    pa = a0 + np.linspace(ta, 1.0, n)[:, None] * (a1 - a0)
    pb = b0 + np.linspace(tb, 1.0, n)[:, None] * (b1 - b0)
    return float(np.sqrt(((pa[:, None, :] - pb[None, :, :]) ** 2).sum(-1)).min())


def separated(t: Template, gap: float) -> Template:
    """The template with radii shrunk so that limbs on different branches (the two
    shins and feet, a hand and the other arm) stay at least ``gap`` apart: a control
    model whose limbs are welded together would tie them in motion. Segments of one
    chain are left as they are, and so are two branches' first segments at the joint
    where they split unless they run side by side (within 45°: legs, fingers; not a
    shoulder and the neck). A branch's first segment is measured over its distal 70 %,
    so the thighs part below the hips but still meet the pelvis."""
    # joints of a hidden segment count as their parent (hips and shoulders sit inside)
    anchor = list(range(len(t.names)))
    for i, p in enumerate(t.parents):
        if p >= 0 and t.names[i] in t.hidden:
            anchor[i] = anchor[p]

    def ancestors(j: int) -> list[int]:
        out = []
        while j >= 0:
            if not out or out[-1] != anchor[j]:
                out.append(anchor[j])
            j = t.parents[j]
        return out  # from j up to the root, anchored

    segs = [i for i, p in enumerate(t.parents) if p >= 0 and t.names[i] not in t.hidden]
    chain = {i: ancestors(i) for i in segs}
    scale = np.ones(len(t.names))
    for x, i in enumerate(segs):
        for j in segs[x + 1 :]:
            ai, aj = chain[i], chain[j]
            if anchor[i] in aj or anchor[j] in ai:
                continue  # one chain
            lca = next(a for a in ai if a in aj)
            first_i, first_j = anchor[t.parents[i]] == lca, anchor[t.parents[j]] == lca
            if first_i and first_j:
                # siblings at the split: apart only when they run side by side (legs)
                di = t.positions[i] - t.positions[t.parents[i]]
                dj = t.positions[j] - t.positions[t.parents[j]]
                cos = float(di @ dj) / max(float(np.linalg.norm(di) * np.linalg.norm(dj)), 1e-12)
                if cos < np.cos(np.radians(45.0)):
                    continue
            ti = 0.3 if first_i else 0.0
            tj = 0.3 if first_j else 0.0
            d = _segment_distance(
                t.positions[t.parents[i]],
                t.positions[i],
                t.positions[t.parents[j]],
                t.positions[j],
                ti,
                tj,
            )
            ri, rj = float(t.radii[i].max()), float(t.radii[j].max())
            if ri + rj + gap > d and ri + rj > 0:
                f = max(d - gap, 0.2 * (ri + rj)) / (ri + rj)
                scale[i] = min(scale[i], f)
                scale[j] = min(scale[j], f)
    return t.with_positions(t.positions, t.radii * scale[:, None])


def control_model(t: Template, target_faces: int = 1500) -> TriMesh:
    """A low-resolution closed control model of the template's body: the capsule
    surface (limbs kept apart, see :func:`separated`) polygonised coarsely, then
    decimated to about ``target_faces`` faces."""
    from layeranim_rs import decimate

    a, b, r = t.capsules()
    size = float(np.linalg.norm(np.maximum(a, b).max(0) - np.minimum(a, b).min(0)))
    thin = float(r[r > 0].min())
    spacing = min(size / 120, thin / 2.5)
    blend = 0.3 * float(np.median(r[r > 0]))
    t = separated(t, gap=blend + 3 * spacing)
    body = body_mesh(t, spacing=spacing, blend=blend)
    out: TriMesh = decimate(body, target_faces=target_faces)
    return out


def demo_subject() -> tuple[TriMesh, Template]:
    """The demo's procedurally made subject: a humanoid whose proportions differ from
    the library biped (longer legs, shorter arms, heavier torso, a wider stance) with
    millimetre surface relief the control model does not have. Returns the high-res
    surface and its own (ground-truth) skeleton."""
    t = biped()
    pos = t.positions.copy()
    radii = t.radii.copy()
    legs = [t.index(n) for n in t.names if "Leg" in n or "Foot" in n or "Toe" in n]
    arms = [t.index(n) for n in t.names if "Arm" in n or "Hand" in n]
    hips = pos[t.index("Hips")].copy()
    for i in legs:  # longer legs, planted on the ground
        pos[i, 1] = hips[1] + (pos[i, 1] - hips[1]) * 1.08
        pos[i, 0] *= 1.15
    for i in arms:  # shorter arms
        sh = pos[t.index("LeftShoulder" if pos[i, 0] > 0 else "RightShoulder")]
        pos[i] = sh + (pos[i] - sh) * 0.92
    pos[:, 1] -= pos[:, 1].min() - 0.02
    for n in ("Spine", "Spine1", "Neck"):
        radii[t.index(n)] *= 1.12
    subject = t.with_positions(pos, radii)
    return body_mesh(subject, spacing=0.007, relief=(0.0025, 70.0)), subject


def animal() -> Template:
    """A procedurally made four-legged animal lying along +x (head at +x, y up): a
    body, a raised neck and head, a drooping tail and four legs with feet, limbs well
    apart so a coarse control model keeps them separate. The ground-truth skeleton of
    the quadruped demo and tests (the hip and shoulder joints sit inside the body)."""
    j: list[Joint] = [
        ("Hips", None, (0.0, 0.56, 0.0), (0.0, 0.0)),
        ("Spine", "Hips", (0.3, 0.01, 0.0), (0.14, 0.135)),
        ("Chest", "Spine", (0.3, 0.0, 0.0), (0.135, 0.14)),
        ("Neck", "Chest", (0.14, 0.16, 0.0), (0.09, 0.065)),
        ("Head", "Neck", (0.1, 0.08, 0.0), (0.07, 0.085)),
        ("Head_end", "Head", (0.17, -0.05, 0.0), (0.075, 0.045)),
        ("Tail", "Hips", (-0.16, 0.0, 0.0), (0.05, 0.04)),
        ("Tail1", "Tail", (-0.16, -0.08, 0.0), (0.04, 0.03)),
        ("Tail_end", "Tail1", (-0.14, -0.1, 0.0), (0.03, 0.02)),
    ]
    for side, z in (("Left", 0.14), ("Right", -0.14)):
        for part, root, x in (("Hind", "Hips", 0.0), ("Front", "Chest", 0.0)):
            j += [
                (f"{side}{part}Leg", root, (x, -0.08, z), (0.07, 0.06)),
                (f"{side}{part}Leg1", f"{side}{part}Leg", (0.02, -0.22, 0.0), (0.055, 0.045)),
                (f"{side}{part}Foot", f"{side}{part}Leg1", (-0.02, -0.2, 0.0), (0.042, 0.036)),
                (f"{side}{part}Foot_end", f"{side}{part}Foot", (0.08, -0.01, 0.0), (0.034, 0.03)),
            ]
    hidden = tuple(f"{s}{p}Leg" for s in ("Left", "Right") for p in ("Hind", "Front"))
    return _build("quadruped", j, hidden=hidden)


def animal_subject(spacing: float = 0.008) -> tuple[TriMesh, Template]:
    """The quadruped demo's subject: :func:`animal` as a closed surface with
    millimetre relief. Returns the surface and its (ground-truth) skeleton."""
    t = animal()
    return body_mesh(t, spacing=spacing, relief=(0.002, 60.0), blend=0.04), t
