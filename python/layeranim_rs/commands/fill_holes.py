"""``layeranim fill-holes IN -o OUT``: close a mesh's holes (constrained Delaunay,
refined and faired)."""

from __future__ import annotations

import argparse
from typing import Any

from layeranim_rs._core import TriMesh, fill_holes
from layeranim_rs.io import load_mesh, save_mesh


def register(sub: Any) -> None:
    p = sub.add_parser(
        "fill-holes",
        help="close a mesh's holes: triangulated, refined to the mesh's density, faired",
        description=(
            "Close each boundary loop within the limits: the loop is projected on its "
            "best-fit plane (or, when that image is not a simple polygon or its fill "
            "would fold, mapped to a circle), triangulated by constrained Delaunay "
            "triangulation, refined to the edge length of the mesh around it, and "
            "faired (bi-Laplacian, the mesh around fixed) so it meets the surface "
            "smoothly (Liepa 2003). Loops through non-manifold vertices and loops that "
            "cannot be filled without folds are left open and counted. With no limit "
            "every loop is closed, the outline of an open sheet too: give --max-edges "
            "or --max-diameter to keep a scan's rim open. The output has vertices and "
            "faces only (UVs and attributes are not carried)."
        ),
    )
    p.add_argument("input", metavar="IN", help="input mesh file (.ply, .obj, .stl)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output mesh file")
    p.add_argument(
        "--max-edges",
        type=int,
        default=None,
        metavar="N",
        help="close loops of at most N boundary edges (default: any)",
    )
    p.add_argument(
        "--max-diameter",
        type=float,
        default=None,
        metavar="D",
        help="close loops at most D across, in mesh units (default: any)",
    )
    p.add_argument(
        "--no-fair",
        dest="fair",
        action="store_false",
        help="span each fill as a membrane (harmonic map) instead of fairing it into the "
        "surface (no bulge, but a crease where it meets the mesh)",
    )
    p.add_argument("--quiet", action="store_true", help="no per-hole table")
    p.set_defaults(run=run)


def summary(rep: dict[str, Any]) -> str:
    """One line: how many loops were closed and why the others were not."""
    left = [
        f"{rep[k]} {k.replace('_', ' ')}"
        for k in ("too_large", "non_manifold", "cannot_parameterise")
        if rep[k]
    ]
    added = sum(h["triangles"] for h in rep["holes"])
    text = f"closed {rep['filled']} of {rep['loops']} boundary loops ({added:,} triangles)"
    return text + (f"; left open: {', '.join(left)}" if left else "")


def run(args: argparse.Namespace) -> int:
    if args.max_edges is not None and args.max_edges < 0:
        raise ValueError(f"--max-edges must be ≥ 0, got {args.max_edges}")
    if args.max_diameter is not None and not args.max_diameter > 0:
        raise ValueError(f"--max-diameter must be a positive length, got {args.max_diameter}")
    mesh = load_mesh(args.input)
    out, rep = fill_holes(
        mesh, max_edges=args.max_edges, max_diameter=args.max_diameter, fair=args.fair
    )
    save_mesh(out, args.output)
    if not args.quiet:
        for h in rep["holes"]:
            if h["status"] == "filled":
                res = "" if h["residual"] != h["residual"] else f", residual {h['residual']:.1e}"
                how = f"filled on the {h['projection']}: {h['triangles']} triangles{res}"
            else:
                how = h["status"].replace("_", " ")
            print(
                f"  loop at vertex {h['first_vertex']}: {h['edges']} edges, "
                f"{h['diameter']:.4g} across — {how}"
            )
    print(f"{args.output}: {summary(rep)}; {describe(out)}")
    return 0


def describe(mesh: TriMesh) -> str:
    topo = mesh.topology()
    return (
        f"{mesh.n_vertices:,} vertices, {mesh.n_faces:,} faces, "
        f"{len(topo['boundary_loops'])} boundary loops, "
        f"watertight: {'yes' if topo['watertight'] else 'no'}"
    )
