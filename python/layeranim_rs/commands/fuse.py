"""``layeranim fuse INPUT... -o OUT --voxel-size H``: fuse overlapping scans."""

from __future__ import annotations

import argparse
import re
import sys
import time
from typing import Any

from tqdm import tqdm

from layeranim_rs._core import Fusion, fill_holes
from layeranim_rs.commands.fill_holes import summary
from layeranim_rs.fusion import count_patches, integrate_patches, iter_patches
from layeranim_rs.io import save_mesh
from layeranim_rs.winding import WindingCheck, flipped


def register(sub: Any) -> None:
    p = sub.add_parser(
        "fuse",
        help="fuse overlapping mesh patches or range scans into one mesh",
        description=(
            "Geometric fusion (normal volumes on a sparse voxel grid, SPEC §3) of "
            "overlapping mesh patches into one watertight-where-observed mesh. INPUT is a "
            "mesh file (.ply, .obj, .stl), a folder of patch meshes, or a Stanford .conf "
            "scan set; a folder "
            "holding a .conf (as Stanford's downloads unpack) is that scan set, aligned "
            "by it. Patch normals must face the sensor."
        ),
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="mesh file, folder or .conf")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output mesh file")
    p.add_argument(
        "--voxel-size", type=float, required=True, metavar="H", help="voxel size (data units)"
    )
    p.add_argument(
        "--d-max",
        type=float,
        default=None,
        metavar="D",
        help="envelope around each patch (default max(4·H, 3·sigma))",
    )
    p.add_argument(
        "--normal-agreement",
        type=float,
        default=0.5,
        metavar="C",
        help="cos of the largest angle between normals that are fused (default 0.5)",
    )
    p.add_argument(
        "--sigma", type=float, default=None, help="measurement error of the patches (data units)"
    )
    p.add_argument(
        "--min-weight", type=float, default=0.0, help="weight a voxel needs to count (default 0)"
    )
    p.add_argument(
        "--min-piece-faces",
        type=int,
        default=16,
        metavar="N",
        help="drop pieces of fewer than N faces, voxel-scale noise (default 16; 0 keeps all)",
    )
    p.add_argument(
        "--no-fill-pinholes",
        dest="fill_pinholes",
        action="store_false",
        help="leave voxel-sized gaps between the normal volumes of noisy patches open "
        "(by default clusters of up to 6 unobserved voxels enclosed by observed ones are "
        "filled from their neighbours; open space at the rim of the scans never is)",
    )
    p.add_argument(
        "--max-hole-perimeter",
        type=float,
        default=None,
        metavar="P",
        help="close each patch's holes whose boundary loop is at most P long (and has at "
        "most 16 edges) before fusing it, so dropouts inside good data are fused as the "
        "surface around them instead of tapering it away (default: 4 × d_max; 0 keeps "
        "every hole open)",
    )
    p.add_argument(
        "--max-memory",
        type=memory_size,
        default=None,
        metavar="SIZE",
        help="refuse, before allocating, a patch whose fusion would take more than SIZE "
        "in all, e.g. 8G, 512M or 3e9 (bytes; K, M, G, T are powers of 1024; 'inf': no "
        "check). Default: the memory the system has available, checked before each "
        "patch (Linux). The message says which voxel size would fit",
    )
    p.add_argument(
        "--skip-missing",
        action="store_true",
        help="fuse the scans of a .conf that are there, leaving out (with a warning that "
        "lists them) those whose files do not exist; without it a missing scan is an "
        "error naming it. Stanford's own .conf files list scans they do not distribute",
    )
    p.add_argument(
        "--fix-winding",
        action="store_true",
        help="flip the patches wound the wrong way (normals into the object), found by "
        "the consensus of the patches overlapping them where the surfaces coincide (a "
        "thin part's far face is not taken for one); the patches are read twice. "
        "Without it such patches are only named in a warning",
    )
    p.add_argument(
        "--fill-holes",
        type=float,
        default=None,
        metavar="D",
        help="close the fused mesh's holes at most D across (the scans' blind spots, e.g. "
        "a turntable's underside), as 'layeranim fill-holes --max-diameter D' does: "
        "constrained Delaunay, refined, faired; loops that cannot be closed without "
        "folds are left open and counted (default: every hole stays open)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def memory_size(text: str) -> float:
    """``8G``, ``512M``, ``3e9`` or ``inf`` as bytes (for ``--max-memory``)."""
    t = text.strip()
    if t.lower() in ("inf", "none", "off"):
        return float("inf")
    m = re.fullmatch(r"(.+?)([KMGT]?)", t, re.IGNORECASE)
    try:
        value = float(m.group(1)) if m else float("nan")
    except ValueError:
        value = float("nan")
    if not value > 0:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a memory size: expected a positive number of bytes with an "
            "optional K, M, G or T (powers of 1024), e.g. 8G, or 'inf'"
        )
    unit = m.group(2).upper() if m else ""
    return value * _UNITS[unit]


