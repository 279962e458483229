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
    from layeranim_rs.motion import load_motion
    from layeranim_rs.pipeline.animate import export_animation
    from layeranim_rs.pipeline.bundle import save_bundle
    from layeranim_rs.pipeline.layered import build, to_bundle
    from layeranim_rs.pipeline.library import demo_subject
    from layeranim_rs.render import control_triangle_colors, render_frames, render_mesh, save_png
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
        verts, joints = [], []
        for f, _c, h in model.animate(motion, sheet_range):
            j = model.skeleton.fk(motion.pose(f))[0]
            walk = np.array([j[0, 0], 0.0, j[0, 2]])  # draw the walk in place
            verts.append(h - walk)
            joints.append(j - walk)
        sheet = render_frames(
            model.highres,
            verts,
            joints,
            model.skeleton,
            labels=[f"frame {f}" for f in sheet_range],
            view="side",
            size=(240, 360),
            columns=8,
        )
        save_png(sheet, out / "walk.png")
        fig9 = control_triangle_colors(model.highres, model.surface_binding.faces)
        render_mesh(model.highres, out / "mapping.png", view="front", size=(480, 640), colors=fig9)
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
