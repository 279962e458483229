"""Hole filling against pymeshlab's ``meshing_close_holes``, on the same meshes in the
same run: holes closed, time, folded triangles, distance of the fill to the truth.

Meshes: a unit sphere with a round, a star-shaped and an elongated hole; a torus
with a hole across its inner (saddle) equator; the Stanford bunny scans fused at 1 mm
(when ../shared/data is present), whose truth is the Stanford reconstruction.

pymeshlab (MeshLab's "Close Holes": ear clipping with a self-intersection check,
optionally refined) is run by the interpreter named by ``$PYMESHLAB_PYTHON`` (a
separate venv, so it never enters the test environment), else by this one if it
imports pymeshlab; otherwise its rows say so. "folded": fill triangles with an
edge-adjacent triangle facing more than 90° away. "distance": over the fill's
vertices, edge midpoints and centroids, to the true surface (mean / max).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import layeranim_rs as la

_PEER = r"""
import json, sys, time
import numpy as np
import pymeshlab
src, dst, max_edges, refine = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4] == "1"
v = np.load(src + ".v.npy").astype(np.float64); f = np.load(src + ".f.npy").astype(np.int32)
best = None
for _ in range(2):
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v, face_matrix=f))
    t = time.perf_counter()
    ms.meshing_close_holes(maxholesize=max_edges, selfintersection=True, refinehole=refine)
    t = time.perf_counter() - t
    best = t if best is None else min(best, t)
