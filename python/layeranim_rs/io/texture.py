"""Texture images carried with a mesh: the bytes, a file name, the image type.

A :class:`~layeranim_rs.TriMesh` names its diffuse texture (``mesh.texture``, a path
relative to the mesh file). The exporters and the model bundle need the image
itself, so they work with a :class:`Texture` (bytes + name), found from the mesh
with :func:`texture_of`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath, PureWindowsPath

from layeranim_rs._core import TriMesh

__all__ = ["Texture", "image_mime", "texture_of"]

_MAGIC = {
    b"\x89PNG\r\n\x1a\n": "image/png",
    b"\xff\xd8\xff": "image/jpeg",
}


def image_mime(data: bytes) -> str | None:
    """``"image/png"`` or ``"image/jpeg"`` from the signature, else None."""
    for magic, mime in _MAGIC.items():
        if data.startswith(magic):
            return mime
    return None


@dataclass(frozen=True)
class Texture:
    """A texture image: ``name`` is a plain file name (no folders), ``data`` the bytes."""

    name: str
    data: bytes

    def __post_init__(self) -> None:
        base = PurePosixPath(PureWindowsPath(self.name).name).name
        if not base or base in {".", ".."} or base != self.name:
            raise ValueError(f"texture name must be a plain file name, got {self.name!r}")

    @property
    def mime(self) -> str | None:
        """``image/png``, ``image/jpeg`` or None (another format)."""
        return image_mime(self.data)

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> Texture:
        p = Path(path)
        return cls(name=p.name, data=p.read_bytes())


def texture_of(
    mesh: TriMesh,
    mesh_path: str | os.PathLike[str] | None = None,
    texture: Texture | str | os.PathLike[str] | None = None,
) -> Texture | None:
    """The texture to use for ``mesh``: ``texture`` when given (a Texture or an
    image path), else the image ``mesh.texture`` names, resolved as given and then
    relative to the folder of ``mesh_path``. None when the mesh has no texture.
    Raises FileNotFoundError when the mesh names a texture that cannot be found."""
    if isinstance(texture, Texture):
        return texture
    if texture is not None:
        return Texture.from_file(texture)
    if mesh.texture is None:
        return None
    name = Path(mesh.texture)
    candidates = [name]
    if mesh_path is not None and not name.is_absolute():
        candidates.insert(0, Path(mesh_path).parent / name)
    for c in candidates:
        if c.is_file():
            return Texture.from_file(c)
    tried = ", ".join(str(c) for c in candidates)
    raise FileNotFoundError(
        f"mesh texture {mesh.texture!r} not found (tried {tried}); pass texture=… explicitly"
    )
