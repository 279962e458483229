"""The sensor wire protocol: frames ⇄ bytes, pure (no I/O), and a streaming decoder.

The format is specified in ``docs/sensor-protocol.md``. One frame is one stripe:

    header (56 bytes, little-endian)
        0  4s  sync        b"\\xa5\\x5aLS"
        4  B   version     1
        5  B   flags       bit 0 sweep start, bit 1 sweep end (others 0)
        6  H   n_points    0 .. MAX_POINTS
        8  I   seq         frame counter, wraps at 2**32
       12  I   sweep       sweep counter
       16  Q   timestamp   microseconds, device clock
       24  7f  pose        position x, y, z; unit quaternion x, y, z, w (sensor → world)
       52  I   header_crc  CRC-32 of bytes 0..52
    payload
       56  n × 3f          points in the sensor frame
           ceil(n/8) B     validity bitmask, bit i (LSB first) = point i valid
    trailer
           I               CRC-32 of everything from the sync to the end of the payload

:class:`Decoder` takes bytes in chunks of any size, resynchronises after garbage,
rejects bad CRCs, detects sequence gaps and counts every case in :class:`DecoderStats`.
It never raises on bad input and never looks at a byte twice except to resynchronise.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field, fields

import numpy as np
import numpy.typing as npt

SYNC = b"\xa5\x5aLS"
VERSION = 1
FLAG_SWEEP_START = 0x01
FLAG_SWEEP_END = 0x02
_FLAGS_KNOWN = FLAG_SWEEP_START | FLAG_SWEEP_END
MAX_POINTS = 4096

_HEAD = struct.Struct("<4sBBHIIQ7f")
_HEAD_CRC = struct.Struct("<I")
HEADER_SIZE = _HEAD.size + _HEAD_CRC.size  # 56
_TRAILER = struct.Struct("<I")
_SEQ_MOD = 1 << 32
_QUAT_TOL = 1e-3


def frame_size(n_points: int) -> int:
    """Bytes of one frame carrying ``n_points`` points."""
    return HEADER_SIZE + 12 * n_points + (n_points + 7) // 8 + _TRAILER.size


@dataclass(eq=False)
class Frame:
    """One stripe as sent by the sensor.

    points: ``(n, 3)`` float32 in the sensor frame; valid: ``(n,)`` bool;
    position: ``(3,)`` and quaternion ``(4,)`` (x, y, z, w), float32 values, the
    tracker's pose of the sensor (sensor → world). ``offset`` is where the decoder
    found the frame in its stream (not part of equality).
    """

    seq: int
    sweep: int
    timestamp_us: int
    position: npt.NDArray[np.float32]
    quaternion: npt.NDArray[np.float32]
    points: npt.NDArray[np.float32]
    valid: npt.NDArray[np.bool_]
    sweep_start: bool = False
    sweep_end: bool = False
    offset: int = field(default=-1, compare=False)

    @property
    def flags(self) -> int:
        return (FLAG_SWEEP_START if self.sweep_start else 0) | (
            FLAG_SWEEP_END if self.sweep_end else 0
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Frame):
            return NotImplemented
        return encode(self) == encode(other)

    __hash__ = None  # type: ignore[assignment]


def encode(frame: Frame) -> bytes:
    """The bytes of one frame. Raises ``ValueError`` for a frame the format cannot hold."""
    pts = np.ascontiguousarray(frame.points, dtype="<f4")
    n = len(pts)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"frame {frame.seq}: points must have shape (n, 3), got {pts.shape}")
    if n > MAX_POINTS:
        raise ValueError(
            f"frame {frame.seq}: {n} points; the protocol carries at most {MAX_POINTS}"
        )
    valid = np.asarray(frame.valid, dtype=bool)
    if valid.shape != (n,):
        raise ValueError(f"frame {frame.seq}: valid must have shape ({n},), got {valid.shape}")
    pos = np.asarray(frame.position, dtype=np.float32).reshape(-1)
    quat = np.asarray(frame.quaternion, dtype=np.float32).reshape(-1)
    if pos.shape != (3,) or quat.shape != (4,):
        raise ValueError(f"frame {frame.seq}: position must be (3,) and quaternion (4,)")
    if not (np.isfinite(pos).all() and np.isfinite(quat).all()):
        raise ValueError(f"frame {frame.seq}: pose is not finite")
    bad = np.flatnonzero(valid & ~np.isfinite(pts).all(axis=1))
    if len(bad):
        raise ValueError(
            f"frame {frame.seq}: valid point {int(bad[0])} is not finite (mark it invalid)"
        )
    qn = float(np.linalg.norm(quat.astype(np.float64)))
    if abs(qn - 1.0) > _QUAT_TOL:
        raise ValueError(f"frame {frame.seq}: quaternion norm is {qn:.6g}, expected 1")
    if not (0 <= frame.seq < _SEQ_MOD and 0 <= frame.sweep < _SEQ_MOD):
        raise ValueError(f"frame {frame.seq}: seq and sweep must be in 0..2**32")
    if not 0 <= frame.timestamp_us < 1 << 64:
        raise ValueError(f"frame {frame.seq}: timestamp must be in 0..2**64 µs")
    head = _HEAD.pack(
        SYNC,
        VERSION,
        frame.flags,
        n,
        frame.seq,
        frame.sweep,
        frame.timestamp_us,
        *pos.tolist(),
        *quat.tolist(),
    )
    head += _HEAD_CRC.pack(zlib.crc32(head))
    body = head + pts.tobytes() + np.packbits(valid, bitorder="little").tobytes()
    return body + _TRAILER.pack(zlib.crc32(body))


def encode_many(frames: list[Frame]) -> bytes:
    """The concatenated bytes of ``frames``."""
    return b"".join(encode(f) for f in frames)


@dataclass
class DecoderStats:
    """What the decoder saw. Every byte fed is in exactly one of ``bytes_in_frames``,
    ``bytes_skipped`` and ``bytes_pending``.

    - ``frames``: frames accepted (both CRCs good).
    - ``header_errors``: a sync marker whose header CRC failed (corrupt header or a
      sync pattern inside other data).
    - ``crc_errors``: a good header whose frame CRC failed (corrupt payload, or a
      frame cut short by a lost byte).
    - ``bad_version`` / ``bad_header``: a CRC-valid header of another protocol version,
      or with an impossible field (point count, flags, pose); skipped.
    - ``bad_points``: a CRC-valid frame with a valid point that is NaN or infinite
      (no sensor measures that: a firmware fault); skipped.
    - ``truncated``: at :meth:`Decoder.finish`, a frame with a good header whose bytes
      ended before its trailer.
    - ``frames_missing``: frames lost, from gaps in the sequence numbers.
    - ``gaps``: number of gaps; ``seq_restarts``: a sequence number going backwards
      (device restarted; not counted as loss).
    """

    bytes_in: int = 0
    bytes_in_frames: int = 0
    bytes_skipped: int = 0
    bytes_pending: int = 0
    frames: int = 0
    header_errors: int = 0
    crc_errors: int = 0
    bad_version: int = 0
    bad_header: int = 0
    bad_points: int = 0
    truncated: int = 0
    frames_missing: int = 0
    gaps: int = 0
    seq_restarts: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def damaged(self) -> int:
        """Frames seen but rejected (header, CRC, truncation)."""
        return self.header_errors + self.crc_errors + self.truncated


class Decoder:
    """Streaming frame decoder: ``feed(chunk)`` returns the frames completed so far.

    Frames are returned in stream order with ``offset`` set to their position in the
    whole stream. A candidate frame that fails is abandoned one byte after its sync
    marker, so a frame that starts inside a damaged one is still found.
    """

    def __init__(self, max_points: int = MAX_POINTS) -> None:
        self.max_points = min(int(max_points), MAX_POINTS)
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._base = 0  # stream offset of _buf[0]
        self._next_seq: int | None = None

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        self._buf += data
        self.stats.bytes_in += len(data)
        return self._scan(final=False)

    def finish(self) -> list[Frame]:
        """End of stream: decode what can be decoded from the tail, drop the rest."""
        return self._scan(final=True)

    def _scan(self, final: bool) -> list[Frame]:
        buf = self._buf
        out: list[Frame] = []
        pos = 0
        end = len(buf)
        st = self.stats
        while True:
            p = buf.find(SYNC, pos)
            if p < 0:
                # keep the last 3 bytes: they may be the start of a sync marker
                keep = 0 if final else min(len(SYNC) - 1, end - pos)
                st.bytes_skipped += end - keep - pos
                pos = end - keep
                break
            st.bytes_skipped += p - pos
            pos = p
            if end - p < HEADER_SIZE:
                if final:
                    st.bytes_skipped += 1
                    pos = p + 1
                    continue
                break
            (crc_h,) = _HEAD_CRC.unpack_from(buf, p + _HEAD.size)
            if zlib.crc32(memoryview(buf)[p : p + _HEAD.size]) != crc_h:
                st.header_errors += 1
                st.bytes_skipped += 1
                pos = p + 1
                continue
            h = _HEAD.unpack_from(buf, p)
            version, flags, n = h[1], h[2], h[3]
            if version != VERSION:
                st.bad_version += 1
                st.bytes_skipped += 1
                pos = p + 1
                continue
            if n > self.max_points or flags & ~_FLAGS_KNOWN:
                st.bad_header += 1
                st.bytes_skipped += 1
                pos = p + 1
                continue
            size = frame_size(n)
            if end - p < size:
                if final:
                    st.truncated += 1
                    st.bytes_skipped += 1
                    pos = p + 1
                    continue
                break
            body_end = p + size - _TRAILER.size
            (crc_f,) = _TRAILER.unpack_from(buf, body_end)
            if zlib.crc32(memoryview(buf)[p:body_end]) != crc_f:
                st.crc_errors += 1
                st.bytes_skipped += 1
                pos = p + 1
                continue
            frame = self._make(buf, p, h, n)
            if frame is None or not np.isfinite(frame.points[frame.valid]).all():
                if frame is None:
                    st.bad_header += 1
                else:
                    st.bad_points += 1
                st.bytes_skipped += 1
                pos = p + 1
                continue
            self._sequence(frame.seq)
            st.frames += 1
            st.bytes_in_frames += size
            out.append(frame)
            pos = p + size
        del buf[:pos]
        self._base += pos
        st.bytes_pending = len(buf)
        return out

    def _make(self, buf: bytearray, p: int, h: tuple, n: int) -> Frame | None:  # type: ignore[type-arg]
        pose = np.array(h[7:14], dtype=np.float32)
        if not np.isfinite(pose).all():
            return None
        qn = float(np.linalg.norm(pose[3:].astype(np.float64)))
        if abs(qn - 1.0) > _QUAT_TOL:
            return None
        a = p + HEADER_SIZE
        b = a + 12 * n
        pts = np.frombuffer(buf, dtype="<f4", count=3 * n, offset=a).reshape(n, 3).copy()
        mask = np.frombuffer(buf, dtype=np.uint8, count=(n + 7) // 8, offset=b)
        valid = np.unpackbits(mask, count=n, bitorder="little").astype(bool)
        return Frame(
            seq=h[4],
            sweep=h[5],
            timestamp_us=h[6],
            position=pose[:3],
            quaternion=pose[3:],
            points=pts,
            valid=valid,
            sweep_start=bool(h[2] & FLAG_SWEEP_START),
            sweep_end=bool(h[2] & FLAG_SWEEP_END),
            offset=self._base + p,
        )

    def _sequence(self, seq: int) -> None:
        st = self.stats
        if self._next_seq is not None and seq != self._next_seq:
            gap = (seq - self._next_seq) % _SEQ_MOD
            if gap < _SEQ_MOD // 2:
                st.gaps += 1
                st.frames_missing += gap
            else:
                st.seq_restarts += 1
        self._next_seq = (seq + 1) % _SEQ_MOD


def decode(data: bytes | bytearray | memoryview) -> tuple[list[Frame], DecoderStats]:
    """Decode a whole stream: every frame, and the decoder's counters."""
    d = Decoder()
    frames = d.feed(data)
    frames += d.finish()
    return frames, d.stats
