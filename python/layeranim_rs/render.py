"""Pictures: meshes rendered to PNG by the Rust core, contact sheets, and the
paper's diagnostics as colourings (fig. 9: the high-res mesh coloured by the control
triangle each vertex maps to; the control model by skeleton segment; a mesh by a
scalar such as fusion confidence).

The rasteriser is ``layeranim_rs._core.render`` (z-buffer, orthographic or
perspective camera, smooth/flat/unlit shading, texture, skeleton overlay,
supersampling); this module adds files (PNG via Pillow), colour helpers and layout.

>>> img = render_image(mesh, view="side", size=(640, 480))   # (480, 640, 4) uint8
>>> render_mesh(mesh, "cow.png", texture="spot_texture.png")
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import TriMesh, fit_camera
from layeranim_rs._core import render as _render
from layeranim_rs.io.atomic import write_bytes

__all__ = [
    "NAMED_VIEWS",
    "component_colors",
    "contact_sheet",
    "face_labels_from_vertex_labels",
    "fit_camera",
    "label_colors",
    "load_texture",
    "normal_colors",
    "parse_size",
    "render_frames",
    "render_image",
    "render_mesh",
    "save_png",
    "scalar_colors",
    "segment_colors",
    "skeleton_overlay",
]

U8 = npt.NDArray[np.uint8]
NAMED_VIEWS = ("front", "back", "side", "right", "left", "top", "bottom")
DEFAULT_SIZE = (640, 480)
BACKGROUND = (246, 246, 248, 255)

View = str | tuple[float, float]


# ---------------------------------------------------------------- files


def load_texture(path: str | os.PathLike[str]) -> U8:
    """Read an image file as a C-contiguous ``(h, w, 4)`` uint8 RGBA array (row 0 = top)."""
    from PIL import Image

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such texture image")
    with Image.open(p) as im:
        return np.ascontiguousarray(np.asarray(im.convert("RGBA"), dtype=np.uint8))


def save_png(image: U8, path: str | os.PathLike[str]) -> None:
    """Write an ``(h, w, 3|4)`` uint8 image as PNG, atomically."""
    from PIL import Image

    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValueError(f"image must be (h, w, 3|4) uint8; got {a.dtype} {a.shape}")
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(a), "RGBA" if a.shape[2] == 4 else "RGB").save(
        buf, format="PNG", optimize=False
    )
    write_bytes(path, buf.getvalue())


def parse_size(text: str) -> tuple[int, int]:
    """``"640x480"`` → ``(640, 480)``."""
    try:
        w, h = text.lower().split("x")
        size = (int(w), int(h))
    except ValueError:
        raise ValueError(f"size must be WIDTHxHEIGHT, e.g. 640x480; got {text!r}") from None
    if min(size) <= 0 or max(size) > 8192:
        raise ValueError(f"size must be between 1 and 8192 pixels per side; got {text!r}")
    return size


# ---------------------------------------------------------------- colours


def _hsv_to_rgb(h: npt.NDArray[Any], s: npt.NDArray[Any], v: npt.NDArray[Any]) -> U8:
    i = np.floor(h * 6.0).astype(np.int64) % 6
    f = h * 6.0 - np.floor(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    r = np.choose(i, [v, q, p, p, t, v])
    g = np.choose(i, [t, v, v, q, p, p])
    b = np.choose(i, [p, p, t, v, v, q])
    return np.ascontiguousarray(
        np.clip(np.stack([r, g, b], axis=-1) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    )


def label_colors(labels: npt.ArrayLike) -> U8:
    """Distinct colours for integer labels: ``(n,)`` → ``(n, 3)`` uint8.

    Hues are spaced by the golden ratio (label k has hue k·0.618… mod 1), with
    saturation and value alternating so that neighbouring labels differ; label −1
    (unmapped) is black. The same label always gets the same colour.
    """
    lab = np.asarray(labels)
    if lab.ndim != 1 or not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(f"labels must be a 1-D integer array; got {lab.dtype} {lab.shape}")
    if lab.size and lab.min() < -1:
        raise ValueError(f"labels must be ≥ -1 (-1 = none); found {int(lab.min())}")
    k = lab.astype(np.float64)
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    h = np.mod(k * golden, 1.0)
    s = np.where(lab % 3 == 1, 0.45, 0.7)
    v = np.where(lab % 2 == 1, 0.78, 0.96)
    rgb = _hsv_to_rgb(h, s, v)
    rgb[lab < 0] = 0
    return rgb


_RAMP = np.array(  # viridis at 0, .25, .5, .75, 1
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]],
    dtype=np.float64,
)


def scalar_colors(
    values: npt.ArrayLike, vmin: float | None = None, vmax: float | None = None
) -> U8:
    """A colour ramp (viridis: dark blue → green → yellow) for ``(n,)`` scalars.

    ``vmin``/``vmax`` default to the finite range of ``values``; non-finite values are
    grey.
    """
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"values must be 1-D; got shape {x.shape}")
    finite = np.isfinite(x)
    lo = float(np.min(x[finite])) if vmin is None and finite.any() else (vmin or 0.0)
    hi = float(np.max(x[finite])) if vmax is None and finite.any() else (vmax or 1.0)
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.zeros_like(x)
    t = np.where(finite, t, 0.0) * (len(_RAMP) - 1)
    i = np.minimum(np.floor(t).astype(np.int64), len(_RAMP) - 2)
    f = (t - i)[:, None]
    rgb = _RAMP[i] * (1 - f) + _RAMP[i + 1] * f
    rgb[~finite] = 128
    return np.ascontiguousarray((rgb + 0.5).astype(np.uint8))


def normal_colors(normals: npt.ArrayLike) -> U8:
    """Unit normals ``(n, 3)`` → RGB ``(n, 3)`` uint8 (x, y, z mapped from [−1, 1])."""
    n = np.asarray(normals, dtype=np.float64)
    return np.ascontiguousarray(np.clip((n * 0.5 + 0.5) * 255 + 0.5, 0, 255).astype(np.uint8))


def face_labels_from_vertex_labels(faces: npt.ArrayLike, labels: npt.ArrayLike) -> npt.NDArray[Any]:
    """Per-face labels ``(m,)`` from per-vertex labels ``(n,)``: the label two or three
    corners share, else the first corner's (so a face is never a blend of labels)."""
    f = np.asarray(faces, dtype=np.int64)
    lab = np.asarray(labels)
    a, b, c = lab[f[:, 0]], lab[f[:, 1]], lab[f[:, 2]]
    return np.where((b == c) & (a != b), b, a)


