"""``layeranim demo``: the whole method on bundled data, in under two minutes.

A procedurally made humanoid with millimetre surface relief is scanned by the
simulated hand-held stripe sensor (the stream is written as a recording and decoded
back), the sweeps are stitched into patches and fused into one mesh, a library biped
skeleton and control model are fitted to it, both bindings are computed, the bundled
CMU walk is retargeted and played, and the result is written as a ``.lam`` bundle,
PC2 + OBJ, a ``.glb`` and pictures.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from layeranim_rs.io.atomic import file_set, staged_path, write_bytes

WALK = "cmu_02_01_walk.bvh"


def bundled(name: str) -> Path:
    """Path of a file in the package's ``data`` folder."""
    return Path(str(resources.files("layeranim_rs") / "data" / name))


def run_demo(
    out_dir: str | Path, log: Callable[[str], None] = print, fps: float = 30.0
) -> dict[str, Any]:
    """Run the demo into ``out_dir``. Its outputs are one file set
    (:func:`layeranim_rs.io.atomic.file_set`): they appear together at the end, so a
    full disk or a kill leaves an earlier demo folder whole and no partial files."""
    out = Path(out_dir)
    with file_set() as fs:
        if not out.exists():
            out.mkdir(parents=True)
            fs.made_folder(out)
        return _run_demo(out, log, fps)


