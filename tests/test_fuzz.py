"""A seeded mutation fuzz of every reader and the CLI (issue 20).

Small real files from ../shared/data (when present) and files generated here are
mutated (truncations, byte flips, inserted bytes, lying numbers, NaN/inf, huge and
negative counts, deleted and repeated lines, deep nesting) and fed to the readers in
a subprocess under RLIMIT_AS. Each input must end in the package's error or a valid
result: no other exception type, no signal, no allocation past the limit, no hang.
Bounded to well under a minute on an idle machine (``FUZZ_CASES`` sets the count).
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import layeranim_rs as la
from conftest import shared_data_dir

HERE = Path(__file__).resolve().parent
PER_SEED = int(os.environ.get("FUZZ_CASES", "14"))
LIMIT = 3 << 30  # RLIMIT_AS of the worker: numpy, the core and rayon's threads fit
HOSTILE_NUMBERS = [
    b"1e400",
    b"-1",
    b"99999999999",
    b"nan",
    b"inf",
    b"-2147483649",
    b"4294967296",
    b"1" * 400,
    b"0",
    b"1e-320",
]


def _generated(folder: Path) -> list[tuple[str, Path]]:
    from layeranim_rs.io import keyframes, pc2, skeleton_json
    from layeranim_rs.motion import load_motion
    from layeranim_rs.pipeline.bundle import Bundle, save_bundle
    from layeranim_rs.pipeline.demo import WALK, bundled
    from layeranim_rs.sensor.protocol import Frame, encode_many

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]], np.float32)
    f = np.array([[0, 1, 2], [1, 3, 2]], np.uint32)
    mesh = la.TriMesh(v, f, uvs=v[:, :2].copy(), uv_faces=f)
    out: list[tuple[str, Path]] = []
    for name, opts in (
        ("a.ply", {"encoding": "ascii"}),
        ("b.ply", {"encoding": "binary_little_endian"}),
        ("c.ply", {"encoding": "binary_big_endian"}),
        ("d.stl", {}),
        ("e.obj", {}),
    ):
        la.save_mesh(mesh, folder / name, **opts)
        out.append(("mesh", folder / name))
    # a small BVH: the bundled walk, cut to three frames
    text = bundled(WALK).read_text()
    head, _, body = text.partition("MOTION")
    rows = [r for r in body.splitlines() if r.strip()][3:6]
    small = head + "MOTION\nFrames: 3\nFrame Time: 0.0083333\n" + "\n".join(rows) + "\n"
    (folder / "w.bvh").write_text(small)
    out += [("motion", folder / "w.bvh"), ("skeleton", folder / "w.bvh")]
    motion = load_motion(folder / "w.bvh")
    skeleton_json.save(motion.skeleton, folder / "s.json")
    out += [("skeleton", folder / "s.json"), ("cli_skeleton", folder / "s.json")]
    keyframes.save(motion, folder / "k.json")
    out.append(("keyframes", folder / "k.json"))
    save_bundle(Bundle(highres=mesh, control=mesh), folder / "m.lam")
    out.append(("bundle", folder / "m.lam"))
    pc2.write_pc2(folder / "p.pc2", np.stack([v, v + 1]))
    out.append(("pc2", folder / "p.pc2"))
    fr = [
        Frame(
            seq=k,
            sweep=0,
            timestamp_us=1000 * k,
            position=np.zeros(3, np.float32),
            quaternion=np.array([0, 0, 0, 1], np.float32),
            points=np.arange(12, dtype=np.float32).reshape(4, 3),
            valid=np.array([True, False, True, True]),
        )
        for k in range(4)
    ]
    (folder / "s.bin").write_bytes(encode_many(fr))
    out += [("sensor", folder / "s.bin"), ("recording", folder / "s.bin")]
    (folder / "meta.json").write_text(json.dumps({"complete": True, "frames": 4}))
    out.append(("meta", folder / "meta.json"))
    out.append(("cli_info", folder / "b.ply"))
    return out


def _real(folder: Path) -> list[tuple[str, Path]]:
    d = shared_data_dir()
    picks = [
        ("mesh", "bunny_reference/bun_zipper_res4.ply"),
        ("mesh", "spot/spot_control_mesh.obj"),
        ("skeleton", "rigged_gltf/RiggedSimple/RiggedSimple.gltf"),
        ("gltf_mesh", "rigged_gltf/RiggedSimple/RiggedSimple.glb"),
        ("gltf_mesh", "rigged_gltf/SimpleSkin/SimpleSkin.gltf"),
        ("mhskel", "makehuman/default.mhskel"),
    ]
    out = []
    for reader, rel in picks:
        src = d / rel
        if not src.is_file() or src.stat().st_size > 400_000:
            continue
        dst = folder / src.name
        shutil.copy(src, dst)
        for side in src.parent.glob("*.bin"):  # external glTF buffers
            shutil.copy(side, folder / side.name)
        out.append((reader, dst))
    return out


def mutate(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rng.choice((1, 1, 2, 3))):
        op = rng.randrange(8)
        if not b:
            b = bytearray(b"\x00")
        if op == 0:  # truncate
            del b[rng.randrange(len(b)) :]
        elif op == 1:  # flip bytes
            for _ in range(rng.randint(1, 8)):
                b[rng.randrange(len(b))] = rng.randrange(256)
        elif op == 2:  # insert bytes
            at = rng.randrange(len(b) + 1)
            b[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
        elif op in (3, 4):  # a number becomes a hostile one
            nums = list(re.finditer(rb"-?\d+(\.\d+)?(e-?\d+)?", bytes(b)))
            if nums:
                m = rng.choice(nums)
                b[m.start() : m.end()] = rng.choice(HOSTILE_NUMBERS)
        elif op == 5:  # delete a line
            lines = bytes(b).split(b"\n")
            if len(lines) > 1:
                del lines[rng.randrange(len(lines))]
            b = bytearray(b"\n".join(lines))
        elif op == 6:  # repeat a line
            lines = bytes(b).split(b"\n")
            k = rng.randrange(len(lines))
            lines[k:k] = [lines[k]] * rng.randint(1, 50)
            b = bytearray(b"\n".join(lines))
        else:  # deep nesting where JSON is
            at = bytes(b).find(b"[")
            if at >= 0:
                b[at:at] = b"[" * rng.choice((100, 5000, 100_000))
    return bytes(b)


def test_fuzz_readers_and_cli(tmp_path: Path) -> None:
    seeds = _generated(tmp_path) + _real(tmp_path)
    rng = random.Random(int(os.environ.get("FUZZ_SEED", "20")))
    cases: list[tuple[str, str]] = []
    for reader, path in seeds:
        data = path.read_bytes()
        cases.append((reader, str(path)))  # the unmutated file reads
        for k in range(PER_SEED):
            m = tmp_path / f"{path.stem}.m{k}{path.suffix}"
            m.write_bytes(mutate(data, rng))
            cases.append((reader, str(m)))
    spec = tmp_path / "cases.json"
    spec.write_text(json.dumps(cases))
    proc = subprocess.Popen(
        [sys.executable, str(HERE / "fuzz_worker.py"), str(spec), str(LIMIT)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        out, err = proc.communicate(timeout=600)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    lines = out.splitlines()
    started = [int(ln.split()[1]) for ln in lines if ln.startswith("start ")]
    last = cases[started[-1]] if started else None
    assert proc.returncode == 0, f"worker died (code {proc.returncode}) on {last}: {err[-2000:]}"
    bad = [ln for ln in lines if ln.startswith("bad ")]
    report = [f"{cases[int(ln.split()[1])]}: {ln.split(None, 2)[2]}" for ln in bad]
    assert not report, "\n".join(report)
    oks = {int(ln.split()[1]) for ln in lines if ln.startswith("ok ")}
    # every unmutated seed reads cleanly (mutations may or may not)
    first_of_seed = [i for i, c in enumerate(cases) if ".m" not in Path(c[1]).name]
    unread = [cases[i] for i in first_of_seed if i not in oks and cases[i][0] != "cli_info"]
    assert not unread, unread
    assert len(started) == len(cases)


@pytest.mark.parametrize("reader", ["mesh"])
def test_fuzz_worker_reports_foreign_exceptions(tmp_path: Path, reader: str) -> None:
    # the harness itself: a directory given as a mesh is an OSError, a file of garbage
    # a FormatError; both are reported, not crashes
    (tmp_path / "x.ply").write_bytes(b"ply\n\xff")
    spec = tmp_path / "c.json"
    spec.write_text(json.dumps([[reader, str(tmp_path / "x.ply")]]))
    r = subprocess.run(
        [sys.executable, str(HERE / "fuzz_worker.py"), str(spec), str(LIMIT)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "err 0 FormatError" in r.stdout, r.stdout + r.stderr
