"""Frame generators shared by the sensor tests (not a test module)."""

from __future__ import annotations

import numpy as np

from layeranim_rs.sensor.protocol import Frame


def random_frames(
    n_frames: int, seed: int = 0, points: tuple[int, int] = (0, 120), frames_per_sweep: int = 7
) -> list[Frame]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n_frames):
        n = int(rng.integers(points[0], points[1] + 1))
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        k = i % frames_per_sweep
        out.append(
            Frame(
                seq=i,
                sweep=i // frames_per_sweep,
                timestamp_us=1000 * i + int(rng.integers(0, 100)),
                position=rng.normal(size=3).astype(np.float32),
                quaternion=q.astype(np.float32),
                points=rng.normal(size=(n, 3)).astype(np.float32),
                valid=rng.random(n) < 0.8,
                sweep_start=k == 0,
                sweep_end=k == frames_per_sweep - 1,
            )
        )
    return out


def uv_sphere(radius: float = 1.0, rings: int = 160, segs: int = 320):
    """A UV sphere at the origin with outward faces: vertices (n,3) f32, faces (m,3) u32."""
    th = np.linspace(0, np.pi, rings + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, segs, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    v = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    v = np.vstack([[0, 0, 1], v, [0, 0, -1]]) * radius
    last = len(v) - 1

    def at(r, s):
        return 1 + (r - 1) * segs + s % segs

    s = np.arange(segs)
    f = [
        np.stack([np.zeros(segs, int), at(1, s), at(1, s + 1)], 1),
        np.stack([np.full(segs, last), at(rings - 1, s + 1), at(rings - 1, s)], 1),
    ]
    for r in range(1, rings - 1):
        f.append(np.stack([at(r, s), at(r + 1, s), at(r + 1, s + 1)], 1))
        f.append(np.stack([at(r, s), at(r + 1, s + 1), at(r, s + 1)], 1))
    return v.astype(np.float32), np.vstack(f).astype(np.uint32)


def torus(big: float = 1.0, small: float = 0.35, nu: int = 120, nv: int = 60):
    """A closed torus around z with outward faces."""
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    w = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    uu, ww = np.meshgrid(u, w, indexing="ij")
    r = big + small * np.cos(ww)
    v = np.stack([r * np.cos(uu), r * np.sin(uu), small * np.sin(ww)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    f = np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    )
    return v.astype(np.float32), f.astype(np.uint32)
