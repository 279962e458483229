"""The layered model (SPEC §0): skeleton → control model → high-res mesh, with both
bindings, built from a scan and a library model (or a given control model and
skeleton), animated by motion, stored as a ``.lam`` bundle.

- :func:`build` fits a library skeleton inside the high-res mesh (or takes the given
  control model and skeleton), binds the control model to the skeleton by the
  point-to-line mapping (SPEC §6) and the high-res mesh to the control model by the
  point-to-surface mapping (SPEC §2.2).
- :meth:`LayeredModel.animate` drives the skeleton with a motion clip (retargeted by
  joint names when its skeleton differs), deforms the control model (joint-plane
  deformer, or LBS / DQS) and the high-res mesh (SPEC §2.3), frame by frame into
  reused buffers.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

import layeranim_rs as la
from layeranim_rs.io import bundle as bundle_format
from layeranim_rs.pipeline.fit import FitReport, fit_template
from layeranim_rs.pipeline.library import Template, control_model, template

DEFORMERS = bundle_format.DEFORMERS
F32 = npt.NDArray[np.float32]


def template_skeleton(t: Template) -> Any:
    """The :class:`layeranim_rs.Skeleton` of a library template (rest = its positions)."""
    return la.Skeleton(list(t.names), list(t.parents), t.offsets)


@dataclass
class LayeredModel:
    """The three layers and their bindings."""

    highres: Any  # TriMesh
    control: Any  # TriMesh
    skeleton: Any  # Skeleton
    skeleton_binding: Any  # SkeletonBinding
    surface_binding: Any  # SurfaceBinding
    deformer: str = "joint_plane"
    texture: Any = None  # layeranim_rs.io.bundle.Texture
    units: str = "m"
    provenance: dict[str, Any] = field(default_factory=dict)
    #: set by :meth:`prepare_motion` when it retargets: see :meth:`settle_on_floor`
    ground_report: dict[str, float] = field(default_factory=dict)

    def control_deformer(self) -> Any:
        """The object whose ``deform_into(pose, out)`` moves the control model."""
        if self.deformer == "joint_plane":
            return self.skeleton_binding
        if self.deformer == "lbs":
            return la.LinearBlendSkinning.from_binding(self.skeleton_binding)
        if self.deformer == "dqs":
            return la.DualQuaternionSkinning.from_binding(self.skeleton_binding)
        raise ValueError(f"unknown deformer {self.deformer!r}; known: {', '.join(DEFORMERS)}")

    def prepare_motion(self, motion: Any, joint_map: Any = None, lock_feet: bool = False) -> Any:
        """``motion`` on this model's skeleton: as is when the joint names agree (and
        no ``joint_map`` is given), else retargeted (the humanoid bones of both found
        automatically, or ``joint_map``: a dict or JSON file, see
        :func:`layeranim_rs.retarget.load_map`). A clip that cannot drive every
        required bone is refused with the bones named. A retargeted clip is put on the
        model's floor where the source's feet are planted (:meth:`settle_on_floor`,
        report in :attr:`ground_report`); ``lock_feet`` pins the ankles during those
        contacts with the two-bone IK (:func:`layeranim_rs.retarget.lock_feet`)."""
        from layeranim_rs.retarget import contacts, retarget
        from layeranim_rs.retarget import lock_feet as lock

        if joint_map is None and list(motion.skeleton.names) == list(self.skeleton.names):
            return motion
        out = retarget(motion, self.skeleton, joint_map)
        on = contacts(motion)
        planted: np.ndarray = on.any(axis=1) if on.size else np.zeros(motion.frames, bool)
        # ankles are pinned (and their sliding measured) while the source's ankles are
        # planted: a toe contact also covers heel-off, when the ankle has to rise
        ankles = contacts(motion, toes=False)
        out, self.ground_report = self.settle_on_floor(out, planted, ankles)
        if lock_feet:
            out, skipped = lock(out, ankles)
            out, self.ground_report = self.settle_on_floor(out, planted, ankles)
            self.ground_report["feet_not_locked"] = float(len(skipped))
        return out

    def floor(self) -> float:
        """Height of the floor the model stands on at rest: its lowest vertex (+Y up)."""
        return float(self.highres.vertices[:, 1].min())

    def lowest_heights(self, motion: Any) -> np.ndarray:
        """Per frame of ``motion``, the height of the lowest high-res vertex."""
        out = np.empty(motion.frames)
        for f, _c, h in self.animate(motion):
            assert h is not None
            out[f] = float(h[:, 1].min())
        return out

    def settle_on_floor(
        self, motion: Any, planted: np.ndarray, ankles_on: np.ndarray | None = None
    ) -> tuple[Any, dict[str, float]]:
        """See :func:`layeranim_rs.retarget.settle_on_floor` (this model's mesh)."""
        from layeranim_rs.retarget import settle_on_floor

        return settle_on_floor(motion, planted, self.lowest_heights, self.floor(), ankles_on)

    def animate(
        self,
        motion: Any,
        frames: range | None = None,
        control_only: bool = False,
    ) -> Iterator[tuple[int, F32, F32 | None]]:
        """Yield ``(frame, control_vertices, highres_vertices)`` for each frame (the
        arrays are reused between frames: copy what you keep). ``motion`` must be on
        this model's skeleton (see :meth:`prepare_motion`)."""
        deformer = self.control_deformer()
        cbuf = np.empty((self.control.n_vertices, 3), np.float32)
        hbuf = None if control_only else np.empty((self.highres.n_vertices, 3), np.float32)
        for f in frames if frames is not None else range(motion.frames):
            deformer.deform_into(motion.pose(f), cbuf)
            if hbuf is not None:
                self.surface_binding.deform_into(cbuf, hbuf)
            yield f, cbuf, hbuf

    def reports(self) -> dict[str, Any]:
        sb = self.surface_binding.report()
        kb = self.skeleton_binding.report
        return {
            "skeleton_binding": kb,
            "surface_binding": {k: v for k, v in sb.items() if k != "per_triangle"},
        }


@dataclass
class BuildReport:
    """Timings, reports and warnings of :func:`build`."""

    seconds: dict[str, float] = field(default_factory=dict)
    fit: FitReport | None = None
    fitted: Template | None = None
    auto: Any = None  # AutoSkeletonReport when the skeleton was made automatically
    control: Any = None  # ControlReport when the control model was generated from the scan
    # joints outside the high-res mesh → their distance to its surface
    joints_outside: dict[str, float] = field(default_factory=dict)
    # scan vertices → control surface: mean and largest distance (mesh units)
    control_distance: tuple[float, float] = (0.0, 0.0)
    warnings: list[str] = field(default_factory=list)


def build(
    highres: Any,
    library: str | None = "biped",
    control: Any = None,
    skeleton: Any = None,
    up: str = "y",
    control_faces: int = 1500,
    deformer: str = "joint_plane",
    texture: Any = None,
    log: Callable[[str], None] | None = None,
    forward: str | None = None,
    joints: int | None = None,
    joint_spacing: float | None = None,
    root: Any = None,
) -> tuple[LayeredModel, BuildReport]:
    """Build a layered model from a high-res mesh.

    - ``skeleton="auto"``: an automatic skeleton from the scan's curve skeleton
      (:func:`~layeranim_rs.pipeline.autoskel.auto_skeleton` with ``joints``,
      ``joint_spacing``, ``root``);
    - ``skeleton`` a :class:`~layeranim_rs.Skeleton`: used as it is;
    - neither: ``library`` names a generic model ("biped", "quadruped", "chain") fitted
      inside the scan (standing on ``up``, facing ``forward``), whose control model is
      generated from the fitted template's capsules.

    Without ``control``, a skeleton that is not a library fit gets a control model
    generated from the scan itself (:func:`~layeranim_rs.pipeline.control.generate_control`,
    ``control_faces`` faces). The report warns when joints lie outside the scan and
    when the control model is far from it, and states the distances.
    """
    from layeranim_rs.pipeline.autoskel import auto_skeleton, joints_outside
    from layeranim_rs.pipeline.control import generate_control, surface_distances

    say = log or (lambda _m: None)
    if deformer not in DEFORMERS:
        raise ValueError(f"unknown deformer {deformer!r}; known: {', '.join(DEFORMERS)}")
    rep = BuildReport()
    t0 = time.perf_counter()
    diag = float(highres.diagonal())
    if isinstance(skeleton, str):
        if skeleton != "auto":
            raise ValueError(f"skeleton must be a Skeleton or 'auto', got {skeleton!r}")
        skeleton, rep.auto = auto_skeleton(highres, joints=joints, spacing=joint_spacing, root=root)
        rep.seconds["automatic skeleton"] = time.perf_counter() - t0
        say(f"automatic skeleton: {len(skeleton.names)} joints; {rep.auto.summary()}")
    if skeleton is None:
        if control is not None:
            raise ValueError("a control model needs its skeleton (give skeleton=, or 'auto')")
        if library is None:
            raise ValueError("give a library model name, a skeleton or skeleton='auto'")
        fitted, fit = fit_template(template(library), highres.vertices, up=up, forward=forward)
        rep.fit, rep.fitted = fit, fitted
        rep.seconds["fit skeleton"] = time.perf_counter() - t0
        say(f"fitted the {library} skeleton: {fit.summary()}")
        sc = np.asarray(fit.scale)
        if float(sc.max() / max(sc.min(), 1e-12)) > 1.6:
            rep.warnings.append(
                f"the {library} template had to be stretched unevenly to the scan (scale x, y, z "
                f"= {sc[0]:.2f}, {sc[1]:.2f}, {sc[2]:.2f}): its proportions disagree with the "
                "scan; check --up/--forward or use --skeleton auto"
            )
        t1 = time.perf_counter()
        skeleton = template_skeleton(fitted)
        control = control_model(fitted, target_faces=control_faces)
        rep.seconds["control model"] = time.perf_counter() - t1
        say(f"generated the control model: {control.n_vertices} vertices, {control.n_faces} faces")
    elif control is None:
        t1 = time.perf_counter()
        control, rep.control = generate_control(highres, target_faces=control_faces)
        rep.seconds["control model"] = time.perf_counter() - t1
        say(f"control model from the scan: {rep.control.summary()}")
        rep.warnings.extend(rep.control.warnings)
    rep.joints_outside = joints_outside(highres, skeleton.rest_positions(), list(skeleton.names))
    if rep.joints_outside:
        worst = max(rep.joints_outside, key=lambda n: rep.joints_outside[n])
        rep.warnings.append(
            f"{len(rep.joints_outside)} joint(s) lie outside the scan, the farthest {worst} by "
            f"{rep.joints_outside[worst]:.4g} ({100 * rep.joints_outside[worst] / diag:.1f} % of "
            "the diagonal): correct them with 'layeranim fit'"
        )
    rep.control_distance = (
        (rep.control.distance_mean, rep.control.distance_max)
        if rep.control is not None
        else surface_distances(highres, control)
    )
    mean_d, max_d = rep.control_distance
    if rep.control is None and (mean_d > 0.03 * diag or max_d > 0.15 * diag):
        rep.warnings.append(
            f"the control model is far from the scan: scan vertices lie {mean_d:.4g} from it on "
            f"average and up to {max_d:.4g} ({100 * max_d / diag:.1f} % of the diagonal)"
        )
    for w in rep.warnings:
        say(f"WARNING: {w}")
    t2 = time.perf_counter()
    kb = la.SkeletonBinding.bind(control, skeleton)
    rep.seconds["bind control → skeleton"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    sb = la.SurfaceBinding.bind(highres, control)
    rep.seconds["bind high-res → control"] = time.perf_counter() - t3
    model = LayeredModel(
        highres=highres,
        control=control,
        skeleton=skeleton,
        skeleton_binding=kb,
        surface_binding=sb,
        deformer=deformer,
        texture=texture,
        provenance={
            "library": library if rep.fitted is not None else None,
            "up": up,
            "skeleton": "auto" if rep.auto is not None else None,
            "control": "generated" if rep.control is not None else None,
        },
    )
    return model, rep


# ----------------------------------------------------------------- bundle ⇄ model


def to_bundle(model: LayeredModel, metadata: dict[str, Any] | None = None) -> Any:
    """The model as a :class:`~layeranim_rs.io.bundle.Bundle`."""
    from layeranim_rs.io import skeleton_json
    from layeranim_rs.io.bundle import Bundle

    sb = model.surface_binding
    surface = {
        "faces": sb.faces,
        "alpha_beta": sb.alpha_beta,
        "offsets": sb.offsets,
        "fallback": sb.fallback_vertices,
    }
    skel = {k: np.ascontiguousarray(v) for k, v in model.skeleton_binding.parameters().items()}
    return Bundle(
        highres=model.highres,
        texture=model.texture,
        control=model.control,
        skeleton=skeleton_json.to_object(model.skeleton, units=model.units),
        surface_binding=surface,
        skeleton_binding=skel,
        deformer=model.deformer,
        units=model.units,
        provenance=dict(model.provenance),
        metadata=dict(metadata or {}),
    )


#: Relative tolerance of the stored skeleton binding against the one recomputed on
#: loading. The skeleton goes through JSON text and the core renormalises its rest
#: rotations on construction, which may move them by an ulp, so rebinding can differ by
#: ~1e-14 of an array's magnitude; a tampered or mismatched part differs by far more.
BINDING_RTOL = 1e-9


def _same_binding(stored: np.ndarray, recomputed: np.ndarray) -> bool:
    """Integer arrays equal; float arrays equal within :data:`BINDING_RTOL` of the
    array's largest magnitude (NaN where and only where the recomputed one has it)."""
    if stored.shape != recomputed.shape:
        return False
    if not (np.issubdtype(recomputed.dtype, np.floating) and stored.dtype.kind in "fiu"):
        return bool(np.array_equal(stored, recomputed))
    a, b = stored.astype(np.float64), recomputed.astype(np.float64)
    if not np.array_equal(np.isnan(a), np.isnan(b)):
        return False
    ok = ~np.isnan(b)
    mag = float(np.abs(b[ok]).max(initial=0.0))
    return bool(np.all(np.abs(a[ok] - b[ok]) <= BINDING_RTOL * max(mag, 1e-300)))


def from_bundle(bundle: Any, path: str = "<bundle>") -> LayeredModel:
    """Rebuild the model from a loaded bundle. The surface binding is restored from
    its arrays; the skeleton binding is recomputed (it is deterministic) and checked
    against the stored parameters (within :data:`BINDING_RTOL`), so a bundle whose parts
    disagree is rejected but one is never refused because of its own round trip."""
    from pathlib import Path

    from layeranim_rs.io import skeleton_json

    if bundle.control is None or bundle.skeleton is None:
        raise la.FormatError(f"{path}: the bundle has no control model or no skeleton")
    skeleton = skeleton_json.from_object(bundle.skeleton, Path(path), "")
    s = bundle.surface_binding
    try:
        sb = la.SurfaceBinding.from_arrays(
            bundle.control, s["faces"], s["alpha_beta"], s["offsets"], s["fallback"]
        )
    except KeyError as e:
        raise la.FormatError(f"{path}: surface binding lacks the array {e}") from None
    kb = la.SkeletonBinding.bind(bundle.control, skeleton)
    stored = bundle.skeleton_binding
    for k, v in kb.parameters().items():
        if k not in stored or not _same_binding(np.asarray(stored[k]), np.asarray(v)):
            raise la.FormatError(
                f"{path}: the stored skeleton binding ({k}) does not match the control model "
                "and skeleton in the bundle"
            )
    return LayeredModel(
        highres=bundle.highres,
        control=bundle.control,
        skeleton=skeleton,
        skeleton_binding=kb,
        surface_binding=sb,
        deformer=bundle.deformer or "joint_plane",
        texture=bundle.texture,
        units=bundle.units,
        provenance=dict(bundle.provenance),
    )
