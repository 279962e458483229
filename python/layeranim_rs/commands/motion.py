"""``layeranim motion info FILE``, ``layeranim motion retarget CLIP --to SKELETON -o OUT``
and ``layeranim motion map SOURCE [TARGET]``."""

from __future__ import annotations

import argparse
import json
from typing import Any

from layeranim_rs.commands import add_retarget_options
from layeranim_rs.io import gltf, load_skeleton
from layeranim_rs.io.registry import find
from layeranim_rs.motion import load_motion, resolve_scale, save_motion
from layeranim_rs.retarget import ankle_slide, contacts, foot_report, lock_feet, retarget


def register(sub: Any) -> None:
    p = sub.add_parser(
        "motion",
        help="inspect, retarget or convert motion clips (BVH, key-frame JSON, glTF)",
        description=(
            "Motion clips: .bvh, key-frame .json, and the animations of a rigged .glb/.gltf "
            "(read only; pick one with --animation, list them with 'motion info')."
        ),
    )
    s = p.add_subparsers(dest="motion_command", metavar="ACTION", required=True)
    i = s.add_parser(
        "info", help="joints, frames, fps, duration, channel orders (and a glTF's animations)"
    )
    i.add_argument("file", metavar="FILE")
    i.add_argument(
        "--animation",
        metavar="NAME|INDEX",
        help="which animation of a glTF file (index or name; default the first)",
    )
    i.add_argument("--scale", default="1", help="length scale or unit (m, cm, cmu…)")
    i.add_argument("--json", action="store_true", help="one JSON object, for machines")
    r = s.add_parser("retarget", help="retarget a clip onto another skeleton")
    r.add_argument("clip", metavar="CLIP")
    r.add_argument("--to", required=True, metavar="SKELETON", help="target skeleton file")
    r.add_argument("-o", "--output", required=True, metavar="OUT", help=".bvh or .json")
    r.add_argument("--root-scale", type=float, help="default: ratio of leg lengths")
    add_retarget_options(r)
    r.add_argument("--scale", default="1", help="length scale of the clip on reading")
    r.add_argument("--target-scale", default="1", help="length scale of the target")
    c = s.add_parser("convert", help="convert a clip (.bvh ⇄ .json), optionally resampled")
    c.add_argument("clip", metavar="CLIP")
    c.add_argument("out", metavar="OUT")
    c.add_argument("--fps", type=float, help="resample to this frame rate (slerp)")
    c.add_argument("--scale", default="1", help="length scale on reading")
    c.add_argument(
        "--animation",
        metavar="NAME|INDEX",
        help="which animation of a glTF file (index or name; default the first)",
    )
    mp = s.add_parser(
        "map",
        help="the humanoid bones (VRM names) of a motion, skeleton or bundle file",
        description=(
            "Print which joint is each humanoid bone (hips, spine, head, the limbs…), found "
            "from hierarchy and geometry with names only as a check. With TARGET, the two "
            "side by side: what `animate`/`motion retarget` would drive. Required bones "
            "not found are listed; such a clip is refused until a --map gives them."
        ),
    )
    mp.add_argument("source", metavar="SOURCE", help="a .bvh/.json clip, skeleton file or .lam")
    mp.add_argument("target", metavar="TARGET", nargs="?", help="a second file to map onto")
    mp.add_argument("--json", action="store_true", help="one JSON object, for machines")
    p.set_defaults(run=run)


def _figure(path: str) -> Any:
    """A Motion, or a Skeleton (skeleton file or the skeleton of a .lam bundle)."""
    from pathlib import Path

    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".lam":
        from layeranim_rs.io import skeleton_json
        from layeranim_rs.io.bundle import load_bundle

        b = load_bundle(p)
        if b.skeleton is None:
            raise ValueError(f"{p}: the bundle has no skeleton")
        return skeleton_json.from_object(b.skeleton, p, "")
    if suffix == ".bvh":
        return load_motion(p)
    if suffix == ".json":
        try:
            return load_motion(p)
        except Exception:  # a skeleton JSON, not a clip
            return load_skeleton(p)
    return load_skeleton(p)


