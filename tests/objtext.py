"""A tiny OBJ reader for tests only (v, vt, f v[/vt[/vn]], polygons fanned), so the
render tests can use the real Spot model before the project's OBJ reader lands.
The package's own reader is ``layeranim_rs.io`` (tobj in Rust)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from layeranim_rs import TriMesh


def read_obj(path: Path) -> TriMesh:
    v: list[list[float]] = []
    vt: list[list[float]] = []
    faces: list[list[int]] = []
    uvf: list[list[int]] = []
    for line in Path(path).read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            v.append([float(x) for x in parts[1:4]])
        elif parts[0] == "vt":
            vt.append([float(x) for x in parts[1:3]])
        elif parts[0] == "f":
            corners = [c.split("/") for c in parts[1:]]
            vi = [int(c[0]) - 1 for c in corners]
            ti = [int(c[1]) - 1 if len(c) > 1 and c[1] else -1 for c in corners]
            for k in range(1, len(vi) - 1):
                faces.append([vi[0], vi[k], vi[k + 1]])
                uvf.append([ti[0], ti[k], ti[k + 1]])
    uv_ok = vt and all(i >= 0 for f in uvf for i in f)
    return TriMesh(
        np.asarray(v, dtype=np.float32),
        np.asarray(faces, dtype=np.uint32),
        uvs=np.asarray(vt, dtype=np.float32) if uv_ok else None,
        uv_faces=np.asarray(uvf, dtype=np.uint32) if uv_ok else None,
    )


def read_ascii_ply(path: Path) -> TriMesh:
    """x y z of each vertex and the triangles of an ASCII PLY (the Stanford bunny)."""
    lines = Path(path).read_text().splitlines()
    end = lines.index("end_header")
    nv = nf = 0
    for line in lines[:end]:
        p = line.split()
        if p[:2] == ["element", "vertex"]:
            nv = int(p[2])
        elif p[:2] == ["element", "face"]:
            nf = int(p[2])
    body = lines[end + 1 :]
    v = np.array([[float(x) for x in s.split()[:3]] for s in body[:nv]], dtype=np.float32)
    f = np.array([[int(x) for x in s.split()[1:4]] for s in body[nv : nv + nf]], dtype=np.uint32)
    return TriMesh(v, f)
