"""USD export of a skinned mesh with joint animations (UsdSkel).

Based on: the UsdSkel schema (SkelRoot, Skeleton with ``bindTransforms`` and
``restTransforms``, SkelAnimation with per-joint ``translations``/``rotations``/
``scales`` time samples, ``UsdSkelBindingAPI`` joint influences on the mesh).

Written: ``/root`` (SkelRoot, the default prim) holding ``/root/skeleton`` (its joints
as paths down the hierarchy, ``bindTransforms`` = rest world transforms,
``restTransforms`` = rest local transforms), ``/root/skeleton/anim`` (the first clip as
a SkelAnimation: local translations and rotations per frame) and ``/root/mesh`` (rest
points, ``skel:jointIndices``/``skel:jointWeights`` primvars of element size K, UVs as
``st``). Stage metadata as the baked USD export: ``metersPerUnit``, ``upAxis`` and
``timeCodesPerSecond`` = the clip's rate. USD matrices are row-vector (``p · M``), the
transpose of the column-vector matrices used elsewhere in the project. Needs usd-core.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import TriMesh
from layeranim_rs.io.usd_export import _pxr

__all__ = ["export_usd_skel", "save_skin"]


def _joint_paths(skeleton: Any) -> list[str]:
    """Each joint's path down the hierarchy (``Hips/Spine/Neck``), as UsdSkel names joints."""
    names = [n.replace("/", "_").replace(":", "_").replace(" ", "_") or f"j{i}" for i, n in
             enumerate(skeleton.names)]  # fmt: skip
    parents = skeleton.parents
    paths: list[str] = [""] * len(names)
    for j in skeleton.order():
        p = parents[j]
        paths[j] = names[j] if p < 0 else f"{paths[p]}/{names[j]}"
    return paths


