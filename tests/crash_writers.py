"""The multi-file writers the crash-safety tests run, each in two versions ("old",
"new") with different content, so a folder can be told apart as: the old set
intact, the new set complete, or a mix.

Run as a script (``python tests/crash_writers.py KIND VERSION FOLDER``) it prints
``ready`` once imported and then writes, so a parent can kill it mid-way.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from layeranim_rs import TriMesh

KINDS = ("pc2", "objseq", "recording", "obj")


def grid_mesh(n: int) -> TriMesh:
    """An n×n vertex sheet (2(n-1)² triangles)."""
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    v = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1).astype(np.float32)
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    f = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.uint32)
    return TriMesh(v, f)


def _frames(mesh: TriMesh, n: int, version: str) -> np.ndarray:
    lift = 0.0 if version == "old" else 1.0
    v = mesh.vertices
    return np.stack([v + np.float32([0, 0, 0.01 * k + lift]) for k in range(n)])


def write(kind: str, version: str, folder: Path, size: int = 40) -> None:
    """Write the ``version`` output set of ``kind`` into ``folder``."""
    big = version == "new"
    mesh = grid_mesh(size)
    if kind == "pc2":
        from layeranim_rs.io.obj_sequence import export_pc2_with_obj

        export_pc2_with_obj(folder / "a.pc2", mesh, _frames(mesh, 12 if big else 8, version))
    elif kind == "objseq":
        from layeranim_rs.io.obj_sequence import export_obj_sequence

        # the old sequence is longer: its extra frames must not survive the new one
        n = 4 if big else 6
        export_obj_sequence(folder / "seq", mesh, _frames(mesh, n, version), progress=False)
    elif kind == "recording":
        from layeranim_rs.sensor.simulator import simulate, write_recording

        scan = simulate(
            mesh, sweeps=3, stripes_per_sweep=30 if big else 20, points_per_stripe=64, seed=1
        )
        write_recording(scan, folder / "scan.rec")
    elif kind == "obj":
        from layeranim_rs import save_mesh

        m = TriMesh(_frames(mesh, 1, version)[0], mesh.faces, material_name="skin")
        save_mesh(m, folder / "m.obj")
    else:
        raise ValueError(kind)


if __name__ == "__main__":
    kind, version, folder = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    size = int(sys.argv[4]) if len(sys.argv) > 4 else 40
    print("ready", flush=True)
    write(kind, version, folder, size)
    print("done", flush=True)
