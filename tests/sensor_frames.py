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
