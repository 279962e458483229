"""``layeranim render MESH -o OUT.png``: pictures of a mesh (shaded, textured,
coloured by component, normal or attribute), from one or several views (several
views make a contact sheet), with a skeleton overlay, or a contact sheet of
animation frames (``--motion M --frames A:B:STEP``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from layeranim_rs.commands import add_retarget_options
from layeranim_rs.io.registry import suffixes
from layeranim_rs.render import (
    BACKGROUND,
    component_colors,
    contact_sheet,
    normal_colors,
    parse_size,
    render_frames,
    render_image,
    save_png,
    scalar_colors,
)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "render",
        help="render a mesh to PNG (views, texture, colourings, skeleton, motion sheets)",
        description=(
            "Render MESH to a PNG picture with the built-in software renderer. Views: "
            "front, back, side (= right), left, top, bottom, or AZIMUTH,ELEVATION in "
            "degrees; several comma-separated names (e.g. front,side,top) make a contact "
            "sheet. The mesh's own texture is used when it has UVs and the image exists. "
            "A bundle (.lam) shows its high-res mesh, texture and skeleton. "
            f"Mesh formats: {', '.join(suffixes('mesh', 'load'))}."
        ),
    )
    p.add_argument("mesh", metavar="MESH|BUNDLE", help="mesh file or layered model (.lam)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.png", help="PNG to write")
    p.add_argument(
        "--view",
        default="front",
        help="view name(s), comma-separated, or AZ,EL degrees (default: front)",
    )
    p.add_argument("--size", default="640x480", help="WIDTHxHEIGHT of each picture")
    p.add_argument("--texture", metavar="PNG", help="texture image ('none' for no texture)")
    p.add_argument(
        "--color-by",
        nargs="+",
        metavar="KIND",
        help="component | normal | attribute NAME (colour instead of shading the texture)",
    )
    p.add_argument(
        "--skeleton", metavar="S", help="skeleton to draw (.json, .bvh, .gltf/.glb, .mhskel)"
    )
    p.add_argument("--no-skeleton", action="store_true", help="do not draw a bundle's skeleton")
    p.add_argument(
        "--skeleton-depth-test",
        action="store_true",
        help="hide the skeleton where the surface is in front (default: always on top)",
    )
    p.add_argument(
        "--motion",
        metavar="M",
        help="motion (BVH, key-frame JSON, glTF animation, joint positions JSON)",
    )
    p.add_argument("--scale", default="1", help="length scale or unit of the motion (m, cm…)")
    p.add_argument(
        "--animation",
        metavar="NAME|INDEX",
        help="which animation of a glTF motion file (default the first; see 'motion info')",
    )
    p.add_argument("--frames", metavar="A:B:STEP", help="frames of the motion to show")
    p.add_argument("--perspective", action="store_true", help="perspective instead of orthographic")
    p.add_argument(
        "--shading", choices=["smooth", "flat", "unlit"], help="lighting (default: smooth)"
    )
    p.add_argument("--supersample", type=int, default=2, help="anti-aliasing samples per axis")
    p.add_argument("--background", default=None, help="background colour #rrggbb[aa]")
    add_retarget_options(p)
    p.set_defaults(run=run)


def parse_color(text: str) -> tuple[int, int, int, int]:
    """``#rrggbb`` or ``#rrggbbaa`` → RGBA."""
    t = text.lstrip("#")
    if len(t) not in (6, 8) or any(c not in "0123456789abcdefABCDEF" for c in t):
        raise ValueError(f"colour must be #rrggbb or #rrggbbaa; got {text!r}")
    v = [int(t[i : i + 2], 16) for i in range(0, len(t), 2)]
    return (v[0], v[1], v[2], v[3] if len(v) == 4 else 255)


def parse_views(text: str) -> list[str | tuple[float, float]]:
    """``front,side`` → names; ``30,20`` → one (azimuth, elevation) pair."""
    parts = [s.strip() for s in text.split(",") if s.strip()]
    try:
        nums = [float(s) for s in parts]
    except ValueError:
        return list(parts)
    if len(nums) != 2:
        raise ValueError(f"a numeric view is AZIMUTH,ELEVATION; got {text!r}")
    return [(nums[0], nums[1])]


def parse_frames(text: str, n: int) -> range:
    """``A:B:STEP`` (Python slice semantics, B exclusive) over ``n`` frames."""
    try:
        parts = [int(s) if s else None for s in text.split(":")]
    except ValueError:
        raise ValueError(f"--frames must be A:B:STEP integers; got {text!r}") from None
    if not 1 <= len(parts) <= 3:
        raise ValueError(f"--frames must be A:B:STEP; got {text!r}")
    if len(parts) == 1:
        parts = [parts[0], (parts[0] or 0) + 1]
    r = range(n)[slice(*parts)]
    if len(r) == 0:
        raise ValueError(f"--frames {text} selects no frames of {n}")
    return r


