"""Animate a layered model with a motion clip and write the result in formats other
tools open: OBJ sequences, PC2 point caches beside the rest-pose OBJ (Blender's Mesh
Cache modifier), glTF binary with morph-target animation, USD (with usd-core)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from layeranim_rs.io import registry
from layeranim_rs.pipeline.layered import LayeredModel

#: The animation formats by name (the writers are chosen in io/registry.py).
FORMATS = tuple(f.name for f in registry.formats("animation", "save"))


def parse_frames(text: str | None, n: int) -> range:
    """``A:B`` or ``A:B:STEP`` (B exclusive, Python-style, negatives from the end) →
    a range within ``0..n``."""
    if text is None:
        return range(n)
    parts = text.split(":")
    if not 1 <= len(parts) <= 3:
        raise ValueError(f"--frames must be A:B or A:B:STEP, got {text!r}")
    try:
        vals = [int(p) if p.strip() else None for p in parts]
    except ValueError:
        raise ValueError(f"--frames must be integers A:B[:STEP], got {text!r}") from None
    if len(parts) == 1:
        if vals[0] is None:
            raise ValueError("--frames needs a number")
        return range(vals[0], vals[0] + 1)
    r = range(n)[slice(*vals)]
    if len(r) == 0:
        raise ValueError(f"--frames {text} selects no frame of the clip's {n}")
    return r


def export_animation(
    model: LayeredModel,
    motion: Any,
    out: str | os.PathLike[str],
    fmt: str,
    frames: range | None = None,
    control_only: bool = False,
    progress: bool | None = None,
) -> list[Path]:
    """Deform the model through ``frames`` of ``motion`` (already on the model's
    skeleton) and write ``fmt`` to ``out`` (a file, or a folder for ``obj``).
    Returns the files written, the main file first (as ``save_animation``: the PC2
    before its rest-pose OBJ)."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    frames = frames if frames is not None else range(motion.frames)
    mesh = model.control if control_only else model.highres
    texture = None if control_only else model.texture
    step = frames.step if len(frames) > 1 else 1
    fps = motion.fps / step

    class _Frames:
        """The deformed frames, computed as the writer asks for them; its length lets
        every writer size the output (and refuse an impossible one) before any work."""

        def __len__(self) -> int:
            return len(frames)

        def __iter__(self) -> Any:
            for _f, c, h in model.animate(motion, frames, control_only=control_only):
                yield (c if control_only else h).copy()

    def gen() -> Any:
        return _Frames()

    out = Path(out)
    options: dict[str, Any] = {"fps": fps, "texture": texture, "progress": progress}
    if fmt == "pc2":
        options.update(start_frame=float(frames.start), sample_rate=float(step))
    written: list[Path] = registry.save("animation", out, mesh, gen(), format=fmt, **options)
    return written
