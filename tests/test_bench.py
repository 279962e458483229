"""The benchmark dispatcher (the benchmarks themselves are run by hand: make bench)."""

from __future__ import annotations

from layeranim_rs import bench
from layeranim_rs.benchmarks import mesh_io


def test_dispatcher_lists_and_rejects(capsys):
    assert "mesh_io" in bench.available()
    assert bench.main(["no_such_benchmark"]) == 2
    assert "mesh_io" in capsys.readouterr().out


def test_benchmark_mesh_is_what_it_says():
    m = mesh_io.grid_mesh(5)
    assert (m.n_vertices, m.n_faces) == (25, 32)
    assert m.degenerate_faces == 0
    assert (m.face_normals()[:, 2] > 0).all()
