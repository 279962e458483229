"""Calibration (SPEC §4): scan a sphere of known radius, fit it, and take the rms
residual as the sensor's σ, which sets fusion's envelope ``d_max`` and weights.

The fit (``rust/src/geometry/sphere_fit.rs``) is a least-squares fit of the centre
with the radius fixed to the known one; points farther than ``trim`` × rms from the
sphere (stray returns from a stand or table) are dropped and the fit repeated.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import fit_sphere
from layeranim_rs.sensor.patches import world_points
from layeranim_rs.sensor.protocol import Frame


@dataclass
class Calibration:
    """σ of the sensor, from a sphere scan."""

    sigma: float  #: rms residual of the fit with the known radius
    radius: float  #: the known radius
    fitted_radius: float  #: radius of a free fit (a scale check)
    center: tuple[float, float, float]
    mean_residual: float  #: > 0: points outside the sphere on average
    points: int  #: points used
    rejected: int  #: points trimmed as outliers

    def fusion_parameters(self, voxel: float | None = None) -> dict[str, float]:
        """``d_max`` (3σ, and at least 4 voxels when ``voxel`` is given) and the
        fusion weight ``1/σ²`` (SPEC §3)."""
        return fusion_parameters(self.sigma, voxel)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["center"] = list(self.center)
        d["fusion"] = self.fusion_parameters()
        return d


def fusion_parameters(sigma: float, voxel: float | None = None) -> dict[str, float]:
    """Fusion's envelope and weight from σ: ``d_max = max(3σ, 4h)``, ``weight = 1/σ²``."""
    if not sigma > 0:
        raise ValueError(f"sigma must be positive, got {sigma}")
    d_max = 3.0 * sigma if voxel is None else max(3.0 * sigma, 4.0 * voxel)
    return {"sigma": sigma, "d_max": d_max, "weight": 1.0 / sigma**2}


def calibrate_points(
    points: npt.NDArray[np.float32], radius: float, trim: float = 4.0, rounds: int = 3
) -> Calibration:
    """Calibrate from world points ``(n, 3)`` of a sphere of known ``radius``."""
    if not radius > 0:
        raise ValueError(f"radius must be positive, got {radius}")
    pts = np.ascontiguousarray(points, dtype=np.float32)
    n0 = len(pts)
    fit = fit_sphere(pts, radius)
    for _ in range(rounds):
        c = np.array(fit["center"])
        res = np.linalg.norm(pts.astype(np.float64) - c, axis=1) - radius
        keep = np.abs(res) <= trim * fit["rms"]
        if keep.all():
            break
        pts = np.ascontiguousarray(pts[keep])
        fit = fit_sphere(pts, radius)
    free = fit_sphere(pts)
    return Calibration(
        sigma=float(fit["rms"]),
        radius=float(radius),
        fitted_radius=float(free["radius"]),
        center=tuple(float(x) for x in fit["center"]),  # type: ignore[arg-type]
        mean_residual=float(fit["mean"]),
        points=len(pts),
        rejected=n0 - len(pts),
    )


def calibrate(frames: Sequence[Frame], radius: float, trim: float = 4.0) -> Calibration:
    """Calibrate from the frames of a sphere scan (all sweeps)."""
    pts = world_points(frames)
    if len(pts) < 4:
        raise ValueError(f"the scan has {len(pts)} valid points; a sphere fit needs at least 4")
    return calibrate_points(pts, radius, trim)
