"""The link over loop://, socket:// and a real pty pair; recordings; device loss."""

from __future__ import annotations

import os
import socket
import threading
import time

import pytest
import serial

from layeranim_rs.sensor import link as L
from layeranim_rs.sensor import protocol as P
from sensor_frames import random_frames

FRAMES = random_frames(120, seed=11, points=(50, 300))
DATA = P.encode_many(FRAMES)


def _check_recording(path, frames):
    rec = L.Recording(path)
    assert rec.frames == frames
    assert rec.raw == P.encode_many(frames)
    assert [r.seq for r in rec.index] == [f.seq for f in frames]
    assert rec.complete
    assert rec.meta["decoder"]["frames"] == len(frames)
    return rec


def test_loop_url_streams_into_identical_recording(tmp_path):
    rec = L.RecordingWriter(tmp_path / "rec", {"port": "loop://"})
    link = L.Link("loop://", recording=rec, poll_interval=0.001).open()
    writer = threading.Thread(target=L.write_paced, args=(link.port, DATA, None))
    writer.start()
    link.run(until=lambda lk: len(lk.frames) == len(FRAMES), duration=20)
    writer.join()
    link.close()
    assert link.frames == FRAMES
    _check_recording(tmp_path / "rec", FRAMES)


def _server(chunks_per_conn, ready, port_box, close_after=True):
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port_box.append(srv.getsockname()[1])
    ready.set()
    srv.settimeout(10)
    for data in chunks_per_conn:
        conn, _ = srv.accept()
        # pyserial's open() flushes what arrived before it returned: let it finish
        time.sleep(0.5)
        for i in range(0, len(data), 1000):
            conn.sendall(data[i : i + 1000])
        time.sleep(0.1)
        conn.close()
    srv.close()


def test_socket_url_streams_into_identical_recording(tmp_path):
    ready, box = threading.Event(), []
    t = threading.Thread(target=_server, args=([DATA], ready, box))
    t.start()
    ready.wait(5)
    link = L.record(f"socket://127.0.0.1:{box[0]}", tmp_path / "rec", idle=3.0, reconnect=False)
    t.join()
    assert link.frames == FRAMES, link.stats
    assert link.stats.disconnects == 1  # the server closed the connection at the end
    _check_recording(tmp_path / "rec", FRAMES)


def test_socket_device_lost_mid_sweep_keeps_frames_and_reconnects(tmp_path):
    cut = P.frame_size(len(FRAMES[0].points)) * 0 + len(P.encode_many(FRAMES[:50])) + 700
    first, second = DATA[:cut], DATA[len(P.encode_many(FRAMES[:51])) :]
    ready, box = threading.Event(), []
    t = threading.Thread(target=_server, args=([first, second], ready, box))
    t.start()
    ready.wait(5)
    url = f"socket://127.0.0.1:{box[0]}"
    rec = L.RecordingWriter(tmp_path / "rec", {"port": url})
    link = L.Link(url, recording=rec, reconnect=True, reconnect_interval=0.05).open()
    link.run(until=lambda lk: lk.stats.disconnects >= 1, duration=10)
    # everything received before the loss is kept, the partial frame 50 is not a frame
    assert [f.seq for f in link.frames] == list(range(50))
    link.run(until=lambda lk: len(lk.frames) == 119, duration=10)
    t.join()
    link.close()
    kinds = [e.kind for e in link.stats.events]
    assert kinds[:3] == ["connect", "disconnect", "reconnect"]
    assert link.frames == FRAMES[:50] + FRAMES[51:]
    assert link.stats.decoder.frames_missing == 1
    r = L.Recording(tmp_path / "rec")
    assert r.frames == link.frames and r.raw == first + second
    assert [e["event"] for e in r.meta["events"]][:3] == kinds[:3]


def _pty_pair():
    master, slave = os.openpty()
    return master, os.ttyname(slave), slave


