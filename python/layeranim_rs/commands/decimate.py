"""``layeranim decimate IN -o OUT --faces N``: quadric-error decimation."""

from __future__ import annotations

import argparse
from typing import Any

from layeranim_rs._core import decimate_mesh
from layeranim_rs.io import load_mesh, save_mesh


def register(sub: Any) -> None:
    p = sub.add_parser(
        "decimate",
        help="reduce a mesh to N faces (quadric error metrics)",
        description=(
            "Quadric-error edge-collapse decimation (Garland & Heckbert 1997). Open "
            "boundaries and UV seams are kept; a closed manifold stays closed."
        ),
    )
    p.add_argument("input", metavar="IN", help="input mesh file")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output mesh file")
    p.add_argument("--faces", type=int, default=None, metavar="N", help="target face count")
    p.add_argument(
        "--max-error",
        type=float,
        default=None,
        metavar="E",
        help="stop before a collapse with rms plane error above E (mesh units)",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.faces is None and args.max_error is None:
        raise ValueError("give --faces N and/or --max-error E")
    mesh = load_mesh(args.input)
    out, rep = decimate_mesh(mesh, target_faces=args.faces, max_error=args.max_error)
    save_mesh(out, args.output)
    print(
        f"{args.output}: {rep['faces_before']:,} → {rep['faces_after']:,} faces "
        f"({rep['collapses']:,} collapses, largest error {rep['max_error']:.3g}, "
        f"{rep['locked_vertices']:,} locked vertices)"
    )
    return 0