m = ms.current_mesh()
np.save(dst + ".v.npy", m.vertex_matrix()); np.save(dst + ".f.npy", m.face_matrix())
print(json.dumps({"time": best}))
"""


def _peer_python() -> str | None:
    env = os.environ.get("PYMESHLAB_PYTHON")
    if env:
        return env
    try:
        import pymeshlab  # type: ignore[import-not-found]  # noqa: F401
    except ImportError:
        return None
    return sys.executable


def _icosphere(levels: int) -> la.TriMesh:
    t = (1 + 5**0.5) / 2
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
         [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]  # fmt: skip
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]  # fmt: skip
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    for _ in range(levels):
        mid: dict[tuple[int, int], int] = {}
        nf = []
        for a, b, c in f:
            m = []
            for x, y in ((a, b), (b, c), (c, a)):
                key = (min(x, y), max(x, y))
                if key not in mid:
                    p = verts[x] + verts[y]
                    verts.append(p / np.linalg.norm(p))
                    mid[key] = len(verts) - 1
                m.append(mid[key])
            nf += [[a, m[0], m[2]], [b, m[1], m[0]], [c, m[2], m[1]], m]
        f = nf
    return la.TriMesh(np.array(verts, np.float32), np.array(f, np.uint32))


def _cut(m: la.TriMesh, drop: np.ndarray) -> la.TriMesh:
    return la.TriMesh(m.vertices, np.ascontiguousarray(m.faces[~drop]))


def _polar(c: np.ndarray, d: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    dd = np.asarray(d, float) / np.linalg.norm(d)
    u = np.cross(dd, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    w = np.cross(dd, u)
    near = c @ dd > 0
    q = c / np.where(near, c @ dd, 1.0)[:, None] - dd
    return np.hypot(q @ u, q @ w), np.arctan2(q @ w, q @ u), near


def sphere_case() -> tuple[str, la.TriMesh, Callable[[np.ndarray], np.ndarray]]:
    s = _icosphere(5)
    c = s.vertices[s.faces].astype(np.float64).mean(1)
    c /= np.linalg.norm(c, axis=1)[:, None]
    r0, _, n0 = _polar(c, [1, 0.2, 0.1])
    r1, a1, n1 = _polar(c, [-0.3, 1, 0.2])
    r2, a2, n2 = _polar(c, [0.1, -0.2, -1])
    drop = (n0 & (r0 < 0.35)) | (n1 & (r1 < 0.22 * (1 + 0.55 * np.cos(5 * a1))))
    drop |= n2 & ((r2 * np.cos(a2) / 0.7) ** 2 + (r2 * np.sin(a2) / 0.1) ** 2 < 1)
    return "sphere, 3 holes", _cut(s, drop), lambda p: np.abs(np.linalg.norm(p, axis=1) - 1)


def torus_case() -> tuple[str, la.TriMesh, Callable[[np.ndarray], np.ndarray]]:
    big, small, nu, nv = 1.0, 0.35, 240, 120
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    w = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    uu, ww = np.meshgrid(u, w, indexing="ij")
    r = big + small * np.cos(ww)
    v = np.stack([r * np.cos(uu), r * np.sin(uu), small * np.sin(ww)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    f = np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    )
    m = la.TriMesh(v.astype(np.float32), f.astype(np.uint32))
    cc = m.vertices[m.faces].astype(np.float64).mean(1)
    ang = np.arctan2(cc[:, 1], cc[:, 0])
    drop = ((ang / 0.35) ** 2 + (cc[:, 2] / 0.25) ** 2 < 1) & (np.hypot(cc[:, 0], cc[:, 1]) < big)

    def dist(p: np.ndarray) -> np.ndarray:
        q = np.hypot(p[:, 0], p[:, 1]) - big
        return np.abs(np.hypot(q, p[:, 2]) - small)

    return "torus, saddle hole", _cut(m, drop), dist


def bunny_case() -> tuple[str, la.TriMesh, Callable[[np.ndarray], np.ndarray]] | None:
    data = Path(
        os.environ.get(
            "LAYERANIM_SHARED_DATA", Path(__file__).parents[3].parent / "shared" / "data"
        )
    )
    conf, ref = data / "bunny_scans" / "bun.conf", data / "bunny_reference" / "bun_zipper.ply"
    if not (conf.exists() and ref.exists()):
        return None
    m = la.fuse(conf, voxel_size=0.001)
    tree = la.AabbTree(la.load_mesh(ref))
    return "bunny fused at 1 mm", m, lambda p: tree.closest_points(p.astype(np.float32))[2]


def _new_faces(before: la.TriMesh, v: np.ndarray, f: np.ndarray) -> np.ndarray:
    old = {tuple(sorted(t)) for t in before.faces.tolist()}
    return np.array([k for k, t in enumerate(f.tolist()) if tuple(sorted(t)) not in old], int)


def _measure(
    before: la.TriMesh, v: np.ndarray, f: np.ndarray, truth: Callable[[np.ndarray], np.ndarray]
) -> dict[str, float]:
    out = la.TriMesh(np.ascontiguousarray(v, np.float32), np.ascontiguousarray(f, np.uint32))
    new = _new_faces(before, v, f)
    loops = len(before.topology()["boundary_loops"]) - len(out.topology()["boundary_loops"])
    n = out.face_normals().astype(np.float64)
    ff = f.astype(np.int64)
    key = {}
    for k, t in enumerate(ff.tolist()):
        for j in range(3):
            key[(t[j], t[(j + 1) % 3])] = k
    sel = set(new.tolist())
    folded: set[int] = set()
    for (a, b), k in key.items():
        o = key.get((b, a))
        if o is not None and (k in sel or o in sel) and n[k] @ n[o] < 0:
            folded.update(x for x in (k, o) if x in sel)
    if len(new):
        p = v[ff[new]].astype(np.float64)
        samples = np.concatenate(
            [p.reshape(-1, 3), p.mean(1), (p + np.roll(p, 1, 1)).reshape(-1, 3) / 2]
        )
        d = truth(samples)
        mean, worst = float(d.mean()), float(d.max())
    else:
        mean = worst = float("nan")
    return {"closed": loops, "faces": len(new), "folded": len(folded), "mean": mean, "max": worst}


def main() -> None:
    cases = [sphere_case(), torus_case()]
    print("building the fused bunny (1 mm) …", file=sys.stderr)
    b = bunny_case()
    if b is not None:
        cases.append(b)
    peer = _peer_python()
    max_edges = 400
    print(f"limit: loops of at most {max_edges} edges, both tools\n")
    print("| mesh | tool | loops | closed | time (s) | fill faces | folded | distance mean | max |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, mesh, truth in cases:
        loops = len(mesh.topology()["boundary_loops"])
        for fair in (True, False):
            best = float("inf")
            for _ in range(2):
                t = time.perf_counter()
                out, _rep = la.fill_holes(mesh, max_edges=max_edges, fair=fair)
                best = min(best, time.perf_counter() - t)
            r = _measure(mesh, out.vertices, out.faces, truth)
            tool = "layeranim fill_holes" + ("" if fair else " (no fairing)")
            print(
                f"| {name} | {tool} | {loops} | {r['closed']} | {best:.3f} | {r['faces']:,} | "
                f"{r['folded']} | {r['mean']:.2e} | {r['max']:.2e} |"
            )
        for refine in (False, True):
            tool = "pymeshlab close_holes" + (" (refined)" if refine else "")
            if peer is None:
                print(
                    f"| {name} | {tool} | {loops} | – | – | – | – | – "
                    "| not installed: set PYMESHLAB_PYTHON |"
                )
                continue
            with tempfile.TemporaryDirectory() as tmp:
                src, dst = os.path.join(tmp, "in"), os.path.join(tmp, "out")
                np.save(src + ".v.npy", mesh.vertices)
                np.save(src + ".f.npy", mesh.faces)
                run = subprocess.run(
                    [peer, "-c", _PEER, src, dst, str(max_edges), "1" if refine else "0"],
                    capture_output=True,
                    text=True,
                )
                if run.returncode != 0:
                    msg = run.stderr.strip().splitlines()[-1:] or ["failed"]
                    print(f"| {name} | {tool} | {loops} | – | – | – | – | – | {msg[0]} |")
                    continue
                info = json.loads(run.stdout.strip().splitlines()[-1])
                v, f = np.load(dst + ".v.npy"), np.load(dst + ".f.npy")
            r = _measure(mesh, v, f, truth)
            print(
                f"| {name} | {tool} | {loops} | {r['closed']} | {info['time']:.3f} "
                f"| {r['faces']:,} | {r['folded']} | {r['mean']:.2e} | {r['max']:.2e} |"
            )


if __name__ == "__main__":
    main()
