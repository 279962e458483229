"""One writer discipline for every output: temporaries beside the target, moved into
place only when the whole output (one file or a set of files) is complete.

Single files
    :func:`atomic_open` / :func:`write_bytes` write ``.NAME.la<pid>-<rand>.tmp`` in
    the target's folder, flush and fsync it, then ``os.replace`` it over ``NAME``. A
    reader sees the old file or the new one, never half of one.

Sets of files (PC2 + rest OBJ, OBJ sequences, demo folders, recordings)
    Inside ``with file_set():`` every :func:`atomic_open` (and every writer built on
    it, so nested writers join the outer set) only *stages* its finished temporary.
    When the block ends without error, all parts are complete on disk; only then is a
    commit journal written (``.la-commit.<pid>-<rand>.json``, itself atomic) and the
    temporaries renamed over their targets, the journal removed last. On an exception
    every temporary this run made is removed and no old file has been touched.

    A kill during the renames leaves the journal: the next run that writes into that
    folder (or :func:`recover`) finishes the renames, so the folder ends with the new
    set complete, never a mix. A kill at any earlier moment leaves the old set intact.

Stale temporaries
    Temporaries carry the pid of the run that made them. The next write to the same
    target removes those whose process is gone (a killed run), so a killed export of a
    100 MB cache does not leave 100 MB behind for ever.

Permissions
    Files are created ``0666`` minus the umask (``0644`` usually), as ``open()``
    would, not ``0600`` as :func:`tempfile.mkstemp` makes them.

Folders (a recording) are staged the same way by :func:`atomic_folder`.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import os
import re
import secrets
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import BinaryIO

__all__ = [
    "FileSet",
    "atomic_folder",
    "atomic_open",
    "file_set",
    "open_live",
    "recover",
    "staged_path",
    "write_bytes",
    "write_bytes_now",
]

_TMP_RE = re.compile(r"^\.(?P<name>.+)\.la(?P<pid>\d+)-[0-9a-f]{8}\.tmp$")
_JOURNAL_RE = re.compile(r"^\.la-commit\.(?P<pid>\d+)-[0-9a-f]{8}\.json$")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    except OverflowError:
        return False
    return True


def _folder(target: Path) -> Path:
    return target.parent if str(target.parent) else Path(".")


def _fsync_dir(folder: Path) -> None:
    # a rename is durable only once its folder is synced; not every system allows it
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            p.unlink()


def _roll_forward(journal: Path) -> None:
    """Finish the renames a killed commit listed in ``journal``, then drop it."""
    try:
        plan = json.loads(journal.read_text())
        moves = [(Path(a), Path(b)) for a, b in plan["moves"]]
        removes = [Path(r) for r in plan.get("remove", [])]
    except (OSError, ValueError, KeyError, TypeError):
        _remove(journal)  # not ours or torn (it is written atomically, so: not ours)
        return
    for tmp, target in moves:
        if tmp.exists():
            if tmp.is_dir() and target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(tmp, target)
    for r in removes:
        _remove(r)
    _fsync_dir(journal.parent)
    _remove(journal)


def recover(folder: str | os.PathLike[str], name: str | None = None) -> list[Path]:
    """Clean up after killed runs in ``folder``: finish interrupted commits (journals
    of dead processes) and remove temporaries of dead processes (only those for
    ``name`` when given). Returns what was removed or completed. Every writer calls
    this for its target's folder before it starts."""
    out: list[Path] = []
    d = Path(folder)
    try:
        entries = list(os.scandir(d))
    except OSError:
        return out
    for e in entries:
        m = _JOURNAL_RE.match(e.name)
        if m and not _alive(int(m.group("pid"))):
            _roll_forward(Path(e.path))
            out.append(Path(e.path))
    for e in entries:
        m = _TMP_RE.match(e.name)
        if m is None or (name is not None and m.group("name") != name):
            continue
        if not _alive(int(m.group("pid"))) and os.path.lexists(e.path):
            _remove(Path(e.path))
            out.append(Path(e.path))
    return out


def _temp_name(target: Path) -> Path:
    return _folder(target) / f".{target.name}.la{os.getpid()}-{secrets.token_hex(4)}.tmp"


def _open_temp(target: Path) -> tuple[BinaryIO, Path]:
    """Create and open the temporary for ``target`` (tests replace this to inject a
    full disk)."""
    tmp = _temp_name(target)
    # O_EXCL: never follow or reuse an existing name; 0o666 & ~umask like open()
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666)
    return os.fdopen(fd, "wb"), tmp


def open_live(path: Path) -> BinaryIO:
    """Open a live log (a recording's ``stream.bin``) for writing in place: a
    recording in progress keeps what it has on a crash, so it is not staged. Its
    folder is the staged part (see :func:`atomic_folder`). Tests replace this to
    inject a full disk."""
    return open(path, "wb")


