"""``layeranim demo``: the main job on bundled data."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser(
        "demo",
        help="scan, fuse, rig and animate a procedural subject (the whole method, ~1 min)",
        description=(
            "Run the whole method on bundled data: a procedurally made humanoid is scanned by "
            "the simulated hand-held stripe sensor, fused into one high-res mesh, fitted with "
            "the library biped skeleton and control model, bound, animated with the bundled "
            "CMU walk, and written as a .lam bundle, PC2 + OBJ, .glb and PNG pictures."
        ),
    )
    p.add_argument(
        "-o",
        "--output",
        default="layeranim-demo",
        metavar="DIR",
        help="output folder (default: layeranim-demo)",
    )
    p.add_argument("--fps", type=float, default=30.0, help="frame rate of the exports (30)")
    p.add_argument(
        "--subject",
        default="biped",
        choices=["biped", "quadruped"],
        help="biped: the humanoid with the library skeleton and the CMU walk (default); "
        "quadruped: a procedural animal with an automatic skeleton, a control model made "
        "from its scan and a key-framed trot",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from layeranim_rs.pipeline.demo import run_demo, run_quadruped_demo

    if args.subject == "quadruped":
        run_quadruped_demo(args.output, fps=args.fps)
    else:
        run_demo(args.output, fps=args.fps)
    return 0
