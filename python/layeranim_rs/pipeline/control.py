"""A control model generated from the scan itself, for any skeleton (beyond the
paper, which takes its control models from a library of generic models).

The scan's own surface is fused again (SPEC §3, the existing normal-volume fusion) at
a coarse voxel size: the result is watertight and manifold by construction (marching
cubes of a signed distance), smooths away detail finer than the voxel and closes
small holes; the few loops it leaves at tips thinner than two voxels are closed by a
fan. The largest piece is kept and decimated (quadric error, a closed mesh
stays closed) to the face count asked for. The voxel size is chosen so that the
coarse surface has about six times the target faces (decimation then has room), and
halved while the coarse surface loses more than a tenth of the scan's area or lies
more than two voxels from some of it (a thin limb fell between voxels or came off as
its own piece).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

import layeranim_rs as la


@dataclass
class ControlReport:
    """How the control model was made and how near it is to what was asked."""

    target_faces: int
    faces: int
    voxel_size: float
    watertight: bool
    components: int
    area_ratio: float  # control area / scan area
    dropped_pieces: int
    holes_closed: int = 0
    decimate: dict[str, Any] = field(default_factory=dict)
    # distances from the scan's vertices to the control surface (mesh units)
    distance_mean: float = 0.0
    distance_max: float = 0.0
    warnings: list[str] = field(default_factory=list)

    @property
    def face_error(self) -> float:
        """Relative miss of the face count (faces / target − 1)."""
        return self.faces / self.target_faces - 1.0

    def summary(self) -> str:
        closed = "watertight" if self.watertight else "NOT watertight"
        s = (
            f"{self.faces} faces for {self.target_faces} asked ({100 * self.face_error:+.1f} %), "
            f"voxel {self.voxel_size:.4g}, {closed}, "
            f"{self.components} piece(s); scan to control: mean {self.distance_mean:.4g}, "
            f"max {self.distance_max:.4g}"
        )
        for w in self.warnings:
            s += f"; WARNING {w}"
        return s


def surface_distances(points_mesh: Any, surface: Any) -> tuple[float, float]:
    """Mean and largest distance from ``points_mesh``'s vertices to ``surface``."""
    v = np.ascontiguousarray(points_mesh.vertices, np.float64)
    if len(v) > 200_000:  # a regular subsample is enough for a report
        v = v[:: len(v) // 200_000 + 1]
    _f, _p, d = la.AabbTree(surface).closest_points(v)
    d = np.asarray(d)
    return float(d.mean()), float(d.max())


def close_small_holes(mesh: Any, max_edges: int = 32) -> tuple[Any, int]:
    """``mesh`` with each boundary loop of at most ``max_edges`` edges closed by a fan
    around its centroid (the loops marching cubes leaves where a limb thinner than two
    voxels ends: a toe tip). Returns the mesh and the number of holes closed."""
    loops = [lp for lp in mesh.topology()["boundary_loops"] if 3 <= len(lp) <= max_edges]
    if not loops:
        return mesh, 0
    v = np.asarray(mesh.vertices, np.float64)
    f = np.asarray(mesh.faces, np.uint32)
    new_v, new_f = [v], [f]
    n = len(v)
    for lp in loops:
        lp = np.asarray(lp, np.uint32)
        new_v.append(v[lp].mean(axis=0)[None, :])
        # the loop runs the way its faces traverse it: the fan traverses it backwards
        nxt = np.roll(lp, -1)
        new_f.append(np.stack([nxt, lp, np.full(len(lp), n, np.uint32)], axis=1))
        n += 1
    out = la.TriMesh(
        np.ascontiguousarray(np.vstack(new_v), np.float32),
        np.ascontiguousarray(np.vstack(new_f), np.uint32),
    )
    return out, len(loops)


def generate_control(
    highres: Any, target_faces: int = 1500, voxel_size: float | None = None
) -> tuple[Any, ControlReport]:
    """A watertight, one-piece, low-resolution control model of ``highres`` with about
    ``target_faces`` faces (module docstring). Returns the mesh and a report that says
    when the face count was missed, and by how much."""
    from layeranim_rs._core import decimate_mesh
    from layeranim_rs.fusion import fuse

    if target_faces < 8:
        raise la.InvalidInputError(f"a control model needs at least 8 faces, got {target_faces}")
    area = float(highres.area())
    if not area > 0:
        raise la.InvalidInputError("the scan has no surface area")
    # marching cubes gives about 2.5 faces per voxel-face of area: aim at 6x the target
    h = voxel_size or float(np.sqrt(2.5 * area / (6.0 * target_faces)))
    tries = 1 if voxel_size else 4
    for attempt in range(tries):
        coarse = fuse([highres], voxel_size=h, d_max=4.0 * h, min_piece_faces=0)
        topo = coarse.topology()
        comp = np.asarray(topo["face_component"])
        if len(comp) == 0:
            h *= 0.5
            continue
        counts = np.bincount(comp)
        big = int(np.argmax(counts))
        piece = coarse.select_faces(np.flatnonzero(comp == big).astype(np.uint32))
        ratio = float(piece.area()) / area
        far = surface_distances(highres, piece)[1]
        if (ratio >= 0.9 and far <= 2.0 * h) or attempt == tries - 1:
            break
        h *= 0.5
    piece, closed = close_small_holes(piece)
    if piece.n_faces > target_faces:
        out, drep = decimate_mesh(piece, target_faces=target_faces)
    else:
        out, drep = piece, {"faces_before": piece.n_faces, "faces_after": piece.n_faces}
    t = out.topology()
    dm, dx = surface_distances(highres, out)
    rep = ControlReport(
        target_faces=target_faces,
        faces=out.n_faces,
        voxel_size=h,
        watertight=bool(t["watertight"]),
        components=int(t["components"]),
        area_ratio=float(out.area()) / area,
        dropped_pieces=int(len(counts) - 1),
        holes_closed=closed,
        decimate=dict(drep),
        distance_mean=dm,
        distance_max=dx,
    )
    if abs(rep.face_error) > 0.05:
        why = drep.get("stop", "the coarse surface had too few faces")
        rep.warnings.append(
            f"the control model has {out.n_faces} faces, {100 * rep.face_error:+.1f} % from the "
            f"{target_faces} asked (decimation stopped: {why})"
        )
    if not rep.watertight:
        rep.warnings.append("the control model is not watertight")
    if dx > 0.03 * float(highres.diagonal()):
        rep.warnings.append(
            f"parts of the scan lie up to {dx:.4g} from the control model "
            f"({100 * dx / float(highres.diagonal()):.1f} % of the diagonal): detail thinner "
            "than the control's faces was lost; ask for more faces"
        )
    if rep.area_ratio < 0.85:
        rep.warnings.append(
            f"the control model has {100 * rep.area_ratio:.0f} % of the scan's area: thin parts "
            "were lost (give a smaller voxel size)"
        )
    return out, rep
