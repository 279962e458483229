"""FK and joint frames of real clips through the Python API (the Rust kernels have
their own benchmark, ``cargo bench --no-default-features --bench fk``)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from layeranim_rs import Skeleton
from layeranim_rs.motion import load_motion


def _best(reps: int, f: Callable[[], object]) -> float:
    out = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        f()
        out = min(out, time.perf_counter() - t)
    return out


def synthetic(frames: int = 1000, joints: int = 60) -> tuple[Skeleton, np.ndarray, np.ndarray]:
    """A chain-of-limbs skeleton and a random clip."""
    rng = np.random.default_rng(0)
    parents = [-1] + [max(0, i - 1 - (i % 7 == 0) * 5) for i in range(1, joints)]
    skel = Skeleton([f"j{i}" for i in range(joints)], parents, rng.normal(size=(joints, 3)))
    q = rng.normal(size=(frames, joints, 4))
    q /= np.linalg.norm(q, axis=2, keepdims=True)
    return skel, q, rng.normal(size=(frames, 3))


def main(argv: list[str] | None = None) -> None:
    rows = []
    s, q, t = synthetic()
    rows.append(("synthetic 1000 × 60", _best(20, lambda: s.fk_clip(q, t)), 1000))
    data = Path(argv[0]) if argv else Path(__file__).resolve().parents[3] / "../shared/data"
    for f in sorted((data / "mocap_bvh").glob("*/*.bvh")):
        m = load_motion(f)
        rows.append((f"{f.name} {m.frames} × {len(m.skeleton)}", _best(5, m.fk), m.frames))
        pos, rot = m.fk()
        rows.append(
            (
                f"  joint frames {f.name}",
                _best(5, lambda m=m, pos=pos, rot=rot: m.skeleton.clip_frames(pos, rot)),
                m.frames,
            )
        )
    print("| clip (frames × joints) | best time | per frame |")
    print("|---|---:|---:|")
    for name, sec, n in rows:
        print(f"| {name} | {sec * 1e3:.3f} ms | {sec * 1e6 / n:.2f} µs |")


if __name__ == "__main__":
    main(sys.argv[1:])