class FileSet:
    """The outputs of one run, staged until all are complete (see the module doc)."""

    def __init__(self) -> None:
        self.moves: list[tuple[Path, Path]] = []  # (temporary, target)
        self.removes: list[Path] = []
        self.made_folders: list[Path] = []

    def stage(self, tmp: Path, target: Path) -> None:
        # a target written twice in one set: the later version wins
        for i, (old_tmp, t) in enumerate(self.moves):
            if t == target:
                _remove(old_tmp)
                self.moves[i] = (tmp, target)
                return
        self.moves.append((tmp, target))

    def remove_on_commit(self, paths: Iterable[Path]) -> None:
        """Old files that the new set replaces without overwriting (a longer old OBJ
        sequence's extra frames): removed after the new set is in place."""
        self.removes.extend(Path(p) for p in paths)

    def made_folder(self, folder: Path) -> None:
        """``folder`` was created by this run: removed on failure when empty."""
        self.made_folders.append(folder)

    def staged(self, target: Path) -> Path | None:
        for tmp, t in self.moves:
            if t == target:
                return tmp
        return None

    def commit(self) -> None:
        staged = {t for _, t in self.moves}
        removes = [r for r in self.removes if r not in staged]
        if len(self.moves) == 1 and not removes and not self.moves[0][0].is_dir():
            tmp, target = self.moves[0]
            _replace(tmp, target)
            _fsync_dir(_folder(target))
        elif self.moves or removes:
            anchor = _folder(self.moves[0][1]) if self.moves else _folder(removes[0])
            journal = anchor / f".la-commit.{os.getpid()}-{secrets.token_hex(4)}.json"
            plan = {
                "moves": [[str(a.absolute()), str(b.absolute())] for a, b in self.moves],
                "remove": [str(r.absolute()) for r in removes],
            }
            write_bytes_now(journal, json.dumps(plan).encode())
            for tmp, target in self.moves:
                _replace(tmp, target)
            for r in removes:
                _remove(r)
            for folder in {_folder(t) for _, t in self.moves}:
                _fsync_dir(folder)
            _remove(journal)
        self.moves, self.removes = [], []

    def abort(self) -> None:
        for tmp, _ in self.moves:
            _remove(tmp)
        self.moves, self.removes = [], []
        for f in reversed(self.made_folders):
            with contextlib.suppress(OSError):
                f.rmdir()


def _replace(tmp: Path, target: Path) -> None:
    if tmp.is_dir() and target.is_dir() and not target.is_symlink():
        # a folder cannot be renamed over a non-empty one: move the old aside first,
        # drop it after (a kill in between is finished by the journal's roll-forward)
        old = _temp_name(target)
        os.replace(target, old)
        os.replace(tmp, target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, target)


_current: contextvars.ContextVar[FileSet | None] = contextvars.ContextVar(
    "layeranim_file_set", default=None
)


@contextlib.contextmanager
def file_set() -> Iterator[FileSet]:
    """Group every write inside the block into one all-or-nothing output. Nested
    blocks join the outermost one."""
    outer = _current.get()
    if outer is not None:
        yield outer
        return
    fs = FileSet()
    token = _current.set(fs)
    try:
        yield fs
    except BaseException:
        _current.reset(token)
        fs.abort()
        raise
    _current.reset(token)
    try:
        fs.commit()
    except BaseException:
        fs.abort()
        raise


def current_set() -> FileSet | None:
    return _current.get()


def staged_path(path: str | os.PathLike[str]) -> Path:
    """Where ``path``'s new content is right now: its staged temporary inside an open
    :func:`file_set`, else ``path`` itself (for reading back an output before the set
    commits)."""
    fs = _current.get()
    p = Path(path)
    if fs is not None:
        tmp = fs.staged(p)
        if tmp is not None:
            return tmp
    return p


def _place(tmp: Path, target: Path) -> None:
    fs = _current.get()
    if fs is not None:
        fs.stage(tmp, target)
    else:
        os.replace(tmp, target)
        _fsync_dir(_folder(target))


def write_bytes_now(target: Path, data: bytes) -> None:
    """Write ``data`` to ``target`` atomically at once, even inside a file set (a
    live log's own state file, the commit journal)."""
    f, tmp = _open_temp(target)
    try:
        with f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        _remove(tmp)
        raise


def begin(target: Path) -> tuple[BinaryIO, Path]:
    """Start writing ``target``: clean after killed runs, open its temporary."""
    folder = _folder(target)
    if not folder.is_dir():
        raise FileNotFoundError(f"{target}: folder {folder} does not exist")
    recover(folder, target.name)
    return _open_temp(target)


def finish(f: BinaryIO, tmp: Path, target: Path) -> None:
    """Flush, sync and close ``f``, then move (or stage) ``tmp`` to ``target``."""
    try:
        f.flush()
        os.fsync(f.fileno())
        f.close()
        _place(tmp, target)
    except BaseException:
        f.close()
        _remove(tmp)
        raise


def discard(f: BinaryIO, tmp: Path) -> None:
    f.close()
    _remove(tmp)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """Open ``path`` for binary writing; the file appears only if the block succeeds
    (and, inside :func:`file_set`, only when the whole set does).

    On any exception the temporary file is removed and ``path`` is untouched.
    """
    target = Path(path)
    f, tmp = begin(target)
    try:
        yield f
    except BaseException:
        discard(f, tmp)
        raise
    finish(f, tmp, target)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path) as f:
        f.write(data)


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Build a folder output (a recording) in a temporary folder beside ``path``;
    it replaces ``path`` only when the block succeeds (inside :func:`file_set`: when
    the whole set does)."""
    target = Path(path)
    parent = _folder(target)
    if not parent.is_dir():
        raise FileNotFoundError(f"{target}: folder {parent} does not exist")
    recover(parent, target.name)
    tmp = _temp_name(target)
    tmp.mkdir()
    try:
        yield tmp
    except BaseException:
        _remove(tmp)
        raise
    try:
        _fsync_dir(tmp)
        fs = _current.get()
        if fs is not None:
            fs.stage(tmp, target)
        else:
            # a folder replaces an old one in two renames: always journaled
            own = FileSet()
            own.stage(tmp, target)
            own.commit()
    except BaseException:
        _remove(tmp)
        raise