def segment_colors(control: TriMesh, vertex_segment: npt.ArrayLike) -> U8:
    """Per-face colours of the control model by the skeleton segment each vertex is
    attached to (``(n,)`` ints, −1 = none → black)."""
    lab = np.asarray(vertex_segment)
    if lab.shape != (control.n_vertices,):
        raise ValueError(f"vertex_segment must have shape ({control.n_vertices},); got {lab.shape}")
    return label_colors(face_labels_from_vertex_labels(control.faces, lab))


def component_colors(mesh: TriMesh) -> U8:
    """Per-face colours by connected component."""
    return label_colors(np.asarray(mesh.topology()["face_component"], dtype=np.int64))


# ---------------------------------------------------------------- skeleton


def skeleton_overlay(skeleton: Any) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]]:
    """Joint positions ``(k, 3)`` and parent→child segments ``(s, 2)`` of a skeleton.

    Accepts the simple JSON form ``{"positions": [[x,y,z],…], "parents": [-1, 0, …]}``
    (also ``"names"``), or any object with ``positions``/``parents`` attributes, or
    ``rest_positions()``/``world_positions()`` and ``parents``.
    """
    if isinstance(skeleton, Mapping):
        pos, parents = skeleton["positions"], skeleton["parents"]
    else:
        pos = None
        for attr in ("positions", "rest_positions", "world_positions"):
            if hasattr(skeleton, attr):
                v = getattr(skeleton, attr)
                pos = v() if callable(v) else v
                break
        if pos is None:
            raise TypeError("skeleton needs positions (or rest_positions()) and parents")
        parents = skeleton.parents() if callable(skeleton.parents) else skeleton.parents
    p = np.ascontiguousarray(np.asarray(pos, dtype=np.float32).reshape(-1, 3))
    par = [int(x) for x in parents]
    if len(par) != len(p):
        raise ValueError(f"skeleton has {len(p)} positions but {len(par)} parents")
    segs = [(q, i) for i, q in enumerate(par) if q >= 0]
    for q, i in segs:
        if q >= len(p):
            raise ValueError(f"skeleton parents[{i}] = {q} is not a joint (0..{len(p) - 1})")
    s = np.asarray(segs, dtype=np.uint32).reshape(-1, 2)
    return p, np.ascontiguousarray(s)