def _map_table(args: argparse.Namespace) -> int:
    from layeranim_rs import humanoid

    files = [args.source] + ([args.target] if args.target else [])
    found = []
    for f in files:
        sk, idx, problems = humanoid.resolve(_figure(f))
        found.append((f, sk, idx, problems))
    if args.json:
        print(
            json.dumps(
                {
                    f: {
                        "bones": {b: sk.names[idx[b]] for b in humanoid.BONES if b in idx},
                        "missing": humanoid.missing(idx),
                        "problems": problems,
                    }
                    for f, sk, idx, problems in found
                }
            )
        )
        return 0
    width = [
        max(len(str(sk.names[i])) for i in idx.values()) if idx else 1 for _, sk, idx, _ in found
    ]
    head = "  ".join(f"{f:<{w}}" for (f, *_), w in zip(found, width, strict=True))
    print(f"{'bone':<18}{head}")
    for b in humanoid.BONES:
        cells = []
        for (_, sk, idx, _), w in zip(found, width, strict=True):
            cells.append(f"{sk.names[idx[b]] if b in idx else '-':<{w}}")
        req = "*" if b in humanoid.REQUIRED else " "
        print(f"{req}{b:<17}" + "  ".join(cells).rstrip())
    print("(* required)")
    for f, _, idx, problems in found:
        miss = humanoid.missing(idx)
        if miss:
            why = f" ({'; '.join(problems)})" if problems else ""
            print(f"{f}: missing required bones: {', '.join(miss)}{why}")
    return 0


def summary(path: str, scale: float = 1.0, animation: int | str | None = None) -> dict[str, Any]:
    """The facts ``layeranim motion info`` prints (for a glTF file, of ``animation``,
    with the list of its animations under ``animations``)."""
    m = load_motion(path, scale=scale, animation=animation)
    orders = sorted({o for o in m.channel_orders if o})
    n_ch = sum(len(c) for c in m.channels) if m.channels else None
    out: dict[str, Any] = {
        "path": str(path),
        "joints": len(m.skeleton),
        "frames": m.frames,
        "fps": m.fps,
        "frame_time": m.frame_time,
        "duration": m.duration,
        "channels": n_ch,
        "channel_orders": orders,
        "per_joint_translations": m.local_translations is not None,
        "rest_size": m.skeleton.size(),
    }
    if find("motion", path, "load").name == "gltf":
        out["animations"] = gltf.animations(path)
    return out


def run(args: argparse.Namespace) -> int:
    if args.motion_command == "map":
        return _map_table(args)
    if args.motion_command == "info":
        s = summary(args.file, resolve_scale(args.scale), args.animation)
        if args.json:
            print(json.dumps(s))
            return 0
        print(s["path"])
        print(f"  joints          {s['joints']}")
        print(f"  frames          {s['frames']}")
        print(f"  fps             {s['fps']:.6g}  (frame time {s['frame_time']:.6g} s)")
        print(f"  duration        {s['duration']:.6g} s")
        if s["channels"] is not None:
            print(f"  channels        {s['channels']}")
        print(f"  channel orders  {', '.join(s['channel_orders']) or '-'}")
        print(f"  joint offsets   {'animated' if s['per_joint_translations'] else 'fixed'}")
        print(f"  rest size       {s['rest_size']:.6g}")
        for a in s.get("animations", []):
            name = a["name"] if a["name"] is not None else "(unnamed)"
            print(
                f"  animation {a['index']:<5d} {name}: {a['channels']} channels, "
                f"{a['start']:.6g}–{a['end']:.6g} s"
            )
        return 0
    if args.motion_command == "convert":
        m = load_motion(args.clip, scale=resolve_scale(args.scale), animation=args.animation)
        if args.fps:
            m = m.resample(args.fps)
        save_motion(m, args.out)
        print(f"wrote {args.out} ({m.frames} frames at {m.fps:.6g} fps)")
        return 0
    m = load_motion(args.clip, scale=resolve_scale(args.scale))
    target = load_skeleton(args.to, scale=resolve_scale(args.target_scale))
    out = retarget(m, target, args.map, args.root_scale)
    if args.lock_feet:
        out, skipped = lock_feet(out, contacts(m, toes=False))
        if skipped:
            print(f"  not locked ({' and '.join(skipped)} leg: joints between hip, knee, ankle)")
    save_motion(out, args.output)
    src, dst = foot_report(m), foot_report(out)
    print(f"wrote {args.output} ({out.frames} frames, {len(target)} joints)")
    ankles = contacts(m, toes=False)
    print(
        f"  ankles while the clip's are planted ({int(ankles.sum())} foot-frames): slide "
        f"{ankle_slide(m, ankles):.4g} -> {ankle_slide(out, ankles):.4g} /s"
    )
    for side in ("left", "right"):
        if f"{side}_min_height" in src and f"{side}_min_height" in dst:
            print(
                f"  {side} foot: lowest {src[side + '_min_height']:.4g} -> "
                f"{dst[side + '_min_height']:.4g}, sliding "
                f"{src[side + '_sliding_speed']:.4g} -> {dst[side + '_sliding_speed']:.4g} /s"
            )
    return 0
