"""Linear-blend-skinning weights fitted to the layered deformation.

Engines (three.js, Unity, Unreal, Godot) play skinned meshes driven by joint
animation, not the paper's two mappings. :func:`fit_skinning` solves, for every
high-res vertex, the LBS weights on the model's own skeleton that best reproduce
what the layered model (joint planes → control model → normal volumes) does over a
set of training poses, so a kilobyte joint clip in an engine moves the scan the way
the layered model moves it.

The model: a vertex ``x`` (rest position) follows

    x'(p) = Σ_k w_k S_{j_k}(p) x,    S_j(p) = W_j(p) W_j(rest)⁻¹,

with ``W_j`` joint ``j``'s world transform from forward kinematics (SPEC §5) — the
glTF skin's joint matrix exactly (``inverseBindMatrices`` = ``W_j(rest)⁻¹``).

The fit, per vertex: minimise ``Σ_p |x'(p) − h(p)|²`` over the training poses ``p``
(``h`` the layered deformation) subject to ``w ≥ 0``, ``Σ w = 1`` and at most
``influences`` non-zero weights. Candidates are the joints that drive the three
control vertices of the vertex's control triangle (the point-to-line binding's own
LBS weights, :meth:`LinearBlendSkinning.from_binding`), interpolated by the
normal-volume barycentrics: these also serve as a small Tikhonov prior, so a joint
the training poses never move keeps a sensible weight. The constrained least squares
is solved by an active set (drop the most negative weight, re-solve the KKT system)
batched over vertices; the influence limit keeps the largest weights and solves again.
Everything is float64 numpy in a fixed order, so results are deterministic.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

import layeranim_rs._core as core
from layeranim_rs.retarget import _qmul

__all__ = [
    "SkinFit",
    "fit_skinning",
    "layered_frames",
    "range_of_motion",
    "skinning_transforms",
]

#: candidate joints per vertex before the influence limit
CANDIDATES = 8
#: weight of the prior (the binding's own weights), relative to the spread of the
#: candidates' columns: it only settles joints the training poses leave undetermined
#: and is small enough never to outweigh one they move
PRIOR = 1e-6
#: vertices solved at once (bounds the working memory to about 20 MB per 100 poses)
CHUNK = 2048


def _quat_matrices(q: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """``(..., 4)`` unit quaternions ``x, y, z, w`` → ``(..., 3, 3)`` rotations."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def world_matrices(skeleton: Any, pose: Any) -> npt.NDArray[np.float64]:
    """``(J, 4, 4)`` world transforms ``W_j`` of ``pose`` by forward kinematics."""
    pos, rot = skeleton.fk(pose)
    m = np.zeros((len(pos), 4, 4))
    m[:, :3, :3] = _quat_matrices(np.asarray(rot, np.float64))
    m[:, :3, 3] = pos
    m[:, 3, 3] = 1.0
    return m


def skinning_transforms(skeleton: Any, poses: list[Any]) -> npt.NDArray[np.float64]:
    """``(P, J, 4, 4)`` skinning matrices ``S_j(p) = W_j(p) W_j(rest)⁻¹``."""
    inv_rest = np.linalg.inv(world_matrices(skeleton, core.Pose.rest(skeleton)))
    return np.stack([world_matrices(skeleton, p) @ inv_rest for p in poses])


