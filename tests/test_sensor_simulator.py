"""Simulator → link → recording, stripes → patches, calibration, and fusion of a scan."""

from __future__ import annotations

import importlib.util
import os
import socket
import threading
import time

import numpy as np
import pytest

import layeranim_rs as la
from layeranim_rs.sensor import calibration, link, patches, simulator
from sensor_frames import torus, uv_sphere

R = 0.1  # a 10 cm calibration sphere


@pytest.fixture(scope="module")
def sphere():
    return la.TriMesh(*uv_sphere(R, 120, 240))


@pytest.fixture(scope="module")
def small_scan(sphere):
    return simulator.simulate(sphere, sweeps=4, stripes_per_sweep=25, points_per_stripe=96, seed=5)


def test_simulation_is_deterministic_and_accounts_for_every_sample(sphere, small_scan):
    again = simulator.simulate(sphere, sweeps=4, stripes_per_sweep=25, points_per_stripe=96, seed=5)
    assert again.encode() == small_scan.encode()
    other = simulator.simulate(sphere, sweeps=4, stripes_per_sweep=25, points_per_stripe=96, seed=6)
    assert other.encode() != small_scan.encode()
    f = small_scan.frames
    assert len(f) == 100 and [x.seq for x in f] == list(range(100))
    assert [x.sweep_start for x in f].count(True) == 4 and f[0].sweep_start and f[-1].sweep_end
    assert sum(small_scan.counts.values()) == 100 * 96
    assert all(np.diff([x.timestamp_us for x in f]) > 0)


def _via_loop(data):
    lk = link.Link("loop://", poll_interval=0.001)
    lk.open()
    return lk, lambda: link.write_paced(lk.port, data, None)


def _via_socket(data):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    lk = link.Link(f"socket://127.0.0.1:{srv.getsockname()[1]}", reconnect=False)
    conn_box = []
    t = threading.Thread(target=lambda: conn_box.append(srv.accept()[0]))
    t.start()
    lk.open()
    t.join(5)

    def send():
        time.sleep(0.1)
        conn_box[0].sendall(data)
        time.sleep(0.2)
        conn_box[0].close()
        srv.close()

    return lk, send


def _via_pty(data):
    master, slave = os.openpty()
    lk = link.Link(os.ttyname(slave), baudrate=460800, reconnect=False)
    lk.open()
    os.close(slave)

    def send():
        with os.fdopen(master, "wb", buffering=0) as m:
            link.write_paced(m, data, None)  # type: ignore[arg-type]
            time.sleep(0.2)

    return lk, send


@pytest.mark.parametrize(
    "transport", [_via_loop, _via_socket, _via_pty], ids=["loop", "socket", "pty"]
)
def test_simulated_scan_streams_through_the_link_into_an_identical_recording(
    tmp_path, small_scan, transport
):
    data = small_scan.encode()
    lk, send = transport(data)
    lk.recording = link.RecordingWriter(tmp_path / "rec", {"port": lk.url})
    t = threading.Thread(target=send)
    t.start()
    lk.run(until=lambda x: len(x.frames) == len(small_scan.frames), duration=30)
    t.join()
    lk.close()
    rec = link.Recording(tmp_path / "rec")
    assert rec.frames == small_scan.frames
    assert rec.raw == data
    assert rec.stats.damaged == 0 and rec.stats.frames_missing == 0


def test_write_recording_reads_back(tmp_path, small_scan):
    simulator.write_recording(small_scan, tmp_path / "sim")
    rec = link.Recording(tmp_path / "sim")
    assert rec.complete and rec.frames == small_scan.frames
    assert len(rec.index) == len(small_scan.frames)
    assert rec.meta["source"]["sigma"] == small_scan.sigma


@pytest.mark.parametrize("noise", [(1e-4, 1e-4, 5e-4), (5e-5, 4e-4, 2e-3)])
def test_calibration_recovers_the_simulated_sigma(sphere, noise):
    rn, pn, on = noise
    scan = simulator.simulate(
        sphere,
        sweeps=12,
        stripes_per_sweep=40,
        points_per_stripe=96,
        range_noise=rn,
        position_noise=pn,
        orientation_noise=on,
        seed=11,
    )
    cal = calibration.calibrate(scan.frames, R)
    assert scan.sigma > 5e-5  # noise dominates the mesh's faceting
    assert abs(cal.sigma - scan.sigma) <= 0.1 * scan.sigma, (cal.sigma, scan.sigma)
    assert abs(cal.fitted_radius - R) < 3 * scan.sigma
    fp = cal.fusion_parameters(voxel=1e-4)
    assert fp["d_max"] == pytest.approx(max(3 * cal.sigma, 4e-4))
    assert fp["weight"] == pytest.approx(cal.sigma**-2)