def run(args: argparse.Namespace) -> int:
    if args.fill_holes is not None and not args.fill_holes > 0:
        print(
            f"layeranim fuse: --fill-holes must be a positive length, got {args.fill_holes}",
            file=sys.stderr,
        )
        return 2
    if args.min_piece_faces < 0:
        print(
            f"layeranim fuse: --min-piece-faces must be ≥ 0, got {args.min_piece_faces}",
            file=sys.stderr,
        )
        return 2
    vol = Fusion(
        args.voxel_size,
        d_max=args.d_max,
        normal_agreement=args.normal_agreement,
        max_hole_perimeter=args.max_hole_perimeter,
        max_memory=args.max_memory,
    )
    import warnings

    # the patches are checked first: a missing scan fails (or, skipped, is listed)
    # before anything is read or fused
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        patches = iter_patches(args.inputs, skip_missing=args.skip_missing)
    for w in caught:
        print(f"layeranim fuse: warning: {w.message}", file=sys.stderr)
    total = count_patches(args.inputs, skip_missing=args.skip_missing)
    check = WindingCheck(args.voxel_size)
    source: Any
    if args.fix_winding:
        with tqdm(total=total, unit="patch", disable=args.quiet, desc="winding") as bar:
            for _ in check.watch(patches):
                bar.update()
        wrong = set(check.wrong())
        if wrong:
            print(f"layeranim fuse: {check.message(sorted(wrong), fixed=True)}", file=sys.stderr)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # told once above
            again = iter_patches(args.inputs, skip_missing=args.skip_missing)
        source = ((n, flipped(m) if i in wrong else m) for i, (n, m) in enumerate(again))
    else:
        source = check.watch(patches)
    t0 = time.perf_counter()
    tris = 0
    with tqdm(total=total, unit="patch", disable=args.quiet) as bar:

        def done(_i: int, name: str, mesh: Any, rep: dict[str, Any]) -> None:
            nonlocal tris
            bar.set_postfix_str(name.rsplit("/", 1)[-1])
            tris += rep["triangles"]
            bar.update()

        integrate_patches(vol, source, sigma=args.sigma, callback=done)
    if not args.fix_winding and (wrong_order := check.wrong()):
        print(f"layeranim fuse: warning: {check.message(wrong_order, False)}", file=sys.stderr)
    t1 = time.perf_counter()
    out = vol.extract_mesh(
        min_weight=args.min_weight,
        min_piece_faces=args.min_piece_faces,
        fill_pinholes=args.fill_pinholes,
    )
    t2 = time.perf_counter()
    filled = None
    if args.fill_holes is not None:
        out, rep = fill_holes(out, max_diameter=args.fill_holes)
        filled = f"{summary(rep)} in {time.perf_counter() - t2:.2f} s"
    save_mesh(out, args.output)
    s = vol.stats()
    topo = out.topology()
    print(
        f"grid: {s['blocks']:,} blocks, {s['voxels']:,} voxels "
        f"({s['observed_voxels']:,} observed), {s['bytes'] / 2**20:.1f} MiB "
        f"({s['bytes_per_voxel']:.2f} B/voxel); voxel size {s['voxel_size']:g}, "
        f"d_max {s['d_max']:g}"
    )
    print(
        f"integrated {s['patches']} patches, {tris:,} triangles in {t1 - t0:.2f} s; "
        f"extracted {out.n_faces:,} faces in {t2 - t1:.2f} s"
    )
    if filled is not None:
        print(filled)
    print(
        f"{args.output}: {out.n_vertices:,} vertices, {out.n_faces:,} faces, "
        f"{topo['components']} components, {len(topo['boundary_loops'])} boundary loops, "
        f"watertight: {'yes' if topo['watertight'] else 'no'}"
    )
    return 0
