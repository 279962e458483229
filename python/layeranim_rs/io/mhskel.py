"""MakeHuman skeletons (``.mhskel``, JSON): bones with head/tail given as *vertex
groups* of the MakeHuman base mesh — a joint position is the mean of its vertices.

Each bone becomes a joint at its head (the bone's parent joint is the parent bone's
head); a bone without child bones gets a leaf joint ``<bone>_end`` at its tail, so the
last segment of a limb has its end point. Rest rotations are identity (the rest pose is
the mesh's A-pose). Units are the mesh's (decimetres for ``base.obj``).

The vertex positions come from ``vertices`` (``(n, 3)``) or the mesh file ``mesh``
(default: ``base.obj`` beside the ``.mhskel``), read with ``load_mesh``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from layeranim_rs._core import FormatError, InvalidInputError, Skeleton
from layeranim_rs.io.jsonutil import fail, load_json, numbers
from layeranim_rs.io.sidefile import resolve_side_file


def _mesh_vertices(path: Path) -> np.ndarray:
    from layeranim_rs.io import load_mesh

    return np.asarray(load_mesh(path).vertices, dtype=np.float64)


def load(
    path: str | os.PathLike[str],
    vertices: np.ndarray | None = None,
    mesh: str | os.PathLike[str] | None = None,
    scale: float = 1.0,
) -> Skeleton:
    """Read a ``.mhskel`` skeleton. The default mesh ``base.obj`` must be a regular
    file inside the skeleton's folder (a link out of it, or a device, is refused);
    a ``mesh=`` the caller names is read wherever it is."""
    p = Path(path)
    obj, text = load_json(p)
    if not isinstance(obj, dict) or not isinstance(obj.get("bones"), dict):
        raise fail(p, text, "bones", "a .mhskel file needs a 'bones' object")
    groups = obj.get("joints", {})
    if not isinstance(groups, dict):
        raise fail(p, text, "joints", "'joints' must be an object {name: [vertex indices]}")
    if vertices is None:
        if mesh is not None:
            mp = Path(mesh)
        else:
            mp = p.parent / "base.obj"
            if mp.exists() or mp.is_symlink():
                real = resolve_side_file(p, "base.obj", what="base mesh")
                if not real.is_file():
                    raise FormatError(f"{p}: base mesh {mp} is not a regular file")
        if not mp.exists():
            raise FileNotFoundError(
                f"{p}: joint positions are vertex means of the base mesh; {mp} not found "
                "(pass vertices= or mesh=)"
            )
        vertices = _mesh_vertices(mp)
    verts = np.asarray(vertices, dtype=np.float64)

    def position(ref: Any, bone: str) -> np.ndarray:
        if isinstance(ref, list) and len(ref) == 3:
            return np.array(numbers(p, text, [ref], 3, f"bone {bone!r} position")[0])
        if not isinstance(ref, str) or ref not in groups:
            raise fail(p, text, ref, f"bone {bone!r} refers to unknown joint {ref!r}")
        idx = groups[ref]
        if (
            not isinstance(idx, list)
            or not idx
            or any(not isinstance(i, int) or not 0 <= i < len(verts) for i in idx)
        ):
            raise fail(p, text, ref, f"joint {ref!r} lists vertex indices outside the mesh")
        return verts[idx].mean(axis=0)

    bones: dict[str, Any] = obj["bones"]
    names = list(bones)
    index = {n: i for i, n in enumerate(names)}
    parents, heads, tails = [], [], []
    for n in names:
        b = bones[n]
        if not isinstance(b, dict):
            raise fail(p, text, n, f"bone {n!r} must be an object with head, tail, parent")
        par = b.get("parent")
        if par is not None and (not isinstance(par, str) or par not in index):
            raise fail(p, text, par, f"bone {n!r} has unknown parent {par!r}")
        parents.append(-1 if par is None else index[par])
        heads.append(position(b.get("head"), n))
        tails.append(position(b.get("tail"), n))
    has_child = [False] * len(names)
    for par in parents:
        if par >= 0:
            has_child[par] = True
    all_names, all_par, pos = list(names), list(parents), list(heads)
    for i, n in enumerate(names):
        if not has_child[i]:
            all_names.append(f"{n}_end")
            all_par.append(i)
            pos.append(tails[i])
    pos_a = np.array(pos) * scale
    off = np.array([pos_a[i] - (pos_a[q] if q >= 0 else 0) for i, q in enumerate(all_par)])
    try:
        return Skeleton(all_names, all_par, off)
    except InvalidInputError as e:
        raise fail(p, text, "bones", str(e)) from None
