"""``layeranim info MESH...``: counts, size and topology of mesh files."""

from __future__ import annotations

import argparse
import json
from typing import Any

from layeranim_rs.io import load_mesh
from layeranim_rs.io.registry import suffixes


def register(sub: Any) -> None:
    p = sub.add_parser(
        "info",
        help="print counts, bounding box, area, volume and topology of meshes",
        description=(
            "Print, for each mesh file, its vertex and face counts, bounding box, surface "
            "area, enclosed volume, whether it is watertight, its connected components, "
            "boundary loops and non-manifold edges. "
            f"Formats: {', '.join(suffixes('mesh', 'load'))}."
        ),
    )
    p.add_argument("meshes", nargs="+", metavar="MESH", help="mesh files")
    p.add_argument("--json", action="store_true", help="one JSON object per file, for machines")
    p.set_defaults(run=run)


def summary(path: str) -> dict[str, Any]:
    """The facts ``layeranim info`` prints about one mesh file."""
    m = load_mesh(path)
    topo = m.topology()
    out: dict[str, Any] = {
        "path": str(path),
        "vertices": m.n_vertices,
        "faces": m.n_faces,
        "degenerate_faces": m.degenerate_faces,
        "uvs": None if m.uvs is None else len(m.uvs),
        "texture": m.texture,
        "groups": m.group_names,
        "attributes": sorted(m.attributes),
    }
    if m.n_vertices:
        lo, hi = m.bounds()
        out["bounds_min"] = [float(x) for x in lo]
        out["bounds_max"] = [float(x) for x in hi]
        out["diagonal"] = m.diagonal()
    out.update(
        area=m.area(),
        volume=m.signed_volume(),
        watertight=topo["watertight"],
        consistently_oriented=topo["consistently_oriented"],
        components=topo["components"],
        boundary_loops=len(topo["boundary_loops"]),
        boundary_edges=topo["boundary_edges"],
        non_manifold_edges=len(topo["non_manifold_edges"]),
        isolated_vertices=topo["isolated_vertices"],
        euler_characteristic=topo["euler_characteristic"],
    )
    return out


def _fmt(v: list[float]) -> str:
    return "(" + ", ".join(f"{x:.6g}" for x in v) + ")"


def run(args: argparse.Namespace) -> int:
    for path in args.meshes:
        s = summary(path)
        if args.json:
            print(json.dumps(s))
            continue
        print(f"{s['path']}")
        print(f"  vertices            {s['vertices']:,}")
        print(f"  faces               {s['faces']:,}  ({s['degenerate_faces']:,} degenerate)")
        if s["uvs"] is not None:
            print(f"  uvs                 {s['uvs']:,}  texture: {s['texture'] or '-'}")
        if s["groups"]:
            print(f"  groups              {', '.join(s['groups'])}")
        if s["attributes"]:
            print(f"  vertex attributes   {', '.join(s['attributes'])}")
        if "bounds_min" in s:
            print(f"  bounding box        {_fmt(s['bounds_min'])} .. {_fmt(s['bounds_max'])}")
            print(f"  diagonal            {s['diagonal']:.6g}")
        print(f"  area                {s['area']:.6g}")
        vol = f"{s['volume']:.6g}" if s["watertight"] else f"{s['volume']:.6g} (not closed)"
        print(f"  volume              {vol}")
        print(f"  watertight          {'yes' if s['watertight'] else 'no'}")
        print(f"  oriented            {'yes' if s['consistently_oriented'] else 'no'}")
        print(f"  components          {s['components']:,}")
        print(
            f"  boundary loops      {s['boundary_loops']:,}  "
            f"({s['boundary_edges']:,} boundary edges)"
        )
        print(f"  non-manifold edges  {s['non_manifold_edges']:,}")
        print(f"  isolated vertices   {s['isolated_vertices']:,}")
        print(f"  euler               {s['euler_characteristic']}")
    return 0
