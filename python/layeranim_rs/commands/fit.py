"""``layeranim fit MESH [--control C] [--skeleton S.json] [-o OUT.json]``: place the
skeleton by hand in front and side orthogonal views in the browser (SPEC §9)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from layeranim_rs.io import load_mesh


def register(sub: Any) -> None:
    p = sub.add_parser(
        "fit",
        help="place the skeleton by hand in two orthogonal views (local web page)",
        description=(
            "Serve a local web page (127.0.0.1 only, with a random token in the URL) "
            "showing MESH (and the control model) from the front and the side, with the "
            "skeleton's joints draggable and listed in hierarchy order; Save writes the "
            "skeleton as JSON. Without --skeleton, the automatic fit of a library "
            "template (--template) is the starting point. Ctrl-C stops the server."
        ),
    )
    p.add_argument(
        "mesh", metavar="MESH|BUNDLE", help="high-res mesh file, or a layered model (.lam)"
    )
    p.add_argument("--control", metavar="C", help="control model mesh file")
    p.add_argument(
        "--skeleton",
        metavar="S",
        help="skeleton to start from (.json, .bvh, .gltf/.glb, .mhskel)",
    )
    p.add_argument(
        "--template",
        choices=["biped", "quadruped", "chain"],
        default="biped",
        help="library skeleton placed automatically when there is no --skeleton",
    )
    p.add_argument(
        "--up",
        choices=["x", "y", "z", "-x", "-y", "-z"],
        default="y",
        help="the scan's up axis (the forward axis is detected)",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="OUT.json",
        help="where Save writes, .json or .bvh (default: the --skeleton file when it is "
        ".json, else MESH.skeleton.json)",
    )
    p.add_argument("--port", type=int, default=0, help="port (default: a free one)")
    p.add_argument("--size", default="480x480", help="WIDTHxHEIGHT of each view")
    p.add_argument("--no-browser", action="store_true", help="print the URL only")
    p.set_defaults(run=run)


def automatic_skeleton(mesh: Any, kind: str, up: str = "y") -> dict[str, Any]:
    """The automatic initial placement (SPEC §9) of the library template ``kind``
    inside ``mesh``, as the simple skeleton the page edits."""
    from layeranim_rs.pipeline.fit import fit_template
    from layeranim_rs.pipeline.library import template
    from layeranim_rs.web.adapter import skeleton_to_simple
    from layeranim_rs.web.server import initial_skeleton

    try:
        fitted, report = fit_template(template(kind), mesh.vertices, up=up)
    except ValueError as e:
        print(f"automatic {kind} fit impossible ({e}); starting from a chain along the mesh")
        return initial_skeleton(mesh)
    print(f"automatic {kind} fit: {report.summary()}")
    return skeleton_to_simple(fitted)


def build_session(args: argparse.Namespace) -> Any:
    """The server session for these arguments (meshes, starting skeleton, output)."""
    from layeranim_rs.render import parse_size
    from layeranim_rs.web.adapter import read_skeleton, skeleton_to_simple
    from layeranim_rs.web.server import Session
    from layeranim_rs.web.sources import open_source

    src = open_source(args.mesh)
    mesh = src.highres
    layers = {"high-res": mesh}
    if src.control is not None:
        layers["control"] = src.control
    if args.control:
        layers["control"] = load_mesh(args.control)
    like = None
    if args.skeleton:
        skeleton, like = read_skeleton(args.skeleton)
    elif src.skeleton is not None:
        skeleton, like = skeleton_to_simple(src.skeleton), src.skeleton
    else:
        skeleton = automatic_skeleton(mesh, args.template, args.up)
    default = Path(args.mesh).with_suffix(".skeleton.json")
    if args.skeleton and Path(args.skeleton).suffix.lower() == ".json":
        default = Path(args.skeleton)
    out = Path(args.output) if args.output else default
    if out.suffix.lower() not in (".json", ".bvh"):
        raise ValueError(f"{out}: the skeleton is saved as .json or .bvh")
    return Session(
        mode="fit",
        layers=layers,
        skeleton=skeleton,
        like=like,
        save_to=out,
        size=parse_size(args.size),
    )


def run(args: argparse.Namespace) -> int:
    from layeranim_rs.web.server import serve

    session = build_session(args)
    print(f"Save writes {session.save_to}")
    return serve(session, port=args.port, open_browser=not args.no_browser)
