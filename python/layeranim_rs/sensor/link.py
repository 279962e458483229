"""The serial link to the sensor, recordings and replay.

:class:`Link` reads a byte stream from any pyserial URL (``/dev/ttyUSB0``, ``loop://``,
``socket://host:port``, ``rfc2217://host:port``, a pty path), decodes it with
:class:`~layeranim_rs.sensor.protocol.Decoder` and appends every byte and every frame
to a :class:`RecordingWriter` as it goes. When the device disappears (USB unplugged,
socket closed, pty gone) it reports a ``disconnect`` event, keeps everything it had
and, if asked, tries to reconnect.

A recording is a folder (``docs/sensor-protocol.md``): ``stream.bin`` (raw bytes),
``index.bin`` (32-byte record per frame) and ``meta.json``. :class:`Recording` reads
one back; :func:`replay` sends its bytes to a port at the line rate.
"""

from __future__ import annotations

import contextlib
import json
import os
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import serial

from layeranim_rs._core import FormatError
from layeranim_rs.io import atomic
from layeranim_rs.io.atomic import write_bytes_now
from layeranim_rs.sensor.protocol import Decoder, DecoderStats, Frame, decode, frame_size

INDEX_MAGIC = b"LSIDX001" + bytes(8)
_INDEX_REC = struct.Struct("<QIIQIB3x")  # offset, size, seq, timestamp, sweep, flags
STREAM_FILE = "stream.bin"
INDEX_FILE = "index.bin"
META_FILE = "meta.json"
DEFAULT_BAUD = 921_600


def line_rate(baudrate: int) -> float:
    """Bytes per second of an 8N1 serial line (10 bits per byte)."""
    return baudrate / 10.0


@dataclass
class IndexRecord:
    """One ``index.bin`` record: where a frame is in ``stream.bin``."""

    offset: int
    size: int
    seq: int
    timestamp_us: int
    sweep: int
    flags: int


class RecordingWriter:
    """Append-only writer of a recording folder; every write is flushed at once, so a
    crash loses at most the frame in flight. ``close()`` writes the final
    ``meta.json`` (atomically) with ``complete: true``."""

    def __init__(self, path: str | os.PathLike[str], source: dict[str, Any]) -> None:
        self.path = Path(path)
        if self.path.exists() and any(self.path.iterdir()):
            raise FileExistsError(f"{self.path}: recording folder exists and is not empty")
        self.path.mkdir(parents=True, exist_ok=True)
        self.source = dict(source)
        self.events: list[dict[str, Any]] = []
        self.bytes_written = 0
        self.frames_written = 0
        self._stream = atomic.open_live(self.path / STREAM_FILE)
        try:
            self._index = atomic.open_live(self.path / INDEX_FILE)
        except BaseException:
            self._stream.close()
            raise
        try:
            self._index.write(INDEX_MAGIC)
            self._index.flush()
            self._write_meta(complete=False, stats=None)
        except BaseException:
            self._stream.close()
            self._index.close()
            raise

    def _write_meta(self, complete: bool, stats: DecoderStats | None) -> None:
        meta = {
            "format": "layeranim sensor recording 1",
            "source": self.source,
            "complete": complete,
            "bytes": self.bytes_written,
            "frames": self.frames_written,
            "events": self.events,
            "decoder": None if stats is None else stats.as_dict(),
        }
        # at once, even inside a file set: a live recording keeps what it has
        write_bytes_now(self.path / META_FILE, json.dumps(meta, indent=1).encode())

    def write_raw(self, data: bytes) -> None:
        self._stream.write(data)
        self._stream.flush()
        self.bytes_written += len(data)

    def add_frames(self, frames: list[Frame], sizes: list[int]) -> None:
        if not frames:
            return
        recs = b"".join(
            _INDEX_REC.pack(f.offset, s, f.seq, f.timestamp_us, f.sweep, f.flags)
            for f, s in zip(frames, sizes, strict=True)
        )
        self._index.write(recs)
        self._index.flush()
        self.frames_written += len(frames)

    def event(self, kind: str, **detail: Any) -> None:
        self.events.append({"event": kind, "time": time.time(), **detail})
        self._write_meta(complete=False, stats=None)

    def close(self, stats: DecoderStats | None = None) -> None:
        if self._stream.closed:
            return
        try:
            for f in (self._stream, self._index):
                f.flush()
                os.fsync(f.fileno())
        finally:
            # closed even when the disk is full (the flush failed)
            for f in (self._stream, self._index):
                with contextlib.suppress(OSError):
                    f.close()
        self._write_meta(complete=True, stats=stats)


