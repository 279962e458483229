"""Skeletons from rigged glTF 2.0 (``.gltf`` with external/embedded buffers, ``.glb``).

Plain ``json`` + ``struct`` + numpy (no extra dependency: only the node tree, the skin
and its inverse-bind-matrix accessor are needed). The joints of a skin become the
skeleton; a joint's parent is its nearest ancestor node that is also a joint. Rest
transforms come from the node tree (TRS or ``matrix``); the transforms of non-joint
ancestors are baked into the root, so rest joint positions are world positions. Scale
is not part of a skeleton: it is removed (rotations are taken from the normalised
matrix columns). Unnamed joint nodes are called ``node<index>``. A skin with several
root joints gets a common root ``<skin>_root`` at the origin.

A character's mesh (:func:`load_skinned_mesh`, :func:`load_mesh`) is every primitive
skinned by the skin plus every *rigid* mesh: a mesh node without a skin that is a joint
or hangs below one moves with that joint (weight 1), the usual way to model robots and
props. Node transforms, scales included, place every part at rest.

Animations (:func:`load_motion`, :func:`animations`) become motion arrays on the skin's
skeleton: every node's rotation, translation and scale channels are evaluated (LINEAR,
STEP, CUBICSPLINE, as the glTF 2.0 spec defines them) at a frame rate, the node tree is
composed, and each joint's local rotation and offset are taken from the world matrices
exactly as the rest skeleton is (so a frame at the rest pose gives the rest skeleton).
"""

from __future__ import annotations

import functools
import json
import os
import struct
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from layeranim_rs._core import (
    FormatError,
    InvalidInputError,
    LayeranimError,
    Skeleton,
    sample_rotation_track,
    sample_vector_track,
)
from layeranim_rs.io.notes import FormatWarning
from layeranim_rs.io.sidefile import decode_data_uri, read_side_file

_R = TypeVar("_R")


def _document_errors(fn: Callable[..., _R]) -> Callable[..., _R]:
    """A document of the wrong shape (a string where an object belongs, an index
    past a list, …) is a FormatError naming the file, never a KeyError or TypeError
    from deep inside the reader."""

    @functools.wraps(fn)
    def wrapper(path: Any, *args: Any, **kwargs: Any) -> _R:
        try:
            return fn(path, *args, **kwargs)
        except LayeranimError as e:
            if str(path) in str(e):
                raise
            raise type(e)(f"{path}: {e}") from None
        except (
            KeyError,
            TypeError,
            IndexError,
            AttributeError,
            ValueError,
            OverflowError,
            RecursionError,
            np.linalg.LinAlgError,
        ) as e:
            what = f"{type(e).__name__}: {e}"
            raise FormatError(f"{path}: not a glTF document this reader can use ({what})") from None

    return wrapper


_COMPONENT = {5120: "b", 5121: "B", 5122: "h", 5123: "H", 5125: "I", 5126: "f"}
_NORMALISED = {"b": 127.0, "B": 255.0, "h": 32767.0, "H": 65535.0}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