def _run_demo(out: Path, log: Callable[[str], None], fps: float) -> dict[str, Any]:
    import layeranim_rs as la
    from layeranim_rs.fusion import decimate, fuse
    from layeranim_rs.io.bundle import save_bundle
    from layeranim_rs.motion import load_motion
    from layeranim_rs.pipeline.animate import export_animation
    from layeranim_rs.pipeline.layered import build, to_bundle
    from layeranim_rs.pipeline.library import demo_subject
    from layeranim_rs.sensor.link import Recording
    from layeranim_rs.sensor.patches import sweep_patches
    from layeranim_rs.sensor.simulator import simulate, write_recording

    timings: dict[str, float] = {}
    summary: dict[str, Any] = {"outputs": {}}

    @contextmanager
    def step(name: str) -> Any:
        t = time.perf_counter()
        yield
        timings[name] = time.perf_counter() - t
        log(f"  {name:<34s} {timings[name]:6.2f} s")

    log(f"layeranim demo → {out}/")
    with step("1. make the subject"):
        subject, _truth = demo_subject()
    log(
        f"     subject: {subject.n_vertices:,} vertices, {subject.n_faces:,} faces, height "
        f"{float(np.ptp(subject.vertices[:, 1])):.2f} m"
    )
    with step("2. scan it (simulated stripe sensor)"):
        scan = simulate(subject, sweeps=48, stripes_per_sweep=160, points_per_stripe=256, seed=7)
        rec_path = out / "scan.rec"
        write_recording(scan, rec_path)  # replaces an old one when the demo commits
        rec = Recording(staged_path(rec_path))
    log(
        f"     {len(rec.frames):,} stripes in {len(rec.sweeps())} sweeps, "
        f"{scan.counts['valid']:,} points, σ = {scan.sigma * 1000:.2f} mm → {rec_path.name}/"
    )
    with step("3. stitch stripes into patches"):
        patches = sweep_patches(rec.frames)
    n_tri = sum(p.mesh.n_faces for p in patches)
    log(f"     {len(patches)} patches, {n_tri:,} triangles")
    with step("4. fuse (normal volumes, sparse MC)"):
        voxel = 0.006
        fused = fuse([p.mesh for p in patches], voxel_size=voxel, sigma=scan.sigma)
    topo = fused.topology()
    log(
        f"     fused: {fused.n_vertices:,} vertices, {fused.n_faces:,} faces, "
        f"{topo['components']} component(s), {len(topo['boundary_loops'])} boundary loop(s)"
    )
    with step("5. optimise (decimate)"):
        highres = decimate(fused, target_faces=min(fused.n_faces, 60_000))
    la.save_mesh(highres, out / "highres.ply")
    with step("6. fit library biped, bind both layers"):
        model, _brep = build(highres, library="biped", log=lambda m: log("     " + m))
    rep = model.reports()
    sb = rep["surface_binding"]
    log(
        f"     control model {model.control.n_vertices} vertices / {model.control.n_faces} faces; "
        f"high-res: {sb['inside']:,} inside normal volumes, {sb['fallback']} by fallback"
    )
    with step("7. save the layered model"):
        save_bundle(to_bundle(model, {"demo": True}), out / "model.lam")
    with step("8. retarget the CMU walk"):
        motion = load_motion(bundled(WALK), scale="cmu")
        motion = model.prepare_motion(motion)
        step_n = max(1, round(motion.fps / fps))
        frames = range(0, motion.frames, step_n)
    log(
        f"     {motion.frames} frames at {motion.fps:.0f} fps → {len(frames)} exported at "
        f"{motion.fps / step_n:.0f} fps"
    )
    with step("9. animate + export PC2/OBJ and glTF"):
        pc2 = export_animation(model, motion, out / "walk.pc2", "pc2", frames, progress=False)
        glb = export_animation(model, motion, out / "walk.glb", "glb", frames, progress=False)
    with step("10. pictures"):
        k = max(1, len(frames) // 8)
        sheet_range = range(frames.start, frames.stop, frames.step * k)[:8]
        # draw the walk in place: the root's ground-plane travel taken out
        _pictures(model, motion, sheet_range, out / "walk.png", lambda j: [j[0, 0], 0.0, j[0, 2]],
                  view="side", size=(240, 360), columns=8, mapping_size=(480, 640))  # fmt: skip
    total = sum(timings.values())
    summary.update(
        timings=timings,
        total_seconds=total,
        subject={"vertices": subject.n_vertices, "faces": subject.n_faces},
        scan={"stripes": len(rec.frames), "sigma": scan.sigma, "patches": len(patches)},
        fused={
            "vertices": fused.n_vertices,
            "faces": fused.n_faces,
            "components": topo["components"],
            "watertight": topo["watertight"],
        },
        control={"vertices": model.control.n_vertices, "faces": model.control.n_faces},
        bindings=rep,
        outputs={
            "recording": str(rec_path),
            "high-res mesh": str(out / "highres.ply"),
            "layered model": str(out / "model.lam"),
            "PC2 + rest OBJ": [str(p) for p in pc2],
            "glTF": str(glb[0]),
            "contact sheet": str(out / "walk.png"),
            "mapping picture (paper fig. 9)": str(out / "mapping.png"),
        },
    )
    write_bytes(out / "demo.json", json.dumps(summary, indent=2, default=str).encode())
    log(f"done in {total:.1f} s. Outputs:")
    for k, v in summary["outputs"].items():
        log(f"  {k:<32s} {', '.join(v) if isinstance(v, list) else v}")
    log(
        "Open walk.glb in any glTF viewer or Blender; in Blender import walk.obj and add a "
        "Mesh Cache modifier reading walk.pc2."
    )
    return summary


def walk_keyframes(
    skeleton: Any,
    up: Any = (0.0, 1.0, 0.0),
    forward: Any = (1.0, 0.0, 0.0),
    period: float = 1.0,
    cycles: int = 2,
    swing_deg: float = 18.0,
    knee_deg: float = 15.0,
    fps: int = 30,
) -> dict[str, Any]:
    """A trot for any skeleton with four feet, as a key-frame JSON object (docs/
    skeleton.md, ``layeranim.keyframes``): the four lowest ends are the feet; each leg
    swings about the side axis at the first joint below its fork and bends at the next,
    diagonal pairs in phase; the chain that ends farthest back wags; the root moves
    forward by the stride. Eight keys per cycle, slerped between."""
    from layeranim_rs.io import skeleton_json

    up_v = np.asarray(up, np.float64)
    fwd = np.asarray(forward, np.float64)
    side = np.cross(fwd, up_v)  # rotating "down" about it by +θ swings forward
    pos = skeleton.rest_positions()
    names = list(skeleton.names)
    n = len(names)
    leaves = [i for i in range(n) if not skeleton.children(i)]
    if len(leaves) < 4:
        raise ValueError(f"a walk needs four feet; the skeleton has {len(leaves)} ends")
    feet = sorted(leaves, key=lambda i: float(pos[i] @ up_v))[:4]

    def chain_up(j: int) -> list[int]:
        """From a foot up to (not including) the first joint with several children."""
        out = [j]
        while (
            skeleton.parents[out[-1]] >= 0
            and len(skeleton.children(skeleton.parents[out[-1]])) == 1
        ):
            out.append(skeleton.parents[out[-1]])
        return out[::-1]  # top first

    def quat(axis: Any, deg: float) -> list[float]:
        a = np.radians(deg) / 2
        x, y, z = np.asarray(axis) * np.sin(a)
        return [float(x), float(y), float(z), float(np.cos(a))]

    keys_per_cycle = 8
    times = [period * k / keys_per_cycle for k in range(cycles * keys_per_cycle + 1)]
    tracks: dict[str, Any] = {}
    leg_length = 0.0
    for foot in feet:
        leg = chain_up(foot)
        leg_length = max(leg_length, float(np.linalg.norm(pos[leg[0]] - pos[foot])))
        front = float(pos[foot] @ fwd) > float(np.median([pos[f] @ fwd for f in feet]))
        left = float(pos[foot] @ side) > float(np.median([pos[f] @ side for f in feet]))
        phase = 0.0 if front == left else 0.5  # diagonal pairs together
        hip, knee = leg[0], leg[1] if len(leg) > 2 else None
        swing, bend = [], []
        for t in times:
            ph = 2 * np.pi * (t / period + phase)
            swing.append(quat(side, swing_deg * np.sin(ph)))
            # the knee folds while the leg swings forward (cos > 0), back for hind legs
            fold = knee_deg * max(0.0, np.cos(ph)) * (1.0 if front else -1.0)
            bend.append(quat(side, -fold))
        tracks[names[hip]] = {"times": times, "rotations": swing}
        if knee is not None:
            tracks[names[knee]] = {"times": times, "rotations": bend}
    # the tail: the end farthest back that is not a foot wags side to side
    others = [i for i in leaves if i not in feet]
    if others:
        tail = min(others, key=lambda i: float(pos[i] @ fwd))
        base = chain_up(tail)[0]
        tracks[names[base]] = {
            "times": times,
            "rotations": [quat(up_v, 20.0 * np.sin(2 * np.pi * 2 * t / period)) for t in times],
        }
    stride = 2.0 * leg_length * np.sin(np.radians(swing_deg))
    root0 = pos[skeleton.root]
    bob = 0.02 * leg_length
    root = {
        "times": times,
        "translations": [
            (
                root0 + fwd * stride * t / period + up_v * bob * np.cos(4 * np.pi * t / period)
            ).tolist()
            for t in times
        ],
    }
    return {
        "format": "layeranim.keyframes",
        "version": 1,
        "fps": fps,
        "skeleton": skeleton_json.to_object(skeleton),
        "root": root,
        "tracks": tracks,
    }


def edge_stretch(rest: Any, faces: Any, moved: Any) -> float:
    """The largest ratio of an edge's length to its rest length (the stretch of
    ``benchmarks.deform_quality``; the fold inside a bend compresses, which it leaves
    out)."""
    f = np.asarray(faces, np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    r = np.linalg.norm(rest[e[:, 0]] - rest[e[:, 1]], axis=1)
    m = np.linalg.norm(moved[e[:, 0]] - moved[e[:, 1]], axis=1)
    ok = r > 1e-9 * float(np.ptp(rest, axis=0).max())
    ratio = m[ok] / r[ok]
    return float(ratio.max())


def run_quadruped_demo(
    out_dir: str | Path, log: Callable[[str], None] = print, fps: float = 30.0
) -> dict[str, Any]:
    """``layeranim demo --subject quadruped``: a procedurally made animal scanned,
    fused, given an automatic skeleton and a control model generated from the scan,
    bound, walked by a key-framed trot, exported and pictured."""
    import layeranim_rs as la
    from layeranim_rs.fusion import decimate, fuse
    from layeranim_rs.motion import load_motion
    from layeranim_rs.pipeline.animate import export_animation
    from layeranim_rs.pipeline.bundle import save_bundle
    from layeranim_rs.pipeline.layered import build, to_bundle
    from layeranim_rs.pipeline.library import animal_subject
    from layeranim_rs.render import render_mesh
    from layeranim_rs.sensor.patches import sweep_patches
    from layeranim_rs.sensor.simulator import simulate

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}

    @contextmanager
    def step(name: str) -> Any:
        t = time.perf_counter()
        yield
        timings[name] = time.perf_counter() - t
        log(f"  {name:<34s} {timings[name]:6.2f} s")

    log(f"layeranim demo --subject quadruped → {out}/")
    with step("1. make the animal"):
        subject, _truth = animal_subject()
    log(f"     subject: {subject.n_vertices:,} vertices, {subject.n_faces:,} faces")
    with step("2. scan it (simulated stripe sensor)"):
        scan = simulate(subject, sweeps=32, stripes_per_sweep=120, points_per_stripe=256, seed=11)
        patches = sweep_patches(scan.frames)
    log(
        f"     {scan.counts['valid']:,} points in {len(patches)} patches, "
        f"σ = {scan.sigma * 1000:.2f} mm"
    )
    with step("3. fuse + optimise"):
        fused = fuse([p.mesh for p in patches], voxel_size=0.006, sigma=scan.sigma)
        highres = decimate(fused, target_faces=min(fused.n_faces, 60_000))
    topo = fused.topology()
    log(
        f"     fused: {fused.n_faces:,} faces, {topo['components']} component(s), "
        f"{len(topo['boundary_loops'])} boundary loop(s) → high-res {highres.n_faces:,} faces"
    )
    la.save_mesh(highres, out / "highres.ply")
    with step("4. auto skeleton, control, bind"):
        model, brep = build(
            highres,
            library=None,
            skeleton="auto",
            control_faces=1500,
            log=lambda m: log("     " + m),
        )
    sb = model.reports()["surface_binding"]
    log(
        f"     {len(model.skeleton.names)} joints; control {model.control.n_faces} faces; "
        f"high-res: {sb['inside']:,} inside normal volumes, {sb['fallback']} by fallback"
    )
    with step("5. key-frame a trot"):
        keys = walk_keyframes(model.skeleton, fps=round(fps))
        kpath = out / "trot.json"
        kpath.write_text(json.dumps(keys, indent=1))
        motion = load_motion(kpath)
    log(f"     {motion.frames} frames at {motion.fps:.0f} fps → {kpath.name}")
    with step("6. animate, check, export"):
        worst, nan = 1.0, False
        rest = np.asarray(model.highres.vertices, np.float64)
        for _f, _c, h in model.animate(motion):
            nan |= not bool(np.isfinite(h).all())
            worst = max(worst, edge_stretch(rest, model.highres.faces, np.asarray(h, np.float64)))
        frames = range(motion.frames)
        pc2 = export_animation(model, motion, out / "trot.pc2", "pc2", frames, progress=False)
        glb = export_animation(model, motion, out / "trot.glb", "glb", frames, progress=False)
        save_bundle(to_bundle(model, {"demo": "quadruped"}), out / "model.lam")
    log(f"     worst high-res edge stretch {worst:.3f}×, NaN: {nan}")
    with step("7. pictures"):
        sheet_range = range(0, motion.frames, max(1, motion.frames // 8))[:8]
        x0 = model.skeleton.rest_positions()[0, 0]
        # the trot in place along x (the animal walks along x)
        _pictures(model, motion, sheet_range, out / "trot.png", lambda j: [j[0, 0] - x0, 0.0, 0.0],
                  view="front", size=(320, 240), columns=4, mapping_size=(640, 480))  # fmt: skip
        render_mesh(
            model.control,
            out / "control.png",
            view=(35.0, 20.0),
            size=(640, 480),
            skeleton=model.skeleton,
        )
    total = sum(timings.values())
    summary = {
        "timings": timings,
        "total_seconds": total,
        "joints": len(model.skeleton.names),
        "auto_skeleton": brep.auto.summary() if brep.auto else None,
        "control": brep.control.summary() if brep.control else None,
        "warnings": brep.warnings,
        "worst_edge_stretch": worst,
        "nan": nan,
        "outputs": {
            "high-res mesh": str(out / "highres.ply"),
            "layered model": str(out / "model.lam"),
            "key-frames": str(kpath),
            "PC2 + rest OBJ": [str(p) for p in pc2],
            "glTF": str(glb[0]),
            "contact sheet": str(out / "trot.png"),
            "mapping picture": str(out / "mapping.png"),
            "control + skeleton": str(out / "control.png"),
        },
    }
    (out / "demo.json").write_text(json.dumps(summary, indent=2, default=str))
    log(f"done in {total:.1f} s. Outputs:")
    for k, v in summary["outputs"].items():
        log(f"  {k:<32s} {', '.join(v) if isinstance(v, list) else v}")
    return summary


def _pictures(
    model: Any,
    motion: Any,
    frames: range,
    sheet: Path,
    shift: Any,
    view: str,
    size: tuple[int, int],
    columns: int,
    mapping_size: tuple[int, int],
) -> None:
    """The demo's contact sheet of ``frames`` (each frame moved back by ``shift(joint
    positions)``, so the figure stays in view) and ``mapping.png`` beside it, the
    paper's fig. 9 in the core's colouring."""
    from layeranim_rs.render import render_frames, render_mesh, save_png

    verts, joints = [], []
    for f, _c, h in model.animate(motion, frames):
        j = model.skeleton.fk(motion.pose(f))[0]
        d = np.asarray(shift(j), dtype=np.float64)
        verts.append(h - d)
        joints.append(j - d)
    picture = render_frames(
        model.highres, verts, joints, model.skeleton, labels=[f"frame {f}" for f in frames],
        view=view, size=size, columns=columns,
    )  # fmt: skip
    save_png(picture, sheet)
    colours = model.surface_binding.face_colours(model.highres)
    render_mesh(model.highres, sheet.parent / "mapping.png", view="front", size=mapping_size,
                colors=colours)  # fmt: skip
