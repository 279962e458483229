"""``layeranim skeleton info FILE``: joints, hierarchy and size of a skeleton file;
``layeranim skeleton convert IN OUT``: between skeleton formats;
``layeranim skeleton auto SCAN -o OUT``: a skeleton made from a scan's curve skeleton."""

from __future__ import annotations

import argparse
import json
from typing import Any

from layeranim_rs.io import SKELETON_FORMATS, load_skeleton, save_skeleton
from layeranim_rs.motion import resolve_scale
from layeranim_rs.retarget import canonical_joints


def register(sub: Any) -> None:
    p = sub.add_parser(
        "skeleton",
        help="inspect, convert or make skeleton files (auto: from a scan)",
        description=f"Skeleton files: {', '.join(SKELETON_FORMATS)}.",
    )
    s = p.add_subparsers(dest="skeleton_command", metavar="ACTION", required=True)
    i = s.add_parser("info", help="joints, hierarchy, rest size and detected naming")
    i.add_argument("file", metavar="FILE")
    i.add_argument("--scale", default="1", help="length scale or unit (m, cm, cmu…)")
    i.add_argument("--json", action="store_true", help="one JSON object, for machines")
    i.add_argument("--tree", action="store_true", help="print the hierarchy")
    c = s.add_parser("convert", help="write a skeleton file in another format (.json, .bvh)")
    c.add_argument("file", metavar="IN")
    c.add_argument("out", metavar="OUT")
    c.add_argument("--scale", default="1", help="length scale or unit applied on reading")
    a = s.add_parser(
        "auto",
        help="make a skeleton for any closed scan from its curve skeleton",
        description=(
            "A skeleton from the scan's curve skeleton (the Reeb graph of the geodesic "
            "distance from an extremity): joints at forks, at ends and along each chain; the "
            "root at the centre of mass or where --root says; every joint inside the scan "
            "(joints that cannot be brought inside are reported). Works in any orientation."
        ),
    )
    a.add_argument("scan", metavar="SCAN", help="mesh file (closed or nearly closed)")
    a.add_argument(
        "-o", "--output", required=True, metavar="OUT", help="skeleton file (.json, .bvh)"
    )
    a.add_argument("--joints", type=int, metavar="N", help="about N joints")
    a.add_argument(
        "--joint-spacing", type=float, metavar="S", help="a joint every S along each chain"
    )
    a.add_argument(
        "--root",
        metavar="WHERE",
        help="'centre' (of mass, default), an axis such as -z (the end farthest along it), an "
        "end's name (end0…) or a point x,y,z",
    )
    p.set_defaults(run=run)


def summary(path: str, scale: float = 1.0) -> dict[str, Any]:
    """The facts ``layeranim skeleton info`` prints."""
    sk = load_skeleton(path, scale=scale)
    naming, parts = canonical_joints(sk)
    pos = sk.rest_positions()
    leaves = [n for i, n in enumerate(sk.names) if not sk.children(i)]
    names = sk.names
    return {
        "path": str(path),
        "joints": len(sk),
        "root": names[sk.root],
        "leaves": len(leaves),
        "max_depth": max(_depths(sk)),
        "rest_size": sk.size(),
        "bounds_min": pos.min(axis=0).tolist(),
        "bounds_max": pos.max(axis=0).tolist(),
        "naming": naming,
        "canonical_parts": len(parts),
        "names": sk.names,
        "parents": sk.parents,
    }


def _depths(sk: Any) -> list[int]:
    # `sk.parents` builds a new list on every access: read it once (a loop over it
    # made `skeleton info` quadratic, 20 s on a 100k-joint star)
    parents = sk.parents
    d = [0] * len(parents)
    for j in sk.order():
        if parents[j] >= 0:
            d[j] = d[parents[j]] + 1
    return d


def run(args: argparse.Namespace) -> int:
    if args.skeleton_command == "auto":
        return run_auto(args)
    scale = resolve_scale(args.scale)
    if args.skeleton_command == "convert":
        save_skeleton(load_skeleton(args.file, scale=scale), args.out)
        print(f"wrote {args.out}")
        return 0
    s = summary(args.file, scale)
    if args.json:
        print(json.dumps(s))
        return 0
    print(s["path"])
    print(f"  joints          {s['joints']}  (root {s['root']!r}, {s['leaves']} leaves)")
    print(f"  depth           {s['max_depth']}")
    print(f"  rest size       {s['rest_size']:.6g}  (bounding-box diagonal of the joints)")
    lo = ", ".join(f"{v:.4g}" for v in s["bounds_min"])
    hi = ", ".join(f"{v:.4g}" for v in s["bounds_max"])
    print(f"  bounds          ({lo}) .. ({hi})")
    print(f"  naming          {s['naming'] or 'unknown'} ({s['canonical_parts']} body parts)")
    if args.tree:
        sk = load_skeleton(args.file, scale=scale)
        d, names = _depths(sk), sk.names
        for j in sk.order():
            print("  " + "  " * d[j] + names[j])
    return 0


def run_auto(args: argparse.Namespace) -> int:
    from layeranim_rs.io import load_mesh
    from layeranim_rs.pipeline.autoskel import auto_skeleton

    if args.joints is not None and args.joint_spacing is not None:
        raise ValueError("give --joints or --joint-spacing, not both")
    mesh = load_mesh(args.scan)
    sk, rep = auto_skeleton(mesh, joints=args.joints, spacing=args.joint_spacing, root=args.root)
    save_skeleton(sk, args.output)
    print(f"{args.output}: {sk.n_joints} joints; {rep.summary()}")
    for name, d in rep.outside.items():
        print(f"  WARNING joint {name} is outside the scan by {d:.4g}")
    return 0
