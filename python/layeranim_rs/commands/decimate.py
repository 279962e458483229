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
            "Quadric-error edge-collapse decimation (Garland & Heckbert 1997). UV seams and "
            "non-manifold edges are kept; open boundaries are kept exactly unless --boundary "
            "free; a closed manifold stays closed. Reports the faces reached against the "
            "target and, when it stops short, why (locked vertices, link condition, flips). "
            "To close holes first, see 'layeranim fill-holes' where available."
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
    p.add_argument(
        "--boundary",
        default="lock",
        choices=["lock", "free"],
        help="lock: open boundaries never move (default); free: they collapse too, held "
        "to their outline, so a scan with holes can still reach a small face count",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.faces is None and args.max_error is None:
        raise ValueError("give --faces N and/or --max-error E")
    mesh = load_mesh(args.input)
    out, rep = decimate_mesh(
        mesh, target_faces=args.faces, max_error=args.max_error, boundary=args.boundary
    )
    save_mesh(out, args.output)
    print(explain(rep, args.faces, args.output, args.boundary))
    return 0


def explain(rep: dict[str, Any], target: int | None, name: str, boundary: str = "lock") -> str:
    """What the decimation did, in words: faces reached against the target and, when it
    stopped short, why."""
    s = (
        f"{name}: {rep['faces_before']:,} → {rep['faces_after']:,} faces "
        f"({rep['collapses']:,} collapses, largest error {rep['max_error']:.3g})"
    )
    stop = rep["stop"]
    if target is not None and stop != "target" and rep["faces_after"] > target:
        miss = rep["faces_after"] - target
        s += f"\n  MISSED the target {target:,} by {miss:,} faces ({100 * miss / target:.1f} %): "
        if stop == "max_error":
            s += "the next collapse would exceed --max-error"
        else:
            s += "no edge left could be collapsed"
    locks = []
    if rep["boundary_vertices"]:
        state = "locked" if boundary == "lock" else "free"
        locks.append(f"{rep['boundary_vertices']:,} on open boundaries ({state})")
    if rep["non_manifold_vertices"]:
        locks.append(f"{rep['non_manifold_vertices']:,} on non-manifold edges (locked)")
    if rep["seam_vertices"]:
        locks.append(f"{rep['seam_vertices']:,} on UV seams (locked)")
    if locks:
        s += "\n  vertices: " + "; ".join(locks)
    s += (
        f"\n  collapses refused: {rep['refused_locked']:,} locked ends, "
        f"{rep['refused_link']:,} link condition, {rep['refused_flip']:,} flips"
    )
    if stop == "no_collapse" and boundary == "lock" and rep["boundary_vertices"]:
        s += "\n  hint: --boundary free lets the boundaries collapse too"
    return s
