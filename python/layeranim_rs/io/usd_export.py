"""USD export: the animated mesh as a ``UsdGeom.Mesh`` with time-sampled ``points``.

Needs the optional ``usd-core`` package (``pip install usd-core``, module ``pxr``);
without it :func:`export_usd` raises a clear ImportError. The file type follows the
suffix: ``.usda`` (text), ``.usdc`` or ``.usd`` (binary crate).

Written: ``/root`` (Xform, the default prim) holding ``/root/mesh`` with face
counts and indices, ``points`` and ``extent`` sampled at every frame (time code
``start + k``, ``timeCodesPerSecond`` = fps), UVs as the face-varying indexed primvar
``st`` (the OBJ-style ``uv_faces``), and, when the mesh has a texture, a
``UsdPreviewSurface`` material reading it (the image is copied beside the file).

Stage metadata, so other tools import at the right size and rate: ``upAxis`` (``Y``
unless told), ``metersPerUnit`` (1.0: the project's lengths are metres; a bundle's
units set it otherwise) and ``timeCodesPerSecond`` = ``framesPerSecond`` = the clip's
rate. Without ``metersPerUnit`` USD assumes centimetres, and Blender imports a 1.8 m
figure 1.8 cm tall. Written to a temporary file and renamed (atomic).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from layeranim_rs._core import TriMesh
from layeranim_rs.io.atomic import write_bytes
from layeranim_rs.io.texture import Texture, texture_of

__all__ = ["export_usd", "usd_available"]


def usd_available() -> bool:
    """True when ``pxr`` (usd-core) can be imported."""
    try:
        import pxr  # noqa: F401
    except ImportError:
        return False
    return True


def _pxr() -> Any:
    try:
        from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt
    except ImportError as e:
        raise ImportError(
            "USD export needs the optional usd-core package: pip install usd-core"
        ) from e
    return Gf, Sdf, Usd, UsdGeom, UsdShade, Vt


def export_usd(
    path: str | os.PathLike[str],
    mesh: TriMesh,
    frames: Any,
    *,
    fps: float = 24.0,
    start: int = 1,
    texture: Texture | str | os.PathLike[str] | None = None,
    mesh_path: str | os.PathLike[str] | None = None,
    meters_per_unit: float = 1.0,
    up_axis: str = "Y",
    progress: bool | None = None,
) -> int:
    """Write ``mesh`` animated by ``frames`` (``(F, #V, 3)`` or an iterable of
    ``(#V, 3)``) to a USD file; returns the number of frames written.

    ``meters_per_unit``: the length of one unit of the positions in metres (1.0 for
    metres, 0.001 for millimetres); ``up_axis``: ``"Y"`` or ``"Z"``."""
    Gf, Sdf, Usd, UsdGeom, UsdShade, Vt = _pxr()
    out = Path(path)
    if out.suffix.lower() not in {".usda", ".usdc", ".usd"}:
        raise ValueError(f"{out}: USD suffix must be .usda, .usdc or .usd")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be finite and > 0, got {fps}")
    if not (np.isfinite(meters_per_unit) and meters_per_unit > 0):
        raise ValueError(f"meters_per_unit must be finite and > 0, got {meters_per_unit}")
    up = str(up_axis).upper()
    if up not in {"Y", "Z"}:
        raise ValueError(f"up_axis must be 'Y' or 'Z' (USD has no other), got {up_axis!r}")
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(f"{out}: folder {folder} does not exist")
    tex = texture_of(mesh, mesh_path, texture)
    n = mesh.n_vertices
    fd, tmp = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=out.suffix, dir=folder)
    os.close(fd)
    os.unlink(tmp)  # USD creates the layer itself
    made_texture: Path | None = None
    try:
        stage = Usd.Stage.CreateNew(tmp)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up == "Y" else UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
        stage.SetTimeCodesPerSecond(float(fps))
        stage.SetFramesPerSecond(float(fps))
        root = UsdGeom.Xform.Define(stage, "/root")
        stage.SetDefaultPrim(root.GetPrim())
        geom = UsdGeom.Mesh.Define(stage, "/root/mesh")
        faces = mesh.faces
        geom.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(faces)))
        geom.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.reshape(-1).astype(np.int32)))
        geom.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        geom.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
        if mesh.uvs is not None and mesh.uv_faces is not None:
            st = UsdGeom.PrimvarsAPI(geom).CreatePrimvar(
                "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying
            )
            st.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(mesh.uvs)))
            st.SetIndices(Vt.IntArray.FromNumpy(mesh.uv_faces.reshape(-1).astype(np.int32)))
        if tex is not None:
            dest = folder / tex.name
            if dest.exists():
                if dest.read_bytes() != tex.data:
                    raise FileExistsError(f"{dest}: a different file is already there")
            else:
                write_bytes(dest, tex.data)
                made_texture = dest
            _material(stage, geom, tex.name, Sdf, UsdShade)
        points = geom.CreatePointsAttr()
        extent = geom.CreateExtentAttr()
        show = sys.stderr.isatty() if progress is None else progress
        try:
            total = len(frames)
        except TypeError:
            total = None
        count = 0
        with tqdm(total=total, disable=not show, unit="frame", desc="usd") as bar:
            for k, v in enumerate(frames):
                a = np.ascontiguousarray(v, dtype=np.float32)
                if a.shape != (n, 3) or not np.isfinite(a).all():
                    raise ValueError(f"frame {k}: expected finite ({n}, 3), got {a.shape}")
                t = Usd.TimeCode(start + k)
                points.Set(Vt.Vec3fArray.FromNumpy(a), t)
                lo, hi = a.min(axis=0), a.max(axis=0)
                extent.Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]), t)
                count += 1
                bar.update()
        if count == 0:
            raise ValueError("no frames to export")
        stage.SetStartTimeCode(start)
        stage.SetEndTimeCode(start + count - 1)
        stage.GetRootLayer().Save()
        del stage
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if made_texture is not None:
            made_texture.unlink(missing_ok=True)
        raise
    return count


def _material(stage: Any, geom: Any, image: str, Sdf: Any, UsdShade: Any) -> None:
    mat = UsdShade.Material.Define(stage, "/root/material")
    surf = UsdShade.Shader.Define(stage, "/root/material/surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(1.0)
    surf.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    reader = UsdShade.Shader.Define(stage, "/root/material/st_reader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    # UsdPrimvarReader's varname is a string input in the UsdPreviewSurface schema
    # (a token there is flagged by usdchecker as a mismatched property type).
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    img = UsdShade.Shader.Define(stage, "/root/material/texture")
    img.CreateIdAttr("UsdUVTexture")
    img.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(f"./{image}")
    img.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        reader.ConnectableAPI(), "result"
    )
    img.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        img.ConnectableAPI(), "rgb"
    )
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(geom.GetPrim()).Bind(mat)


def save_animation(
    mesh: TriMesh, frames: Any, path: str | os.PathLike[str], **options: Any
) -> list[Path]:
    """The registry's writer (io/registry.py): :func:`export_usd`, returning ``[path]``."""
    export_usd(path, mesh, frames, **options)
    return [Path(path)]