def range_of_motion(skeleton: Any, count: int = 64, max_angle: float = 60.0, seed: int = 0) -> list:
    """Training poses that move every joint: ``count`` poses in which each joint with
    a child turns from its rest rotation about a random axis by an angle drawn up to
    ``max_angle`` degrees (half the poses move every joint at once, half one joint
    and its chain only, so each joint is seen both alone and combined). Seeded:
    the same skeleton and seed give the same poses."""
    rng = np.random.default_rng(seed)
    n = skeleton.n_joints
    parents = skeleton.parents
    movable = [j for j in range(n) if j != skeleton.root and skeleton.children(j)]
    movable_root = [skeleton.root]
    rest_rot = np.asarray(skeleton.rest_rotations, np.float64)
    rest_root = np.asarray(core.Pose.rest(skeleton).root_translation, np.float64)
    poses = []
    for k in range(count):
        rot = rest_rot.copy()
        if k % 2 == 0 or not movable:
            chosen = movable + movable_root
        else:
            j = movable[(k // 2) % len(movable)]
            chosen = [j] + [c for c in range(n) if parents[c] == j and skeleton.children(c)]
        for j in chosen:
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            ang = np.radians(max_angle) * rng.uniform(-1.0, 1.0)
            dq = np.array([*(np.sin(ang / 2) * axis), np.cos(ang / 2)])
            rot[j] = _qmul(rot[j], dq)
        poses.append(core.Pose(rot, rest_root))
    return poses


def layered_frames(model: Any, poses: list[Any]) -> npt.NDArray[np.float32]:
    """``(P, V, 3)`` high-res vertices of the layered deformation at ``poses``."""
    deformer = model.control_deformer()
    cbuf = np.empty((model.control.n_vertices, 3), np.float32)
    out = np.empty((len(poses), model.highres.n_vertices, 3), np.float32)
    for i, p in enumerate(poses):
        deformer.deform_into(p, cbuf)
        model.surface_binding.deform_into(cbuf, out[i])
    return out


@dataclass
class SkinFit:
    """Fitted LBS weights of a layered model's high-res mesh.

    - ``joints``: ``(V, K)`` uint16 joint indices (unused slots repeat joint 0 with
      weight 0, as glTF allows)
    - ``weights``: ``(V, K)`` float32, non-negative, each row summing to 1
    - ``inverse_bind``: ``(J, 4, 4)`` float64, ``W_j(rest)⁻¹``
    - ``report``: training poses, errors (absolute and relative to the model's
      height), time
    """

    joints: npt.NDArray[np.uint16]
    weights: npt.NDArray[np.float32]
    inverse_bind: npt.NDArray[np.float64]
    report: dict[str, Any] = field(default_factory=dict)

    def deform(self, rest: npt.NDArray[Any], transforms: npt.NDArray[Any]) -> npt.NDArray[Any]:
        """LBS of ``rest (V, 3)`` by skinning matrices ``(J, 4, 4)``: ``(V, 3)`` f64."""
        x = np.asarray(rest, np.float64)
        w = self.weights.astype(np.float64)
        m = (w[:, :, None] * transforms[self.joints][:, :, :3, :].reshape(len(x), -1, 12)).sum(1)
        m = m.reshape(-1, 3, 4)
        return (m[:, :, :3] @ x[:, :, None])[:, :, 0] + m[:, :, 3]


def _candidates(
    model: Any,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """Per high-res vertex: up to :data:`CANDIDATES` joints, their prior weights
    (from the control triangle's three vertices' binding weights) and which slots
    hold a candidate."""
    lbs = core.LinearBlendSkinning.from_binding(model.skeleton_binding)
    cj, cw = lbs.weights
    cj = np.asarray(cj, np.int64)
    cw = np.asarray(cw, np.float64)
    sb = model.surface_binding
    tri = np.asarray(model.control.faces, np.int64)[np.asarray(sb.faces, np.int64)]
    ab = np.asarray(sb.alpha_beta, np.float64)
    bary = np.column_stack([ab[:, 0], ab[:, 1], 1.0 - ab[:, 0] - ab[:, 1]]).clip(0.0, 1.0)
    n_joints = model.skeleton.n_joints
    v = len(tri)
    dense = np.zeros((v, n_joints))
    rows = np.arange(v)
    for c in range(3):
        for k in range(cj.shape[1]):
            np.add.at(dense, (rows, cj[tri[:, c], k]), bary[:, c] * cw[tri[:, c], k])
    # the joints next to those (parents and children) may serve the layered
    # deformation better than the binding's own choice: candidates too, ranked after
    # every joint of the binding's (a tiny share of the neighbour's weight)
    parents = np.asarray(model.skeleton.parents)
    adj = np.zeros((n_joints, n_joints))
    for c_, p_ in enumerate(parents):
        if p_ >= 0:
            adj[c_, p_] = adj[p_, c_] = 1.0
    reach = adj + adj @ adj  # two steps along the skeleton
    rank = dense + 1e-9 * (dense @ reach)
    # top CANDIDATES joints per vertex by prior weight, ties broken by joint index
    order = np.argsort(-rank, axis=1, kind="stable")[:, :CANDIDATES]
    prior = np.take_along_axis(dense, order, axis=1)
    prior /= np.maximum(prior.sum(axis=1, keepdims=True), 1e-300)
    valid = np.take_along_axis(rank, order, axis=1) > 0.0
    return order, prior, valid


def _solve(
    g: npt.NDArray[np.float64], c: npt.NDArray[np.float64], active: npt.NDArray[np.bool_]
) -> npt.NDArray[np.float64]:
    """min wᵀGw − 2cᵀw subject to Σw = 1 and w = 0 off ``active``, per row."""
    n, k = c.shape
    m = np.zeros((n, k + 1, k + 1))
    m[:, :k, :k] = g * (active[:, :, None] & active[:, None, :])
    idx = np.arange(k)
    m[:, idx, idx] = np.where(active, g[:, idx, idx], 1.0)
    m[:, :k, k] = active
    m[:, k, :k] = active
    rhs = np.zeros((n, k + 1))
    rhs[:, :k] = np.where(active, c, 0.0)
    rhs[:, k] = 1.0
    return np.linalg.solve(m, rhs[..., None])[:, :k, 0]


def _constrained(
    g: npt.NDArray[np.float64],
    c: npt.NDArray[np.float64],
    active: npt.NDArray[np.bool_],
) -> npt.NDArray[np.float64]:
    """Active set: drop each row's most negative weight until none is negative."""
    active = active.copy()
    for _ in range(active.shape[1]):
        w = _solve(g, c, active)
        neg = active & (w < 0.0)
        rows = np.flatnonzero(neg.any(axis=1))
        if rows.size == 0:
            break
        worst = np.argmin(np.where(neg[rows], w[rows], np.inf), axis=1)
        active[rows, worst] = False
    w = np.where(active, _solve(g, c, active), 0.0).clip(min=0.0)
    return w / w.sum(axis=1, keepdims=True)


def fit_skinning(
    model: Any,
    poses: list[Any] | None = None,
    *,
    influences: int = 4,
    progress: Any = None,
) -> SkinFit:
    """LBS weights for ``model.highres`` on ``model.skeleton`` fitted to the layered
    deformation at ``poses`` (default :func:`range_of_motion`; add clip frames with
    ``[motion.pose(f) for f in ...]``). ``influences``: joints per vertex (1–8; 4 is
    what every engine reads)."""
    if not 1 <= int(influences) <= CANDIDATES:
        raise ValueError(f"influences must be 1..{CANDIDATES}, got {influences}")
    t0 = time.perf_counter()
    skeleton = model.skeleton
    poses = range_of_motion(skeleton) if poses is None else list(poses)
    if not poses:
        raise ValueError("fit_skinning needs at least one training pose")
    targets = layered_frames(model, poses).astype(np.float64)  # (P, V, 3)
    s = skinning_transforms(skeleton, poses)  # (P, J, 4, 4)
    rest = np.asarray(model.highres.vertices, np.float64)
    cand, prior, valid = _candidates(model)
    g, c = _normal_equations(rest, targets, s, cand, progress)
    w = _fit(g, c, prior, valid, PRIOR, influences)
    # compact to `influences` columns, largest first
    order = np.argsort(-w, axis=1, kind="stable")[:, :influences]
    joints = np.take_along_axis(cand, order, axis=1)
    w = np.take_along_axis(w, order, axis=1)
    joints = np.where(w > 0.0, joints, 0).astype(np.uint16)
    w32 = w.astype(np.float32)
    w32[:, 0] += np.float32(1.0) - w32.sum(axis=1)  # rows sum to 1 in float32 too
    inv_rest = np.linalg.inv(world_matrices(skeleton, core.Pose.rest(skeleton)))
    fit = SkinFit(joints, w32, inv_rest)
    err = evaluate(fit, model, poses, s, targets)
    fit.report = {
        "training_poses": len(poses),
        "vertices": len(rest),
        "influences": int(influences),
        "train_mean": err["mean"],
        "train_max": err["max"],
        "train_mean_rel": err["mean_rel"],
        "train_max_rel": err["max_rel"],
        "seconds": time.perf_counter() - t0,
    }
    return fit


def _normal_equations(
    rest: npt.NDArray[np.float64],
    targets: npt.NDArray[np.float64],
    s: npt.NDArray[np.float64],
    cand: npt.NDArray[np.int64],
    progress: Any,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Per vertex ``G = AAᵀ (k, k)`` and ``c = Ab (k,)`` of the least squares
    ``min |Aᵀw − b|²`` whose column ``A[k]`` stacks ``S_{cand[k]}(p) x`` over poses."""
    n_poses, n_joints = s.shape[:2]
    nv, k = cand.shape
    s3 = np.ascontiguousarray(s[:, :, :3, :]).reshape(-1, 4)  # (P·J·3, 4)
    g = np.empty((nv, k, k))
    c = np.empty((nv, k))
    for lo in range(0, nv, CHUNK):
        hi = min(lo + CHUNK, nv)
        n = hi - lo
        xh = np.column_stack([rest[lo:hi], np.ones(n)])  # (n, 4)
        # every joint's transform of every vertex in one product, then each vertex's
        # candidates gathered: u[v, k, p, :] = S_{cand[v,k]}(p) x_v
        every = (xh @ s3.T).reshape(n, n_poses, n_joints, 3)
        a = every[np.arange(n)[:, None], :, cand[lo:hi], :].reshape(n, k, 3 * n_poses)
        b = np.moveaxis(targets[:, lo:hi], 0, 1).reshape(n, 3 * n_poses)
        g[lo:hi] = a @ a.transpose(0, 2, 1)
        c[lo:hi] = (a @ b[:, :, None])[:, :, 0]
        if progress is not None:
            progress(hi, nv)
    return g, c


def _fit(
    g: npt.NDArray[np.float64],
    c: npt.NDArray[np.float64],
    prior: npt.NDArray[np.float64],
    valid: npt.NDArray[np.bool_],
    strength: float,
    influences: int,
) -> npt.NDArray[np.float64]:
    """Constrained weights pulled towards ``prior`` by ``strength`` × the mean
    diagonal of each vertex's ``G`` (so the pull is scale-free), limited to
    ``influences`` non-zero weights."""
    k = c.shape[1]
    # the scale of what the weights change: the spread of the candidates' columns
    # about their mean (the trace of G alone is dominated by |x|², the distance from
    # the origin, which no choice of weights affects)
    spread = np.trace(g, axis1=1, axis2=2) - g.sum(axis=(1, 2)) / k
    lam = strength * np.maximum(spread, 1e-300)[:, None] / k
    gg = g + lam[:, :, None] * np.eye(k)
    cc = c + lam * prior
    out = np.empty_like(c)
    for lo in range(0, len(c), CHUNK):
        sl = slice(lo, min(lo + CHUNK, len(c)))
        active = valid[sl]
        w = _constrained(gg[sl], cc[sl], active)
        if influences < k:
            keep = np.argsort(-w, axis=1, kind="stable")[:, :influences]
            limited = np.zeros_like(active)
            np.put_along_axis(limited, keep, True, axis=1)
            w = _constrained(gg[sl], cc[sl], limited & active)
        out[sl] = w
    return out


def evaluate(
    fit: SkinFit,
    model: Any,
    poses: list[Any],
    transforms: npt.NDArray[Any] | None = None,
    targets: npt.NDArray[Any] | None = None,
) -> dict[str, float]:
    """Vertex error of ``fit`` against the layered deformation at ``poses``: mean and
    max distance, and both relative to the model's height (the largest extent of
    the rest high-res mesh's bounding box)."""
    s = skinning_transforms(model.skeleton, poses) if transforms is None else transforms
    h = layered_frames(model, poses) if targets is None else targets
    rest = np.asarray(model.highres.vertices, np.float64)
    d = np.stack([np.linalg.norm(fit.deform(rest, s[i]) - h[i], axis=1) for i in range(len(s))])
    size = float(np.ptp(rest, axis=0).max())
    return {
        "mean": float(d.mean()),
        "max": float(d.max()),
        "mean_rel": float(d.mean() / size),
        "max_rel": float(d.max() / size),
    }
