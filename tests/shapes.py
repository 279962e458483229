"""Procedural shapes with known skeletons for the automatic-skeleton tests: closed
capsule bodies (smooth unions) and the truth's forks and ends with the length of the
limb each belongs to."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from layeranim_rs.pipeline.library import Template, _build, animal, biped, body_mesh, separated


@dataclass
class Truth:
    template: Template
    ends: np.ndarray  # (k, 3)
    forks: np.ndarray  # (m, 3)
    limb: np.ndarray  # (k,) length of the chain ending at each end
    fork_limb: np.ndarray  # (m,) the longest such chain reaching each fork


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def truth_of(t: Template) -> Truth:
    """Forks and ends of the visible body (hidden segments fold into their parent)."""
    n = len(t.names)
    anchor = list(range(n))
    for i, p in enumerate(t.parents):
        if p >= 0 and t.names[i] in t.hidden:
            anchor[i] = anchor[p]
    deg: dict[int, int] = {}
    adj: dict[int, set[int]] = {}
    for i, p in enumerate(t.parents):
        if p < 0 or anchor[i] == anchor[p]:
            continue
        a, b = anchor[p], anchor[i]
        adj.setdefault(a, set()).add(b)
        adj.setdefault(b, set()).add(a)
    for k, v in adj.items():
        deg[k] = len(v)
    ends = [k for k, d in deg.items() if d == 1]
    forks = [k for k, d in deg.items() if d >= 3]
    limb = []
    reach = {f: 0.0 for f in forks}
    for e in ends:  # walk to the nearest fork
        prev, cur, length = -1, e, 0.0
        while True:
            nxt = [m for m in adj[cur] if m != prev]
            if deg[cur] >= 3 or not nxt or (prev >= 0 and deg[cur] != 2):
                break
            length += float(np.linalg.norm(t.positions[nxt[0]] - t.positions[cur]))
            prev, cur = cur, nxt[0]
        limb.append(length)
        if cur in reach:
            reach[cur] = max(reach[cur], length)
    return Truth(
        t,
        t.positions[ends],
        t.positions[forks],
        np.array(limb),
        np.array([reach[f] for f in forks]),
    )


def transformed(t: Template, r: np.ndarray, shift=(0.0, 0.0, 0.0)) -> Template:
    return t.with_positions(t.positions @ r.T + np.asarray(shift))


def quadruped_shape():
    t = animal()
    return body_mesh(t, spacing=0.01, blend=0.04), truth_of(t)


def snake_shape():
    """A sinuous chain of 8 capsules lying in a tilted plane."""
    j = [("J0", None, (0.0, 0.0, 0.0), (0.0, 0.0))]
    x = np.linspace(0, 1.6, 9)
    y = 0.2 * np.sin(x * 4.0)
    for i in range(1, 9):
        j.append((f"J{i}", f"J{i - 1}", (x[i] - x[i - 1], y[i] - y[i - 1], 0.0), (0.05, 0.05)))
    t = transformed(_build("chain", j), _rot("x", 30) @ _rot("z", 20))
    return body_mesh(t, spacing=0.008, blend=0.02), truth_of(t)


def star_shape(arms: int = 5):
    j = [("Hub", None, (0.0, 0.0, 0.0), (0.0, 0.0))]
    for k in range(arms):
        a = 2 * np.pi * k / arms
        d = np.array([np.cos(a), 0.0, np.sin(a)])
        j.append((f"Arm{k}", "Hub", tuple(0.35 * d), (0.09, 0.07)))
        j.append((f"Arm{k}_end", f"Arm{k}", tuple(0.3 * d), (0.07, 0.05)))
    t = _build("chain", j)
    return body_mesh(t, spacing=0.01, blend=0.03), truth_of(t)


def biped_on_its_side():
    """The library biped in an A-pose (arms 45° down, legs 8° apart), lying on its
    side (its up along world −x, facing world +y)."""
    t = biped()
    pos = t.positions.copy()
    for side, sgn in (("Left", 1.0), ("Right", -1.0)):
        sh = pos[t.index(f"{side}Arm")].copy()
        for n in ("ForeArm", "Hand", "Hand_end"):
            i = t.index(f"{side}{n}")
            pos[i] = sh + (pos[i] - sh) @ _rot("z", -45 * sgn).T
        hip = pos[t.index(f"{side}UpLeg")].copy()
        for n in ("Leg", "Foot", "ToeBase", "ToeBase_end"):
            i = t.index(f"{side}{n}")
            pos[i] = hip + (pos[i] - hip) @ _rot("z", 8 * sgn).T
    t = separated(t.with_positions(pos), gap=0.03)
    t = transformed(t, _rot("x", -90) @ _rot("z", 90))
    return body_mesh(t, spacing=0.008, blend=0.03), truth_of(t)