class GltfDocument:
    """A parsed glTF document with its buffers."""

    def __init__(self, path: Path) -> None:
        self.path = path
        raw = path.read_bytes()
        self.bin: bytes | None = None
        if raw[:4] == b"glTF":
            if len(raw) < 20:
                raise FormatError(f"{path}: byte 0: truncated GLB header")
            _, version, length = struct.unpack_from("<4sII", raw, 0)
            if version != 2:
                raise FormatError(f"{path}: byte 4: GLB version {version}, expected 2")
            off = 12
            chunks = []
            while off + 8 <= min(length, len(raw)):
                clen, ctype = struct.unpack_from("<II", raw, off)
                if off + 8 + clen > len(raw):
                    raise FormatError(f"{path}: byte {off}: GLB chunk runs past the end")
                chunks.append((ctype, raw[off + 8 : off + 8 + clen]))
                off += 8 + clen
            if not chunks or chunks[0][0] != 0x4E4F534A:
                raise FormatError(f"{path}: byte 12: first GLB chunk is not JSON")
            try:
                text = chunks[0][1].decode("utf-8")
            except UnicodeDecodeError as e:
                raise FormatError(f"{path}: byte {20 + e.start}: JSON chunk is not UTF-8") from None
            self.bin = next((c for t, c in chunks[1:] if t == 0x004E4942), None)
        else:
            try:
                text = raw.decode("utf-8-sig")
            except UnicodeDecodeError as e:
                raise FormatError(
                    f"{path}: byte {e.start}: not UTF-8 text (glTF is JSON)"
                ) from None
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as e:
            tok = text[e.pos : e.pos + 12].split("\n")[0] or "end of file"
            raise FormatError(f"{path}:{e.lineno}:{e.colno}: {e.msg} at {tok!r}") from None
        except RecursionError:
            raise FormatError(f"{path}: JSON nested too deeply") from None
        except ValueError as e:  # an integer of more than 4300 digits
            raise FormatError(f"{path}: {e}") from None
        if not isinstance(doc, dict):
            raise FormatError(f"{path}: a glTF document is a JSON object, not {type(doc).__name__}")
        self.doc: dict[str, Any] = doc
        self._text = text
        self._buffers: dict[int, bytes] = {}

    def error(self, token: str, message: str) -> FormatError:
        i = self._text.find(token)
        line = self._text.count("\n", 0, i) + 1 if i >= 0 else 0
        return FormatError(f"{self.path}{f':{line}' if line else ''}: {message} (token {token})")

    def buffer(self, i: int) -> bytes:
        if i not in self._buffers:
            bufs = self.doc.get("buffers", [])
            if not 0 <= i < len(bufs):
                raise self.error('"buffers"', f"buffer {i} does not exist")
            b = bufs[i]
            uri = b.get("uri")
            if uri is None:
                if self.bin is None:
                    raise self.error('"buffers"', f"buffer {i} has no uri and there is no GLB BIN")
                data = self.bin
            elif not isinstance(uri, str):
                raise self.error('"buffers"', f"buffer {i}: uri is not a string")
            elif uri.startswith("data:"):
                data = decode_data_uri(self.path, uri, what=f"buffer {i}")
            else:
                # only a regular file inside the asset's folder, size-capped
                data = read_side_file(self.path, uri, what=f"buffer {i}")
            if len(data) < b.get("byteLength", 0):
                raise self.error(f'"{uri}"' if uri else '"buffers"', f"buffer {i} is too short")
            self._buffers[i] = data
        return self._buffers[i]

    def accessor(self, i: int) -> np.ndarray:
        accs = self.doc.get("accessors", [])
        if not 0 <= i < len(accs):
            raise self.error('"accessors"', f"accessor {i} does not exist")
        a = accs[i]
        comp = _COMPONENT.get(a.get("componentType"))
        width = _WIDTH.get(a.get("type"))
        if comp is None or width is None:
            raise self.error('"accessors"', f"accessor {i}: unsupported type")
        count = a.get("count")
        views = self.doc.get("bufferViews", [])
        view = a.get("bufferView")
        if not _index(count, 1 << 62) or count < 1:
            raise self.error('"accessors"', f"accessor {i}: count must be a positive integer")
        if not _index(view, len(views)):
            raise self.error('"accessors"', f"accessor {i}: no bufferView {view!r}")
        bv = views[view]
        offs = (bv.get("byteOffset", 0), a.get("byteOffset", 0), bv.get("byteStride") or 0)
        if not all(_index(o, 1 << 62) for o in offs):
            raise self.error('"bufferViews"', f"accessor {i}: offsets must be integers >= 0")
        data = self.buffer(bv["buffer"])
        start = offs[0] + offs[1]
        item = struct.calcsize("<" + comp) * width
        stride = offs[2] or item
        if stride < item:
            raise self.error('"bufferViews"', f"accessor {i}: byteStride is less than an item")
        # bounds before allocation: the accessor must lie inside the bytes there are
        if start + stride * (count - 1) + item > len(data):
            raise self.error('"accessors"', f"accessor {i} runs past its buffer")
        dt = np.dtype("<" + comp)
        if stride == item:
            arr = np.frombuffer(data, dtype=dt, count=count * width, offset=start)
        else:
            arr = np.stack(
                [np.frombuffer(data, dt, width, start + k * stride) for k in range(count)]
            )
        out = arr.reshape(count, width).astype(np.float64)
        if a.get("normalized") and comp != "f":
            # normalised integers (quantised weights, UVs, rotation keys): glTF 2.0 §3.11
            out = np.maximum(out / _NORMALISED[comp], -1.0)
        return out


def _index(x: Any, n: int) -> bool:
    """``x`` is an int in ``0..n-1`` (JSON bools are not indices)."""
    return isinstance(x, int) and not isinstance(x, bool) and 0 <= x < n


