"""``layeranim view MODEL --motion M``: play a clip in the browser (WebGL2): the
high-res mesh (textured when it has a texture), the control model and the skeleton,
with an orbit camera and the paper's diagnostic figures as toggles."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from layeranim_rs.commands import add_retarget_options
from layeranim_rs.io import load_mesh
from layeranim_rs.motion import resolve_scale


def register(sub: Any) -> None:
    p = sub.add_parser(
        "view",
        help="play an animation in a local web page (WebGL: high-res, control, skeleton)",
        description=(
            "Serve a local web page (127.0.0.1 only, with a random token in the URL) that "
            "plays the motion at the clip's frame rate. With a layered model (.lam) the "
            "server deforms the control model and the high-res mesh frame by frame and "
            "streams them to the page, which draws them with WebGL2; with a mesh file the "
            "skeleton moves over the still mesh. Drag to orbit, shift- or right-drag to "
            "pan, the wheel zooms, double-click resets; space plays and pauses, the arrow "
            "keys step. Toggles: the layers, the texture, the control model as wireframe or "
            "translucent, and the paper's figures (fig. 9: the high-res mesh coloured by "
            "control triangle; the control model by skeleton segment; the vertices bound by "
            "the normal-volume fallback). Ctrl-C stops the server."
        ),
    )
    p.add_argument(
        "mesh", metavar="MESH|BUNDLE", help="layered model (.lam), or a high-res mesh file"
    )
    p.add_argument(
        "--motion",
        required=True,
        metavar="M",
        help="motion: BVH, key-frame JSON, a glTF animation, or joint world positions per "
        'frame ({"fps", "names", "parents", "frames"}); retargeted to a bundle\'s skeleton',
    )
    p.add_argument("--scale", default="1", help="length scale or unit of the motion (m, cm…)")
    p.add_argument(
        "--animation",
        metavar="NAME|INDEX",
        help="which animation of a glTF motion file (default the first; see 'motion info')",
    )
    p.add_argument("--control", metavar="C", help="control model mesh file (with a MESH file)")
    p.add_argument("--port", type=int, default=0, help="port (default: a free one)")
    p.add_argument("--size", default="480x480", help="WIDTHxHEIGHT of the server's still pictures")
    p.add_argument("--no-browser", action="store_true", help="print the URL only")
    add_retarget_options(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from layeranim_rs.web.server import serve

    return serve(build_session(args), port=args.port, open_browser=not args.no_browser)


def _is_simple_motion(path: Path) -> Any:
    """The parsed file when it is a motion in the simple JSON form, else None."""
    if path.suffix.lower() != ".json":
        return None
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}:{e.lineno}: not JSON ({e.msg})") from None
    except RecursionError:
        raise ValueError(f"{path}: JSON nested too deeply") from None
    if isinstance(d, dict) and isinstance(d.get("frames"), list) and "format" not in d:
        return d
    return None


def build_session(args: argparse.Namespace) -> Any:
    from layeranim_rs.motion import load_motion
    from layeranim_rs.render import parse_size
    from layeranim_rs.web import player
    from layeranim_rs.web.adapter import validate_motion
    from layeranim_rs.web.server import Session
    from layeranim_rs.web.sources import open_source

    size = parse_size(args.size)
    motion_path = Path(args.motion)
    scale = resolve_scale(args.scale)
    animation = getattr(args, "animation", None)  # callers may build args without it
    # (read first: a JSON file nested too deeply is refused here with one line)
    simple = _is_simple_motion(motion_path)
    if str(args.mesh).lower().endswith(".lam"):
        if args.control:
            raise ValueError("--control goes with a mesh file; a bundle has its own")
        if simple is not None:
            raise ValueError(
                f"{motion_path}: joint positions alone cannot drive a layered model; give a "
                "motion with rotations (BVH or key-frame JSON)"
            )
        motion = load_motion(motion_path, scale=scale, animation=animation)
        return _bundle_session(
            args.mesh, motion, size, getattr(args, "map", None), getattr(args, "lock_feet", False)
        )
    src = open_source(args.mesh)
    layers = {"high-res": src.highres}
    if src.control is not None:
        layers["control"] = src.control
    if args.control:
        layers["control"] = load_mesh(args.control)
    if simple is not None:
        m = validate_motion(simple, str(motion_path))
        if scale != 1.0:
            m["frames"] = [[[x * scale for x in p] for p in f] for f in m["frames"]]
        clip = player.from_positions(m["names"], m["parents"], m["fps"], m["frames"])
    else:
        clip = player.from_motion(load_motion(motion_path, scale=scale, animation=animation))
    return Session(mode="view", layers=layers, player=clip, texture=src.texture, size=size)


def _bundle_session(
    path: str,
    motion: Any,
    size: tuple[int, int],
    joint_map: str | None = None,
    lock_feet: bool = False,
) -> Any:
    """A layered model: the motion (retargeted to the model's skeleton) drives the
    skeleton, the control model (its deformer) and the high-res mesh (its binding)."""
    from layeranim_rs.io.bundle import load_bundle
    from layeranim_rs.pipeline.layered import from_bundle
    from layeranim_rs.web import player
    from layeranim_rs.web.server import Session
    from layeranim_rs.web.sources import _decode

    model = from_bundle(load_bundle(path), path)
    clip = player.from_model(model, model.prepare_motion(motion, joint_map, lock_feet))
    texture = _decode(model.texture.data) if model.texture is not None else None
    return Session(
        mode="view",
        layers={"high-res": model.highres, "control": model.control},
        player=clip,
        texture=texture,
        colorings=player.paper_colorings(model),
        up=str(model.provenance.get("up") or "y"),
        size=size,
    )
