"""Skeletons from rigged glTF 2.0 (``.gltf`` with external/embedded buffers, ``.glb``).

Plain ``json`` + ``struct`` + numpy (no extra dependency: only the node tree, the skin
and its inverse-bind-matrix accessor are needed). The joints of a skin become the
skeleton; a joint's parent is its nearest ancestor node that is also a joint. Rest
transforms come from the node tree (TRS or ``matrix``); the transforms of non-joint
ancestors are baked into the root, so rest joint positions are world positions. Scale
is not part of a skeleton: it is removed (rotations are taken from the normalised
matrix columns). Unnamed joint nodes are called ``node<index>``. A skin with several
root joints gets a common root ``<skin>_root`` at the origin.
"""

from __future__ import annotations

import functools
import json
import os
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from layeranim_rs._core import FormatError, InvalidInputError, LayeranimError, Skeleton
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
        return arr.reshape(count, width).astype(np.float64)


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


@_document_errors
def load_skinned_mesh(
    path: str | os.PathLike[str], skin: int = 0, scale: float = 1.0
) -> tuple[Any, Skeleton, np.ndarray, np.ndarray]:
    """A rigged glTF/GLB character as a control model: ``(mesh, skeleton, joints,
    weights)``. The mesh is every primitive skinned by ``skin``, posed at the rest
    pose of the node tree (``Σ w_j · world_j · inverseBind_j · v``, so it lines up with
    the skeleton), with its UVs; ``joints``/``weights`` are ``(n, 4)`` skin weights
    (normalised) indexing the skeleton's joints, for LBS/DQS."""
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
    if not verts:
        raise g.error('"meshes"', f"no triangle mesh is skinned by skin {skin}")
    fa = np.concatenate(faces).astype(np.uint32)
    kw: dict[str, Any] = {}
    if all(u is not None for u in uvs):
        uv = np.concatenate([u for u in uvs if u is not None]).astype(np.float32)
        uv[:, 1] = 1.0 - uv[:, 1]  # glTF's origin is top-left, OBJ's bottom-left
        kw = {"uvs": uv, "uv_faces": fa}
    mesh = TriMesh(np.concatenate(verts).astype(np.float32), fa, **kw)
    return mesh, skeleton, np.concatenate(jidx).astype(np.uint32), np.concatenate(wts)
