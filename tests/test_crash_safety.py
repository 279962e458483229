"""Crash safety of every multi-file writer (issue 20): with an old output set in
place, a full disk (injected ENOSPC at every size) or a kill -9 at random moments
leaves the old set intact or the new set complete, never a mix, and no temporaries
once the next run (``atomic.recover``) has passed."""

from __future__ import annotations

import errno
import os
import random
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from crash_writers import KINDS, grid_mesh, write
from layeranim_rs.io import atomic

HERE = Path(__file__).resolve().parent


def _scratch(rel: Path) -> bool:
    return any(part.endswith(".tmp") or part.startswith(".la-commit") for part in rel.parts)


def snapshot(folder: Path, temporaries: bool = True) -> dict[str, bytes]:
    """Every file below ``folder`` (relative name → bytes), without the writers'
    temporaries unless ``temporaries``."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and (temporaries or not _scratch(p.relative_to(folder)))
    }


def leftovers(folder: Path) -> list[str]:
    return sorted(
        str(p.relative_to(folder))
        for p in folder.rglob("*")
        if p.name.endswith(".tmp") or p.name.startswith(".la-commit")
    )


def stable(snap: dict[str, bytes]) -> dict[str, bytes]:
    """Recordings carry wall-clock event times in meta.json: compare the rest."""
    return {k: v for k, v in snap.items() if not k.endswith("meta.json")}


@pytest.fixture(scope="module")
def references(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, dict[str, bytes]]]:
    """The old and the new set of each writer, written undisturbed."""
    out: dict[str, dict[str, dict[str, bytes]]] = {}
    for kind in KINDS:
        out[kind] = {}
        for version in ("old", "new"):
            d = tmp_path_factory.mktemp(f"{kind}-{version}")
            write(kind, version, d)
            out[kind][version] = stable(snapshot(d))
            assert out[kind][version], kind
        assert out[kind]["old"] != out[kind]["new"]
    return out


def outcome(folder: Path, ref: dict[str, dict[str, bytes]], temporaries: bool = True) -> str:
    now = stable(snapshot(folder, temporaries))
    for version in ("old", "new"):
        if now == ref[version]:
            return version
    return "mixed"


class FullDisk:
    """A file object that takes ``budget`` bytes in all, then fails with ENOSPC (the
    budget is shared by every temporary the run opens, as a disk's free space is)."""

    def __init__(self, f: Any, left: list[int]) -> None:
        self._f, self._left = f, left

    def write(self, data: Any) -> int:
        n = len(memoryview(data).cast("B"))
        if n > self._left[0]:
            raise OSError(errno.ENOSPC, "No space left on device (injected)")
        self._left[0] -= n
        return int(self._f.write(data))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._f, name)

    def __enter__(self) -> FullDisk:
        return self

    def __exit__(self, *exc: object) -> None:
        self._f.close()


@pytest.mark.parametrize("kind", KINDS)
def test_full_disk_keeps_the_old_set(
    kind: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    references: dict[str, dict[str, dict[str, bytes]]],
) -> None:
    ref = references[kind]
    real_open, real_live = atomic._open_temp, atomic.open_live
    total = sum(len(v) for v in ref["new"].values())
    # the disk fills after 0 bytes, a few, and at spread points up to the whole set
    budgets = sorted({0, 1, 33, *np.linspace(0, total + 4096, 9).astype(int).tolist()})
    succeeded = False
    for budget in budgets:
        d = tmp_path / f"b{budget}"
        d.mkdir()
        write(kind, "old", d)
        left = [budget]

        def full(target: Path, left: list[int] = left) -> tuple[Any, Path]:
            f, tmp = real_open(target)
            return FullDisk(f, left), tmp

        def live(path: Path, left: list[int] = left) -> Any:
            return FullDisk(real_live(path), left)

        monkeypatch.setattr(atomic, "_open_temp", full)
        monkeypatch.setattr(atomic, "open_live", live)
        try:
            write(kind, "new", d)
        except OSError as e:
            assert e.errno == errno.ENOSPC, e
            assert outcome(d, ref) == "old", f"budget {budget}: old set damaged"
        else:
            succeeded = True
            assert outcome(d, ref) == "new", f"budget {budget}"
        finally:
            monkeypatch.setattr(atomic, "_open_temp", real_open)
            monkeypatch.setattr(atomic, "open_live", real_live)
        assert leftovers(d) == [], f"budget {budget}"
    assert succeeded, "the largest budget should have been enough"


