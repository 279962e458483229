"""``layeranim skin``: a skinned glTF of the layered model, for engines."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser(
        "skin",
        help="fit skinning weights to the layered deformation and write a skinned .glb",
        description=(
            "Engines (three.js, Unity, Unreal, Godot) play skinned meshes driven by joint "
            "animation. This solves linear-blend-skinning weights for the bundle's high-res "
            "mesh on its own skeleton (non-negative, summing to one, at most --influences "
            "joints per vertex) by least squares over training poses of the layered "
            "deformation: a range-of-motion set (--poses of them) plus the frames of any "
            "--train clips. The .glb holds the mesh (UVs, texture), the skin, and each "
            "--motion clip as a glTF joint animation: kilobytes per clip, where the baked "
            "morph-target .glb of 'layeranim animate' stores every vertex of every frame. "
            "The fit's error is printed on frames it was not trained on."
        ),
        epilog=(
            "example: layeranim skin subject.lam -o subject.glb --motion walk.bvh --scale cmu\n"
            "Clips are retargeted onto the bundle's skeleton as 'animate' does."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("bundle", metavar="BUNDLE", help="a .lam layered model")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help="the skinned file: .glb (glTF skin + animations) or .usda/.usdc (UsdSkel, needs "
        "usd-core; the first --motion becomes the skeleton's animation)",
    )
    p.add_argument(
        "--motion",
        action="append",
        default=[],
        metavar="CLIP",
        help="a clip to include as a glTF animation (repeatable); also used to report "
        "the fit's error on its frames",
    )
    p.add_argument(
        "--train",
        action="append",
        default=[],
        metavar="CLIP",
        help="a clip whose frames join the training poses (repeatable)",
    )
    p.add_argument(
        "--train-every",
        type=int,
        default=4,
        metavar="N",
        help="use every N-th frame of the --train clips (default 4)",
    )
    p.add_argument(
        "--poses",
        type=int,
        default=64,
        metavar="N",
        help="range-of-motion training poses (default 64; 0 for clips only)",
    )
    p.add_argument("--influences", type=int, default=4, metavar="K", help="joints per vertex, 1-4")
    p.add_argument("--fps", type=float, help="resample the --motion clips to this rate first")
    p.add_argument(
        "--scale", default="1", metavar="S", help="clip units to metres: a number, or cmu/cm/mm/m"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the range-of-motion poses")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from layeranim_rs import skinning
    from layeranim_rs.io import registry
    from layeranim_rs.motion import load_motion, resolve_scale
    from layeranim_rs.pipeline.bundle import load_bundle
    from layeranim_rs.pipeline.layered import from_bundle

    out = Path(args.output)
    fmt = registry.find("skin", out, "save")  # an unknown suffix is refused before any work
    if fmt.name == "usd":
        from layeranim_rs.io.usd_export import _pxr

        _pxr()  # without usd-core: one line now, not after the fit
    if not 1 <= args.influences <= 4:
        raise ValueError(
            f"--influences must be 1..4 (what glTF's JOINTS_0 holds), got {args.influences}"
        )
    if args.poses < 0 or args.train_every < 1:
        raise ValueError("--poses must be ≥ 0 and --train-every ≥ 1")
    if args.poses == 0 and not args.train:
        raise ValueError("no training poses: give --poses N or --train CLIP")
    scale = resolve_scale(args.scale)
    model = from_bundle(load_bundle(args.bundle), args.bundle)

    def clip(path: str) -> Any:
        m = model.prepare_motion(load_motion(path, scale=scale))
        return m.resample(args.fps) if args.fps else m

    motions = [(Path(c).stem, clip(c)) for c in args.motion]
    poses = (
        skinning.range_of_motion(model.skeleton, args.poses, seed=args.seed) if args.poses else []
    )
    for c in args.train:
        m = clip(c)
        poses += [m.pose(f) for f in range(0, m.frames, args.train_every)]
    show = sys.stderr.isatty()

    def progress(done: int, total: int) -> None:
        if show:
            print(f"\rfitting weights: {done}/{total} vertices", end="", file=sys.stderr)

    fit = skinning.fit_skinning(model, poses, influences=args.influences, progress=progress)
    if show:
        print(file=sys.stderr)
    out.parent.mkdir(parents=True, exist_ok=True)
    registry.save(
        "skin",
        out,
        model.highres,
        model.skeleton,
        fit.joints,
        fit.weights,
        fit.inverse_bind,
        motions,
        texture=model.texture,
        name=Path(args.bundle).stem,
    )
    size = out.stat().st_size
    r = fit.report
    print(
        f"fitted {r['vertices']} vertices × {r['influences']} influences on "
        f"{r['training_poses']} poses in {r['seconds']:.1f} s; training error mean "
        f"{r['train_mean_rel']:.2%} max {r['train_max_rel']:.2%} of the model's height"
    )
    for label, m in motions:
        held = [m.pose(f) for f in range(0, m.frames, max(1, m.frames // 50))]
        e = skinning.evaluate(fit, model, held)
        print(
            f"{label}: {m.frames} frames; held back from the fit: mean {e['mean_rel']:.2%} "
            f"max {e['max_rel']:.2%} of the height (mean {e['mean'] * 1000:.1f} mm)"
        )
    print(f"→ {out} ({size / 1e6:.2f} MB)")
    return 0
