"""``layeranim animate``: play a motion clip on a layered model and export it."""

from __future__ import annotations

import argparse
from typing import Any

from layeranim_rs.commands import add_retarget_options
from layeranim_rs.io.registry import formats


def register(sub: Any) -> None:
    p = sub.add_parser(
        "animate",
        help="animate a layered model with a BVH, key-frame or glTF clip and export it",
        description=(
            "Drive the bundle's skeleton with MOTION (BVH, key-frame JSON or a glTF animation, "
            "--animation picking one; retargeted by joint names when its skeleton differs), "
            "deform the control model and the high-res mesh frame by frame, and export: "
            "obj (a folder of OBJs), pc2 (point cache + rest-pose "
            "OBJ for Blender's Mesh Cache modifier), glb (glTF morph-target animation) or usd."
        ),
    )
    p.add_argument("bundle", metavar="BUNDLE", help="a .lam layered model")
    p.add_argument(
        "motion", metavar="MOTION", help="a .bvh, key-frame .json or glTF (.glb/.gltf) clip"
    )
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output file or folder")
    p.add_argument(
        "--format",
        default=None,
        choices=[f.name for f in formats("animation", "save")],
        help="output format (default: from the output suffix; a folder means obj)",
    )
    p.add_argument("--frames", metavar="A:B[:STEP]", help="frames to export (default all)")
    p.add_argument("--fps", type=float, help="resample the clip to this frame rate first")
    p.add_argument(
        "--scale",
        default="1",
        metavar="S",
        help="motion units to metres: a number, or cmu / cm / mm / m",
    )
    p.add_argument(
        "--animation",
        metavar="NAME|INDEX",
        help="which animation of a glTF motion file (default the first; see 'motion info')",
    )
    p.add_argument(
        "--control-only",
        action="store_true",
        help="export the control model instead of the high-res mesh",
    )
    add_retarget_options(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from layeranim_rs.io.bundle import load_bundle
    from layeranim_rs.io.registry import animation_format_of
    from layeranim_rs.motion import load_motion, resolve_scale
    from layeranim_rs.pipeline.animate import export_animation, parse_frames
    from layeranim_rs.pipeline.layered import from_bundle

    model = from_bundle(load_bundle(args.bundle), args.bundle)
    clip = load_motion(args.motion, scale=resolve_scale(args.scale), animation=args.animation)
    motion = model.prepare_motion(clip, args.map, args.lock_feet)
    if args.fps:
        motion = motion.resample(args.fps)
    frames = parse_frames(args.frames, motion.frames)
    out = Path(args.output)
    fmt = args.format or animation_format_of(out)
    written = export_animation(model, motion, out, fmt, frames, control_only=args.control_only)
    print(f"{len(frames)} frames → " + ", ".join(str(p) for p in written))
    g = model.ground_report
    if g:
        u = model.units
        print(
            f"  on the floor: lowest vertex {g['lowest_planted_median']:+.4f} {u} (median), "
            f"{g['lowest_planted_min']:+.4f} {u} (min) over {g['planted_frames']:.0f} planted "
            f"frames, {g['lowest_min']:+.4f} {u} lowest overall; feet slide "
            f"{g['foot_slide']:.3g} {u}/s while planted"
        )
    return 0
