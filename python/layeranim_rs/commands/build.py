"""``layeranim build``: a scan (mesh, patches or recording) → a layered model bundle."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

GLTF = (".glb", ".gltf")


def register(sub: Any) -> None:
    p = sub.add_parser(
        "build",
        help="build a layered model (.lam) from a scan and a library model",
        description=(
            "Build a layered model: the high-res mesh (a mesh file, or a recording folder / "
            "patch folder that is fused first with --voxel-size), a skeleton (a library model "
            "fitted automatically, '--skeleton auto' from the scan's curve skeleton, or a "
            "skeleton file) and a control model (the library's, --control, or generated from "
            "the scan when a skeleton is given without one), and both bindings. A rigged glTF "
            "(.glb/.gltf) as SCAN is its own control model and skeleton (its mesh at rest, rigid "
            "parts below joints included) unless --control/--skeleton say otherwise. Prints both "
            "bind reports and warns about joints outside the scan and a control model far "
            "from it. Correct the skeleton with 'layeranim fit'."
        ),
    )
    p.add_argument(
        "input",
        metavar="SCAN",
        help="mesh file (a rigged .glb/.gltf too), Stanford .conf scan set, recording folder or "
        "patch folder",
    )
    p.add_argument("-o", "--output", required=True, metavar="BUNDLE", help="output .lam file")
    p.add_argument(
        "--library",
        default="biped",
        choices=["biped", "quadruped", "chain"],
        help="library model to fit (default biped)",
    )
    p.add_argument(
        "--control",
        metavar="MESH",
        help="a control model (mesh or rigged glTF) instead of the library's",
    )
    p.add_argument(
        "--skeleton",
        metavar="FILE|auto",
        help="a skeleton file (JSON, BVH, glTF, .mhskel), or 'auto': made from the scan",
    )
    p.add_argument("--joints", type=int, metavar="N", help="with --skeleton auto: about N joints")
    p.add_argument(
        "--joint-spacing",
        type=float,
        metavar="S",
        help="with --skeleton auto: a joint every S along each chain (mesh units)",
    )
    p.add_argument(
        "--root",
        metavar="WHERE",
        help="with --skeleton auto: 'centre' (of mass, default), an axis such as -z (the end "
        "farthest along it), an end's name (end0…) or a point x,y,z",
    )
    p.add_argument("--texture", metavar="IMAGE", help="texture image of the high-res mesh")
    p.add_argument(
        "--up",
        default="y",
        choices=["x", "y", "z", "-x", "-y", "-z"],
        help="the scan's up axis, for a library fit (y)",
    )
    p.add_argument(
        "--forward",
        choices=["x", "y", "z", "-x", "-y", "-z"],
        help="the way the scan faces, for a library fit (default: detected; a biped on y or z "
        "faces +z or -y)",
    )
    p.add_argument(
        "--control-faces",
        type=int,
        default=1500,
        metavar="N",
        help="faces of the generated control model (1500)",
    )
    p.add_argument(
        "--deformer",
        default="joint_plane",
        choices=["joint_plane", "lbs", "dqs"],
        help="control-model deformer (default: the paper's joint planes)",
    )
    p.add_argument(
        "--voxel-size", type=float, metavar="H", help="voxel size when SCAN must be fused first"
    )
    p.set_defaults(run=run)


def load_highres(path: Path, voxel_size: float | None) -> Any:
    import layeranim_rs as la

    if path.is_file() and path.suffix.lower() == ".conf":
        # a Stanford scan set: its range scans are fused first
        if voxel_size is None:
            raise ValueError(f"{path} is a scan set: give --voxel-size to fuse it first")
        from layeranim_rs.fusion import fuse

        return fuse(path, voxel_size)
    if path.is_file():
        return la.load_mesh(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such file or folder")
    if voxel_size is None:
        raise ValueError(f"{path} is a folder: give --voxel-size to fuse it first")
    from layeranim_rs.fusion import fuse

    if (path / "stream.bin").is_file():
        from layeranim_rs.sensor.link import Recording
        from layeranim_rs.sensor.patches import sweep_patches

        rec = Recording(path)
        sigma = rec.meta.get("sigma")
        return fuse([p.mesh for p in sweep_patches(rec.frames)], voxel_size, sigma=sigma)
    return fuse(path, voxel_size)


def run(args: argparse.Namespace) -> int:
    import layeranim_rs as la
    from layeranim_rs.io import load_skeleton
    from layeranim_rs.io.bundle import save_bundle
    from layeranim_rs.io.texture import texture_of
    from layeranim_rs.pipeline.layered import build, to_bundle

    src = Path(args.input)
    highres = load_highres(src, args.voxel_size)
    control = la.load_mesh(args.control) if args.control else None
    skeleton: Any = None
    if args.skeleton == "auto":
        skeleton = "auto"
    elif args.skeleton:
        skeleton = load_skeleton(args.skeleton)
    if skeleton != "auto" and (args.joints or args.joint_spacing or args.root):
        raise ValueError("--joints, --joint-spacing and --root go with --skeleton auto")
    # a rigged glTF carries its own control model (its mesh) and skeleton
    rigged = [Path(f) for f in (args.control, args.input) if f and Path(f).suffix.lower() in GLTF]
    if control is None and rigged and rigged[0] == src and src.is_file():
        control = highres
    if skeleton is None and control is not None and rigged:
        skeleton = load_skeleton(rigged[0])
    if src.suffix.lower() in GLTF and src.is_file() and args.texture is None:
        from layeranim_rs.io import gltf

        texture = gltf.texture(src)
    else:
        texture = texture_of(highres, src if src.is_file() else None, args.texture)
    model, rep = build(
        highres,
        library=None if skeleton is not None else args.library,
        control=control,
        skeleton=skeleton,
        up=args.up,
        control_faces=args.control_faces,
        deformer=args.deformer,
        texture=texture,
        log=print,
        forward=args.forward,
        joints=args.joints,
        joint_spacing=args.joint_spacing,
        root=args.root,
    )
    reports = model.reports()
    kb, sb = reports["skeleton_binding"], reports["surface_binding"]
    print("control → skeleton (point-to-line):")
    for k, v in kb.items():
        print(f"  {k:<28s} {v}")
    print("high-res → control (point-to-surface):")
    for k, v in sb.items():
        print(f"  {k:<28s} {v}")
    print("scan ↔ layers:")
    print(f"  {'joints_outside_scan':<28s} {rep.joints_outside or 'none'}")
    mean_d, max_d = rep.control_distance
    print(f"  {'scan → control distance':<28s} mean {mean_d:.4g}, max {max_d:.4g}")
    for k, v in rep.seconds.items():
        print(f"  {k:<28s} {v:.2f} s")
    save_bundle(to_bundle(model, {"source": str(src)}), args.output)
    print(f"wrote {args.output}")
    return 0