def test_calibration_rejects_bad_input():
    with pytest.raises(ValueError, match="radius"):
        calibration.calibrate_points(np.zeros((10, 3), np.float32), -1.0)
    with pytest.raises(ValueError, match="at least 4"):
        calibration.calibrate([], 1.0)


def test_sweep_patches_follow_the_surface_and_never_bridge(sphere):
    scan = simulator.simulate(sphere, sweeps=6, stripes_per_sweep=40, points_per_stripe=96, seed=2)
    ps = patches.sweep_patches(scan.frames)
    assert len(ps) >= 5
    for p in ps:
        m = p.mesh
        v = m.vertices.astype(np.float64)
        dist = np.abs(np.linalg.norm(v, axis=1) - R)
        assert dist.max() < 6 * scan.sigma + 2e-5
        e = v[m.faces] - v[np.roll(m.faces, 1, axis=1)]
        assert np.linalg.norm(e, axis=2).max() <= p.max_edge * (1 + 1e-6)
        conf = m.attributes["confidence"]
        assert conf.shape == (m.n_vertices,) and conf.min() >= 0 and conf.max() <= 1
        t = m.topology()
        assert t["consistently_oriented"] and len(t["non_manifold_edges"]) == 0
        # triangles face the sensor: outward on a sphere seen from outside
        fn = m.face_normals()
        centres = v[m.faces].mean(axis=1)
        assert (np.einsum("ij,ij->i", fn, centres) > 0).mean() > 0.99


# The 'fused scan lies within 2σ' requirement is tested end to end in Rust, on the
# fusion core: rust/tests/sensor_fusion.rs.


def _has_fusion() -> bool:
    try:
        return importlib.util.find_spec("layeranim_rs.fusion") is not None
    except ImportError:
        return False


@pytest.mark.skipif(
    not _has_fusion(),
    reason="fusion's Python API (layeranim_rs.fusion.fuse, issue 4) is not in this build; "
    "the same check runs on the Rust core in rust/tests/sensor_fusion.rs",
)
def test_recording_of_a_closed_object_fuses_within_two_sigma(tmp_path):
    from layeranim_rs.fusion import fuse  # type: ignore[import-not-found, unused-ignore]

    mesh = la.TriMesh(*torus(0.1, 0.035, 160, 80))
    scan = simulator.simulate(mesh, sweeps=32, stripes_per_sweep=40, points_per_stripe=64, seed=7)
    simulator.write_recording(scan, tmp_path / "rec")
    rec = link.Recording(tmp_path / "rec")
    ps = patches.sweep_patches(rec.frames)
    fused = fuse([p.mesh for p in ps], voxel_size=2e-3, sigma=scan.sigma)
    _, _, d = la.AabbTree(mesh).closest_points(np.ascontiguousarray(fused.vertices, np.float64))
    assert np.sqrt(np.mean(d**2)) <= 2 * scan.sigma
    assert fused.area() > 0.8 * mesh.area()


def test_scan_of_the_stanford_bunny_streams_stitches_and_calibrates_consistently(
    shared_data, tmp_path
):
    from conftest import need

    mesh = la.load_mesh(need(shared_data / "bunny_reference" / "bun_zipper.ply"))
    scan = simulator.simulate(mesh, sweeps=10, stripes_per_sweep=60, points_per_stripe=128, seed=4)
    assert scan.counts["valid"] > 20_000 and scan.counts["occluded"] > 0
    simulator.write_recording(scan, tmp_path / "bunny.rec")
    rec = link.Recording(tmp_path / "bunny.rec")
    assert rec.frames == scan.frames
    ps = patches.sweep_patches(rec.frames)
    assert len(ps) >= 8
    tree = la.AabbTree(mesh)
    for p in ps:
        v = np.ascontiguousarray(p.mesh.vertices, np.float64)
        _, _, d = tree.closest_points(v)
        # patch vertices are measured points: within a few σ of the true surface
        assert np.sqrt(np.mean(d**2)) < 2 * scan.sigma
        assert p.mesh.topology()["consistently_oriented"]
