"""Export and bundle throughput on a textured mesh (Spot when ../shared/data is
present, else a generated UV sphere of similar size). Prints a Markdown table.

    python -m layeranim_rs.benchmarks.export [frames]
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from layeranim_rs import TriMesh
from layeranim_rs.io.bundle import Bundle, load_bundle, save_bundle
from layeranim_rs.io.gltf_export import export_glb
from layeranim_rs.io.pc2 import read_pc2, write_pc2
from layeranim_rs.io.texture import Texture


def _subject() -> tuple[TriMesh, Texture | None, str]:
    data = Path(
        os.environ.get("LAYERANIM_SHARED_DATA", Path(__file__).parents[3] / "../shared/data")
    )
    spot = data / "spot" / "spot_triangulated.obj"
    if spot.is_file():
        try:
            from layeranim_rs import load_mesh

            mesh = load_mesh(spot)
            return mesh, Texture.from_file(spot.with_name("spot_texture.png")), "Spot"
        except (ImportError, ValueError):
            pass
    n = 54
    th, ph = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, n), indexing="ij")
    v = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    v = v.reshape(-1, 3).astype(np.float32)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    f = np.concatenate([np.stack([a, c, b], -1), np.stack([b, c, d], -1)]).reshape(-1, 3)
    return TriMesh(v, f.astype(np.uint32)), None, f"UV sphere {n}x{n}"


def _frames(mesh: TriMesh, n: int) -> Iterator[np.ndarray]:
    v = mesh.vertices
    for k in range(n):
        out = v.copy()
        out[:, 0] += 0.1 * np.sin(0.2 * k + v[:, 1])
        yield out


def _time(fn: Callable[[], object]) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main(argv: list[str] | None = None) -> None:
    args = sys.argv[1:] if argv is None else argv
    n_frames = int(args[0]) if args else 100
    mesh, tex, name = _subject()
    rows: list[tuple[str, float, int | None, Path | None]] = []  # label, s, frames, file
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        t = _time(lambda: write_pc2(d / "a.pc2", _frames(mesh, n_frames)))
        rows.append(("PC2 write", t, n_frames, d / "a.pc2"))
        rows.append(("PC2 read", _time(lambda: read_pc2(d / "a.pc2")), n_frames, d / "a.pc2"))
        for label, normals, out in (("with", True, d / "a.glb"), ("without", False, d / "b.glb")):

            def glb(out: Path = out, normals: bool = normals) -> object:
                return export_glb(
                    out, mesh, _frames(mesh, n_frames), texture=tex, normals=normals,
                    progress=False,
                )  # fmt: skip

            t = _time(glb)
            rows.append((f"GLB morph targets, {label} normals", t, n_frames, out))
        try:
            from layeranim_rs.io.obj_sequence import export_obj_sequence

            k = min(n_frames, 20)
            t = _time(lambda: export_obj_sequence(d, mesh, _frames(mesh, k), progress=False))
            rows.append((f"OBJ sequence (first {k} frames)", t, k, d / "frame_0001.obj"))
        except ImportError:
            pass
        b = Bundle(highres=mesh, texture=tex, control=mesh,
                   surface_binding={"triangle": np.zeros(mesh.n_vertices, np.uint32),
                                    "d": np.zeros(mesh.n_vertices)})  # fmt: skip
        rows.append(("bundle save", _time(lambda: save_bundle(b, d / "m.lam")), None, d / "m.lam"))
        rows.append(
            ("bundle load (validated)", _time(lambda: load_bundle(d / "m.lam")), None, None)
        )
        sizes = {r[0]: r[3].stat().st_size if r[3] else None for r in rows}
    print(f"### Export ({name}: {mesh.n_vertices} vertices, {mesh.n_faces} faces, "
          f"{n_frames} frames)\n")  # fmt: skip
    print("| step | seconds | frames/s | file MB |")
    print("|---|---:|---:|---:|")
    for label, secs, frames, _ in rows:
        per = f"{frames / secs:,.0f}" if frames else "–"
        size = sizes[label]
        mb = f"{size / 1e6:.2f}" if size is not None else "–"
        note = " (per file)" if label.startswith("OBJ") else ""
        print(f"| {label} | {secs:.3f} | {per} | {mb}{note} |")


if __name__ == "__main__":
    main()
