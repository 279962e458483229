"""Sensor benchmarks: protocol decoding throughput, the simulator on a 100k-triangle
mesh, stripes → patches, calibration. ``python -m layeranim_rs.benchmarks.sensor``."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from layeranim_rs import TriMesh
from layeranim_rs.sensor import calibration, patches, protocol, simulator


def torus(nu: int = 320, nv: int = 160, big: float = 0.1, small: float = 0.035) -> TriMesh:
    """A closed torus of ``2·nu·nv`` triangles (102,400 by default)."""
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
    return TriMesh(v.astype(np.float32), f.astype(np.uint32))


def sphere_mesh(radius: float, rings: int = 160, segs: int = 320) -> TriMesh:
    """A UV sphere at the origin, outward faces."""
    th = np.linspace(0, np.pi, rings + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, segs, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    v = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    v = np.vstack([[0, 0, 1], v, [0, 0, -1]]) * radius
    last = len(v) - 1
    s = np.arange(segs)

    def at(r: int, k: Any) -> Any:
        return 1 + (r - 1) * segs + k % segs

    f = [
        np.stack([np.zeros(segs, int), at(1, s), at(1, s + 1)], 1),
        np.stack([np.full(segs, last), at(rings - 1, s + 1), at(rings - 1, s)], 1),
    ]
    for r in range(1, rings - 1):
        f.append(np.stack([at(r, s), at(r + 1, s), at(r + 1, s + 1)], 1))
        f.append(np.stack([at(r, s), at(r + 1, s + 1), at(r, s + 1)], 1))
    return TriMesh(v.astype(np.float32), np.vstack(f).astype(np.uint32))


def _best(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def _cpu() -> float:
    """CPU seconds of this process (all threads): independent of machine load."""
    return time.process_time()


def _decode_chunked(data: bytes, chunk: int = 1 << 16) -> protocol.DecoderStats:
    d = protocol.Decoder()
    for i in range(0, len(data), chunk):
        d.feed(data[i : i + chunk])
    d.finish()
    return d.stats


def run() -> list[tuple[str, str, str]]:
    rows: list[tuple[str, str, str]] = []
    mesh = torus()
    c0 = _cpu()
    t_sim, scan = _best(lambda: simulator.simulate(mesh, sweeps=100, seed=1), repeat=1)
    cpu = _cpu() - c0
    n_rays = len(scan.frames) * scan.frames[0].points.shape[0]
    rows.append(
        (
            f"simulate 100 sweeps × 120 stripes × 256 points, {mesh.n_faces:,}-triangle torus",
            f"{t_sim:.2f} s wall, {cpu:.2f} s CPU",
            f"{n_rays / t_sim / 1e6:.2f} M samples/s (+ camera occlusion rays); "
            f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}",
        )
    )
    t_enc, data = _best(scan.encode, repeat=1)
    rows.append(
        ("encode frames", f"{len(data) / t_enc / 1e6:.0f} MB/s", f"{len(data) / 1e6:.1f} MB")
    )
    sub = data[:40_000_000]
    t_dec, st = _best(lambda: _decode_chunked(sub))
    rows.append(
        (
            "decode stream (256-point stripes, 64 KiB chunks)",
            f"{len(sub) / t_dec / 1e6:.0f} MB/s",
            f"{st.frames / t_dec:,.0f} frames/s; "
            f"{len(sub) / t_dec / 92_160:,.0f}× a 921,600-baud line",
        )
    )
    rng = np.random.default_rng(0)
    arr = np.frombuffer(sub, np.uint8).copy()
    hit = rng.random(len(arr)) < 1e-4
    arr[hit] ^= 0x5A
    bad = arr.tobytes()
    t_bad, st_bad = _best(lambda: _decode_chunked(bad))
    rows.append(
        (
            "decode stream with 1e-4 byte flips",
            f"{len(bad) / t_bad / 1e6:.0f} MB/s",
            f"{st_bad.frames_missing:,} frames lost of {st_bad.frames + st_bad.frames_missing:,}",
        )
    )
    t_p, ps = _best(lambda: patches.sweep_patches(scan.frames), repeat=1)
    nf = sum(p.mesh.n_faces for p in ps)
    rows.append(("stripes → patches (100 sweeps)", f"{t_p:.2f} s", f"{nf:,} triangles"))
    sphere = sphere_mesh(0.1)
    sscan = simulator.simulate(sphere, sweeps=24, seed=2)
    t_c, cal = _best(lambda: calibration.calibrate(sscan.frames, 0.1))
    rows.append(
        (
            "calibrate on a simulated sphere scan (24 sweeps)",
            f"{t_c * 1e3:.0f} ms",
            f"{cal.points:,} points; σ {cal.sigma:.4g} vs true {sscan.sigma:.4g} "
            f"({100 * (cal.sigma / sscan.sigma - 1):+.1f} %)",
        )
    )
    return rows


def main() -> None:
    rows = run()
    print("| sensor benchmark | time / rate | notes |")
    print("|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} |")


if __name__ == "__main__":
    main()