def export_usd_skel(
    path: str | os.PathLike[str],
    mesh: TriMesh,
    skeleton: Any,
    joints: npt.NDArray[Any],
    weights: npt.NDArray[Any],
    inverse_bind: npt.NDArray[Any],
    motions: list[tuple[str, Any]] = (),  # type: ignore[assignment]
    *,
    meters_per_unit: float = 1.0,
    up_axis: str = "Y",
    **_ignored: Any,
) -> int:
    """Write a UsdSkel stage (``.usda``/``.usdc``/``.usd``); returns the file size.
    Only the first of ``motions`` becomes the skeleton's animation (UsdSkel binds one
    animation source per skeleton)."""
    Gf, Sdf, Usd, UsdGeom, _UsdShade, Vt = _pxr()
    from pxr import UsdSkel

    out = Path(path)
    if out.suffix.lower() not in {".usda", ".usdc", ".usd"}:
        raise ValueError(f"{out}: USD suffix must be .usda, .usdc or .usd")
    up = str(up_axis).upper()
    if up not in {"Y", "Z"}:
        raise ValueError(f"up_axis must be 'Y' or 'Z', got {up_axis!r}")
    j = np.asarray(joints, np.int32)
    w = np.asarray(weights, np.float32)
    n_joints = skeleton.n_joints
    if j.shape != w.shape or j.ndim != 2 or j.shape[0] != mesh.n_vertices:
        raise ValueError(f"joints and weights must both be ({mesh.n_vertices}, K)")
    inv = np.asarray(inverse_bind, np.float64)
    if inv.shape != (n_joints, 4, 4):
        raise ValueError(f"inverse_bind must be ({n_joints}, 4, 4); got {inv.shape}")
    bind_world = np.linalg.inv(inv)
    from layeranim_rs._core import Pose

    rest = Pose.rest(skeleton)
    offsets = np.asarray(skeleton.rest_offsets, np.float64)
    root = skeleton.root

    def local(t: npt.NDArray[Any], q: npt.NDArray[Any]) -> Any:
        m = Gf.Matrix4d(1.0)
        m.SetRotateOnly(Gf.Quatd(float(q[3]), Gf.Vec3d(*map(float, q[:3]))))
        m.SetTranslateOnly(Gf.Vec3d(*map(float, t)))
        return m

    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(f"{out}: folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=out.suffix, dir=folder)
    os.close(fd)
    os.unlink(tmp)
    try:
        stage = Usd.Stage.CreateNew(tmp)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up == "Y" else UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
        root_prim = UsdSkel.Root.Define(stage, "/root")
        stage.SetDefaultPrim(root_prim.GetPrim())
        skel = UsdSkel.Skeleton.Define(stage, "/root/skeleton")
        paths = _joint_paths(skeleton)
        skel.CreateJointsAttr(Vt.TokenArray(paths))
        # row-vector matrices: the transpose of ours
        skel.CreateBindTransformsAttr(
            Vt.Matrix4dArray([Gf.Matrix4d(*m.T.ravel().tolist()) for m in bind_world])
        )
        rest_rot = np.asarray(rest.rotations, np.float64)
        rest_t = [np.asarray(rest.root_translation) if i == root else offsets[i]
                  for i in range(n_joints)]  # fmt: skip
        skel.CreateRestTransformsAttr(
            Vt.Matrix4dArray([local(rest_t[i], rest_rot[i]) for i in range(n_joints)])
        )
        geom = UsdGeom.Mesh.Define(stage, "/root/mesh")
        geom.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(mesh.vertices)))
        geom.CreateFaceVertexCountsAttr(Vt.IntArray([3] * mesh.n_faces))
        geom.CreateFaceVertexIndicesAttr(
            Vt.IntArray.FromNumpy(mesh.faces.reshape(-1).astype(np.int32))
        )
        geom.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        if mesh.uvs is not None and mesh.uv_faces is not None:
            st = UsdGeom.PrimvarsAPI(geom).CreatePrimvar(
                "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying
            )
            st.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(mesh.uvs)))
            st.SetIndices(Vt.IntArray.FromNumpy(mesh.uv_faces.reshape(-1).astype(np.int32)))
        binding = UsdSkel.BindingAPI.Apply(geom.GetPrim())
        k = j.shape[1]
        binding.CreateJointIndicesPrimvar(False, k).Set(Vt.IntArray.FromNumpy(j.reshape(-1)))
        binding.CreateJointWeightsPrimvar(False, k).Set(Vt.FloatArray.FromNumpy(w.reshape(-1)))
        binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
        binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
        fps = 24.0
        if motions:
            _label, motion = motions[0]
            fps = float(motion.fps)
            anim = UsdSkel.Animation.Define(stage, "/root/skeleton/anim")
            anim.CreateJointsAttr(Vt.TokenArray(paths))
            rots = np.asarray(motion.local_rotations, np.float64)
            trans = np.repeat(np.asarray(rest_t)[None], motion.frames, axis=0)
            trans[:, root] = motion.root_translations
            if motion.local_translations is not None:
                lt = np.asarray(motion.local_translations)
                other = [i for i in range(n_joints) if i != root]
                trans[:, other] = lt[:, other]
            t_attr = anim.CreateTranslationsAttr()
            r_attr = anim.CreateRotationsAttr()
            s_attr = anim.CreateScalesAttr()
            s_attr.Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * n_joints))
            for f in range(motion.frames):
                t_attr.Set(Vt.Vec3fArray.FromNumpy(trans[f].astype(np.float32)), Usd.TimeCode(f))
                q = rots[f]
                r_attr.Set(
                    Vt.QuatfArray(
                        [Gf.Quatf(float(x[3]), float(x[0]), float(x[1]), float(x[2])) for x in q]
                    ),
                    Usd.TimeCode(f),
                )
            UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
                [anim.GetPath()]
            )
            stage.SetStartTimeCode(0)
            stage.SetEndTimeCode(motion.frames - 1)
        stage.SetTimeCodesPerSecond(fps)
        stage.SetFramesPerSecond(fps)
        stage.GetRootLayer().Save()
        del stage
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return out.stat().st_size


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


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
    """The registry's writer (io/registry.py): :func:`export_usd_skel`, ``[path]``."""
    export_usd_skel(path, mesh, skeleton, joints, weights, inverse_bind, motions, **options)
    return [Path(path)]
