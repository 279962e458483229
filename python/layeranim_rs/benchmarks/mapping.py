"""Surface binding benchmark (SPEC §2.2–2.3) from Python.

Binds a 1M-vertex bumpy torus onto a 2,048-triangle control torus, then times the
per-frame ``deform_into`` against a numpy implementation of eq. 11 and against the
machine's copy bandwidth measured in the same run (two threads copying halves of a
buffer; numpy releases the GIL), and prints the fraction of that roofline reached.
``python -m layeranim_rs.benchmarks.mapping [--vertices N]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from layeranim_rs._core import SurfaceBinding, TriMesh


def torus(nu: int, nv: int, bumps: float = 0.0) -> TriMesh:
    """A closed torus grid ``nu × nv`` (major radius 1, minor 0.35)."""
    u = np.arange(nu)[:, None] / nu * 2 * np.pi
    w = np.arange(nv)[None, :] / nv * 2 * np.pi
    r = 0.35 * (1 + bumps * np.sin(7 * u) * np.cos(5 * w))
    rr = 1 + r * np.cos(w)
    v = np.stack(
        np.broadcast_arrays(rr * np.cos(u), r * np.sin(w), rr * np.sin(u)), axis=-1
    ).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    f = np.stack([np.stack([a, d, c], -1), np.stack([a, c, b], -1)], axis=2).reshape(-1, 3)
    return TriMesh(np.ascontiguousarray(v, np.float32), np.ascontiguousarray(f, np.uint32))


def _best(reps: int, fn: Callable[[], object]) -> float:
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def _cpu_best(reps: int, fn: Callable[[], object]) -> float:
    best = float("inf")
    for _ in range(reps):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def eq11_numpy(
    control_vertices: np.ndarray,
    normals: np.ndarray,
    control_faces: np.ndarray,
    faces: np.ndarray,
    alpha_beta: np.ndarray,
    offsets: np.ndarray,
) -> np.ndarray:
    """Eq. 11 in numpy (normals given): ``P' = Σ w_k (V'_k + d N'_k)``."""
    t = control_faces[faces]
    a = alpha_beta[:, :1]
    b = alpha_beta[:, 1:]
    g = 1 - a - b
    d = offsets[:, None]
    v, n = control_vertices, normals
    out: np.ndarray = (
        a * (v[t[:, 0]] + d * n[t[:, 0]])
        + b * (v[t[:, 1]] + d * n[t[:, 1]])
        + g * (v[t[:, 2]] + d * n[t[:, 2]])
    )
    return out


def copy_bandwidth(nbytes: int, threads: int = 2) -> float:
    """Bytes read + written per second copying ``nbytes`` with ``threads`` threads."""
    src = np.ones(nbytes // 4, np.float32)
    dst = np.zeros_like(src)
    dst[:] = 0  # touch the pages
    parts = np.array_split(np.arange(len(src)), threads)
    spans = [(int(p[0]), int(p[-1]) + 1) for p in parts]

    with ThreadPoolExecutor(threads) as pool:

        def run() -> None:
            list(pool.map(lambda s: np.copyto(dst[s[0] : s[1]], src[s[0] : s[1]]), spans))

        t = _best(5, run)
    return 2 * nbytes / t


def main(argv: list[str] | None = None) -> None:
    """Print the table; ``argv`` (default: none, as ``python -m layeranim_rs.bench``
    calls it) may hold ``--vertices N``."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--vertices", type=int, default=1_000_000, help="high-res vertices (≈)")
    ap.add_argument(
        "--defective",
        action="store_true",
        help="a control with three holes and every 9th face flipped (a decimated scan)",
    )
    args = ap.parse_args([] if argv is None else argv)
    side = max(round(args.vertices**0.5), 8)
    control = torus(32, 32)
    if args.defective:
        f = control.faces.copy()
        f = f[~np.isin(f, [100, 400, 700]).any(axis=1)]
        f[::9] = f[::9, ::-1]
        control = TriMesh(control.vertices, np.ascontiguousarray(f))
    high = torus(side, side, bumps=0.04)
    n = high.n_vertices
    threads = os.cpu_count() or 1

    wall = _best(3, lambda: SurfaceBinding.bind(high, control))
    cpu = _cpu_best(3, lambda: SurfaceBinding.bind(high, control))
    b = SurfaceBinding.bind(high, control)
    r = b.report()

    moved = np.ascontiguousarray(
        control.vertices * np.float32([1.1, 1.0, 0.9])
        + np.float32([0, 0.1, 0]) * control.vertices[:, :1] ** 2
    )
    out = np.empty((n, 3), np.float32)
    t_rust = _best(20, lambda: b.deform_into(moved, out))
    cpu_rust = _cpu_best(20, lambda: b.deform_into(moved, out))
    normals = control.with_vertices(moved).vertex_normals()
    cf, tri, ab, d = control.faces, b.faces, b.alpha_beta, b.offsets
    t_np = _best(3, lambda: eq11_numpy(moved, normals, cf, tri, ab, d))
    ref = eq11_numpy(moved, normals, cf, tri, ab, d)
    agree = float(np.abs(ref - out).max())

    traffic = b.bytes_per_vertex + 12  # read the bind record, write the position
    bw_same = copy_bandwidth(n * traffic)
    bw_dram = copy_bandwidth(max(n * traffic, 1 << 30))

    def rate(t: float) -> str:
        return f"{n / t / 1e6:,.0f} M vertices/s"

    print(
        f"control: {control.n_faces:,} triangles; high-res: {n:,} vertices; "
        f"{threads} cores; bind report: {r['inside']:,} inside, {r['fallback']:,} fallback, "
        f"{r.get('rule_rejected', 0):,} broke the validity rule, seam edges "
        f"{r.get('seam_edges_before', 0):,} → {r.get('seam_edges_after', 0):,}\n"
    )
    print("| step | time | throughput | note |")
    print("|---|---:|---:|---|")
    print(
        f"| bind (SPEC §2.2) | {wall:.3f} s | {n / wall / 1e6:.2f} M vertices/s | "
        f"CPU {cpu:.2f} s: {cpu / threads:.3f} s on {threads} idle cores |"
    )
    print(
        f"| deform_into (eq. 11 + control normals) | {t_rust * 1e3:.2f} ms | {rate(t_rust)} | "
        f"{b.bytes_per_vertex} B/vertex bind data; CPU {cpu_rust * 1e3:.2f} ms: "
        f"{n / (cpu_rust / threads) / 1e6:,.0f} M vertices/s on {threads} idle cores |"
    )
    print(
        f"| numpy eq. 11 (normals given) | {t_np * 1e3:.1f} ms | {rate(t_np)} | "
        f"max difference {agree:.1e} |"
    )
    for label, bw in (("same working set", bw_same), ("≥ 1 GiB", bw_dram)):
        roof = bw / traffic
        print(
            f"| copy bandwidth, {label} | {bw / 1e9:.1f} GB/s | roofline "
            f"{roof / 1e6:,.0f} M vertices/s at {traffic} B/vertex | deform_into reaches "
            f"{100 * n / t_rust / roof:.0f}% |"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