# ---------------------------------------------------------------- rendering


def _view_args(view: View) -> Any:
    if isinstance(view, str):
        return view
    az, el = view
    return (float(az), float(el))


def render_image(
    mesh: TriMesh,
    view: View = "front",
    size: tuple[int, int] = DEFAULT_SIZE,
    colors: npt.ArrayLike | None = None,
    texture: str | os.PathLike[str] | U8 | None = None,
    skeleton: Any = None,
    *,
    per: str = "auto",
    vertices: npt.ArrayLike | None = None,
    joints: npt.ArrayLike | None = None,
    bounds: tuple[Sequence[float], Sequence[float]] | None = None,
    projection: str = "orthographic",
    shading: str | None = None,
    background: tuple[int, int, int, int] = BACKGROUND,
    supersample: int = 2,
    overlay_on_top: bool = True,
    **options: Any,
) -> U8:
    """Render ``mesh`` to an ``(h, w, 4)`` uint8 RGBA array.

    ``colors``: ``(n_vertices|n_faces, 3|4)`` uint8 (``per`` = "vertex", "face" or
    "auto" by length). ``texture``: an image path or ``(h, w, 4)`` array, used with the
    mesh's UVs when there are no colours. ``skeleton``: see :func:`skeleton_overlay`
    (``joints (k, 3)`` replaces its positions, e.g. for an animation frame).
    ``vertices (n, 3)`` replaces the mesh positions. ``shading`` defaults to "smooth",
    or "unlit" for per-face label colours. Other options go to the core renderer
    (``margin``, ``fov``, ``base_color``, ``line_width``, ``point_radius``, ``light``…).
    """
    w, h = size
    kw: dict[str, Any] = dict(options)
    if colors is not None:
        c = np.ascontiguousarray(np.asarray(colors, dtype=np.uint8))
        if per == "auto":
            if len(c) == mesh.n_faces and len(c) != mesh.n_vertices:
                per = "face"
            elif len(c) == mesh.n_vertices:
                per = "vertex"
            else:
                raise ValueError(
                    f"colors has {len(c)} rows; the mesh has {mesh.n_vertices} vertices "
                    f"and {mesh.n_faces} faces"
                )
        if per not in ("vertex", "face"):
            raise ValueError(f"per must be 'vertex', 'face' or 'auto'; got {per!r}")
        kw["face_colors" if per == "face" else "vertex_colors"] = c
    if texture is not None and colors is None:
        tex = (
            texture if isinstance(texture, np.ndarray) else load_texture(texture)  # type: ignore[arg-type]
        )
        if mesh.uvs is not None:
            kw["texture"] = np.ascontiguousarray(tex, dtype=np.uint8)
    if skeleton is not None:
        pts, segs = skeleton_overlay(skeleton)
        if joints is not None:
            pts = np.ascontiguousarray(np.asarray(joints, dtype=np.float32).reshape(-1, 3))
        kw["points"], kw["segments"] = pts, segs
    elif joints is not None:
        kw["points"] = np.ascontiguousarray(np.asarray(joints, dtype=np.float32).reshape(-1, 3))
    if vertices is not None:
        kw["vertices"] = np.ascontiguousarray(np.asarray(vertices, dtype=np.float32))
    if bounds is not None:
        lo, hi = bounds
        kw["bounds"] = (tuple(float(x) for x in lo), tuple(float(x) for x in hi))
    if shading is None:
        shading = "unlit" if per == "face" and colors is not None else "smooth"
    img: U8 = _render(
        mesh,
        width=w,
        height=h,
        view=_view_args(view),
        projection=projection,
        shading=shading,
        background=tuple(background),
        supersample=supersample,
        overlay_on_top=overlay_on_top,
        **kw,
    )
    return img


