"""Skinned export vs Dem Bones vs the baked glb, in one run. Prints Markdown tables.

    python -m layeranim_rs.benchmarks.skinning [BUNDLE]

The model is BUNDLE (a .lam), else the demo's procedural subject decimated to 60k
faces on the library biped (the demo's sizes). Both solvers fit weights on the same
training poses of the layered deformation (the 64-pose range-of-motion set) and the
same skeleton, 4 influences per vertex; Dem Bones (``py-dem-bones``, Electronic Arts'
Smooth Skinning Decomposition with Rigid Bones) runs with the bone transforms locked
to the skeleton's, so it solves weights only, as our fit does. Errors are measured on
frames of clips held back from training (the bundled CMU walk, and the shared
clips when ../shared/data is present), relative to the model's height.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import layeranim_rs as la
from layeranim_rs import skinning
from layeranim_rs.io.gltf_skin import export_skinned_glb

WALK = Path(la.__file__).parent / "data" / "cmu_02_01_walk.bvh"


def _model(argv: list[str]) -> tuple[Any, str]:
    from layeranim_rs.pipeline.bundle import load_bundle
    from layeranim_rs.pipeline.layered import build, from_bundle
    from layeranim_rs.pipeline.library import demo_subject

    if argv:
        return from_bundle(load_bundle(argv[0]), argv[0]), Path(argv[0]).name
    subject, _ = demo_subject()
    model, _ = build(la.decimate(subject, target_faces=60000), library="biped")
    return model, "demo subject, 60k faces"


def _clips() -> list[tuple[str, Path, str]]:
    data = Path(
        os.environ.get("LAYERANIM_SHARED_DATA", Path(__file__).parents[3] / "../shared/data")
    )
    out = [("CMU 02_01 walk", WALK, "cmu")]
    mocap = data / "mocap_bvh"
    for label, rel, scale in (
        ("CMU 05_06 dance", "cmu/05_06.bvh", "cmu"),
        ("CMU 01_01 jumps", "cmu/01_01.bvh", "cmu"),
        ("Bandai bye-bye", "bandai_namco/dataset-1_byebye_normal_001.bvh", "cm"),
        ("Bandai run", "bandai_namco/dataset-1_run_normal_001.bvh", "cm"),
    ):
        if (mocap / rel).is_file():
            out.append((label, mocap / rel, scale))
    return out


def _dem_bones(rest: np.ndarray, faces: np.ndarray, train: np.ndarray, s: np.ndarray) -> Any:
    """Dem Bones weights ``(B, V)`` with the transforms locked, and its seconds."""
    import py_dem_bones as pdb

    n_frames, n_bones = s.shape[:2]
    solver = pdb.DemBones()
    solver.nV = len(rest)
    solver.nF = n_frames
    solver.nS = 1
    solver.nB = n_bones
    solver.nnz = 4
    solver.nIters = 3
    solver.nTransIters = 0
    solver.fStart = np.array([0, n_frames], np.int32)
    solver.subjectID = np.zeros(n_frames, np.int32)
    solver.u = np.ascontiguousarray(rest.T)
    solver.v = np.ascontiguousarray(train.transpose(0, 2, 1).reshape(3 * n_frames, len(rest)))
    solver.fv = [[int(i) for i in f] for f in faces]
    solver.m = np.ascontiguousarray(s.transpose(0, 2, 1, 3).reshape(4 * n_frames, 4 * n_bones))
    solver.lockM = np.ones(n_bones, np.int32)
    t0 = time.perf_counter()
    solver.compute()
    return np.asarray(solver.get_weights(), np.float64), time.perf_counter() - t0


def _errors(weights_bv: np.ndarray, rest: np.ndarray, s: np.ndarray, h: np.ndarray, size: float):
    d = []
    for i in range(len(s)):
        m = np.einsum("bv,bij->vij", weights_bv, s[i])
        p = np.einsum("vij,vj->vi", m[:, :3, :3], rest) + m[:, :3, 3]
        d.append(np.linalg.norm(p - h[i], axis=1))
    e = np.stack(d)
    return e.mean() / size, e.max() / size


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    argv = [a for a in argv if a.endswith(".lam")]  # `bench skinning` passes its own name
    model, label = _model(argv)
    rest = np.asarray(model.highres.vertices, np.float64)
    size = float(np.ptp(rest, axis=0).max())
    poses = skinning.range_of_motion(model.skeleton)
    t0 = time.perf_counter()
    fit = skinning.fit_skinning(model, poses)
    ours_s = time.perf_counter() - t0
    n_j = model.skeleton.n_joints
    ours_bv = np.zeros((n_j, len(rest)))
    np.add.at(
        ours_bv, (fit.joints.ravel(), np.repeat(np.arange(len(rest)), 4)), fit.weights.ravel()
    )
    train = skinning.layered_frames(model, poses)
    s_train = skinning.skinning_transforms(model.skeleton, poses)
    try:
        db_bv, db_s = _dem_bones(
            rest, np.asarray(model.highres.faces), train.astype(np.float64), s_train
        )
    except ImportError:
        db_bv, db_s = None, None
    print(f"model: {label}, {len(rest):,} vertices, {n_j} joints; 64 training poses; errors")
    print("on frames of clips held back from training, % of the model's height (mean / max)\n")
    print("| clip | frames | layeranim fit | Dem Bones |")
    print("|---|---:|---:|---:|")
    walk = None
    for name, path, scale in _clips():
        motion = model.prepare_motion(la.load_motion(path, scale=scale))
        if walk is None:
            walk = motion
        step = max(1, motion.frames // 20)
        held = [motion.pose(f) for f in range(0, motion.frames, step)]
        h = skinning.layered_frames(model, held).astype(np.float64)
        s = skinning.skinning_transforms(model.skeleton, held)
        ours = _errors(ours_bv, rest, s, h, size)
        peer = (
            "not installed"
            if db_bv is None
            else "{:.3f} / {:.2f}".format(*(100 * x for x in _errors(db_bv, rest, s, h, size)))
        )
        print(f"| {name} | {len(held)} | {100 * ours[0]:.3f} / {100 * ours[1]:.2f} | {peer} |")
    print("\n| | seconds to fit | file for the walk |")
    print("|---|---:|---:|")
    from layeranim_rs.pipeline.animate import export_animation

    with tempfile.TemporaryDirectory() as tmp:
        skinned = export_skinned_glb(
            Path(tmp) / "s.glb",
            model.highres,
            model.skeleton,
            fit.joints,
            fit.weights,
            fit.inverse_bind,
            [("walk", walk)],
        )
        t0 = time.perf_counter()
        baked = (
            export_animation(model, walk, Path(tmp) / "b.glb", "glb", progress=False)[0]
            .stat()
            .st_size
        )
        baked_s = time.perf_counter() - t0
    print(f"| layeranim fit + skinned glb | {ours_s:.1f} | {skinned / 1e6:.2f} MB |")
    print(
        f"| Dem Bones (weights only, 3 iterations) | {'–' if db_s is None else f'{db_s:.1f}'} | |"
    )
    print(
        f"| baked morph-target glb ({walk.frames} frames) | {baked_s:.1f} (export) "
        f"| {baked / 1e6:.1f} MB ({baked / skinned:.0f}×) |"
    )


if __name__ == "__main__":
    main()
