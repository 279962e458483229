"""The layeranim skeleton file: versioned JSON (``docs/skeleton.md``).

```json
{"format": "layeranim.skeleton", "version": 1, "units": "m",
 "joints": [{"name": "Hips", "parent": null, "offset": [0, 0.9, 0],
             "rotation": [0, 0, 0, 1]}, ...]}
```

Joints may be listed in any order (parents by name); ``rotation`` (x, y, z, w) is
optional (identity). Errors name the file, line and offending token.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from layeranim_rs._core import InvalidInputError, Skeleton
from layeranim_rs.io.atomic import write_bytes
from layeranim_rs.io.jsonutil import fail, load_json, numbers

FORMAT = "layeranim.skeleton"
VERSION = 1


def from_object(obj: Any, path: Path, text: str, scale: float = 1.0) -> Skeleton:
    """Build a skeleton from a parsed skeleton JSON object."""
    if not isinstance(obj, dict):
        raise fail(path, text, "{", "a skeleton file must be a JSON object")
    fmt = obj.get("format", FORMAT)
    if fmt != FORMAT:
        raise fail(path, text, fmt, f"format must be {FORMAT!r}, got {fmt!r}")
    ver = obj.get("version", VERSION)
    if not isinstance(ver, int) or ver > VERSION or ver < 1:
        raise fail(path, text, ver, f"unsupported skeleton version {ver!r} (this reads 1)")
    joints = obj.get("joints")
    if not isinstance(joints, list) or not joints:
        raise fail(path, text, "joints", "'joints' must be a non-empty list")
    names: list[str] = []
    for i, j in enumerate(joints):
        if not isinstance(j, dict) or not isinstance(j.get("name"), str):
            raise fail(path, text, "joints", f"joints[{i}] needs a string 'name'")
        names.append(j["name"])
    index = {n: i for i, n in enumerate(names)}
    parents: list[int] = []
    for j in joints:
        p = j.get("parent")
        if p is None:
            parents.append(-1)
        elif isinstance(p, str) and p in index:
            parents.append(index[p])
        else:
            raise fail(path, text, p, f"joint {j['name']!r} has unknown parent {p!r}")
    offsets = numbers(path, text, [j.get("offset") for j in joints], 3, "offset", "offset")
    rots = numbers(
        path, text, [j.get("rotation", [0, 0, 0, 1]) for j in joints], 4, "rotation", "rotation"
    )
    try:
        return Skeleton(names, parents, np.array(offsets) * scale, np.array(rots))
    except InvalidInputError as e:
        raise fail(path, text, "joints", str(e)) from None


def to_object(skeleton: Skeleton, units: str | None = None, scale: float = 1.0) -> dict[str, Any]:
    """The JSON object of a skeleton (lengths divided by ``scale``)."""
    names = skeleton.names
    par = skeleton.parents
    off = skeleton.rest_offsets / scale
    rot = skeleton.rest_rotations
    obj: dict[str, Any] = {"format": FORMAT, "version": VERSION}
    if units:
        obj["units"] = units
    obj["joints"] = [
        {
            "name": names[i],
            "parent": None if par[i] < 0 else names[par[i]],
            "offset": [float(v) for v in off[i]],
            "rotation": [float(v) for v in rot[i]],
        }
        for i in range(len(names))
    ]
    return obj


def load(path: str | os.PathLike[str], scale: float = 1.0) -> Skeleton:
    """Read a skeleton JSON file."""
    p = Path(path)
    obj, text = load_json(p)
    return from_object(obj, p, text, scale)


def save(
    skeleton: Skeleton, path: str | os.PathLike[str], units: str | None = None, scale: float = 1.0
) -> None:
    """Write a skeleton JSON file atomically."""
    data = json.dumps(to_object(skeleton, units, scale), indent=1)
    write_bytes(path, (data + "\n").encode())