def render_mesh(
    mesh: TriMesh,
    path: str | os.PathLike[str],
    view: View = "front",
    size: tuple[int, int] = DEFAULT_SIZE,
    colors: npt.ArrayLike | None = None,
    skeleton: Any = None,
    **options: Any,
) -> U8:
    """Render ``mesh`` (see :func:`render_image`) and write the PNG to ``path``."""
    img = render_image(mesh, view=view, size=size, colors=colors, skeleton=skeleton, **options)
    save_png(img, path)
    return img


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: fixed bitmap font
        return ImageFont.load_default()


def contact_sheet(
    frames: Sequence[U8],
    labels: Sequence[str] | None = None,
    columns: int | None = None,
    pad: int = 6,
    background: tuple[int, int, int, int] = (255, 255, 255, 255),
    label_height: int = 18,
) -> U8:
    """Lay out equally sized ``(h, w, 4)`` frames in a grid (row-major), each with an
    optional label under it. ``columns`` defaults to ⌈√n⌉."""
    from PIL import Image, ImageDraw

    if not frames:
        raise ValueError("contact_sheet needs at least one frame")
    h, w = frames[0].shape[:2]
    for i, f in enumerate(frames):
        if f.shape[:2] != (h, w):
            raise ValueError(f"frame {i} is {f.shape[1]}×{f.shape[0]}; frame 0 is {w}×{h}")
    if labels is not None and len(labels) != len(frames):
        raise ValueError(f"{len(labels)} labels for {len(frames)} frames")
    n = len(frames)
    cols = columns or math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    lh = label_height if labels else 0
    cell_w, cell_h = w + pad, h + lh + pad
    sheet = Image.new("RGBA", (cols * cell_w + pad, rows * cell_h + pad), tuple(background))
    draw = ImageDraw.Draw(sheet)
    font = _font(max(10, lh - 5)) if labels else None
    for i, f in enumerate(frames):
        r, c = divmod(i, cols)
        x, y = pad + c * cell_w, pad + r * cell_h
        tile = Image.fromarray(np.ascontiguousarray(f[..., :4]), "RGBA")
        sheet.alpha_composite(tile, (x, y))
        if labels:
            draw.text((x + 2, y + h + 2), str(labels[i]), fill=(40, 40, 40, 255), font=font)
    return np.ascontiguousarray(np.asarray(sheet, dtype=np.uint8))


def render_frames(
    mesh: TriMesh,
    vertex_frames: Sequence[npt.ArrayLike] | None = None,
    joint_frames: Sequence[npt.ArrayLike] | None = None,
    skeleton: Any = None,
    labels: Sequence[str] | None = None,
    view: View = "front",
    size: tuple[int, int] = (320, 240),
    columns: int | None = None,
    **options: Any,
) -> U8:
    """A contact sheet of animation frames with one camera for all of them.

    ``vertex_frames``: per frame ``(n, 3)`` positions (None = the mesh's own);
    ``joint_frames``: per frame ``(k, 3)`` joint positions for the ``skeleton``'s
    segments. The camera frames the union of every frame's box.
    """
    nv = len(vertex_frames) if vertex_frames is not None else 0
    nj = len(joint_frames) if joint_frames is not None else 0
    if nv and nj and nv != nj:
        raise ValueError(f"{nv} vertex frames but {nj} joint frames")
    n = max(nv, nj, 1)
    boxes = [np.asarray(mesh.vertices, dtype=np.float64)]
    if vertex_frames is not None:
        boxes += [np.asarray(v, dtype=np.float64).reshape(-1, 3) for v in vertex_frames]
    if joint_frames is not None:
        boxes += [np.asarray(j, dtype=np.float64).reshape(-1, 3) for j in joint_frames]
    allp = np.concatenate(boxes)
    bounds = (allp.min(axis=0).tolist(), allp.max(axis=0).tolist())
    if vertex_frames is None and "normals" not in options:
        options["normals"] = mesh.vertex_normals()  # the same for every frame
    out = []
    for i in range(n):
        out.append(
            render_image(
                mesh,
                view=view,
                size=size,
                skeleton=skeleton,
                vertices=vertex_frames[i] if vertex_frames is not None else None,
                joints=joint_frames[i] if joint_frames is not None else None,
                bounds=bounds,
                **options,
            )
        )
    return contact_sheet(out, labels=labels, columns=columns)