def _run_child(kind: str, folder: Path, delay: float) -> str:
    child = subprocess.Popen(
        [sys.executable, str(HERE / "crash_writers.py"), kind, "new", str(folder)],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert child.stdout is not None
    assert child.stdout.readline().strip() == "ready"
    time.sleep(delay)
    child.send_signal(signal.SIGKILL)
    child.wait()
    rest = child.stdout.read()
    child.stdout.close()
    return "done" if "done" in rest else "killed"


def _time_child(kind: str, folder: Path) -> float:
    child = subprocess.Popen(
        [sys.executable, str(HERE / "crash_writers.py"), kind, "new", str(folder)],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert child.stdout is not None
    assert child.stdout.readline().strip() == "ready"
    t0 = time.perf_counter()
    assert child.stdout.readline().strip() == "done"
    span = time.perf_counter() - t0
    child.stdout.close()
    assert child.wait() == 0
    return span


@pytest.mark.parametrize("kind", KINDS)
def test_kill_at_random_points(
    kind: str, tmp_path: Path, references: dict[str, dict[str, dict[str, bytes]]]
) -> None:
    ref = references[kind]
    # how long an undisturbed run takes after "ready"
    probe = tmp_path / "probe"
    probe.mkdir()
    span = max(_time_child(kind, probe), 0.05)
    rng = random.Random(20 + KINDS.index(kind))
    seen = set()
    for k in range(5):
        d = tmp_path / f"k{k}"
        d.mkdir()
        write(kind, "old", d)
        delay = rng.uniform(0.0, 1.2 * span)
        status = _run_child(kind, d, delay)
        before = outcome(d, ref, temporaries=False)
        # a kill during the final renames leaves the commit journal: the next run
        # (here: recover, which every writer calls first) finishes them
        journal = [p for p in d.rglob(".la-commit*")]
        assert before != "mixed" or journal, f"kill after {delay:.3f} s: mixed set, no journal"
        atomic.recover(d)
        for sub in d.rglob("*"):
            if sub.is_dir():
                atomic.recover(sub)
        after = outcome(d, ref)
        assert after in ("old", "new"), f"kill after {delay:.3f} s ({status}): {after}"
        assert leftovers(d) == [], f"kill after {delay:.3f} s"
        seen.add(after)
    assert seen, kind


def test_stale_temporaries_of_a_dead_run_are_removed(tmp_path: Path) -> None:
    target = tmp_path / "a.obj"
    # a temporary named by a process that no longer exists
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    pid = int(dead.stdout)
    stale = tmp_path / f".a.obj.la{pid}-0123abcd.tmp"
    stale.write_bytes(b"x" * 1000)
    mine = tmp_path / f".a.obj.la{os.getpid()}-0123abcd.tmp"  # a live writer's
    mine.write_bytes(b"y")
    other = tmp_path / f".b.obj.la{pid}-0123abcd.tmp"  # another target's
    other.write_bytes(b"z")
    atomic.write_bytes(target, b"new")
    assert target.read_bytes() == b"new"
    assert not stale.exists() and mine.exists() and other.exists()
    atomic.recover(tmp_path)
    assert not other.exists() and mine.exists()
    mine.unlink()


def test_files_get_the_umask_mode(tmp_path: Path) -> None:
    from layeranim_rs.io.pc2 import write_pc2

    old = os.umask(0o022)
    try:
        atomic.write_bytes(tmp_path / "x.bin", b"1")
        write_pc2(tmp_path / "x.pc2", np.zeros((2, 3, 3), np.float32))
        write("pc2", "old", tmp_path)
        for name in ("x.bin", "x.pc2", "a.pc2", "a.obj", "a.mtl"):
            mode = stat.S_IMODE((tmp_path / name).stat().st_mode)
            assert mode == 0o644, (name, oct(mode))
    finally:
        os.umask(old)


def test_failure_removes_only_what_this_run_made(tmp_path: Path) -> None:
    from layeranim_rs.io.obj_sequence import export_obj_sequence

    mesh = grid_mesh(5)
    (tmp_path / "keep.txt").write_text("mine")
    (tmp_path / "frame.mtl").write_text("old material")

    def frames_then_fail() -> Any:
        yield mesh.vertices
        raise RuntimeError("source failed")

    with pytest.raises(RuntimeError):
        export_obj_sequence(tmp_path, mesh, frames_then_fail(), progress=False)
    assert snapshot(tmp_path) == {"keep.txt": b"mine", "frame.mtl": b"old material"}


def test_a_shorter_sequence_replaces_a_longer_one(tmp_path: Path) -> None:
    write("objseq", "old", tmp_path)
    assert len(list((tmp_path / "seq").glob("frame_*.obj"))) == 6
    write("objseq", "new", tmp_path)
    assert sorted(p.name for p in (tmp_path / "seq").glob("frame_*.obj")) == [
        f"frame_{k:04d}.obj" for k in range(1, 5)
    ]
