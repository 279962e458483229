"""``layeranim convert REST CACHE -o OUT``: re-export a vertex animation (a rest mesh
plus a PC2 point cache) as glTF, USD, an OBJ sequence or another PC2."""

from __future__ import annotations

import argparse
from typing import Any

from layeranim_rs.io import load_mesh
from layeranim_rs.io.animation import animation_formats, save_animation
from layeranim_rs.io.pc2 import read_pc2


def register(sub: Any) -> None:
    p = sub.add_parser(
        "convert",
        help="convert a rest mesh + PC2 point cache to .glb, USD or an OBJ sequence",
        description=(
            "Read a rest-pose mesh and a PC2 point cache with the same vertex order, and "
            "write the animation to OUT, chosen by its suffix "
            f"({', '.join(animation_formats())}) or, for a folder, an OBJ sequence. "
            "The texture the mesh names (or --texture) is carried along. Frames are "
            "streamed from the cache, never all loaded."
        ),
    )
    p.add_argument("rest", metavar="REST", help="rest-pose mesh (.obj, .ply)")
    p.add_argument("cache", metavar="CACHE", help="PC2 point cache")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output file or folder")
    p.add_argument("--fps", type=float, default=24.0, help="frames per second (glb, usd)")
    p.add_argument("--texture", metavar="IMAGE", help="texture image (default: the mesh's)")
    p.add_argument(
        "--mode", choices=["morph", "nodes"], default="morph", help=".glb animation mode"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    mesh = load_mesh(args.rest)
    cache = read_pc2(args.cache, mmap=True)
    if cache.n_points != mesh.n_vertices:
        raise ValueError(
            f"{args.cache}: {cache.n_points} points per sample, but {args.rest} has "
            f"{mesh.n_vertices} vertices"
        )
    options: dict[str, Any] = {
        "mesh_path": args.rest,
        "texture": args.texture,
        "progress": False if args.no_progress else None,
    }
    out = str(args.output)
    if out.lower().endswith((".glb", ".usda", ".usdc", ".usd")):
        options["fps"] = args.fps
    if out.lower().endswith(".glb"):
        options["mode"] = args.mode
    files = save_animation(out, mesh, cache.frames, **options)
    print(f"wrote {cache.n_samples} frames: " + ", ".join(str(f) for f in files[:3])
          + (f" … ({len(files)} files)" if len(files) > 3 else ""))  # fmt: skip
    return 0