def _node_matrix(n: dict[str, Any]) -> np.ndarray:
    with np.errstate(all="ignore"):  # non-finite results are refused just below
        m = _node_matrix_unchecked(n)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        name = n.get("name") if isinstance(n, dict) else None
        raise FormatError(f"node {name!r}: its transform is not a finite 4×4 matrix")
    return m


def _node_matrix_unchecked(n: dict[str, Any]) -> np.ndarray:
    if "matrix" in n:
        return np.array(n["matrix"], dtype=np.float64).reshape(4, 4).T
    m = np.eye(4)
    x, y, z, w = n.get("rotation", [0, 0, 0, 1])
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    m[:3, :3] = r * np.array(n.get("scale", [1, 1, 1]))[None, :]
    m[:3, 3] = n.get("translation", [0, 0, 0])
    return m


def _quat(m: np.ndarray) -> list[float]:
    """Rotation of a 3×3 matrix with scale removed (columns normalised), x, y, z, w."""
    r = m / np.linalg.norm(m, axis=0, keepdims=True)
    u, _, vt = np.linalg.svd(r)
    r = u @ vt
    t = np.trace(r)
    if t > 0:
        s = np.sqrt(t + 1) * 2
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = np.sqrt(1 + r[i, i] - r[j, j] - r[k, k]) * 2
        q = [0.0, 0.0, 0.0, (r[k, j] - r[j, k]) / s]
        q[i] = s / 4
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
    v = np.array(q)
    return list(v / np.linalg.norm(v))


def world_matrices(doc: dict[str, Any]) -> tuple[list[np.ndarray], list[int]]:
    """World matrix and parent node of every node of the glTF node tree."""
    nodes = doc.get("nodes", [])
    parent = [-1] * len(nodes)
    for i, n in enumerate(nodes):
        for c in n.get("children", []):
            if not 0 <= c < len(nodes) or parent[c] != -1:
                raise FormatError(f"node {i} has an invalid or repeated child {c}")
            parent[c] = i
    world: list[np.ndarray | None] = [None] * len(nodes)
    # iteratively, root-down along each unresolved chain (a chain of thousands of
    # nodes must not exhaust Python's stack)
    for i in range(len(nodes)):
        chain = []
        j = i
        while j >= 0 and world[j] is None:
            chain.append(j)
            if len(chain) > len(nodes):
                raise FormatError(f"the node tree has a cycle through node {i}")
            j = parent[j]
        for k in reversed(chain):
            local = _node_matrix(nodes[k])
            pk = parent[k]
            world[k] = local if pk < 0 else world[pk] @ local  # type: ignore[operator]
    return [w for w in world if w is not None], parent


@_document_errors
def load_skeleton(path: str | os.PathLike[str], skin: int = 0, scale: float = 1.0) -> Skeleton:
    """The skeleton of skin ``skin`` of a glTF/GLB file."""
    p = Path(path)
    g = GltfDocument(p)
    return skeleton_of(g, skin, scale)


def skeleton_of(g: GltfDocument, skin: int = 0, scale: float = 1.0) -> Skeleton:
    """Skeleton of a skin of a parsed document."""
    doc = g.doc
    skins = doc.get("skins", [])
    if not 0 <= skin < len(skins):
        raise g.error('"skins"', f"the file has {len(skins)} skins, no skin {skin}")
    joints = skins[skin].get("joints", [])
    nodes = doc.get("nodes", [])
    if not joints or any(not isinstance(j, int) or not 0 <= j < len(nodes) for j in joints):
        raise g.error('"joints"', f"skin {skin} has no joints or a joint that is not a node")
    try:
        world, parent = world_matrices(doc)
    except FormatError as e:
        raise g.error('"children"', str(e)) from None
    jset = {n: i for i, n in enumerate(joints)}

    def joint_parent(n: int) -> int:
        p = parent[n]
        while p >= 0 and p not in jset:
            p = parent[p]
        return jset.get(p, -1)

    names = [nodes[n].get("name") or f"node{n}" for n in joints]
    parents = [joint_parent(n) for n in joints]
    offsets, rots = [], []
    for i, n in enumerate(joints):
        pw = world[joints[parents[i]]] if parents[i] >= 0 else np.eye(4)
        for node in (n, joints[parents[i]] if parents[i] >= 0 else None):
            if node is not None and not np.linalg.norm(world[node][:3, :3], axis=0).min() > 1e-12:
                raise g.error('"nodes"', f"joint node {node} has a zero scale (no rotation)")
        pr = pw[:3, :3] / np.linalg.norm(pw[:3, :3], axis=0, keepdims=True)
        local_t = pr.T @ (world[n][:3, 3] - pw[:3, 3])
        local_r = pr.T @ (world[n][:3, :3] / np.linalg.norm(world[n][:3, :3], axis=0))
        if not (np.isfinite(local_t).all() and np.isfinite(local_r).all()):
            raise g.error('"nodes"', f"joint node {n}: its transform overflows")
        offsets.append(local_t * scale)
        rots.append(_quat(local_r))
    roots = [i for i, pi in enumerate(parents) if pi < 0]
    if len(roots) > 1:
        name = (skins[skin].get("name") or f"skin{skin}") + "_root"
        names = [name, *names]
        parents = [-1] + [pi + 1 for pi in parents]
        offsets = [np.zeros(3), *offsets]
        rots = [[0.0, 0.0, 0.0, 1.0], *rots]
    try:
        return Skeleton(names, parents, np.array(offsets), np.array(rots))
    except InvalidInputError as e:
        raise g.error('"joints"', str(e)) from None


