"""A virtual hand-held stripe sensor: scans any mesh and speaks the wire protocol.

The ray casting, noise and sweep paths run in the Rust core
(``layeranim_rs._core.simulate_scan``, ``rust/src/sensor/simulate.rs``); this module
turns the result into protocol frames and writes them to a recording or to a serial
URL at the real line rate.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from layeranim_rs._core import TriMesh, simulate_scan
from layeranim_rs.io.atomic import atomic_folder
from layeranim_rs.sensor.link import (
    DEFAULT_BAUD,
    RecordingWriter,
    line_rate,
    write_paced,
)
from layeranim_rs.sensor.protocol import Frame, encode, frame_size

#: noise defaults as fractions of the mesh's bounding-box diagonal
DEFAULT_RANGE_NOISE = 2e-4
DEFAULT_POSITION_NOISE = 5e-4
DEFAULT_ORIENTATION_NOISE = 5e-4  # radians


@dataclass
class SimulatedScan:
    """A simulated scan: the frames a sensor would send, and the ground truth."""

    frames: list[Frame]
    sigma: float  #: the true rms surface error of the valid points
    error: npt.NDArray[np.float32]  #: per point ground-truth error (S·P,)
    params: dict[str, Any]
    counts: dict[str, int] = field(default_factory=dict)

    def encode(self) -> bytes:
        """The whole stream, as the sensor sends it."""
        return b"".join(encode(f) for f in self.frames)


def simulate(
    mesh: TriMesh,
    sweeps: int = 24,
    stripes_per_sweep: int = 120,
    points_per_stripe: int = 256,
    range_noise: float | None = None,
    position_noise: float | None = None,
    orientation_noise: float | None = None,
    **options: Any,
) -> SimulatedScan:
    """Scan ``mesh`` with a simulated hand-held sensor.

    Noise defaults scale with the mesh: range 2·10⁻⁴ and tracker position 5·10⁻⁴ of
    the bounding-box diagonal, orientation 5·10⁻⁴ rad. Other options (``standoff``,
    ``fov_deg``, ``baseline``, ``max_incidence_deg``, ``dropout``, ``wobble``,
    ``stripe_rate_hz``, ``seed``) go to ``layeranim_rs._core.simulate_scan``.
    """
    diag = mesh.diagonal()
    params: dict[str, Any] = dict(
        sweeps=sweeps,
        stripes_per_sweep=stripes_per_sweep,
        points_per_stripe=points_per_stripe,
        range_noise=DEFAULT_RANGE_NOISE * diag if range_noise is None else range_noise,
        position_noise=DEFAULT_POSITION_NOISE * diag if position_noise is None else position_noise,
        orientation_noise=(
            DEFAULT_ORIENTATION_NOISE if orientation_noise is None else orientation_noise
        ),
        **options,
    )
    s = simulate_scan(mesh, **params)
    p = int(s["points_per_stripe"])
    pts = s["points"].reshape(-1, p, 3)
    valid = s["valid"].reshape(-1, p)
    sweep = s["sweep"]
    n = len(sweep)
    frames = []
    for i in range(n):
        k = int(sweep[i])
        frames.append(
            Frame(
                seq=i,
                sweep=k,
                timestamp_us=int(s["timestamp_us"][i]),
                position=s["positions"][i],
                quaternion=s["quaternions"][i],
                points=pts[i],
                valid=valid[i],
                sweep_start=i == 0 or int(sweep[i - 1]) != k,
                sweep_end=i == n - 1 or int(sweep[i + 1]) != k,
            )
        )
    counts = {k: int(s[k]) for k in ("missed", "grazing", "occluded", "dropped")}
    counts["valid"] = int(s["valid"].sum())
    return SimulatedScan(frames, float(s["sigma"]), s["error"], params, counts)


def write_recording(scan: SimulatedScan, path: str | os.PathLike[str]) -> None:
    """Write the scan as a recording folder (as if received by ``layeranim scan record``).

    The folder is built beside ``path`` and moved into place when complete
    (:func:`layeranim_rs.io.atomic.atomic_folder`): a full disk or a kill leaves no
    partial recording and an old one at ``path`` intact."""
    with atomic_folder(path) as tmp:
        _write_recording(scan, tmp)


def _write_recording(scan: SimulatedScan, path: Path) -> None:
    rec = RecordingWriter(
        path, {"simulator": scan.params, "sigma": scan.sigma, "counts": scan.counts}
    )
    try:
        offset = 0
        chunk: list[bytes] = []
        frames: list[Frame] = []
        for f in scan.frames:
            b = encode(f)
            f.offset = offset
            offset += len(b)
            chunk.append(b)
            frames.append(f)
            if len(chunk) >= 256:
                rec.write_raw(b"".join(chunk))
                rec.add_frames(frames, [len(x) for x in chunk])
                chunk, frames = [], []
        if chunk:
            rec.write_raw(b"".join(chunk))
            rec.add_frames(frames, [len(x) for x in chunk])
    finally:
        rec.close()


def stream_to_port(
    scan: SimulatedScan,
    url: str,
    baudrate: int = DEFAULT_BAUD,
    realtime: bool = True,
) -> int:
    """Send the scan's frames to a pyserial URL, paced at the line rate of ``baudrate``
    (8N1) when ``realtime``. Returns the bytes sent."""
    import serial

    data = scan.encode()
    port = serial.serial_for_url(url, baudrate=baudrate, write_timeout=10.0)
    try:
        return write_paced(port, data, line_rate(baudrate) if realtime else None)
    finally:
        port.close()


def stream_seconds(scan: SimulatedScan, baudrate: int = DEFAULT_BAUD) -> float:
    """How long the scan takes on a serial line of ``baudrate`` (8N1)."""
    return sum(frame_size(len(f.points)) for f in scan.frames) / line_rate(baudrate)
