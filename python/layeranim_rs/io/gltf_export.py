"""glTF 2.0 binary (``.glb``) export of an animated mesh.

Based on: the Khronos glTF 2.0 specification (GLB container §4.4, accessors §3.6,
morph targets §3.7.2.2, animations §3.11). Written directly (JSON + one binary
buffer), no third-party writer: the format is small and fully specified.

What is written:

- the rest mesh: ``POSITION``, ``NORMAL`` (SPEC §1 normals), ``TEXCOORD_0`` and
  ``uint32`` indices. glTF has one index per vertex, so vertices are split where
  the OBJ-style ``uv_faces`` give one position several UVs (:func:`split_seams`
  returns the map back to the mesh's vertices). glTF's UV origin is the top-left
  corner: ``v`` is flipped (``1 - v``).
- the texture (PNG or JPEG) embedded in the buffer with a PBR material, when the
  mesh has one;
- the animation, in one of two modes:

  - ``"morph"`` (default): one morph target per frame storing the position (and
    normal) *deltas* from the rest mesh, and a ``weights`` animation whose key
    ``k`` (time ``k / fps``) puts weight 1 on target ``k``. ``LINEAR`` blends
    neighbouring frames; ``STEP`` holds each frame. Blender imports the targets
    as shape keys (named ``frame_0001``… via ``extras.targetNames``).
  - ``"nodes"``: one mesh per frame (sharing indices and UVs) under its own node,
    shown in turn by a ``STEP`` scale animation (1 while its frame is current,
    0 otherwise). Larger, but plays in viewers without morph-target support.

Every ``POSITION`` accessor has exact ``min``/``max``; buffer views are 4-byte
aligned; the JSON chunk is padded with spaces and the BIN chunk with zeros. Frames
are streamed into a temporary buffer file, so a long animation is never held in
memory, and the ``.glb`` appears only when complete (atomic).
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import sys
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from layeranim_rs._core import TriMesh, __version__
from layeranim_rs.io.atomic import atomic_open
from layeranim_rs.io.texture import Texture, texture_of

__all__ = ["GLB_LIMIT", "SPARSE_WEIGHTS_FROM", "GlbStats", "export_glb", "split_seams"]

_FLOAT, _UINT = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
#: the GLB length field is a uint32
GLB_LIMIT = 2**32 - 1
#: what to do instead when a baked glb would be too large (said in every refusal)
_ALTERNATIVES = (
    "export fewer frames (--frames A:B:STEP, --fps F), a PC2 cache (-o OUT.pc2) or USD "
    "(-o OUT.usdc), or a skinned glb ('layeranim skin', kilobytes per clip)"
)
#: above this many frames the morph weights are written as a sparse accessor
SPARSE_WEIGHTS_FROM = 512


@dataclass(frozen=True)
class GlbStats:
    """What :func:`export_glb` wrote."""

    path: Path
    frames: int
    vertices: int  # after seam splitting
    bytes: int


def split_seams(
    mesh: TriMesh,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64] | None, npt.NDArray[np.uint32]]:
    """One index per vertex, as glTF needs: ``(vertex_map, uv_map, faces)``.

    ``vertex_map (k,)`` gives the mesh vertex of each output vertex, ``uv_map (k,)``
    its UV row (None without UVs), ``faces (m, 3)`` the re-indexed triangles. Output
    vertices are sorted by (mesh vertex, UV row), so the split is deterministic and a
    mesh without seams keeps its vertex order."""
    faces = mesh.faces.astype(np.int64)
    uvs, uvf = mesh.uvs, mesh.uv_faces
    if uvs is None or uvf is None:
        return np.arange(mesh.n_vertices, dtype=np.int64), None, mesh.faces
    n_uv = max(len(uvs), 1)
    keys = faces.ravel() * n_uv + uvf.astype(np.int64).ravel()
    uniq, inverse = np.unique(keys, return_inverse=True)
    return (
        uniq // n_uv,
        uniq % n_uv,
        inverse.reshape(-1, 3).astype(np.uint32),
    )


class _Buffer:
    """The BIN chunk, streamed to a temporary file; buffer views 4-byte aligned."""

    def __init__(self, tmp: IO[bytes], limit: int) -> None:
        self.f = tmp
        self.size = 0
        self.limit = limit
        self.views: list[dict[str, Any]] = []
        self.accessors: list[dict[str, Any]] = []

    def view(self, data: bytes, target: int | None = None, stride: int | None = None) -> int:
        pad = (-self.size) % 4
        if self.size + pad + len(data) > self.limit:
            raise ValueError(f"the .glb would exceed {self.limit / 1e6:,.0f} MB; {_ALTERNATIVES}")
        self.f.write(b"\0" * pad)
        self.size += pad
        v: dict[str, Any] = {"buffer": 0, "byteOffset": self.size, "byteLength": len(data)}
        if target is not None:
            v["target"] = target
        if stride is not None:
            v["byteStride"] = stride
        self.f.write(data)
        self.size += len(data)
        self.views.append(v)
        return len(self.views) - 1

    def accessor(
        self,
        a: npt.NDArray[Any],
        kind: str,
        target: int | None = None,
        bounds: bool = False,
    ) -> int:
        ctype = _UINT if a.dtype == np.uint32 else _FLOAT
        a = np.ascontiguousarray(a, dtype="<u4" if ctype == _UINT else "<f4")
        count = a.shape[0]
        acc: dict[str, Any] = {
            "bufferView": self.view(a.tobytes(), target),
            "componentType": ctype,
            "count": int(count),
            "type": kind,
        }
        if bounds and count:
            cols = a.reshape(count, -1)
            acc["min"] = [float(x) for x in cols.min(axis=0)]
            acc["max"] = [float(x) for x in cols.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def _frames_iter(frames: Any, n_vertices: int) -> tuple[Iterable[Any], int | None]:
    if isinstance(frames, np.ndarray):
        if frames.ndim != 3 or frames.shape[1:] != (n_vertices, 3):
            raise ValueError(f"frames must be (F, {n_vertices}, 3); got {frames.shape}")
        return frames, frames.shape[0]
    try:
        n = len(frames)
    except TypeError:
        n = None
    return frames, n


def _check_frame(k: int, v: Any, n_vertices: int) -> npt.NDArray[np.float32]:
    a = np.asarray(v, dtype=np.float32)
    if a.shape != (n_vertices, 3):
        raise ValueError(f"frame {k} has shape {a.shape}; expected ({n_vertices}, 3)")
    if not np.isfinite(a).all():
        row = int(np.nonzero(~np.isfinite(a).all(axis=1))[0][0])
        raise ValueError(f"frame {k} row {row} is not finite")
    return a


def _unit_normals(n: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    """glTF requires unit normals: isolated vertices (zero normal, SPEC §1) get +Y."""
    n = np.array(n, dtype=np.float32)
    n[np.linalg.norm(n, axis=1) < 0.5] = (0.0, 1.0, 0.0)
    return n


def _normals(mesh: TriMesh, v: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    return _unit_normals(mesh.with_vertices(np.ascontiguousarray(v)).vertex_normals())


def export_glb(
    path: str | os.PathLike[str],
    mesh: TriMesh,
    frames: Any,
    *,
    fps: float = 24.0,
    mode: str = "morph",
    interpolation: str = "LINEAR",
    normals: bool = True,
    texture: Texture | str | os.PathLike[str] | None = None,
    mesh_path: str | os.PathLike[str] | None = None,
    name: str = "layeranim",
    max_bytes: int = 1 << 31,
    max_frames: int = 10_000,
    sparse_weights: bool | None = None,
    progress: bool | None = None,
) -> GlbStats:
    """Write ``mesh`` animated by ``frames`` to a ``.glb`` file.

    mesh: the rest pose (its UVs and texture are kept); frames: ``(F, #V, 3)`` or an
    iterable of ``(#V, 3)`` positions in the mesh's vertex order (F ≥ 1; frame ``k``
    plays at time ``k / fps``). ``texture`` overrides the mesh's image (a
    :class:`~layeranim_rs.io.texture.Texture` or a path); ``mesh_path`` is where the
    mesh was read from, to resolve its relative texture reference. ``progress``:
    None shows a bar when stderr is a terminal. Guards: at most ``max_frames``
    frames and ``max_bytes`` bytes (ValueError before the limit is passed).
    ``sparse_weights`` stores the morph weights as a sparse accessor (8 bytes per
    frame instead of 4·F); None: sparse above :data:`SPARSE_WEIGHTS_FROM` frames."""
    if mode not in {"morph", "nodes"}:
        raise ValueError(f"mode must be 'morph' or 'nodes', got {mode!r}")
    if interpolation not in {"LINEAR", "STEP"}:
        raise ValueError(f"interpolation must be 'LINEAR' or 'STEP', got {interpolation!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be finite and > 0, got {fps}")
    limit = min(int(max_bytes), GLB_LIMIT - (1 << 20))
    out = Path(path)
    tex = texture_of(mesh, mesh_path, texture)
    if mesh.uvs is None:
        tex = None  # nothing to map it with
    if tex is not None and tex.mime is None:
        raise ValueError(
            f"texture {tex.name!r} is neither PNG nor JPEG (the image types glTF allows); "
            "convert it first"
        )
    vmap, uvmap, faces = split_seams(mesh)
    n = mesh.n_vertices
    it, n_frames = _frames_iter(frames, n)
    if n_frames is not None and n_frames > max_frames:
        raise ValueError(
            f"{n_frames} frames exceed max_frames={max_frames} for a .glb; {_ALTERNATIVES}"
        )
    if n_frames is not None and mode == "morph":
        k = len(vmap)
        sparse = n_frames > SPARSE_WEIGHTS_FROM if sparse_weights is None else sparse_weights
        weights = 12 * n_frames if sparse else 4 * n_frames * (n_frames + 1)
        need = n_frames * k * 12 * (2 if normals else 1) + weights
        if need > limit:
            raise ValueError(
                f"{n_frames} frames × {k} vertices need ~{need / 1e6:,.0f} MB, over the "
                f"limit of {limit / 1e6:,.0f} MB for a .glb; {_ALTERNATIVES}"
            )
    show = sys.stderr.isatty() if progress is None else progress
    folder = out.parent if str(out.parent) else Path(".")
    with tempfile.TemporaryFile(dir=folder) as tmp:
        buf = _Buffer(tmp, limit)
        doc, count = _build(
            buf, mesh, it, n_frames, vmap, uvmap, faces, tex, fps, mode, interpolation,
            normals, name, max_frames, sparse_weights, show,
        )  # fmt: skip
        head, tail, total = glb_container(doc, buf.views, buf.accessors, buf.size)
        tmp.seek(0)
        with atomic_open(out) as f:
            f.write(head)
            shutil.copyfileobj(tmp, f, 1 << 20)
            f.write(tail)
    return GlbStats(path=out, frames=count, vertices=len(vmap), bytes=total)


def glb_container(
    doc: dict[str, Any], views: list[Any], accessors: list[Any], bin_size: int
) -> tuple[bytes, bytes, int]:
    """The GLB framing around a BIN chunk of ``bin_size`` bytes: ``(head, tail,
    total)``, where ``head`` is the 12-byte header, the JSON chunk (``doc`` with its
    buffer, views and accessors, space-padded) and the BIN chunk header, and ``tail``
    the zeros that pad BIN to 4 bytes. Write head, the BIN bytes, tail. ValueError
    past the GLB length limit."""
    doc["buffers"] = [{"byteLength": bin_size}]
    doc["bufferViews"] = views
    doc["accessors"] = accessors
    js = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()
    js += b" " * ((-len(js)) % 4)
    bin_len = bin_size + (-bin_size) % 4
    total = 12 + 8 + len(js) + 8 + bin_len
    if total > GLB_LIMIT:
        raise ValueError(f"the .glb would be {total} bytes, over the GLB limit")
    head = (
        struct.pack("<4sII", b"glTF", 2, total)
        + struct.pack("<I4s", len(js), b"JSON")
        + js
        + struct.pack("<I4s", bin_len, b"BIN\0")
    )
    return head, b"\0" * (bin_len - bin_size), total


def new_document(mesh: TriMesh, tex: Texture | None, view: Any) -> dict[str, Any]:
    """A glTF document with its asset header and the mesh's one material: the texture
    (embedded through ``view(bytes) -> bufferView index``) as base colour, or grey."""
    doc: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": f"layeranim {__version__}"},
        "scene": 0,
    }
    material: dict[str, Any] = {
        "name": mesh.material_name or "material",
        "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 1.0},
    }
    if tex is not None:
        image = view(tex.data)
        doc["images"] = [{"bufferView": image, "mimeType": tex.mime, "name": tex.name}]
        doc["samplers"] = [{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}]
        doc["textures"] = [{"sampler": 0, "source": 0}]
        material["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0, "texCoord": 0}
    else:
        material["pbrMetallicRoughness"]["baseColorFactor"] = [0.8, 0.8, 0.8, 1.0]
    doc["materials"] = [material]
    return doc


def _build(
    buf: _Buffer,
    mesh: TriMesh,
    frames: Iterable[Any],
    n_frames: int | None,
    vmap: npt.NDArray[np.int64],
    uvmap: npt.NDArray[np.int64] | None,
    faces: npt.NDArray[np.uint32],
    tex: Texture | None,
    fps: float,
    mode: str,
    interpolation: str,
    normals: bool,
    name: str,
    max_frames: int,
    sparse_weights: bool | None,
    show: bool,
) -> tuple[dict[str, Any], int]:
    n = mesh.n_vertices
    rest = mesh.vertices[vmap]
    rest_n = _unit_normals(mesh.vertex_normals())[vmap]
    base: dict[str, int] = {
        "POSITION": buf.accessor(rest, "VEC3", _ARRAY_BUFFER, bounds=True),
        "NORMAL": buf.accessor(rest_n, "VEC3", _ARRAY_BUFFER),
    }
    if uvmap is not None:
        uv = mesh.uvs[uvmap].astype(np.float32)  # type: ignore[index]
        uv[:, 1] = 1.0 - uv[:, 1]
        base["TEXCOORD_0"] = buf.accessor(uv, "VEC2", _ARRAY_BUFFER)
    idx = buf.accessor(faces.reshape(-1), "SCALAR", _ELEMENT_ARRAY_BUFFER)

    doc = new_document(mesh, tex, buf.view)

    bar = tqdm(total=n_frames, disable=not show, unit="frame", desc="glb")
    count = 0
    try:
        if mode == "morph":
            targets, names = [], []
            for k, v in enumerate(frames):
                if k >= max_frames:
                    raise ValueError(f"more than max_frames={max_frames} frames for a .glb")
                a = _check_frame(k, v, n)
                t = {"POSITION": buf.accessor(a[vmap] - rest, "VEC3", _ARRAY_BUFFER, True)}
                if normals:
                    t["NORMAL"] = buf.accessor(
                        _normals(mesh, a)[vmap] - rest_n, "VEC3", _ARRAY_BUFFER
                    )
                targets.append(t)
                names.append(f"frame_{k + 1:04d}")
                count += 1
                bar.update()
            if count == 0:
                raise ValueError("no frames to export")
            prim = {"attributes": base, "indices": idx, "material": 0, "targets": targets}
            weights0 = [1.0] + [0.0] * (count - 1)
            doc["meshes"] = [
                {
                    "name": name,
                    "primitives": [prim],
                    "weights": weights0,
                    "extras": {"targetNames": names},
                }
            ]
            doc["nodes"] = [{"name": name, "mesh": 0}]
            doc["scenes"] = [{"name": name, "nodes": [0]}]
            times = np.arange(count, dtype=np.float32) / np.float32(fps)
            t_acc = buf.accessor(times, "SCALAR", bounds=True)
            # key k has weight 1 on target k: the count×count identity
            sparse = count > SPARSE_WEIGHTS_FROM if sparse_weights is None else sparse_weights
            if sparse:
                # zeros everywhere (no bufferView) except the diagonal: 8·count bytes
                diag = np.arange(count, dtype=np.uint32) * np.uint32(count + 1)
                if count * count > 2**32 - 1:
                    raise ValueError(f"{count} frames: too many for uint32 sparse indices")
                buf.accessors.append(
                    {
                        "componentType": _FLOAT,
                        "count": count * count,
                        "type": "SCALAR",
                        "sparse": {
                            "count": count,
                            "indices": {"bufferView": buf.view(diag.tobytes()),
                                        "componentType": _UINT},
                            "values": {"bufferView": buf.view(
                                np.ones(count, dtype="<f4").tobytes())},
                        },
                    }
                )  # fmt: skip
            else:
                w_view = _identity_view(buf, count)
                buf.accessors.append(
                    {"bufferView": w_view, "componentType": _FLOAT, "count": count * count,
                     "type": "SCALAR"}
                )  # fmt: skip
            w_acc = len(buf.accessors) - 1
            doc["animations"] = [
                {
                    "name": f"{name}_animation",
                    "samplers": [{"input": t_acc, "output": w_acc, "interpolation": interpolation}],
                    "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
                }
            ]
        else:
            uv_acc = base.get("TEXCOORD_0")
            meshes, nodes, samplers, channels = [], [], [], []
            for k, v in enumerate(frames):
                if k >= max_frames:
                    raise ValueError(f"more than max_frames={max_frames} frames for a .glb")
                a = _check_frame(k, v, n)
                attrs = {
                    "POSITION": buf.accessor(a[vmap], "VEC3", _ARRAY_BUFFER, bounds=True),
                    "NORMAL": buf.accessor(_normals(mesh, a)[vmap], "VEC3", _ARRAY_BUFFER),
                }
                if uv_acc is not None:
                    attrs["TEXCOORD_0"] = uv_acc
                meshes.append(
                    {
                        "name": f"frame_{k + 1:04d}",
                        "primitives": [{"attributes": attrs, "indices": idx, "material": 0}],
                    }
                )
                nodes.append({"name": f"frame_{k + 1:04d}", "mesh": k})
                count += 1
                bar.update()
            if count == 0:
                raise ValueError("no frames to export")
            for k in range(count):
                keys: list[tuple[float, float]] = []
                if k > 0:
                    keys.append((0.0, 0.0))
                keys.append((k / fps, 1.0))
                if k < count - 1:
                    keys.append(((k + 1) / fps, 0.0))
                kt = np.array([x for x, _ in keys], dtype=np.float32)
                ks = np.repeat(np.array([y for _, y in keys], dtype=np.float32)[:, None], 3, 1)
                samplers.append(
                    {
                        "input": buf.accessor(kt, "SCALAR", bounds=True),
                        "output": buf.accessor(ks, "VEC3"),
                        "interpolation": "STEP",
                    }
                )
                channels.append({"sampler": k, "target": {"node": k + 1, "path": "scale"}})
                if k > 0:
                    nodes[k]["scale"] = [0.0, 0.0, 0.0]
            doc["meshes"] = meshes
            doc["nodes"] = [{"name": name, "children": list(range(1, count + 1))}, *nodes]
            doc["scenes"] = [{"name": name, "nodes": [0]}]
            doc["animations"] = [
                {"name": f"{name}_animation", "samplers": samplers, "channels": channels}
            ]
    finally:
        bar.close()
    doc["extras"] = {"frames": count, "fps": fps, "mode": mode}
    return doc, count


def _identity_view(buf: _Buffer, count: int) -> int:
    """A buffer view holding the count×count identity (float32), streamed row by row."""
    nbytes = 4 * count * count
    pad = (-buf.size) % 4
    if buf.size + pad + nbytes > buf.limit:
        raise ValueError(
            f"the morph weights of {count} frames need {nbytes} bytes, over the limit; "
            "export fewer frames, or mode='nodes', PC2 or USD"
        )
    buf.f.write(b"\0" * pad)
    buf.size += pad
    offset = buf.size
    row = np.zeros(count, dtype="<f4")
    for k in range(count):
        row[k] = 1.0
        buf.f.write(row.tobytes())
        row[k] = 0.0
    buf.size += nbytes
    buf.views.append({"buffer": 0, "byteOffset": offset, "byteLength": nbytes})
    return len(buf.views) - 1


def save_animation(
    mesh: TriMesh, frames: Any, path: str | os.PathLike[str], **options: Any
) -> list[Path]:
    """The registry's writer (io/registry.py): :func:`export_glb`, returning ``[path]``."""
    return [export_glb(path, mesh, frames, **options).path]
