"""Batch on Dask (batch.py, ``layeranim batch``): a LocalCluster builds two subjects
and animates them with three clips; the outputs equal the one-by-one CLI's byte for
byte; a re-run does nothing; a corrupt clip fails only its own tasks; a worker killed
mid-run leaves every output valid and recorded."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import layeranim_rs as la
from layeranim_rs import batch
from layeranim_rs.cli import main as cli

distributed = pytest.importorskip("distributed")

WALK = Path(la.__file__).parent / "data" / "cmu_02_01_walk.bvh"


def _clip(src: Path, dst: Path, frames: int) -> Path:
    """The first ``frames`` frames of a BVH clip (a short clip for a quick test)."""
    text = src.read_text().splitlines()
    at = next(i for i, line in enumerate(text) if line.startswith("Frames:"))
    head = [*text[:at], f"Frames: {frames}", text[at + 1]]
    dst.write_text("\n".join(head + text[at + 2 : at + 2 + frames]) + "\n")
    return dst


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    """Two scans (the demo subject decimated, and a copy turned and scaled: another
    subject) and three clips, with a jobs file."""
    from layeranim_rs.pipeline.library import demo_subject

    d = tmp_path_factory.mktemp("batch")
    subject, _ = demo_subject()
    a = la.decimate(subject, target_faces=4000)
    la.save_mesh(a, d / "a.ply")
    v = a.vertices.astype(np.float64) * 0.92
    la.save_mesh(la.TriMesh(v.astype(np.float32), a.faces), d / "b.ply")
    clips = d / "clips"
    clips.mkdir()
    for i, n in enumerate((40, 55, 30)):
        _clip(WALK, clips / f"walk{i}.bvh", n)
    (d / "jobs.toml").write_text(
        "[[build]]\nname = 'a'\nscan = 'a.ply'\nlibrary = 'biped'\ncontrol_faces = 600\n\n"
        "[[build]]\nname = 'b'\nscan = 'b.ply'\nlibrary = 'biped'\ncontrol_faces = 600\n\n"
        "[[animate]]\nbundles = ['a', 'b']\nmotions = ['clips/*.bvh']\n"
        "formats = ['pc2', 'glb']\nscale = 'cmu'\n"
    )
    return d


@pytest.fixture(scope="module")
def cluster():
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as c,
        distributed.Client(c) as client,
    ):
        yield client


def test_batch_equals_one_by_one_and_reruns_nothing(workspace, cluster, tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    out = tmp_path / "out"
    rows = batch.run(workspace / "jobs.toml", out, cluster, progress=False, log=lambda s: None)
    assert len(rows) == 2 + 2 * 3 * 2
    assert {r["status"] for r in rows} == {"done"}, rows
    # the same jobs one by one through the command line
    one = tmp_path / "one"
    one.mkdir()
    for name in ("a", "b"):
        assert cli(["build", str(workspace / f"{name}.ply"), "-o", str(one / f"{name}.lam"),
                    "--library", "biped", "--control-faces", "600"]) == 0  # fmt: skip
        assert (one / f"{name}.lam").read_bytes() == (out / "models" / f"{name}.lam").read_bytes()
        for clip in sorted((workspace / "clips").glob("*.bvh")):
            for fmt, suffix in (("pc2", ".pc2"), ("glb", ".glb")):
                target = one / name / (clip.stem + suffix)
                target.parent.mkdir(parents=True, exist_ok=True)
                # the batch animated its own bundle; the CLI animates the batch's too
                bundle = out / "models" / f"{name}.lam"
                assert cli(["animate", str(bundle), str(clip), "-o", str(target),
                            "--format", fmt, "--scale", "cmu"]) == 0  # fmt: skip
                mine = out / "animations" / name / (clip.stem + suffix)
                assert target.read_bytes() == mine.read_bytes(), mine
                if fmt == "pc2":
                    assert (
                        target.with_suffix(".obj").read_bytes()
                        == mine.with_suffix(".obj").read_bytes()
                    )
    manifest = json.loads((out / "batch.json").read_text())
    assert all(r["status"] == "done" for r in manifest["tasks"].values())
    assert manifest["expansion"]["animate/a/walk0.pc2"]["inputs"][1].endswith("walk0.bvh")
    # a re-run does nothing, and says so
    again = batch.run(workspace / "jobs.toml", out, cluster, progress=False, log=lambda s: None)
    assert {r["status"] for r in again} == {"skipped"}
    dry = batch.run(workspace / "jobs.toml", out, dry_run=True)
    assert {r["status"] for r in dry} == {"up to date"}
    # an input changed: its animations run again, nothing else
    clip0 = workspace / "clips" / "walk0.bvh"
    saved = clip0.read_bytes()
    try:
        _clip(WALK, clip0, 41)
        rows = batch.run(workspace / "jobs.toml", out, cluster, progress=False, log=lambda s: None)
        redone = sorted(r["key"] for r in rows if r["status"] == "done")
        assert redone == [f"animate/{b}/walk0.{f}" for b in "ab" for f in ("glb", "pc2")]
    finally:
        clip0.write_bytes(saved)


def test_a_corrupt_clip_fails_only_its_tasks(workspace, cluster, tmp_path):
    bad = tmp_path / "jobs"
    shutil.copytree(workspace, bad)
    (bad / "clips" / "walk1.bvh").write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    out = tmp_path / "out"
    rows = batch.run(bad / "jobs.toml", out, cluster, retries=0, progress=False, log=lambda s: None)
    failed = sorted(r["key"] for r in rows if r["status"] == "failed")
    assert failed == sorted(f"animate/{b}/walk1.{f}" for b in "ab" for f in ("pc2", "glb"))
    assert all(r["status"] == "done" for r in rows if r["key"] not in failed)
    manifest = json.loads((out / "batch.json").read_text())
    assert "walk1.bvh" in manifest["tasks"]["animate/a/walk1.pc2"]["error"]
    assert not (out / "animations" / "a" / "walk1.pc2").exists()
    # the command line says so in its exit status
    r = subprocess.run(
        [sys.executable, "-m", "layeranim_rs", "batch", str(bad / "jobs.toml"), "-o", str(out),
         "--workers", "1", "--retries", "0"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert r.returncode == 1, r.stderr
    assert "failed: animate/a/walk1.pc2" in r.stdout and "Traceback" not in r.stderr


def test_bad_jobs_files_are_refused_with_their_place(tmp_path):
    jobs = tmp_path / "j.toml"
    for text, match in (
        ("[[build]]\nname = 'a'\n", "'scan' must be"),
        ("[[build]]\nname = 'a'\nscan = 'nope.ply'\n", "no such file"),
        ("[[animate]]\nbundles = []\nmotions = ['x']\nformats = ['pc2']\n", "'bundles'"),
        ("[[animate]]\nbundles = ['*.lam']\nmotions = ['x']\nformats = ['pc2']\n", "matches no"),
        ("[[render]]\n", "unknown tables"),
        ("[[build]\n", "j.toml"),
    ):
        jobs.write_text(text)
        with pytest.raises(batch.BatchError, match=match):
            batch.load_jobs(jobs, tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_worker_killed_mid_run(workspace, tmp_path):
    """A scheduler and two worker processes; one worker is killed while tasks run.
    The batch completes (Dask reschedules the lost tasks), every output is valid and
    recorded, and nothing half-written is left."""
    port = 8700 + os.getpid() % 200
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    sched = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", str(port), "--no-dashboard"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
    )  # fmt: skip
    workers = []
    try:
        addr = f"tcp://127.0.0.1:{port}"
        for _ in range(2):
            workers.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "distributed.cli.dask_worker",
                        addr,
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--nworkers",
                        "1",
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    env=env,
                    start_new_session=True,
                )
            )
        with distributed.Client(addr, timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
            out = tmp_path / "out"
            killer_done = []

            def kill_one() -> None:
                # mid-run: once the first task is recorded (the builds come first, so
                # most of the graph is still to run), whatever the machine's speed
                deadline = time.monotonic() + 300
                while not (out / "batch.json").exists() and time.monotonic() < deadline:
                    time.sleep(0.05)
                os.killpg(workers[0].pid, signal.SIGKILL)
                killer_done.append(True)

            import threading

            threading.Thread(target=kill_one, daemon=True).start()
            rows = batch.run(workspace / "jobs.toml", out, client, retries=3, progress=False,
                             log=lambda s: None)  # fmt: skip
        assert killer_done
        assert {r["status"] for r in rows} <= {"done"}, rows
        manifest = json.loads((out / "batch.json").read_text())
        assert len(manifest["tasks"]) == len(rows)
        for t in manifest["tasks"].values():
            for p, h in t["outputs"].items():
                assert batch._hash_path(Path(p)) == h
        leftovers = [p for p in out.rglob("*") if p.name.startswith(".") or p.suffix == ".tmp"]
        assert leftovers == []
        from layeranim_rs.io.pc2 import read_pc2

        for p in (out / "animations").rglob("*.pc2"):
            assert read_pc2(p).frames.shape[0] > 0
    finally:
        for w in workers:
            with_kill(w)
        with_kill(sched)


def with_kill(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.kill()
    p.wait(timeout=30)
