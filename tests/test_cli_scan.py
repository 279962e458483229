"""The `layeranim scan …` and `layeranim calibrate` commands, end to end."""

from __future__ import annotations

import json
import socket
import threading
import time

import pytest

import layeranim_rs as la
from layeranim_rs.cli import main
from layeranim_rs.sensor import link
from sensor_frames import uv_sphere


@pytest.fixture(scope="module")
def sphere_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("mesh") / "sphere.ply"
    la.save_mesh(la.TriMesh(*uv_sphere(0.1, 80, 160)), p)
    return p


def test_simulate_calibrate_patches(tmp_path, sphere_file, capsys):
    rec = tmp_path / "rec"
    args = ["scan", "simulate", str(sphere_file), "-o", str(rec), "--sweeps", "8"]
    args += ["--stripes", "30", "--points", "80", "--seed", "3"]
    assert main(args) == 0
    meta = json.loads((rec / "meta.json").read_text())
    assert meta["complete"]
    sigma = meta["source"]["sigma"]
    capsys.readouterr()
    assert main(["calibrate", str(rec), "--radius", "0.1", "--json"]) == 0
    cal = json.loads(capsys.readouterr().out)
    assert abs(cal["sigma"] - sigma) <= 0.1 * sigma
    assert cal["fusion"]["d_max"] == pytest.approx(3 * cal["sigma"])
    assert main(["scan", "patches", str(rec), "-o", str(tmp_path / "patches")]) == 0
    files = sorted((tmp_path / "patches").glob("sweep_*.ply"))
    assert len(files) >= 6
    m = la.load_mesh(files[0])
    assert m.n_faces > 0 and "confidence" in m.attributes
    # an existing recording is never overwritten
    assert main(args) == 1


def test_record_and_replay_over_sockets(tmp_path, sphere_file):
    rec = tmp_path / "rec"
    assert (
        main(
            [
                "scan",
                "simulate",
                str(sphere_file),
                "-o",
                str(rec),
                "--sweeps",
                "2",
                "--stripes",
                "10",
                "--points",
                "40",
            ]
        )
        == 0
    )
    raw = (rec / "stream.bin").read_bytes()
    # replay REC into a socket server that forwards to a second server the recorder reads
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(2)
    port = srv.getsockname()[1]
    conns = []

    def broker():
        a, _ = srv.accept()  # the recorder connects first
        conns.append(a)
        b, _ = srv.accept()  # then the replayer
        while chunk := b.recv(65536):
            a.sendall(chunk)
        b.close()
        time.sleep(0.2)
        a.close()
        srv.close()

    t = threading.Thread(target=broker)
    t.start()
    out = tmp_path / "rec2"
    rec_thread = threading.Thread(
        target=main,
        args=(
            [
                "scan",
                "record",
                "--port",
                f"socket://127.0.0.1:{port}",
                "-o",
                str(out),
                "--no-reconnect",
                "--idle",
                "5",
            ],
        ),
    )
    rec_thread.start()
    while not conns:
        time.sleep(0.01)
    time.sleep(0.3)
    assert main(["scan", "replay", str(rec), "--port", f"socket://127.0.0.1:{port}", "--fast"]) == 0
    t.join(10)
    rec_thread.join(20)
    r = link.Recording(out)
    assert r.raw == raw and r.frames == link.Recording(rec).frames
