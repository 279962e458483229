"""Deformation quality of the control-model deformers side by side (SPEC §7):
the joint-plane (point-to-line) deformer, linear-blend and dual-quaternion skinning.

1. A capped cylinder of radius r = 0.15 around a two-segment chain (joints at y = 0,
   1, 2; 32 × 81 rings), LBS/DQS with the automatic weights of the binding: volume
   ratio and largest bulge (distance to the skeleton over rest distance) at 45°, 90°,
   135° bends of the middle joint; volume ratio, smallest joint-ring radius (over r)
   and twist linearity (largest deviation of a ring's turn from the linear ramp) at
   90° and 180° twists of the end joint; cross-section areas; largest edge stretch.
2. The MakeHuman body (``base.obj`` group ``body``, ``default.mhskel``; LBS/DQS with
   ``default_weights.mhw``) driven by the CMU walk ``02_01.bvh`` retargeted to it: NaNs,
   largest edge stretch and volume range over the clip, torso vertices attached to an
   arm segment.

3. Any model on any clip (``--model demo|makehuman|BUNDLE --clip FILE...``): per clip ×
   model × deformer, the worst control and high-res edge stretch, their ratio, the
   control volume range and NaN frames; per model, the high-res vertices bound by the
   fallback and the high-res edges spanning control triangles that share no vertex.

``python -m layeranim_rs.bench deform-quality [DATA_DIR] [--model M]... [--clip FILE...]``
prints Markdown tables.
"""

from __future__ import annotations

import itertools
import os
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import (
    DualQuaternionSkinning,
    LinearBlendSkinning,
    Pose,
    Skeleton,
    SkeletonBinding,
    SurfaceBinding,
    TriMesh,
)

R = 0.15
AROUND = 32
ALONG = 80

Deformer = SkeletonBinding | LinearBlendSkinning | DualQuaternionSkinning


def cylinder(
    radius: float = R, around: int = AROUND, along: int = ALONG
) -> tuple[TriMesh, Skeleton]:
    """Capped cylinder along +y from 0 to 2 around joints at y = 0, 1, 2. Vertex
    ``k·around + j`` is ring ``k``, angle ``2πj/around`` from +x towards −z; the two
    cap centres come last."""
    k, j = np.meshgrid(np.arange(along + 1), np.arange(around), indexing="ij")
    t = 2 * np.pi * j / around
    v = np.stack([radius * np.cos(t), 2.0 * k / along, -radius * np.sin(t)], axis=-1)
    v = np.concatenate([v.reshape(-1, 3), [[0, 0, 0], [0, 2, 0]]])
    a = (k[:-1] * around + j[:-1]).ravel()
    b = (k[:-1] * around + (j[:-1] + 1) % around).ravel()
    m = around
    faces = [np.stack([a, b, b + m], 1), np.stack([a, b + m, a + m], 1)]
    c0, c1 = len(v) - 2, len(v) - 1
    jj = np.arange(around)
    top = along * around
    faces.append(np.stack([np.full(around, c0), (jj + 1) % around, jj], 1))
    faces.append(np.stack([np.full(around, c1), top + jj, top + (jj + 1) % around], 1))
    mesh = TriMesh(v.astype(np.float32), np.concatenate(faces).astype(np.uint32))
    skel = Skeleton(
        ["root", "mid", "end"], [-1, 0, 1], np.array([[0, 0, 0], [0, 1, 0], [0, 1, 0.0]])
    )
    return mesh, skel


def _axis_quat(axis: int, deg: float) -> list[float]:
    q = [0.0, 0.0, 0.0, np.cos(np.radians(deg) / 2)]
    q[axis] = float(np.sin(np.radians(deg) / 2))
    return q


def chain_pose(bend_deg: float = 0.0, twist_deg: float = 0.0) -> Pose:
    """Bend the middle joint about z, twist the end joint about its bone (y)."""
    rot = np.array([[0, 0, 0, 1.0], _axis_quat(2, bend_deg), _axis_quat(1, twist_deg)])
    return Pose(rot, [0.0, 0.0, 0.0])