def _colors(mesh: Any, spec: list[str] | None) -> np.ndarray | None:
    if not spec:
        return None
    kind = spec[0]
    if kind == "component" and len(spec) == 1:
        return component_colors(mesh)
    if kind == "normal" and len(spec) == 1:
        return normal_colors(mesh.vertex_normals())
    if kind == "attribute" and len(spec) == 2:
        attrs = mesh.attributes
        if spec[1] not in attrs:
            have = ", ".join(sorted(attrs)) or "none"
            raise ValueError(f"mesh has no vertex attribute {spec[1]!r} (has: {have})")
        a = np.asarray(attrs[spec[1]])
        if a.ndim == 1 or a.shape[1] == 1:
            return scalar_colors(a.reshape(-1).astype(np.float64))
        if a.dtype == np.uint8 and a.shape[1] in (3, 4):
            return np.ascontiguousarray(a[:, :3])
        if a.shape[1] >= 3:
            f = a[:, :3].astype(np.float64)
            if f.min() >= 0 and f.max() <= 1:
                return np.ascontiguousarray((f * 255 + 0.5).astype(np.uint8))
            return normal_colors(f)
        raise ValueError(f"attribute {spec[1]!r} has {a.shape[1]} columns; cannot colour by it")
    raise ValueError(
        f"--color-by must be 'component', 'normal' or 'attribute NAME'; got {' '.join(spec)!r}"
    )


def _texture(args: argparse.Namespace, own: Any) -> Any:
    if args.texture:
        return None if args.texture.lower() == "none" else Path(args.texture)
    return own


def run(args: argparse.Namespace) -> int:
    from layeranim_rs.motion import resolve_scale
    from layeranim_rs.web.adapter import read_motion, read_skeleton, skeleton_to_simple
    from layeranim_rs.web.sources import open_source

    src = open_source(args.mesh)
    mesh = src.highres
    size = parse_size(args.size)
    views = parse_views(args.view)
    colors = _colors(mesh, args.color_by)
    opts: dict[str, Any] = {
        "projection": "perspective" if args.perspective else "orthographic",
        "supersample": args.supersample,
        "background": parse_color(args.background) if args.background else BACKGROUND,
        "overlay_on_top": not args.skeleton_depth_test,
    }
    if args.shading:
        opts["shading"] = args.shading
    if colors is not None:
        opts["colors"] = colors
    else:
        tex = _texture(args, src.texture)
        if tex is not None:
            opts["texture"] = tex
    skeleton = read_skeleton(args.skeleton)[0] if args.skeleton else None
    if skeleton is None and src.skeleton is not None and not args.no_skeleton:
        skeleton = skeleton_to_simple(src.skeleton)
    if args.frames and not args.motion:
        raise ValueError("--frames needs --motion")
    if args.motion and str(args.mesh).lower().endswith(".lam"):
        # a layered model: the motion (retargeted) deforms the high-res mesh
        from layeranim_rs.io.bundle import load_bundle
        from layeranim_rs.motion import load_motion
        from layeranim_rs.pipeline.layered import from_bundle

        model = from_bundle(load_bundle(args.mesh), args.mesh)
        clip = load_motion(
            args.motion, scale=resolve_scale(args.scale), animation=getattr(args, "animation", None)
        )
        clip = model.prepare_motion(
            clip, getattr(args, "map", None), getattr(args, "lock_feet", False)
        )
        frames = parse_frames(args.frames or "::1", clip.frames)
        if len(frames) > 400:
            raise ValueError(f"{len(frames)} frames is too many for one sheet; use a STEP")
        verts = [h.copy() for _f, _c, h in model.animate(clip, frames)]
        joints = [model.skeleton.fk(clip.pose(i))[0] for i in frames]
        img = render_frames(
            mesh,
            vertex_frames=verts,
            joint_frames=None if args.no_skeleton else joints,
            skeleton=None if args.no_skeleton else model.skeleton,
            labels=[f"frame {i}  t={i / clip.fps:.2f}s" for i in frames],
            view=views[0],
            size=size,
            **opts,
        )
        print(f"{args.output}: {len(frames)} frames of {args.motion}")
    elif args.motion:
        motion = read_motion(args.motion, scale=resolve_scale(args.scale), animation=args.animation)
        frames = parse_frames(args.frames or "::1", len(motion["frames"]))
        if len(frames) > 400:
            raise ValueError(f"{len(frames)} frames is too many for one sheet; use a STEP")
        simple = {
            "names": motion["names"],
            "parents": motion["parents"],
            "positions": motion["frames"][frames[0]],
        }
        fps = motion["fps"]
        img = render_frames(
            mesh,
            joint_frames=[motion["frames"][i] for i in frames],
            skeleton=simple,
            labels=[f"frame {i}  t={i / fps:.2f}s" for i in frames],
            view=views[0],
            size=size,
            **opts,
        )
        print(f"{args.output}: {len(frames)} frames of {args.motion}")
    else:
        pics = [render_image(mesh, view=v, size=size, skeleton=skeleton, **opts) for v in views]
        if len(pics) == 1:
            img = pics[0]
        else:
            img = contact_sheet(pics, labels=[str(v) for v in views], columns=len(pics))
        print(f"{args.output}: {img.shape[1]}×{img.shape[0]} ({', '.join(map(str, views))})")
    save_png(img, args.output)
    return 0
