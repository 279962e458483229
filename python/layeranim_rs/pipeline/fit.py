"""Automatic initial placement of a library skeleton inside a scan (beyond the paper,
whose skeletons are placed by hand in two orthogonal views; the hand here only
corrects, with ``layeranim fit``).

Steps, for a scan standing on any ``up`` axis (default +y) and facing ``forward``
(given, or detected: :func:`detect_forward`), in the template's frame:

1. **Proportions**: the template's joint positions are scaled per axis to the scan's
   bounding box (height along ``up``, span across) and placed on its base.
2. **Cross-sections**: joints are visited in hierarchy order; each is moved, within
   the plane perpendicular to its segment, to the centroid of the scan's surface
   points in a thin slab around it (points of a limb's cross-section ring average to
   the limb's axis), keeping the joint inside the body. End joints slide along their
   segment to the extremity of the data.
3. **Radii**: the body radius at both ends of each segment is the median distance of
   the nearby surface points to the segment, so the generated control model takes
   the scan's proportions.

Vectorised numpy over the scan's vertices; the whole fit takes milliseconds for
10^5 vertices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from layeranim_rs.pipeline.library import Template

F64 = npt.NDArray[np.float64]


@dataclass
class FitReport:
    """What the fit did: per-joint displacement from the proportional placement and
    the number of surface points that supported it (0 = kept the proportional guess)."""

    scale: F64
    moved: dict[str, float]
    support: dict[str, int]

    def summary(self) -> str:
        unsupported = [n for n, s in self.support.items() if s == 0]
        s = (
            f"scale (x, y, z) = ({self.scale[0]:.3f}, {self.scale[1]:.3f}, {self.scale[2]:.3f}); "
            f"{len(self.support) - len(unsupported)}/{len(self.support)} joints placed by "
            "cross-sections"
        )
        if unsupported:
            s += f"; kept proportional: {', '.join(unsupported)}"
        return s


def _template_extent(t: Template) -> tuple[F64, F64]:
    a, b, r = t.capsules()
    pts = np.concatenate([a, b])
    rad = np.concatenate([r[:, 0], r[:, 1]])[:, None]
    return (pts - rad).min(axis=0), (pts + rad).max(axis=0)


AXES = ("x", "y", "z", "-x", "-y", "-z", "+x", "+y", "+z")


def axis_vector(name: str) -> F64:
    """The unit vector of an axis name ``x``, ``-y``, ``+z``…"""
    n = name.strip().lower()
    if n not in AXES:
        raise ValueError(f"an axis is one of x, y, z, -x, -y, -z; got {name!r}")
    v = np.zeros(3)
    v["xyz".index(n[-1])] = -1.0 if n.startswith("-") else 1.0
    return v


def detect_forward(vertices: F64, up: str, kind: str) -> str:
    """The scan's forward axis, perpendicular to ``up``: for a quadruped (or a chain)
    the horizontal axis of largest extent, for a biped the one of smallest (a person
    is thinner front to back than side to side). The sign is +, unless the front half
    along it is lower than the back (an animal holds its head above its tail)."""
    u = axis_vector(up)
    ext = np.ptp(vertices, axis=0)
    cand = [k for k in range(3) if abs(u[k]) < 0.5]
    k = max(cand, key=lambda c: ext[c]) if kind != "biped" else min(cand, key=lambda c: ext[c])
    f = np.zeros(3)
    f[k] = 1.0
    if kind == "quadruped":
        along = vertices @ f
        height = vertices @ u
        mid = 0.5 * (along.min() + along.max())
        front, back = height[along > mid], height[along <= mid]
        if len(front) and len(back) and np.quantile(front, 0.95) < np.quantile(back, 0.95):
            f = -f
    return ("-" if f.sum() < 0 else "") + "xyz"[k]


def _axis_frame(up: str, forward: str | None = None) -> npt.NDArray[np.float64]:
    """Rotation taking the scan's axes to the template's (y up, facing +z, left +x).
    ``forward`` defaults to +z for ``up`` y and −y for ``up`` z (the convention of
    z-up tools)."""
    if forward is None:
        defaults = {"y": "z", "+y": "z", "z": "-y", "+z": "-y"}
        if up.strip().lower() not in defaults:
            raise ValueError(f"give the forward axis for up {up!r}")
        forward = defaults[up.strip().lower()]
    u, f = axis_vector(up), axis_vector(forward)
    if abs(float(u @ f)) > 1e-9:
        raise ValueError(f"the forward axis {forward!r} must be perpendicular to up {up!r}")
    left = np.cross(u, f)
    return np.array([left, u, f])


def fit_template(
    template: Template,
    vertices: npt.ArrayLike,
    up: str = "y",
    refine: bool = True,
    forward: str | None = None,
) -> tuple[Template, FitReport]:
    """Place ``template`` inside the surface points ``vertices`` (n, 3), standing on
    ``up`` (``x``, ``y``, ``z``, ``-x``…) and facing ``forward`` (default: detected, see
    :func:`detect_forward`; a biped standing on y or z keeps the conventions +z for y up
    and −y for z up).

    Returns the fitted template (positions and radii in the scan's frame) and a report.
    """
    v_in = np.asarray(vertices, np.float64)
    if v_in.ndim != 2 or v_in.shape[1] != 3 or len(v_in) < 10:
        raise ValueError(f"vertices must be (n, 3) with n >= 10, got shape {v_in.shape}")
    if not np.isfinite(v_in).all():
        raise ValueError("vertices contain NaN or infinity")
    conventional = template.kind == "biped" and up.strip().lower() in ("y", "+y", "z", "+z")
    if forward is None and not conventional:
        forward = detect_forward(v_in, up, template.kind)
    rot = _axis_frame(up, forward)
    v = v_in @ rot.T
    lo, hi = v.min(axis=0), v.max(axis=0)
    tlo, thi = _template_extent(template)
    ext, text = hi - lo, thi - tlo
    if (ext <= 0).any():
        raise ValueError(f"the scan is flat along an axis (extent {ext})")
    scale = ext / text
    # depth follows the larger of the two other scales' geometric mean: keeps limbs round
    scale[2] = float(np.sqrt(scale[0] * scale[1]))
    pos = (template.positions - tlo) * scale + lo
    # centre in depth on the data's mean (the bounding box is skewed by feet and noses)
    pos[:, 2] += v[:, 2].mean() - (pos[:, 2].mean())
    radii = template.radii * float(np.sqrt(scale[0] * scale[1]))
    moved: dict[str, float] = {}
    support: dict[str, int] = {}
    children: dict[int, list[int]] = {i: [] for i in range(len(template.names))}
    for i, p in enumerate(template.parents):
        if p >= 0:
            children[p].append(i)

    if refine:
        start = pos.copy()
        for i, name in enumerate(template.names):
            p = template.parents[i]
            if p < 0:
                support[name] = 0
                continue
            seg = pos[i] - pos[p]
            length = float(np.linalg.norm(seg))
            if length < 1e-9:
                support[name] = 0
                continue
            u = seg / length
            reach = 2.5 * max(radii[i].max(), 1e-3)
            rel = v - pos[i]
            along = rel @ u
            perp = rel - along[:, None] * u
            dist = np.linalg.norm(perp, axis=1)
            near = dist < reach
            if not children[i]:
                # end joint: slide to the extremity of the data along the segment
                sel = near & (along > -0.5 * length)
                if sel.sum() >= 5:
                    tip = np.quantile(along[sel], 0.98)
                    pos[i] = pos[i] + u * (tip - float(radii[i, 1]))
                    support[name] = int(sel.sum())
                else:
                    support[name] = 0
                continue
            slab = near & (np.abs(along) < max(0.08 * length, 1e-3))
            if slab.sum() >= 8 and name not in template.hidden:
                c = perp[slab].mean(axis=0)
                shift = c - (c @ u) * u
                pos[i] = pos[i] + shift
                support[name] = int(slab.sum())
                # the subtree follows its joint, so children start from a good guess
                stack = list(children[i])
                while stack:
                    k = stack.pop()
                    pos[k] += shift
                    stack.extend(children[k])
            else:
                support[name] = 0
        for i, name in enumerate(template.names):
            moved[name] = float(np.linalg.norm(pos[i] - start[i]))

        # radii from the data: median distance of nearby points to each segment
        for i, p in enumerate(template.parents):
            if p < 0 or template.names[i] in template.hidden:
                continue
            a, b = pos[p], pos[i]
            ab = b - a
            l2 = float(ab @ ab)
            if l2 < 1e-12:
                continue
            t = np.clip((v - a) @ ab / l2, 0.0, 1.0)
            d = np.linalg.norm(v - (a + t[:, None] * ab), axis=1)
            guess = radii[i].max()
            for end, (t0, t1) in enumerate(((0.1, 0.35), (0.65, 0.9))):
                sel = (t > t0) & (t < t1) & (d < 2.0 * guess)
                if sel.sum() >= 8:
                    radii[i, end] = float(np.clip(np.median(d[sel]), 0.4 * guess, 1.6 * guess))
    fitted = template.with_positions(pos @ rot, radii)
    return fitted, FitReport(scale=scale, moved=moved, support=support)