def _pty_writer(master, data, close=True):
    view = memoryview(data)
    while view:
        n = os.write(master, view[:512])
        view = view[n:]
    if close:
        time.sleep(0.3)
        os.close(master)


def test_pty_pair_streams_into_identical_recording(tmp_path):
    master, path, slave = _pty_pair()
    try:
        rec = L.RecordingWriter(tmp_path / "rec", {"port": path})
        link = L.Link(path, baudrate=115200, recording=rec, reconnect=False).open()
        t = threading.Thread(target=_pty_writer, args=(master, DATA, False))
        t.start()
        link.run(until=lambda lk: len(lk.frames) == len(FRAMES), duration=20)
        t.join()
        link.close()
    finally:
        os.close(master)
        os.close(slave)
    assert link.frames == FRAMES
    _check_recording(tmp_path / "rec", FRAMES)


def test_pty_unplugged_mid_sweep_loses_nothing_received(tmp_path):
    master, path, slave = _pty_pair()
    cut = len(P.encode_many(FRAMES[:30])) + 333
    rec = L.RecordingWriter(tmp_path / "rec", {"port": path})
    link = L.Link(path, recording=rec, reconnect=False).open()
    os.close(slave)  # only the link holds the slave now
    t = threading.Thread(target=_pty_writer, args=(master, DATA[:cut], True))
    t.start()
    link.run(until=lambda lk: lk.stats.disconnects >= 1, duration=20)
    t.join()
    link.close()
    assert link.stats.disconnects == 1
    assert link.frames == FRAMES[:30]
    r = L.Recording(tmp_path / "rec")
    assert r.frames == FRAMES[:30] and r.raw == DATA[:cut]
    assert r.stats.truncated == 1  # the frame cut by the unplug, counted


def test_recording_cut_by_a_crash_is_recovered_from_the_stream(tmp_path):
    rec = L.RecordingWriter(tmp_path / "rec", {"port": "test"})
    d = P.Decoder()
    for i in range(0, len(DATA), 777):
        part = DATA[i : i + 777]
        rec.write_raw(part)
        fr = d.feed(part)
        rec.add_frames(fr, [P.frame_size(len(f.points)) for f in fr])
    # simulate a crash: the files are dropped without close() (no final meta.json);
    # the index lost its last records and one is torn
    rec._stream.close()
    rec._index.close()
    idx = (tmp_path / "rec" / L.INDEX_FILE).read_bytes()
    (tmp_path / "rec" / L.INDEX_FILE).write_bytes(idx[: len(idx) - 32 * 10 - 5])
    r = L.Recording(tmp_path / "rec")
    assert not r.complete
    assert r.frames == FRAMES
    assert len(r.index) == len(FRAMES) - 11


def test_replay_is_byte_for_byte(tmp_path):
    rec = L.RecordingWriter(tmp_path / "rec", {"port": "test"})
    junk = b"\x00garbage\xa5\x5a"
    rec.write_raw(junk + DATA[:5000])
    rec.close()
    ready, box, got = threading.Event(), [], bytearray()

    def sink():
        srv = socket.socket()
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)
        box.append(srv.getsockname()[1])
        ready.set()
        conn, _ = srv.accept()
        while chunk := conn.recv(65536):
            got.extend(chunk)
        conn.close()
        srv.close()

    t = threading.Thread(target=sink)
    t.start()
    ready.wait(5)
    n = L.replay(tmp_path / "rec", f"socket://127.0.0.1:{box[0]}", realtime=False)
    t.join(10)
    assert n == len(junk) + 5000 and bytes(got) == junk + DATA[:5000]


def test_open_failure_raises_and_existing_recording_is_not_overwritten(tmp_path):
    with pytest.raises(serial.SerialException):
        L.Link("/dev/does-not-exist-layeranim").open()
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "x").write_text("keep")
    with pytest.raises(FileExistsError):
        L.RecordingWriter(tmp_path / "rec", {})
