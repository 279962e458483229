"""``layeranim view MESH --motion M.json [--control C]``: play an animation in the
browser with the skeleton, the control model and the high-res model toggled."""

from __future__ import annotations

import argparse
from typing import Any

from layeranim_rs.io import load_mesh
from layeranim_rs.motion import resolve_scale


def register(sub: Any) -> None:
    p = sub.add_parser(
        "view",
        help="play an animation in a local web page (skeleton, control, high-res)",
        description=(
            "Serve a local web page (127.0.0.1 only, with a random token in the URL) that "
            "plays the motion's joint positions over the meshes at the clip's frame rate, "
            "with a scrubbable slider, play/pause, and toggles for the skeleton, the "
            "control model and the high-res model. Ctrl-C stops the server."
        ),
    )
    p.add_argument(
        "mesh", metavar="MESH|BUNDLE", help="high-res mesh file, or a layered model (.lam)"
    )
    p.add_argument(
        "--motion",
        required=True,
        metavar="M",
        help="motion: BVH, key-frame JSON, or joint world positions per frame "
        '({"fps", "names", "parents", "frames"})',
    )
    p.add_argument("--scale", default="1", help="length scale or unit of the motion (m, cm…)")
    p.add_argument("--control", metavar="C", help="control model mesh file")
    p.add_argument("--port", type=int, default=0, help="port (default: a free one)")
    p.add_argument("--size", default="640x480", help="WIDTHxHEIGHT of the view")
    p.add_argument("--no-browser", action="store_true", help="print the URL only")
    p.add_argument(
        "--map",
        metavar="JSON",
        help="joint map for retargeting onto a .lam model: {canonical bone: clip joint} "
        "(VRM names, see `layeranim motion map`) or {model joint: clip joint}",
    )
    p.add_argument(
        "--lock-feet",
        action="store_true",
        help="pin the ankles with two-bone IK while the clip's feet are planted",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from layeranim_rs.render import parse_size
    from layeranim_rs.web.adapter import read_motion
    from layeranim_rs.web.server import Session, serve
    from layeranim_rs.web.sources import open_source

    if str(args.mesh).lower().endswith(".lam"):
        session = _bundle_session(args)
    else:
        src = open_source(args.mesh)
        layers = {"high-res": src.highres}
        if src.control is not None:
            layers["control"] = src.control
        if args.control:
            layers["control"] = load_mesh(args.control)
        session = Session(
            mode="view",
            layers=layers,
            motion=read_motion(args.motion, scale=resolve_scale(args.scale)),
            size=parse_size(args.size),
        )
    return serve(session, port=args.port, open_browser=not args.no_browser)


def _bundle_session(args: argparse.Namespace) -> Any:
    """A layered model: the motion (retargeted to the model's skeleton) drives the
    skeleton, the control model (its deformer) and the high-res mesh (its binding)."""
    import numpy as np

    from layeranim_rs.motion import load_motion
    from layeranim_rs.pipeline.bundle import load_bundle
    from layeranim_rs.pipeline.layered import from_bundle
    from layeranim_rs.render import parse_size
    from layeranim_rs.web.adapter import motion_to_simple
    from layeranim_rs.web.server import Session

    model = from_bundle(load_bundle(args.mesh), args.mesh)
    motion = model.prepare_motion(
        load_motion(args.motion, scale=resolve_scale(args.scale)),
        getattr(args, "map", None),
        getattr(args, "lock_feet", False),
    )
    deformer = model.control_deformer()

    def control(f: int) -> np.ndarray:
        out: np.ndarray = deformer.deform(motion.pose(f))
        return out

    def highres(f: int) -> np.ndarray:
        out: np.ndarray = model.surface_binding.deform(control(f))
        return out

    return Session(
        mode="view",
        layers={"high-res": model.highres, "control": model.control},
        motion=motion_to_simple(motion),
        animate={"control": control, "high-res": highres},
        size=parse_size(args.size),
    )
