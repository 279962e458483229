"""Batch throughput with 1 and 2 local Dask workers on the same jobs, in one run.

    python -m layeranim_rs.benchmarks.batch [CLIPS]

Two subjects (the demo's procedural subject decimated to 8k faces, and a copy
scaled 0.92) are built, then animated with CLIPS short clips (default 6, cut from the
bundled CMU walk) into pc2 and glb: 2 builds + 2 × CLIPS × 2 animations. Prints a
Markdown table: seconds, tasks per second, speed-up over one worker.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import layeranim_rs as la
from layeranim_rs import batch

WALK = Path(la.__file__).parent / "data" / "cmu_02_01_walk.bvh"


def _workspace(d: Path, clips: int) -> Path:
    from layeranim_rs.pipeline.library import demo_subject

    subject, _ = demo_subject()
    a = la.decimate(subject, target_faces=8000)
    la.save_mesh(a, d / "a.ply")
    la.save_mesh(la.TriMesh((a.vertices * 0.92).astype(np.float32), a.faces), d / "b.ply")
    (d / "clips").mkdir()
    lines = WALK.read_text().splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("Frames:"))
    for k in range(clips):
        n = 60 + 20 * k
        body = lines[at + 2 : at + 2 + n]
        (d / "clips" / f"c{k}.bvh").write_text(
            "\n".join([*lines[:at], f"Frames: {n}", lines[at + 1], *body]) + "\n"
        )
    jobs = d / "jobs.toml"
    jobs.write_text(
        "[[build]]\nname = 'a'\nscan = 'a.ply'\n\n[[build]]\nname = 'b'\nscan = 'b.ply'\n\n"
        "[[animate]]\nbundles = ['a', 'b']\nmotions = ['clips/*.bvh']\n"
        "formats = ['pc2', 'glb']\nscale = 'cmu'\n"
    )
    return jobs


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    clips = next((int(a) for a in argv if a.isdigit()), 6)
    with tempfile.TemporaryDirectory() as tmp:
        jobs = _workspace(Path(tmp), clips)
        rows = []
        for workers in (1, 2):
            out = Path(tmp) / f"out{workers}"
            t0 = time.perf_counter()
            res = batch.run(jobs, out, workers=workers, progress=False, log=lambda s: None)
            dt = time.perf_counter() - t0
            assert all(r["status"] == "done" for r in res), res
            rows.append((workers, dt, len(res)))
    print(f"2 builds + {2 * clips * 2} animations (8k-face subjects, clips of 60–{40 + 20 * clips}")
    print("frames); wall time includes starting the LocalCluster\n")
    print("| workers | seconds | tasks/s | speed-up |")
    print("|---:|---:|---:|---:|")
    for workers, dt, n in rows:
        print(f"| {workers} | {dt:.1f} | {n / dt:.2f} | {rows[0][1] / dt:.2f}× |")


if __name__ == "__main__":
    main()
