# ruff: noqa: E501  (a table of one-line expressions)
"""Every Rust entry point driven with NaN, infinite, empty and huge inputs (issue 20).

Each call must return or raise an ordinary exception (the package's errors,
ValueError, TypeError, IndexError, OverflowError); a Rust panic surfaces as pyo3's
PanicException, which derives from BaseException, not Exception, so it fails the
test. The calls run in a subprocess so that an abort fails one test, not the run.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

SETUP = textwrap.dedent(
    """
    import numpy as np
    import layeranim_rs as la
    from layeranim_rs import _core as C

    NAN, INF, HUGE = float("nan"), float("inf"), 1e300
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.2]], np.float32)
    F = np.array([[0, 1, 2], [1, 3, 2]], np.uint32)
    M = la.TriMesh(V, F)
    SK = la.Skeleton(["a", "b", "c"], [-1, 0, 1], np.array([[0, 0, 0], [0, 1, 0], [0, 1, 0.0]]))
    REST = la.Pose.rest(SK)

    def bad(kind, shape, dtype=np.float64):
        if kind == "nan":
            return np.full(shape, np.nan, dtype)
        if kind == "inf":
            return np.full(shape, np.inf, dtype)
        if kind == "huge":
            return np.full(shape, 1e300 if dtype == np.float64 else 3e38, dtype)
        return np.zeros((0,) + tuple(shape[1:]), dtype)
    """
)

# (name, expression using `x` = a hostile array of the shape given)
CALLS = [
    ("TriMesh vertices", "la.TriMesh(bad(x, (4, 3), np.float32), F)"),
    ("TriMesh uvs", "la.TriMesh(V, F, uvs=bad(x, (4, 2), np.float32), uv_faces=F)"),
    ("with_vertices", "M.with_vertices(bad(x, (4, 3), np.float32))"),
    ("AabbTree.closest_points", "la.AabbTree(M).closest_points(bad(x, (3, 3)))"),
    ("AabbTree.ray_cast", "la.AabbTree(M).ray_cast(bad(x, (2, 3)), bad(x, (2, 3)))"),
    ("ray_cast t_max", "la.AabbTree(M).ray_cast(np.zeros((1, 3)), np.ones((1, 3)), t_max=NAN)"),
    (
        "triangulate_range_grid",
        "C.triangulate_range_grid(bad(x, (4, 3), np.float32), np.arange(4), 2, 2)",
    ),
    (
        "Fusion voxel",
        "C.Fusion(voxel_size={'nan': NAN, 'inf': INF, 'huge': 1e-300, 'empty': 0.0}[x])",
    ),
    (
        "Fusion.integrate",
        "C.Fusion(voxel_size=0.1).integrate((bad(x, (4, 3), np.float32), F), sigma=0.01)",
    ),
    (
        "Fusion sigma",
        "C.Fusion(voxel_size=0.1).integrate(M, sigma={'nan': NAN, 'inf': INF, 'huge': HUGE, 'empty': 0.0}[x])",
    ),
    ("decimate_mesh", "C.decimate_mesh(la.TriMesh(bad(x, (4, 3), np.float32), F), target_faces=1)"),
    ("SurfaceBinding.bind", "C.SurfaceBinding.bind(la.TriMesh(bad(x, (4, 3), np.float32), F), M)"),
    ("SurfaceBinding.deform", "C.SurfaceBinding.bind(M, M).deform(bad(x, (4, 3), np.float32))"),
    ("fit_sphere", "C.fit_sphere(bad(x, (5, 3)))"),
    (
        "sample_capsules",
        "C.sample_capsules(bad(x, (1, 3)), bad(x, (1, 3)), bad(x, (1, 2)), [0, 0, 0], 0.1, [4, 4, 4])",
    ),
    ("polygonise", "C.polygonise(bad(x, (3, 3, 3), np.float32), [0, 0, 0], 0.1)"),
    ("render vertices", "C.render(M, 16, 16, vertices=bad(x, (4, 3), np.float32))"),
    ("fit_camera", "C.fit_camera(bad(x, (3,)), bad(x, (3,)), 16, 16)"),
    (
        "stripes_to_world",
        "C.stripes_to_world(bad(x, (1, 3)), bad(x, (1, 4)), np.array([0, 2], np.uint32), bad(x, (2, 3), np.float32))",
    ),
    ("Skeleton offsets", "la.Skeleton(['a', 'b'], [-1, 0], bad(x, (2, 3)))"),
    ("Pose", "SK.fk(la.Pose(bad(x, (3, 4)), bad(x, (3,))))"),
    ("euler_to_quat", "C.euler_to_quat(bad(x, (2, 3)), 'ZYX')"),
    ("quat_to_euler", "C.quat_to_euler(bad(x, (2, 4)), 'ZYX')"),
    ("two_bone_ik", "C.two_bone_ik(SK, REST, 2, bad(x, (3,)))"),
    (
        "sample_rotation_track",
        "C.sample_rotation_track([0.0, 1.0], np.array([[0, 0, 0, 1.0]] * 2), list(bad(x, (2,))))",
    ),
    ("sample_vector_track", "C.sample_vector_track([0.0, 1.0], bad(x, (2, 3)), [0.5])"),
    ("joint_frames", "SK.joint_frames(bad(x, (3, 3)), bad(x, (3, 4)))"),
    (
        "SkeletonBinding.bind",
        "C.SkeletonBinding.bind(la.TriMesh(bad(x, (4, 3), np.float32), F), SK)",
    ),
    (
        "LinearBlendSkinning",
        "C.LinearBlendSkinning(M, SK, np.zeros((4, 1), np.uint32), bad(x, (4, 1)))",
    ),
    (
        "DualQuaternionSkinning",
        "C.DualQuaternionSkinning(M, SK, np.zeros((4, 1), np.uint32), bad(x, (4, 1)))",
    ),
    (
        "parse_ascii_numbers",
        "C.parse_ascii_numbers(b'1 2 nan\\n', {'nan': 10**6, 'inf': 2**63 - 1, 'huge': 3, 'empty': 0}[x])",
    ),
]

RUNNER = textwrap.dedent(
    """
    import sys, json
    results = []
    for name, expr in json.loads(sys.argv[1]):
        for x in ("nan", "inf", "huge", "empty"):
            try:
                eval(expr)
                results.append((name, x, "ok"))
            except Exception as e:  # ordinary errors are fine
                results.append((name, x, type(e).__name__))
            except BaseException as e:  # PanicException and friends
                results.append((name, x, "PANIC " + type(e).__name__ + ": " + str(e)[:200]))
    print(json.dumps(results))
    """
)

ALLOWED = {
    "ok",
    "InvalidInputError",
    "FormatError",
    "LayeranimError",
    "ValueError",
    "TypeError",
    "IndexError",
    "OverflowError",
}


def test_bindings_survive_hostile_values() -> None:
    import json

    r = subprocess.run(
        [sys.executable, "-c", SETUP + RUNNER, json.dumps(CALLS)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    results = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(results) == 4 * len(CALLS)
    wrong = [res for res in results if res[2] not in ALLOWED]
    assert not wrong, wrong
    # NaN must never be accepted where it cannot be meant
    nan_ok = {name for name, x, out in results if x == "nan" and out == "ok"}
    must_refuse = {
        "TriMesh vertices",
        "AabbTree.closest_points",
        "AabbTree.ray_cast",
        "Skeleton offsets",
        "sample_rotation_track",
        "sample_vector_track",
        "SurfaceBinding.deform",
    }
    assert not (nan_ok & must_refuse), nan_ok & must_refuse


@pytest.mark.parametrize("n", [0])
def test_empty_mesh_tree(n: int) -> None:
    import numpy as np

    import layeranim_rs as la

    tree = la.AabbTree(la.TriMesh(np.zeros((n, 3), np.float32), np.zeros((0, 3), np.uint32)))
    with pytest.raises(la.LayeranimError, match="empty"):
        tree.closest_points(np.zeros((1, 3)))