def _read_meta(path: Path) -> dict[str, Any]:
    """``meta.json``, or a FormatError naming it (missing: an incomplete recording)."""
    if not path.is_file():
        return {"complete": False}
    try:
        meta = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as e:
        raise FormatError(f"{path}: byte {e.start}: not UTF-8 text") from None
    except json.JSONDecodeError as e:
        raise FormatError(f"{path}:{e.lineno}:{e.colno}: {e.msg}") from None
    except (ValueError, RecursionError) as e:
        raise FormatError(f"{path}: not valid JSON ({type(e).__name__})") from None
    if not isinstance(meta, dict):
        raise FormatError(f"{path}: must be a JSON object, not {type(meta).__name__}")
    return meta


class Recording:
    """A recording folder read back. ``frames`` decodes ``stream.bin`` exactly as the
    live decoder did; ``index`` holds the index records that point at valid frames
    (a torn or missing tail of ``index.bin`` is ignored)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        stream = self.path / STREAM_FILE
        if not stream.is_file():
            raise FileNotFoundError(f"{self.path}: not a recording (no {STREAM_FILE})")
        self.raw = stream.read_bytes()
        self.meta: dict[str, Any] = _read_meta(self.path / META_FILE)
        self.frames, self.stats = decode(self.raw)
        by_offset = {f.offset: f for f in self.frames}
        self.index: list[IndexRecord] = []
        ipath = self.path / INDEX_FILE
        idx = ipath.read_bytes() if ipath.is_file() else b""
        if idx[: len(INDEX_MAGIC)] == INDEX_MAGIC:
            body = idx[len(INDEX_MAGIC) :]
            for k in range(len(body) // _INDEX_REC.size):
                r = IndexRecord(*_INDEX_REC.unpack_from(body, k * _INDEX_REC.size))
                f = by_offset.get(r.offset)
                if f is None or f.seq != r.seq:
                    break
                self.index.append(r)

    @property
    def complete(self) -> bool:
        """True when the recording was closed cleanly (not cut by a crash)."""
        return bool(self.meta.get("complete"))

    def sweeps(self) -> dict[int, list[Frame]]:
        """Frames grouped by sweep number, in stream order."""
        out: dict[int, list[Frame]] = {}
        for f in self.frames:
            out.setdefault(f.sweep, []).append(f)
        return out


@dataclass
class LinkEvent:
    """Something that happened to the link (``connect``, ``disconnect``, ``reconnect``,
    ``reconnect_failed``)."""

    kind: str
    time: float
    detail: str = ""
    byte: int = 0


@dataclass
class LinkStats:
    """The decoder's counters plus the link's own."""

    decoder: DecoderStats
    disconnects: int = 0
    reconnects: int = 0
    events: list[LinkEvent] = field(default_factory=list)


class Link:
    """A sensor on a pyserial URL. Use as a context manager or call ``open``/``close``.

    ``poll()`` reads what is there (sleeping ``poll_interval`` s if nothing) and returns the
    frames completed; ``run()`` polls until a condition. Device loss never raises:
    it becomes a ``disconnect`` event, the frames and bytes received stay, and with
    ``reconnect=True`` the port is re-opened every ``reconnect_interval`` s.
    """

    def __init__(
        self,
        url: str,
        baudrate: int = DEFAULT_BAUD,
        poll_interval: float = 0.002,
        write_timeout: float = 5.0,
        recording: RecordingWriter | None = None,
        reconnect: bool = True,
        reconnect_interval: float = 0.2,
        on_event: Callable[[LinkEvent], None] | None = None,
    ) -> None:
        self.url = url
        self.baudrate = baudrate
        self.poll_interval = poll_interval
        self.write_timeout = write_timeout
        self.recording = recording
        self.reconnect = reconnect
        self.reconnect_interval = reconnect_interval
        self.on_event = on_event
        self.decoder = Decoder()
        self.stats = LinkStats(self.decoder.stats)
        self.frames: list[Frame] = []
        self.port: serial.SerialBase | None = None
        self._last_attempt = 0.0
        self._bytes = 0
        self.last_data: float | None = None  # time.monotonic() of the last byte

    def _event(self, kind: str, detail: str = "") -> None:
        ev = LinkEvent(kind, time.time(), detail, self._bytes)
        self.stats.events.append(ev)
        if self.recording is not None:
            self.recording.event(kind, detail=detail, byte=self._bytes)
        if self.on_event is not None:
            self.on_event(ev)

    def _open_port(self) -> serial.SerialBase:
        return serial.serial_for_url(
            self.url, baudrate=self.baudrate, timeout=0, write_timeout=self.write_timeout
        )

    def open(self) -> Link:
        """Open the port; raises ``serial.SerialException`` if it cannot be opened."""
        self.port = self._open_port()
        self._event("connect", self.url)
        return self

    @property
    def connected(self) -> bool:
        return self.port is not None

    def __enter__(self) -> Link:
        return self.open() if self.port is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _lost(self, err: Exception) -> None:
        if self.port is not None:
            with contextlib.suppress(OSError, serial.SerialException):
                self.port.close()
        self.port = None
        self.stats.disconnects += 1
        self._last_attempt = time.monotonic()
        self._event("disconnect", str(err))

    def _try_reconnect(self) -> None:
        now = time.monotonic()
        if now - self._last_attempt < self.reconnect_interval:
            time.sleep(min(self.poll_interval * 10, self.reconnect_interval))
            return
        self._last_attempt = now
        try:
            self.port = self._open_port()
        except (OSError, serial.SerialException, ValueError):
            return
        self.stats.reconnects += 1
        self._event("reconnect", self.url)

    def poll(self) -> list[Frame]:
        """Read once; returns the frames completed by these bytes."""
        if self.port is None:
            if self.reconnect:
                self._try_reconnect()
            else:
                time.sleep(self.poll_interval)
            return []
        try:
            # non-blocking (the port has timeout 0): a blocking multi-byte read in
            # pyserial drops the bytes it already had when the device disappears
            data = self.port.read(1 << 16)
        except (OSError, serial.SerialException) as e:
            self._lost(e)
            return []
        if not data:
            time.sleep(self.poll_interval)
            return []
        self._bytes += len(data)
        self.last_data = time.monotonic()
        if self.recording is not None:
            self.recording.write_raw(data)
        frames = self.decoder.feed(data)
        self._keep(frames)
        return frames

    def _keep(self, frames: list[Frame]) -> None:
        if frames and self.recording is not None:
            self.recording.add_frames(frames, [frame_size(len(f.points)) for f in frames])
        self.frames += frames

    def run(
        self,
        until: Callable[[Link], bool] | None = None,
        duration: float | None = None,
        idle: float | None = None,
        stop: threading.Event | None = None,
    ) -> list[Frame]:
        """Poll until ``until(link)`` is true, ``duration`` s have passed, no byte has
        arrived for ``idle`` s while connected, or ``stop`` is set. Returns all frames."""
        t0 = last = time.monotonic()
        seen = self._bytes
        while True:
            self.poll()
            now = time.monotonic()
            if self._bytes != seen:
                seen, last = self._bytes, now
            if until is not None and until(self):
                break
            if duration is not None and now - t0 >= duration:
                break
            if idle is not None and now - last >= idle:
                break
            if stop is not None and stop.is_set():
                break
        return self.frames

    def close(self) -> None:
        """Close the port, decode the tail, close the recording."""
        self._keep(self.decoder.finish())
        if self.port is not None:
            with contextlib.suppress(OSError, serial.SerialException):
                self.port.close()
            self.port = None
        if self.recording is not None:
            self.recording.close(self.decoder.stats)


def write_paced(
    port: serial.SerialBase,
    data: bytes,
    rate: float | None,
    chunk: int = 4096,
    stop: threading.Event | None = None,
) -> int:
    """Write ``data`` in chunks at ``rate`` bytes/s (``None``: as fast as the port
    takes it). Returns the bytes written."""
    t0 = time.monotonic()
    sent = 0
    while sent < len(data):
        if stop is not None and stop.is_set():
            break
        part = data[sent : sent + chunk]
        port.write(part)
        sent += len(part)
        if rate:
            ahead = sent / rate - (time.monotonic() - t0)
            if ahead > 0:
                time.sleep(ahead)
    port.flush()
    return sent


def replay(
    recording: str | os.PathLike[str],
    url: str,
    baudrate: int = DEFAULT_BAUD,
    realtime: bool = True,
) -> int:
    """Send a recording's ``stream.bin`` byte for byte to ``url``, at the line rate of
    ``baudrate`` when ``realtime``. Returns the bytes sent."""
    raw = (Path(recording) / STREAM_FILE).read_bytes()
    port = serial.serial_for_url(url, baudrate=baudrate, write_timeout=10.0)
    try:
        return write_paced(port, raw, line_rate(baudrate) if realtime else None)
    finally:
        port.close()


def record(
    url: str,
    out: str | os.PathLike[str],
    baudrate: int = DEFAULT_BAUD,
    duration: float | None = None,
    idle: float | None = None,
    reconnect: bool = True,
    on_event: Callable[[LinkEvent], None] | None = None,
    stop: threading.Event | None = None,
) -> Link:
    """Record from ``url`` into the folder ``out`` until ``duration``, ``idle`` or
    ``stop``; returns the closed link (frames, stats, events)."""
    rec = RecordingWriter(out, {"port": url, "baudrate": baudrate})
    link = Link(url, baudrate, recording=rec, reconnect=reconnect, on_event=on_event)
    try:
        link.open()
        link.run(duration=duration, idle=idle, stop=stop)
    finally:
        link.close()
    return link
