"""glTF 2.0 binary (``.glb``) export of a skinned mesh with joint animations.

Based on: the Khronos glTF 2.0 specification (skins §3.7.3, the joint matrix
``globalTransform(joint) · inverseBindMatrix``; animations §3.11; GLB §4.4).

What is written:

- one node per skeleton joint, in the skeleton's order, with its rest TRS: the
  translation is the rest offset (the root's: its rest position), the rotation the
  rest local rotation — so a glTF player's node hierarchy is exactly the project's
  forward kinematics (SPEC §5);
- the mesh at rest with ``POSITION``, ``NORMAL``, ``TEXCOORD_0`` (``v`` flipped),
  ``JOINTS_0`` (unsigned short) and ``WEIGHTS_0`` (float, rows summing to 1), split
  at UV seams as :func:`~layeranim_rs.io.gltf_export.split_seams` does; the texture
  embedded with its material;
- the skin: joints, ``inverseBindMatrices`` = the inverse rest world transforms,
  ``skeleton`` = the root joint;
- one animation per clip: a ``rotation`` channel per joint and a ``translation``
  channel for the root (and for joints whose clip moves their offsets), keyed at the
  clip's own frame times ``k / fps`` from 0, last frame included, ``LINEAR``.

A clip of ``F`` frames on ``J`` joints costs ``F·(4 + 16·J)`` bytes (plus 12 per
translated joint and frame), independent of the mesh: kilobytes where a baked
morph-target glb stores every vertex of every frame.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import TriMesh
from layeranim_rs.io.atomic import atomic_open
from layeranim_rs.io.gltf_export import glb_container, new_document, split_seams
from layeranim_rs.io.texture import Texture, texture_of

__all__ = ["export_skinned_glb", "save_skin"]

_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_DTYPES = {_FLOAT: "<f4", _USHORT: "<u2", _UINT: "<u4"}


class _Bin:
    """The BIN chunk in memory (a skinned file is small); views 4-byte aligned."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0
        self.views: list[dict[str, Any]] = []
        self.accessors: list[dict[str, Any]] = []

    def view(self, data: bytes, target: int | None = None) -> int:
        pad = (-self.size) % 4
        self.parts.append(b"\0" * pad)
        self.size += pad
        v: dict[str, Any] = {"buffer": 0, "byteOffset": self.size, "byteLength": len(data)}
        if target is not None:
            v["target"] = target
        self.parts.append(data)
        self.size += len(data)
        self.views.append(v)
        return len(self.views) - 1

    def accessor(
        self, a: npt.NDArray[Any], kind: str, ctype: int = _FLOAT, target: int | None = None,
        bounds: bool = False,
    ) -> int:  # fmt: skip
        a = np.ascontiguousarray(a, dtype=_DTYPES[ctype])
        acc: dict[str, Any] = {
            "bufferView": self.view(a.tobytes(), target),
            "componentType": ctype,
            "count": int(a.shape[0]),
            "type": kind,
        }
        if bounds and a.shape[0]:
            cols = a.reshape(a.shape[0], -1)
            acc["min"] = [float(x) for x in cols.min(axis=0)]
            acc["max"] = [float(x) for x in cols.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def _unit(n: npt.NDArray[Any]) -> npt.NDArray[np.float32]:
    n = np.asarray(n, np.float32)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    out = np.where(length > 0, n / np.where(length > 0, length, 1), [0.0, 0.0, 1.0])
    return out.astype(np.float32)


def export_skinned_glb(
    path: str | os.PathLike[str],
    mesh: TriMesh,
    skeleton: Any,
    joints: npt.NDArray[Any],
    weights: npt.NDArray[Any],
    inverse_bind: npt.NDArray[Any],
    motions: list[tuple[str, Any]] = (),  # type: ignore[assignment]
    *,
    texture: Texture | str | os.PathLike[str] | None = None,
    mesh_path: str | os.PathLike[str] | None = None,
    name: str = "layeranim",
) -> int:
    """Write ``mesh`` skinned to ``skeleton`` by ``joints``/``weights`` (``(V, K)``,
    K ≤ 4, rows summing to 1) and ``inverse_bind`` (``(J, 4, 4)``, the inverse rest
    world transforms, e.g. :attr:`~layeranim_rs.skinning.SkinFit.inverse_bind`) with
    ``motions`` (``(name, Motion)`` pairs, each on ``skeleton``) as glTF joint
    animations. Returns the file size in bytes."""
    n_joints = skeleton.n_joints
    j = np.asarray(joints)
    w = np.asarray(weights, np.float32)
    nv = mesh.n_vertices
    if j.shape != w.shape or j.ndim != 2 or j.shape[0] != nv or not 1 <= j.shape[1] <= 4:
        raise ValueError(
            f"joints and weights must both be ({nv}, K) with K ≤ 4; got {j.shape}, {w.shape}"
        )
    if j.size and (j.min() < 0 or j.max() >= n_joints):
        raise ValueError(f"joint indices must lie in 0..{n_joints - 1}")
    if not np.isfinite(w).all() or (w < 0).any():
        raise ValueError("weights must be finite and non-negative")
    if not np.allclose(w.sum(axis=1), 1.0, atol=1e-5):
        raise ValueError("each vertex's weights must sum to 1")
    for label, motion in motions:
        if list(motion.skeleton.names) != list(skeleton.names):
            raise ValueError(f"motion {label!r} is not on the skin's skeleton; retarget it first")
    pad = 4 - j.shape[1]
    j4 = np.pad(j.astype(np.uint16), ((0, 0), (0, pad)))
    w4 = np.pad(w, ((0, 0), (0, pad)))
    tex = texture_of(mesh, mesh_path, texture)
    if mesh.uvs is None:
        tex = None
    if tex is not None and tex.mime is None:
        raise ValueError(f"texture {tex.name!r} is neither PNG nor JPEG; convert it first")

    buf = _Bin()
    vmap, uvmap, faces = split_seams(mesh)
    attrs = {
        "POSITION": buf.accessor(mesh.vertices[vmap], "VEC3", target=_ARRAY_BUFFER, bounds=True),
        "NORMAL": buf.accessor(_unit(mesh.vertex_normals())[vmap], "VEC3", target=_ARRAY_BUFFER),
        "JOINTS_0": buf.accessor(j4[vmap], "VEC4", _USHORT, _ARRAY_BUFFER),
        "WEIGHTS_0": buf.accessor(w4[vmap], "VEC4", target=_ARRAY_BUFFER),
    }
    if uvmap is not None:
        uv = mesh.uvs[uvmap].astype(np.float32)  # type: ignore[index]
        uv[:, 1] = 1.0 - uv[:, 1]
        attrs["TEXCOORD_0"] = buf.accessor(uv, "VEC2", target=_ARRAY_BUFFER)
    idx = buf.accessor(faces.reshape(-1), "SCALAR", _UINT, _ELEMENT_ARRAY_BUFFER)

    doc = new_document(mesh, tex, buf.view)
    doc["meshes"] = [
        {"name": name, "primitives": [{"attributes": attrs, "indices": idx, "material": 0}]}
    ]

    # joint nodes 0..J-1 in skeleton order, then the mesh node
    from layeranim_rs._core import Pose

    rest = Pose.rest(skeleton)
    offsets = np.asarray(skeleton.rest_offsets, np.float64)
    rest_rot = np.asarray(rest.rotations, np.float64)
    root = skeleton.root
    nodes: list[dict[str, Any]] = []
    for i, nm in enumerate(skeleton.names):
        t = np.asarray(rest.root_translation) if i == root else offsets[i]
        node: dict[str, Any] = {
            "name": nm,
            "translation": [float(x) for x in t],
            "rotation": [float(x) for x in rest_rot[i]],
        }
        kids = skeleton.children(i)
        if kids:
            node["children"] = [int(c) for c in kids]
        nodes.append(node)
    mesh_node = len(nodes)
    nodes.append({"name": name, "mesh": 0, "skin": 0})
    doc["nodes"] = nodes
    doc["scenes"] = [{"name": name, "nodes": [int(root), mesh_node]}]

    inv = np.asarray(inverse_bind, np.float64)
    if inv.shape != (n_joints, 4, 4) or not np.isfinite(inv).all():
        raise ValueError(f"inverse_bind must be finite ({n_joints}, 4, 4); got {inv.shape}")
    # glTF matrices are column-major
    ibm = np.ascontiguousarray(inv.transpose(0, 2, 1)).reshape(n_joints, 16)
    doc["skins"] = [
        {
            "name": name,
            "joints": list(range(n_joints)),
            "skeleton": int(root),
            "inverseBindMatrices": buf.accessor(ibm, "MAT4"),
        }
    ]
    animations = []
    for label, motion in motions:
        animations.append(_animation(buf, label, motion, root))
    if animations:
        doc["animations"] = animations
    doc["extras"] = {"skinned": True, "clips": [label for label, _ in motions]}

    head, tail, total = glb_container(doc, buf.views, buf.accessors, buf.size)
    with atomic_open(Path(path)) as f:
        f.write(head)
        for part in buf.parts:
            f.write(part)
        f.write(tail)
    return total


def _animation(buf: _Bin, label: str, motion: Any, root: int) -> dict[str, Any]:
    """One glTF animation: keys at the clip's own frame times, last frame included."""
    n = motion.frames
    if n < 1:
        raise ValueError(f"motion {label!r} has no frames")
    times = (np.arange(n, dtype=np.float64) * motion.frame_time).astype(np.float32)
    t_acc = buf.accessor(times, "SCALAR", bounds=True)
    samplers: list[dict[str, Any]] = []
    channels: list[dict[str, Any]] = []

    def channel(node: int, path: str, values: npt.NDArray[Any], kind: str) -> None:
        samplers.append(
            {"input": t_acc, "output": buf.accessor(values, kind), "interpolation": "LINEAR"}
        )
        channels.append({"sampler": len(samplers) - 1, "target": {"node": node, "path": path}})

    rot = np.array(motion.local_rotations, np.float64)  # a copy: signs flip below
    # one hemisphere per joint track, so LINEAR (normalised lerp / slerp) takes the short way
    for k in range(1, n):
        dot = np.einsum("jq,jq->j", rot[k], rot[k - 1])
        rot[k] *= np.where(dot < 0, -1.0, 1.0)[:, None]
    for j in range(rot.shape[1]):
        channel(j, "rotation", rot[:, j], "VEC4")
    channel(root, "translation", np.asarray(motion.root_translations), "VEC3")
    lt = motion.local_translations
    if lt is not None:
        lt = np.asarray(lt)
        offsets = np.asarray(motion.skeleton.rest_offsets)
        for j in range(lt.shape[1]):
            if j != root and (lt[:, j] != offsets[j]).any():
                channel(j, "translation", lt[:, j], "VEC3")
    return {"name": label, "samplers": samplers, "channels": channels}


def save_skin(
    mesh: TriMesh,
    skeleton: Any,
    joints: npt.NDArray[Any],
    weights: npt.NDArray[Any],
    inverse_bind: npt.NDArray[Any],
    motions: list[tuple[str, Any]],
    path: str | os.PathLike[str],
    **options: Any,
) -> list[Path]:
    """The registry's writer (io/registry.py): :func:`export_skinned_glb`, ``[path]``."""
    export_skinned_glb(path, mesh, skeleton, joints, weights, inverse_bind, motions, **options)
    return [Path(path)]