def _polyline_distance(p: npt.NDArray[Any], joints: npt.NDArray[Any]) -> npt.NDArray[Any]:
    best = np.full(len(p), np.inf)
    for a, b in itertools.pairwise(joints):
        d = b - a
        lam = np.clip((p - a) @ d / (d @ d), 0, 1)
        best = np.minimum(best, np.linalg.norm(p - a - lam[:, None] * d, axis=1))
    return best


def edges(mesh: TriMesh) -> npt.NDArray[np.int64]:
    """Unique undirected edges ``(e, 2)``."""
    f = mesh.faces.astype(np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def edge_stretch(rest: npt.NDArray[Any], out: npt.NDArray[Any], e: npt.NDArray[Any]) -> float:
    """Largest edge length over its rest length."""
    l0 = np.linalg.norm(rest[e[:, 0]] - rest[e[:, 1]], axis=1)
    l1 = np.linalg.norm(out[e[:, 0]] - out[e[:, 1]], axis=1)
    ok = l0 > 0
    return float(np.max(l1[ok] / l0[ok]))


def volume_ratio(mesh: TriMesh, out: npt.NDArray[Any]) -> float:
    return mesh.with_vertices(np.ascontiguousarray(out)).signed_volume() / mesh.signed_volume()


def cylinder_figures(d: Deformer, mesh: TriMesh, skel: Skeleton) -> dict[str, float]:
    """The quality figures of one deformer on the cylinder (see the module docs)."""
    rest = mesh.vertices.astype(np.float64)
    e = edges(mesh)
    rest_j = skel.rest_positions()
    d0 = _polyline_distance(rest, rest_j)
    far = d0 > 0.5 * R
    n_ring = (ALONG + 1) * AROUND
    rings = np.arange(n_ring).reshape(ALONG + 1, AROUND)
    fig: dict[str, float] = {}
    stretch = 1.0
    for deg in (45, 90, 135):
        pose = chain_pose(bend_deg=deg)
        out = d.deform(pose).astype(np.float64)
        pj, _ = skel.fk(pose)
        fig[f"bend {deg}° volume"] = volume_ratio(mesh, out)
        fig[f"bend {deg}° bulge"] = float(np.max(_polyline_distance(out[far], pj) / d0[far]))
        fig[f"bend {deg}° edge stretch"] = s = edge_stretch(rest, out, e)
        stretch = max(stretch, s)
    for deg in (90, 180):
        pose = chain_pose(twist_deg=deg)
        out = d.deform(pose).astype(np.float64)
        pj, _ = skel.fk(pose)
        fig[f"twist {deg}° volume"] = volume_ratio(mesh, out)
        joint_rings = np.concatenate([rings[ALONG // 2], rings[ALONG]])
        fig[f"twist {deg}° joint-ring radius"] = float(
            np.min(_polyline_distance(out[joint_rings], pj)) / R
        )
        # cross-section areas of every ring
        areas = []
        for k in range(ALONG + 1):
            p0, p1 = rest[rings[k]], out[rings[k]]
            a0 = np.linalg.norm(np.cross(p0 - p0.mean(0), np.roll(p0, -1, 0) - p0.mean(0)).sum(0))
            a1 = np.linalg.norm(np.cross(p1 - p1.mean(0), np.roll(p1, -1, 0) - p1.mean(0)).sum(0))
            areas.append(a1 / a0)
        fig[f"twist {deg}° smallest cross-section"] = float(min(areas))
        # twist linearity on segment 1 → 2: turn of ring vertex 0 about +y
        ks = np.arange(ALONG // 2, ALONG + 1)
        p = out[rings[ks, 0]]
        ang = np.unwrap(np.arctan2(-p[:, 2], p[:, 0]))
        y = 2.0 * ks / ALONG
        want = np.radians(deg) * (y - 1.0)
        fig[f"twist {deg}° linearity error (°)"] = float(np.degrees(np.max(np.abs(ang - want))))
        fig[f"twist {deg}° edge stretch"] = s = edge_stretch(rest, out, e)
        stretch = max(stretch, s)
    fig["largest edge stretch"] = stretch
    return fig


def cylinder_deformers(mesh: TriMesh, skel: Skeleton) -> dict[str, Deformer]:
    b = SkeletonBinding.bind(mesh, skel)
    return {
        "joint-plane": b,
        "LBS": LinearBlendSkinning.from_binding(b),
        "DQS": DualQuaternionSkinning.from_binding(b),
    }


def _table(title: str, figs: dict[str, dict[str, float]]) -> str:
    names = list(figs)
    keys = list(next(iter(figs.values())))
    lines = [f"### {title}", "", "| figure | " + " | ".join(names) + " |"]
    lines.append("|---|" + "---:|" * len(names))
    for k in keys:
        cells = []
        for n in names:
            v = figs[n][k]
            cells.append(f"{v:.3f}" if abs(v) < 1e4 else f"{v:.3g}")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


ARM = re.compile(r"^(upperarm|lowerarm|wrist|hand|finger|metacarpal|thumb)")
TORSO = re.compile(r"^(root|spine|pelvis|breast)")
SHOULDER = re.compile(r"^(shoulder|upperarm|lowerarm|wrist|hand|finger|metacarpal|thumb)")


def torso_vertices(skel: Skeleton, joints: Any, weights: Any) -> npt.NDArray[np.bool_]:
    """Torso vertices by the artist's weights: the heaviest bone is a torso bone and
    less than 15% of the weight is on shoulder or arm bones (the armpit region shared
    with the arm is not counted as torso)."""
    names = skel.names
    dominant = joints[np.arange(len(joints)), np.argmax(weights, axis=1)]
    on_arm = np.array([bool(SHOULDER.match(n)) for n in names])[joints]
    arm_w = np.where(on_arm, weights, 0).sum(1) / np.maximum(weights.sum(1), 1e-300)
    return np.array([bool(TORSO.match(names[j])) for j in dominant]) & (arm_w < 0.15)


def arm_attached(skel: Skeleton, b: SkeletonBinding) -> npt.NDArray[np.bool_]:
    """Vertices attached to an arm segment (its parent joint is an arm bone)."""
    names, parents = skel.names, skel.parents
    return np.array([bool(ARM.match(names[parents[s]])) for s in b.segments])


def makehuman(data: Path) -> tuple[TriMesh, Skeleton, Any, Any]:
    """The MakeHuman body: (control mesh, skeleton, mhw joints, mhw weights)."""
    from layeranim_rs.io import load_mesh, mhskel, mhw

    mh = data / "makehuman"
    base = load_mesh(mh / "base.obj")
    n = base.n_vertices
    tagged = TriMesh(
        base.vertices,
        base.faces,
        face_groups=base.face_groups,
        group_names=base.group_names,
        attributes={"vid": np.arange(n, dtype=np.float32)},
    )
    body_t = tagged.select_group("body")
    vid = body_t.attributes["vid"].astype(np.int64)
    vmap = np.full(n, -1, dtype=np.int64)
    vmap[vid] = np.arange(len(vid))
    body = TriMesh(body_t.vertices, body_t.faces)
    skel = mhskel.load(mh / "default.mhskel", vertices=base.vertices.astype(np.float64))
    joints, weights = mhw.load(mh / "default_weights.mhw", skel, body.n_vertices, vmap)
    return body, skel, joints, weights


def walk(data: Path, skel: Skeleton) -> Any:
    """The CMU walk 02_01 retargeted to ``skel``."""
    from layeranim_rs.motion import load_motion
    from layeranim_rs.retarget import retarget

    return retarget(load_motion(data / "mocap_bvh" / "cmu" / "02_01.bvh"), skel)


def body_figures(data: Path, frames: int | None = None) -> dict[str, dict[str, float]]:
    """Figures over the walk for each deformer on the MakeHuman body."""
    body, skel, joints, weights = makehuman(data)
    motion = walk(data, skel)
    t0 = time.perf_counter()
    b = SkeletonBinding.bind(body, skel)
    bind_s = time.perf_counter() - t0
    ds: dict[str, Deformer] = {
        "joint-plane": b,
        "LBS": LinearBlendSkinning(body, skel, joints, weights),
        "DQS": DualQuaternionSkinning(body, skel, joints, weights),
    }
    torso = torso_vertices(skel, joints, weights)
    arm_seg = arm_attached(skel, b)
    rest = body.vertices.astype(np.float64)
    e = edges(body)
    nf = motion.frames if frames is None else min(frames, motion.frames)
    out_buf = np.empty((body.n_vertices, 3), dtype=np.float32)
    res: dict[str, dict[str, float]] = {}
    for name, d in ds.items():
        nan = 0
        stretch = 1.0
        vols = []
        t = time.perf_counter()
        for f in range(nf):
            d.deform_into(motion.pose(f), out_buf)
            if not np.isfinite(out_buf).all():
                nan += 1
                continue
            stretch = max(stretch, edge_stretch(rest, out_buf.astype(np.float64), e))
            vols.append(volume_ratio(body, out_buf))
        dt = time.perf_counter() - t
        res[name] = {
            "frames": nf,
            "frames with NaN": nan,
            "largest edge stretch": stretch,
            "smallest volume": min(vols) if vols else float("nan"),
            "largest volume": max(vols) if vols else float("nan"),
            "ms per frame (Python loop, incl. checks)": 1e3 * dt / max(nf, 1),
        }
    rep = b.report
    res["joint-plane"]["torso vertices on an arm segment"] = float(np.sum(torso & arm_seg))
    res["joint-plane"]["clamped (fallback) vertices"] = rep["clamped"]
    res["joint-plane"]["occluded (fallback) vertices"] = rep["occluded"]
    res["joint-plane"]["regularised vertices"] = rep["regularised"]
    res["joint-plane"]["seam edges (segments sharing no joint)"] = rep["seam_edges"]
    res["joint-plane"]["seam-blended vertices"] = rep["seam_blended"]
    res["joint-plane"]["bind time (s)"] = bind_s
    for k in ("LBS", "DQS"):
        res[k]["torso vertices on an arm segment"] = float("nan")
        res[k]["clamped (fallback) vertices"] = float("nan")
        res[k]["occluded (fallback) vertices"] = float("nan")
        res[k]["regularised vertices"] = float("nan")
        res[k]["seam edges (segments sharing no joint)"] = float("nan")
        res[k]["seam-blended vertices"] = float("nan")
        res[k]["bind time (s)"] = float("nan")
    return res


# ------------------------------------------------------- any model × any clip

MODELS = ("demo", "makehuman")


@dataclass
class BenchModel:
    """A control model with its skeleton binding, optional high-res layer, and the
    LBS/DQS peers."""

    name: str
    control: TriMesh
    skeleton: Skeleton
    binding: SkeletonBinding
    lbs: LinearBlendSkinning
    dqs: DualQuaternionSkinning
    highres: TriMesh | None = None
    surface: SurfaceBinding | None = None


def load_bench_model(spec: str, data: Path) -> BenchModel:
    """``demo`` (the demo's subject with the library biped fitted, as ``layeranim
    demo`` builds it but without the simulated scan), ``makehuman`` (the MakeHuman
    body, no high-res layer; LBS/DQS with its artist weights) or a ``.lam`` bundle."""
    if spec == "demo":
        from layeranim_rs.pipeline.layered import build
        from layeranim_rs.pipeline.library import demo_subject

        subject, _ = demo_subject()
        m, _rep = build(subject, library="biped")
        b = m.skeleton_binding
        return BenchModel(
            "demo",
            m.control,
            m.skeleton,
            b,
            LinearBlendSkinning.from_binding(b),
            DualQuaternionSkinning.from_binding(b),
            m.highres,
            m.surface_binding,
        )
    if spec == "makehuman":
        body, skel, joints, weights = makehuman(data)
        b = SkeletonBinding.bind(body, skel)
        return BenchModel(
            "makehuman",
            body,
            skel,
            b,
            LinearBlendSkinning(body, skel, joints, weights),
            DualQuaternionSkinning(body, skel, joints, weights),
        )
    from layeranim_rs.pipeline.bundle import load_bundle
    from layeranim_rs.pipeline.layered import from_bundle

    m = from_bundle(load_bundle(spec), spec)
    b = m.skeleton_binding
    return BenchModel(
        Path(spec).name,
        m.control,
        m.skeleton,
        b,
        LinearBlendSkinning.from_binding(b),
        DualQuaternionSkinning.from_binding(b),
        m.highres,
        m.surface_binding,
    )


def default_clips(data: Path) -> list[Path]:
    """Every ``.bvh`` under ``DATA/mocap_bvh`` and the bundled CMU walk."""
    from layeranim_rs.pipeline.demo import WALK, bundled

    return [*sorted((data / "mocap_bvh").rglob("*.bvh")), bundled(WALK)]


def seam_edges(surface: SurfaceBinding, highres: TriMesh, control: TriMesh) -> int:
    """High-res edges whose two vertices are bound to control triangles that share
    no vertex (a tear where the two normal volumes are not adjacent)."""
    e = edges(highres)
    t = surface.faces.astype(np.int64)
    ta, tb = t[e[:, 0]], t[e[:, 1]]
    diff = ta != tb
    cf = control.faces.astype(np.int64)
    fa, fb = cf[ta[diff]], cf[tb[diff]]
    share = (fa[:, :, None] == fb[:, None, :]).any(axis=(1, 2))
    return int(np.sum(~share))


def clip_rows(
    model: BenchModel, clip: Path, fps: float = 30.0, deformers: tuple[str, ...] | None = None
) -> list[tuple[str, int, int, float, float, float, float]]:
    """Per deformer (all, or those named in ``deformers``): (name, frames, NaN frames,
    control worst stretch, high-res worst stretch (nan without a high-res layer),
    smallest and largest control volume)."""
    from layeranim_rs.motion import load_motion
    from layeranim_rs.retarget import retarget

    motion = load_motion(clip)
    if list(motion.skeleton.names) != list(model.skeleton.names):
        motion = retarget(motion, model.skeleton)
    step = max(1, round(motion.fps / fps))
    frames = range(0, motion.frames, step)
    rest_c = model.control.vertices.astype(np.float64)
    e_c = edges(model.control)
    cbuf = np.empty((model.control.n_vertices, 3), np.float32)
    hi = model.highres
    if hi is not None:
        rest_h = hi.vertices.astype(np.float64)
        e_h = edges(hi)
        hbuf = np.empty((hi.n_vertices, 3), np.float32)
    rows = []
    for name, d in (("joint-plane", model.binding), ("LBS", model.lbs), ("DQS", model.dqs)):
        if deformers is not None and name not in deformers:
            continue
        nan, sc, sh, vols = 0, 1.0, 1.0, []
        for f in frames:
            d.deform_into(motion.pose(f), cbuf)
            if not np.isfinite(cbuf).all():
                nan += 1
                continue
            sc = max(sc, edge_stretch(rest_c, cbuf.astype(np.float64), e_c))
            vols.append(volume_ratio(model.control, cbuf))
            if hi is not None and model.surface is not None:
                model.surface.deform_into(cbuf, hbuf)
                if not np.isfinite(hbuf).all():
                    nan += 1
                    continue
                sh = max(sh, edge_stretch(rest_h, hbuf.astype(np.float64), e_h))
        rows.append(
            (
                name,
                len(frames),
                nan,
                sc,
                sh if hi is not None else float("nan"),
                min(vols) if vols else float("nan"),
                max(vols) if vols else float("nan"),
            )
        )
    return rows


def any_data(models: list[str], clips: list[Path], data: Path, fps: float) -> None:
    """Print the per clip × model × deformer table."""
    for spec in models:
        t = time.perf_counter()
        m = load_bench_model(spec, data)
        line = (
            f"### {m.name}: control {m.control.n_vertices:,} vertices / {m.control.n_faces:,} faces"
        )
        if m.highres is not None and m.surface is not None:
            r = m.surface.report()
            line += (
                f"; high-res {m.highres.n_vertices:,} vertices, fallback {r['fallback']:,}, "
                f"worst fallback residual {r['max_fallback_residual']:.3g}, edges spanning "
                f"non-adjacent control triangles {seam_edges(m.surface, m.highres, m.control):,}"
            )
            if "seam_edges_before" in r:
                line += (
                    f" (before the seam relabelling {r['seam_edges_before']:,}; "
                    f"{r['seam_relabelled']:,} vertices relabelled; "
                    f"{r['rule_rejected']:,} roots broke the validity rule)"
                )
        print(line + f" (built in {time.perf_counter() - t:.1f} s)\n")
        print(
            "| clip | deformer | frames | NaN frames | control worst stretch | "
            "high-res worst stretch | ratio | control volume range |"
        )
        print("|---|---|---:|---:|---:|---:|---:|---|")
        for clip in clips:
            for name, nf, nan, sc, sh, v0, v1 in clip_rows(m, clip, fps):
                print(
                    f"| {clip.name} | {name} | {nf} | {nan} | {sc:.3f} | {sh:.3f} | "
                    f"{sh / sc:.3f} | {v0:.3f}–{v1:.3f} |",
                    flush=True,
                )
        print()


def _parser() -> Any:
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m layeranim_rs.bench deform-quality",
        description="Deformation quality of the joint-plane deformer, LBS and DQS. Without "
        "--model: the cylinder figures and the MakeHuman body on the CMU walk. With --model: "
        "per model × clip, the worst control and high-res edge stretch, their ratio, the "
        "control volume range and NaN frames.",
    )
    p.add_argument("data", nargs="?", help="shared data folder (default ../shared/data)")
    p.add_argument(
        "--model",
        action="append",
        metavar="demo|makehuman|BUNDLE",
        help="a model: demo, makehuman or a .lam bundle (repeatable)",
    )
    p.add_argument(
        "--clip",
        nargs="+",
        type=Path,
        metavar="FILE",
        help="motion clips (.bvh/.json); default every shared clip and the bundled walk",
    )
    p.add_argument("--fps", type=float, default=30.0, help="frames sampled per second (30)")
    return p


def main(argv: list[str] | None = None) -> None:
    """``argv``: ``[DATA_DIR] [--model M]... [--clip FILE...]`` (data default
    ``$LAYERANIM_SHARED_DATA``, else ``../shared/data`` beside the checkout).
    ``python -m layeranim_rs.bench`` calls it without arguments."""
    args = _parser().parse_args([] if argv is None else argv)
    env = os.environ.get("LAYERANIM_SHARED_DATA")
    default = Path(env) if env else Path(__file__).resolve().parents[3].parent / "shared" / "data"
    data = Path(args.data) if args.data else default
    if args.model:
        any_data(args.model, args.clip or default_clips(data), data, args.fps)
        return
    mesh, skel = cylinder()
    figs = {n: cylinder_figures(d, mesh, skel) for n, d in cylinder_deformers(mesh, skel).items()}
    print(
        _table(
            f"Cylinder r = {R} around a two-segment chain ({mesh.n_vertices} vertices, "
            f"{mesh.n_faces} triangles)",
            figs,
        )
    )
    print()
    need = [
        data / "makehuman" / "base.obj",
        data / "makehuman" / "default.mhskel",
        data / "makehuman" / "default_weights.mhw",
        data / "mocap_bvh" / "cmu" / "02_01.bvh",
    ]
    missing = [str(p) for p in need if not p.exists()]
    if missing:
        print(f"MakeHuman body: skipped — data not found: {', '.join(missing)}")
        return
    print(_table("MakeHuman body (group body) driven by the CMU walk 02_01", body_figures(data)))


if __name__ == "__main__":
    main(sys.argv[1:])
