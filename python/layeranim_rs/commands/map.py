"""``layeranim map HIGHRES CONTROL -o coloured.ply``: bind a high-res mesh to its
control mesh (SPEC §2.2), print the report, write the fig. 9 diagnostic."""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from layeranim_rs._core import SurfaceBinding
from layeranim_rs.io import load_mesh, save_mesh
from layeranim_rs.mapping import fig9_mesh


def register(sub: Any) -> None:
    p = sub.add_parser(
        "map",
        help="bind a high-res mesh to a control mesh; write the fig. 9 colour diagnostic",
        description=(
            "Map every vertex of HIGHRES onto the control mesh CONTROL through the normal "
            "volumes of its triangles (the point-to-surface mapping of the layered model), "
            "print how many vertices fell inside a normal volume and how many needed the "
            "Euclidean fallback, and write the paper's fig. 9 diagnostic: each high-res face "
            "in the colour of its control triangle, black where its vertices map to "
            "different control triangles."
        ),
    )
    p.add_argument("highres", metavar="HIGHRES", help="the high-res mesh (.obj, .ply)")
    p.add_argument("control", metavar="CONTROL", help="the low-res control mesh (.obj, .ply)")
    p.add_argument("-o", "--output", metavar="PLY", help="write the coloured diagnostic mesh here")
    p.add_argument("--binding", metavar="NPZ", help="also save the binding (.npz)")
    p.add_argument(
        "--eps",
        type=float,
        default=1e-9,
        help="barycentric tolerance of a valid mapping (default 1e-9)",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    high = load_mesh(args.highres)
    control = load_mesh(args.control)
    t0 = time.perf_counter()
    b = SurfaceBinding.bind(high, control, eps=args.eps)
    dt = time.perf_counter() - t0
    r = b.report()
    per = r["per_triangle"]
    n = max(r["vertices"], 1)
    print(f"{args.highres} -> {args.control}")
    print(f"  high-res vertices        {r['vertices']:,}")
    print(f"  control triangles        {len(per):,}")
    print(f"  inside a normal volume   {r['inside']:,}  ({100 * r['inside'] / n:.2f}%)")
    print(f"  Euclidean fallback       {r['fallback']:,}  ({100 * r['fallback'] / n:.2f}%)")
    if r["fallback"]:
        print(f"  largest fallback residual {r['max_fallback_residual']:.6g}")
    print(f"  largest |d|              {r['max_abs_d']:.6g}")
    print(
        f"  vertices per triangle    min {int(per.min())}, median {float(np.median(per)):g}, "
        f"max {int(per.max())}; {int((per == 0).sum()):,} triangles with none"
    )
    if r["control_boundary_edges"] or r["control_non_manifold_edges"]:
        print(
            f"  control mesh             {r['control_boundary_edges']:,} boundary edges, "
            f"{r['control_non_manifold_edges']:,} non-manifold edges (gaps: fallbacks)"
        )
    if r["control_isolated_vertices"]:
        print(f"  control isolated verts   {r['control_isolated_vertices']:,} (ignored)")
    print(f"  bind time                {dt:.3f} s")
    if args.output:
        coloured = fig9_mesh(b, high)
        black = int((coloured.attributes["color"][::3] == 0).all(axis=1).sum())
        save_mesh(coloured, args.output)
        print(f"  wrote {args.output}: {high.n_faces:,} faces, {black:,} black (split)")
    if args.binding:
        b.save(args.binding)
        print(f"  wrote {args.binding}: {b.bytes_per_vertex} bytes per vertex")
    return 0
