"""``layeranim bundle check|extract MODEL.lam``: validate a layered model bundle and
print what it holds, or unpack its meshes, texture and JSON for inspection."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from layeranim_rs.io import save_mesh
from layeranim_rs.io.atomic import write_bytes
from layeranim_rs.io.bundle import Bundle, load_bundle
from layeranim_rs.io.obj_sequence import frame_mesh_template


def register(sub: Any) -> None:
    p = sub.add_parser(
        "bundle",
        help="check or unpack a layered model bundle (.lam)",
        description=(
            "check: validate MODEL.lam (checksums, array shapes, indices, bindings; exit "
            "status 1 with the reason when it is damaged) and print its contents. "
            "extract: also write its meshes as OBJ (with the texture), the skeleton and "
            "the metadata as JSON into a folder."
        ),
    )
    p.add_argument("action", choices=["check", "extract"])
    p.add_argument("bundle", metavar="MODEL.lam")
    p.add_argument("folder", nargs="?", metavar="FOLDER", help="where extract writes")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(run=run)


def summary(path: str, b: Bundle) -> dict[str, Any]:
    """What ``layeranim bundle check`` prints."""
    m = b.manifest or {}

    def mesh(t: Any) -> dict[str, Any] | None:
        if t is None:
            return None
        return {"vertices": t.n_vertices, "faces": t.n_faces, "uvs": t.uvs is not None}

    return {
        "path": path,
        "format_version": m.get("format_version"),
        "layeranim_version": m.get("layeranim_version"),
        "created": m.get("created"),
        "units": b.units,
        "deformer": b.deformer,
        "highres": mesh(b.highres),
        "texture": None if b.texture is None else b.texture.name,
        "control": mesh(b.control),
        "skeleton": b.skeleton is not None,
        "surface_binding": sorted(b.surface_binding),
        "skeleton_binding": sorted(b.skeleton_binding),
        "provenance": b.provenance,
        "members": len(m.get("members", [])),
    }


def run(args: argparse.Namespace) -> int:
    b = load_bundle(args.bundle)
    info = summary(args.bundle, b)
    if args.json:
        print(json.dumps(info))
    else:
        print(f"{args.bundle}: valid layeranim bundle (format {info['format_version']})")
        for k in ("units", "deformer", "highres", "texture", "control", "skeleton",
                  "surface_binding", "skeleton_binding"):  # fmt: skip
            print(f"  {k}: {info[k]}")
    if args.action == "extract":
        if args.folder is None:
            raise ValueError("extract needs a FOLDER")
        out = Path(args.folder)
        out.mkdir(parents=True, exist_ok=True)
        if b.texture is not None:
            write_bytes(out / b.texture.name, b.texture.data)
        save_mesh(frame_mesh_template(b.highres, "highres.mtl", b.texture), out / "highres.obj")
        if b.control is not None:
            save_mesh(b.control, out / "control.obj")
        if b.skeleton is not None:
            write_bytes(out / "skeleton.json", json.dumps(b.skeleton, indent=1).encode())
        write_bytes(out / "metadata.json", json.dumps(b.metadata, indent=1).encode())
        print(f"extracted to {out}")
    return 0
