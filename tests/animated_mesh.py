"""Synthetic inputs for the export and bundle tests: a UV-mapped cylinder with a
texture seam, a tiny PNG, and frames moving by a known function."""

from __future__ import annotations

import struct
import zlib

import numpy as np

from layeranim_rs import TriMesh


def png_bytes(w: int = 4, h: int = 3) -> bytes:
    """A valid RGB PNG of w×h pixels (written by hand: no imaging library)."""
    rows = b"".join(
        b"\0" + b"".join(bytes((x * 60 % 256, y * 80 % 256, 200)) for x in range(w))
        for y in range(h)
    )

    def chunk(tag: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data))
            + tag
            + data
            + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
        )

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(rows))
        + chunk(b"IEND", b"")
    )


def cylinder(rings: int = 4, segments: int = 6, texture: str | None = None) -> TriMesh:
    """An open cylinder: rings×segments vertices, UVs with a seam (segments+1 columns)."""
    ang = 2 * np.pi * np.arange(segments) / segments
    z = np.linspace(0.0, 1.0, rings)
    v = np.array([[np.cos(a), np.sin(a), zz] for zz in z for a in ang], dtype=np.float32)
    uv = np.array(
        [[s / segments, r / (rings - 1)] for r in range(rings) for s in range(segments + 1)],
        dtype=np.float32,
    )
    faces, uvf = [], []
    for r in range(rings - 1):
        for s in range(segments):
            s1 = (s + 1) % segments
            a, b = r * segments + s, r * segments + s1
            c, d = (r + 1) * segments + s, (r + 1) * segments + s1
            ta, tb = r * (segments + 1) + s, r * (segments + 1) + s + 1
            tc, td = (r + 1) * (segments + 1) + s, (r + 1) * (segments + 1) + s + 1
            faces += [[a, b, d], [a, d, c]]
            uvf += [[ta, tb, td], [ta, td, tc]]
    return TriMesh(
        v,
        np.array(faces, dtype=np.uint32),
        uvs=uv,
        uv_faces=np.array(uvf, dtype=np.uint32),
        material_name="skin" if texture else None,
        texture=texture,
    )


def frame(mesh: TriMesh, k: int) -> np.ndarray:
    """Frame k of the known motion: a sway in x growing with height, a lift in z."""
    v = mesh.vertices.astype(np.float64)
    t = 0.3 * k
    out = v.copy()
    out[:, 0] += 0.2 * np.sin(t) * v[:, 2]
    out[:, 2] += 0.05 * k
    out[:, 1] *= 1.0 + 0.1 * np.sin(t + v[:, 2])
    return out.astype(np.float32)


def frames(mesh: TriMesh, n: int) -> np.ndarray:
    return np.stack([frame(mesh, k) for k in range(n)])


def with_texture(mesh: TriMesh, texture: str, material: str = "material_0") -> TriMesh:
    """``mesh`` naming ``texture`` (the Spot OBJ has UVs but no .mtl)."""
    return TriMesh(
        mesh.vertices,
        mesh.faces,
        uvs=mesh.uvs,
        uv_faces=mesh.uv_faces,
        face_groups=mesh.face_groups,
        group_names=mesh.group_names,
        attributes=mesh.attributes,
        material_library=mesh.material_library,
        material_name=mesh.material_name or material,
        texture=texture,
    )