@_document_errors
def inverse_bind_positions(
    path: str | os.PathLike[str], skin: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """(joint positions from the inverse bind matrices in world space, the node-tree
    world positions) for checking a skin: both ``(J, 3)``. The bind matrices are in the
    skinned mesh node's space, so they are mapped to world by that node's transform."""
    g = GltfDocument(Path(path))
    doc = g.doc
    sk = doc["skins"][skin]
    world, _ = world_matrices(doc)
    mesh_node = next((i for i, n in enumerate(doc.get("nodes", [])) if n.get("skin") == skin), None)
    m = world[mesh_node] if mesh_node is not None else np.eye(4)
    ibm = g.accessor(sk["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    bind = np.array([m @ np.linalg.inv(b) for b in ibm])[:, :3, 3]
    nodes = np.array([world[n][:3, 3] for n in sk["joints"]])
    return bind, nodes


def _rigid_parts(g: GltfDocument, skin: int) -> list[tuple[int, int]]:
    """(mesh node, skin joint index) of every mesh node without a skin that is a joint
    of ``skin`` or a descendant of one (its nearest joint). Mesh nodes that hang below
    no joint are left out, with a :class:`FormatWarning`."""
    doc = g.doc
    nodes = doc.get("nodes", [])
    joints = doc["skins"][skin].get("joints", [])
    jset = {n: i for i, n in enumerate(joints)}
    _, parent = world_matrices(doc)
    out, loose = [], []
    for n, node in enumerate(nodes):
        if "mesh" not in node or "skin" in node:
            continue
        a = n
        while a >= 0 and a not in jset:
            a = parent[a]
        if a >= 0:
            out.append((n, jset[a]))
        else:
            loose.append(node.get("name") or f"node{n}")
    if loose:
        warnings.warn(
            f"{g.path}: mesh nodes neither skinned by skin {skin} nor below one of its "
            f"joints were left out: {', '.join(loose)}",
            FormatWarning,
            stacklevel=3,
        )
    return out


@_document_errors
def load_skinned_mesh(
    path: str | os.PathLike[str], skin: int = 0, scale: float = 1.0
) -> tuple[Any, Skeleton, np.ndarray, np.ndarray]:
    """A rigged glTF/GLB character as a control model: ``(mesh, skeleton, joints,
    weights)``. The mesh is every primitive skinned by ``skin``, posed at the rest
    pose of the node tree (``Σ w_j · world_j · inverseBind_j · v``, so it lines up with
    the skeleton), then every rigid part below a joint (``world_node · v``, weight 1 on
    that joint), with their UVs (when every part has them); ``joints``/``weights`` are
    ``(n, 4)`` skin weights (normalised) indexing the skeleton's joints, for LBS/DQS."""
    from layeranim_rs._core import TriMesh

    p = Path(path)
    g = GltfDocument(p)
    doc = g.doc
    skeleton = skeleton_of(g, skin, scale)
    sk = doc["skins"][skin]
    joints = sk["joints"]
    shift = len(skeleton.names) - len(joints)  # a synthetic root, when one was added
    ibm = (
        g.accessor(sk["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
        if "inverseBindMatrices" in sk
        else np.tile(np.eye(4), (len(joints), 1, 1))
    )
    world, _ = world_matrices(doc)
    skin_m = np.stack([world[n] for n in joints]) @ ibm  # (J, 4, 4)
    verts, faces, uvs, jidx, wts = [], [], [], [], []
    base = 0
    for node in doc.get("nodes", []):
        if node.get("skin") != skin or "mesh" not in node:
            continue
        for prim in doc["meshes"][node["mesh"]].get("primitives", []):
            if prim.get("mode", 4) != 4:
                continue
            att = prim.get("attributes", {})
            if "POSITION" not in att or "JOINTS_0" not in att or "WEIGHTS_0" not in att:
                raise g.error(
                    '"attributes"', "a skinned primitive needs POSITION, JOINTS_0, WEIGHTS_0"
                )
            v = g.accessor(att["POSITION"])
            j = g.accessor(att["JOINTS_0"]).astype(np.int64)
            w = g.accessor(att["WEIGHTS_0"])
            if j.max(initial=0) >= len(joints) or (j < 0).any():
                raise g.error('"JOINTS_0"', f"a joint index is outside the skin's {len(joints)}")
            s = w.sum(axis=1, keepdims=True)
            if (s <= 0).any():
                raise g.error('"WEIGHTS_0"', "a vertex has no skin weight")
            w = w / s
            vh = np.concatenate([v, np.ones((len(v), 1))], axis=1)
            posed = np.einsum("nk,nkab,nb->na", w, skin_m[j], vh)[:, :3]
            idx = (
                g.accessor(prim["indices"]).astype(np.int64).reshape(-1, 3)
                if "indices" in prim
                else np.arange(len(v)).reshape(-1, 3)
            )
            verts.append(posed * scale)
            faces.append(idx + base)
            uv = g.accessor(att["TEXCOORD_0"]) if "TEXCOORD_0" in att else None
            uvs.append(uv)
            jidx.append(j + shift)
            wts.append(w)
            base += len(v)
    for n, joint in _rigid_parts(g, skin):
        for prim in doc["meshes"][doc["nodes"][n]["mesh"]].get("primitives", []):
            att = prim.get("attributes", {})
            if prim.get("mode", 4) != 4 or "POSITION" not in att:
                continue
            v = g.accessor(att["POSITION"])
            posed = v @ world[n][:3, :3].T + world[n][:3, 3]
            idx = (
                g.accessor(prim["indices"]).astype(np.int64).reshape(-1, 3)
                if "indices" in prim
                else np.arange(len(v)).reshape(-1, 3)
            )
            verts.append(posed * scale)
            faces.append(idx + base)
            uvs.append(g.accessor(att["TEXCOORD_0"]) if "TEXCOORD_0" in att else None)
            jidx.append(np.tile([joint + shift, 0, 0, 0], (len(v), 1)))
            wts.append(np.tile([1.0, 0.0, 0.0, 0.0], (len(v), 1)))
            base += len(v)
    if not verts:
        raise g.error(
            '"meshes"', f"no triangle mesh is skinned by skin {skin} or hangs below its joints"
        )
    fa = np.concatenate(faces).astype(np.uint32)
    kw: dict[str, Any] = {}
    if all(u is not None for u in uvs):
        uv = np.concatenate([u for u in uvs if u is not None]).astype(np.float32)
        uv[:, 1] = 1.0 - uv[:, 1]  # glTF's origin is top-left, OBJ's bottom-left
        kw = {"uvs": uv, "uv_faces": fa}
    mesh = TriMesh(np.concatenate(verts).astype(np.float32), fa, **kw)
    return mesh, skeleton, np.concatenate(jidx).astype(np.uint32), np.concatenate(wts)


def load_mesh(path: str | os.PathLike[str], skin: int = 0, scale: float = 1.0) -> Any:
    """The character's mesh at rest (:func:`load_skinned_mesh` without the weights):
    the registry's glTF mesh reader."""
    return load_skinned_mesh(path, skin, scale)[0]


# ------------------------------------------------------------------ animations

_PATH_WIDTH = {"rotation": 4, "translation": 3, "scale": 3}


def animations(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The animations of a glTF file: ``index``, ``name`` (None when unnamed),
    ``channels``, ``start`` and ``end`` (seconds, from the sampler inputs)."""
    g = GltfDocument(Path(path))
    out = []
    for i, a in enumerate(g.doc.get("animations", [])):
        times = [g.accessor(s["input"]) for s in a.get("samplers", [])]
        start = min((float(t.min()) for t in times if len(t)), default=0.0)
        end = max((float(t.max()) for t in times if len(t)), default=0.0)
        out.append(
            {
                "index": i,
                "name": a.get("name"),
                "channels": len(a.get("channels", [])),
                "start": start,
                "end": end,
            }
        )
    return out


def _pick_animation(g: GltfDocument, animation: int | str | None) -> int:
    """The index of ``animation``: an index, a name, or an index given as text (as a
    command line does) when no animation has that name. None: the first."""
    anims = g.doc.get("animations", [])
    if not anims:
        raise g.error('"nodes"', "the file has no animation")
    if animation is None:
        return 0
    names = [a.get("name") for a in anims]
    if isinstance(animation, str) and animation in names:
        return names.index(animation)
    try:
        i = int(animation)
    except ValueError:
        i = -1
    if 0 <= i < len(anims) and not isinstance(animation, bool):
        return i
    listed = ", ".join(f"{k}: {n or '(unnamed)'}" for k, n in enumerate(names))
    raise ValueError(f"{g.path}: no animation {animation!r}; the file has {listed}")


def _sample(
    g: GltfDocument, sampler: dict[str, Any], width: int, quat: bool, at: np.ndarray
) -> np.ndarray:
    """One sampler evaluated at the times ``at`` ``(F,)`` → ``(F, width)``; clamped to
    the first / last key outside its times (glTF 2.0 §3.11)."""
    t = g.accessor(sampler["input"])[:, 0]
    v = g.accessor(sampler["output"])
    interp = sampler.get("interpolation", "LINEAR")
    if v.shape[1] != width:
        raise g.error('"samplers"', f"a {width}-wide channel has {v.shape[1]}-wide keys")
    if interp == "CUBICSPLINE":
        if len(v) != 3 * len(t):
            raise g.error('"CUBICSPLINE"', "a cubic spline needs 3 values per key")
        v = v.reshape(len(t), 3, width)  # in-tangent, value, out-tangent
    elif len(v) != len(t):
        raise g.error('"samplers"', f"{len(t)} key times but {len(v)} values")
    if len(t) == 0 or not np.isfinite(t).all() or (np.diff(t) <= 0).any():
        raise g.error('"input"', "key times must be finite and increase strictly")
    if not np.isfinite(v).all():
        raise g.error('"output"', "a key value is not finite")
    if quat:
        # exporters write float32 (or quantised) keys a little off unit length; glTF
        # players normalise them, and so does this reader (a zero key has no rotation)
        norm = np.linalg.norm(v, axis=-1, keepdims=True)
        if v.ndim == 2 and (norm < 1e-6).any():
            raise g.error('"output"', "a rotation key is zero")
        if v.ndim == 2:
            v = v / norm
    if interp == "LINEAR" or len(t) == 1:
        keys = v[:, 1] if v.ndim == 3 else v
        fn = sample_rotation_track if quat else sample_vector_track
        try:
            out: np.ndarray = fn(t.tolist(), np.ascontiguousarray(keys), at.tolist())
        except InvalidInputError as e:
            raise g.error('"samplers"', str(e)) from None
        return out
    k = np.clip(np.searchsorted(t, at, side="right") - 1, 0, len(t) - 1)
    if interp == "STEP":
        return v[k]
    if interp != "CUBICSPLINE":
        raise g.error(f'"{interp}"', f"unknown interpolation {interp!r}")
    k = np.minimum(k, len(t) - 2)
    dt = t[k + 1] - t[k]
    s = np.clip((at - t[k]) / dt, 0.0, 1.0)[:, None]
    s2, s3 = s * s, s * s * s
    p = (
        (2 * s3 - 3 * s2 + 1) * v[k, 1]
        + dt[:, None] * (s3 - 2 * s2 + s) * v[k, 2]
        + (-2 * s3 + 3 * s2) * v[k + 1, 1]
        + dt[:, None] * (s3 - s2) * v[k + 1, 0]
    )
    if quat:
        p /= np.linalg.norm(p, axis=1, keepdims=True)
    return p


def _trs_matrices(r: np.ndarray, t: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``(F, 4, 4)`` from rotations x, y, z, w ``(F, 4)``, translations and scales."""
    r = r / np.linalg.norm(r, axis=1, keepdims=True)
    x, y, z, w = r.T
    m = np.zeros((len(r), 4, 4))
    m[:, 0, 0] = 1 - 2 * (y * y + z * z)
    m[:, 0, 1] = 2 * (x * y - z * w)
    m[:, 0, 2] = 2 * (x * z + y * w)
    m[:, 1, 0] = 2 * (x * y + z * w)
    m[:, 1, 1] = 1 - 2 * (x * x + z * z)
    m[:, 1, 2] = 2 * (y * z - x * w)
    m[:, 2, 0] = 2 * (x * z - y * w)
    m[:, 2, 1] = 2 * (y * z + x * w)
    m[:, 2, 2] = 1 - 2 * (x * x + y * y)
    m[:, :3, :3] *= s[:, None, :]
    m[:, :3, 3] = t
    m[:, 3, 3] = 1.0
    return m


def _quats(m: np.ndarray) -> np.ndarray:
    """Rotations x, y, z, w of ``(F, 3, 3)`` matrices with scale removed (the nearest
    rotation of the column-normalised matrix), as :func:`_quat` for one."""
    return np.array([_quat(a) for a in m])


def load_motion(
    path: str | os.PathLike[str],
    animation: int | str | None = None,
    fps: float = 30.0,
    skin: int = 0,
    scale: float = 1.0,
) -> dict[str, Any]:
    """Animation ``animation`` (index or name; default the first) of a glTF file as
    motion arrays on the skeleton of ``skin`` (:func:`skeleton_of`), sampled at ``fps``
    from its first key time to its last. Scale channels change where children sit (the
    offsets follow), not the skeleton; joints whose offsets move get
    ``local_translations``."""
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    g = GltfDocument(Path(path))
    doc = g.doc
    index = _pick_animation(g, animation)
    a = doc["animations"][index]
    skeleton = skeleton_of(g, skin, scale)
    nodes = doc.get("nodes", [])
    samplers = a.get("samplers", [])
    starts, ends = [], []
    for sm in samplers:
        t = g.accessor(sm["input"])[:, 0]
        if len(t):
            starts.append(float(t.min()))
            ends.append(float(t.max()))
    t0, t1 = (min(starts), max(ends)) if starts else (0.0, 0.0)
    n = int(np.floor((t1 - t0) * fps + 1e-9)) + 1
    at = t0 + np.arange(n) / fps
    # every node's TRS at every frame: its rest values, overridden by its channels
    trs: dict[int, dict[str, np.ndarray]] = {}
    for ch in a.get("channels", []):
        target = ch.get("target", {})
        node, what = target.get("node"), target.get("path")
        if what not in _PATH_WIDTH:
            continue  # morph weights (and extensions) do not move the skeleton
        if not isinstance(node, int) or not 0 <= node < len(nodes):
            raise g.error('"target"', f"a channel targets node {node!r}, which does not exist")
        if "matrix" in nodes[node]:
            raise g.error('"matrix"', f"node {node} has a matrix and cannot be animated")
        si = ch.get("sampler")
        if not isinstance(si, int) or not 0 <= si < len(samplers):
            raise g.error('"sampler"', f"a channel uses sampler {si!r}, which does not exist")
        trs.setdefault(node, {})[what] = _sample(
            g, samplers[si], _PATH_WIDTH[what], what == "rotation", at
        )
    try:
        _, parent = world_matrices(doc)
    except FormatError as e:
        raise g.error('"children"', str(e)) from None
    world: list[np.ndarray | None] = [None] * len(nodes)

    def get(i: int) -> np.ndarray:
        w = world[i]
        if w is None:
            nd = nodes[i]
            ch = trs.get(i)
            if ch is None:
                local = np.broadcast_to(_node_matrix(nd), (n, 4, 4))
            else:
                rest = {
                    "rotation": nd.get("rotation", [0, 0, 0, 1]),
                    "translation": nd.get("translation", [0, 0, 0]),
                    "scale": nd.get("scale", [1, 1, 1]),
                }
                r, t, s = (
                    ch[k] if k in ch else np.tile(np.asarray(rest[k], float), (n, 1))
                    for k in ("rotation", "translation", "scale")
                )
                local = _trs_matrices(r, t, s)
            w = local if parent[i] < 0 else get(parent[i]) @ local
            world[i] = w
        return w

    joints = doc["skins"][skin]["joints"]
    shift = len(skeleton) - len(joints)
    parents = skeleton.parents
    jw = [get(j) for j in joints]
    offsets = np.zeros((n, len(skeleton), 3))
    rots = np.zeros((n, len(skeleton), 4))
    rots[..., 3] = 1.0
    for i, jn in enumerate(jw):
        pi = parents[i + shift] - shift
        pw = jw[pi] if pi >= 0 else np.broadcast_to(np.eye(4), (n, 4, 4))
        pr = pw[:, :3, :3] / np.linalg.norm(pw[:, :3, :3], axis=1, keepdims=True)
        prt = pr.transpose(0, 2, 1)
        offsets[:, i + shift] = np.einsum("fab,fb->fa", prt, jn[:, :3, 3] - pw[:, :3, 3]) * scale
        local_r = prt @ (jn[:, :3, :3] / np.linalg.norm(jn[:, :3, :3], axis=1, keepdims=True))
        rots[:, i + shift] = _quats(local_r)
    # one hemisphere from frame to frame, so resampling slerps the short way
    flip = np.cumsum(np.sum(rots[1:] * rots[:-1], axis=2) < 0, axis=0) % 2 == 1
    rots[1:][flip] *= -1
    root = skeleton.root
    rest = skeleton.rest_offsets
    moved = np.abs(np.delete(offsets - rest[None], root, axis=1)).max(initial=0.0)
    lt = offsets if moved > 1e-9 * max(skeleton.size(), 1e-12) else None
    return {
        "skeleton": skeleton,
        "frame_time": 1.0 / fps,
        "local_rotations": rots,
        "root_translations": offsets[:, root].copy(),
        "local_translations": lt,
    }


def texture(path: str | os.PathLike[str], skin: int = 0) -> Any:
    """The base-colour image of the character's first textured part, as a
    :class:`~layeranim_rs.io.texture.Texture` (None when no part has one): from the GLB
    binary chunk, a data URI or a file beside the glTF. A mesh carries one texture, so
    when parts use different images the first is kept, with a :class:`FormatWarning`."""
    from layeranim_rs.io.texture import Texture

    p = Path(path)
    g = GltfDocument(p)
    doc = g.doc
    nodes = doc.get("nodes", [])
    parts = [n for n, nd in enumerate(nodes) if nd.get("skin") == skin and "mesh" in nd]
    parts += [n for n, _ in _rigid_parts(g, skin)] if doc.get("skins") else []
    images: list[int] = []
    for n in parts:
        for prim in doc["meshes"][nodes[n]["mesh"]].get("primitives", []):
            mat = prim.get("material")
            if not isinstance(mat, int) or not 0 <= mat < len(doc.get("materials", [])):
                continue
            ref = doc["materials"][mat].get("pbrMetallicRoughness", {}).get("baseColorTexture")
            tex = ref.get("index") if isinstance(ref, dict) else None
            if isinstance(tex, int) and 0 <= tex < len(doc.get("textures", [])):
                src = doc["textures"][tex].get("source")
                if isinstance(src, int) and src not in images:
                    images.append(src)
    if not images:
        return None
    if len(images) > 1:
        warnings.warn(
            f"{p}: the parts use {len(images)} base-colour images; the first is kept",
            FormatWarning,
            stacklevel=2,
        )
    imgs = doc.get("images", [])
    if not 0 <= images[0] < len(imgs):
        raise g.error('"images"', f"image {images[0]} does not exist")
    im = imgs[images[0]]
    ext = {"image/png": ".png", "image/jpeg": ".jpg"}.get(im.get("mimeType", ""), "")
    if "bufferView" in im:
        bv = doc["bufferViews"][im["bufferView"]]
        start = bv.get("byteOffset", 0)
        data = g.buffer(bv["buffer"])[start : start + bv["byteLength"]]
        name = f"{p.stem}_texture{ext or '.png'}"
    elif str(im.get("uri", "")).startswith("data:"):
        data = decode_data_uri(p, str(im["uri"]), what="image")
        name = f"{p.stem}_texture{ext or '.png'}"
    elif "uri" in im:
        # the same confinement as buffers: inside the asset's folder, a regular file, capped
        data = read_side_file(p, str(im["uri"]), what="texture image")
        name = Path(str(im["uri"])).name
    else:
        raise g.error('"images"', f"image {images[0]} has neither a uri nor a bufferView")
    return Texture(name=name, data=data)
