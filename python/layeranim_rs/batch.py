"""Batch runs on Dask: scans rigged into layered models, bundles × clips exported.

A jobs file (TOML) names what to do; :func:`run` turns it into one Dask task per
build and one per (bundle, clip, format), with each animation depending on the build
that makes its bundle through Dask's own graph. Without a client an embedded
``LocalCluster`` runs (one process per core by default); with one (or ``--scheduler``)
the same graph runs on an existing cluster.

Each task runs the same code as the command line (``layeranim build`` /
``layeranim animate``), so a batch output equals the one-by-one output byte for byte
(bundles record their creation time: set ``SOURCE_DATE_EPOCH`` for identical bytes).
Bundles and clips travel to workers by path: the output folder and the inputs must be
on a file system the workers share (one machine, or a cluster's shared storage).

Nothing lost, nothing done twice: every output is written atomically; ``OUT/batch.json``
records per task its inputs and their SHA-256, its options, its outputs and their
SHA-256, its status and error; a re-run skips a task whose inputs, options and outputs
are unchanged (``force=True`` redoes everything); a failing task is retried, then
recorded with its error while the others go on.

Jobs file::

    [[build]]                 # a scan → a layered model
    name = "subject-a"
    scan = "scans/a.conf"     # a mesh, a .conf scan set, a recording or patch folder
    voxel_size = 0.002        # when the scan must be fused first
    library = "biped"         # or skeleton = "...", control = "..."

    [[animate]]               # bundles × clips → files
    bundles = ["subject-a", "models/*.lam"]   # build names or globs
    motions = ["clips/**/*.bvh"]
    formats = ["pc2", "glb"]                  # pc2, glb, usd, obj
    fps = 30                                  # optional: resample the clips
    scale = "cmu"                             # optional: clip units to metres

Paths are relative to the jobs file; globs expand when the batch starts and the
expansion is recorded in the manifest.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import io
import json
import logging
import os
import shutil
import sys
import time
import tomllib
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from layeranim_rs.io.atomic import write_bytes

__all__ = ["BatchError", "Task", "load_jobs", "run"]

MANIFEST = "batch.json"
#: the folder of per-task records the workers write (merged into the manifest)
TASK_RECORDS = "batch.tasks"
#: the options a [[build]] table may hold (→ ``layeranim build`` flags)
BUILD_KEYS = {
    "name": None,
    "scan": None,
    "voxel_size": "--voxel-size",
    "library": "--library",
    "skeleton": "--skeleton",
    "control": "--control",
    "texture": "--texture",
    "up": "--up",
    "control_faces": "--control-faces",
    "deformer": "--deformer",
}
ANIMATE_KEYS = {"bundles", "motions", "formats", "fps", "scale", "frames"}
FORMATS = {"pc2": ".pc2", "glb": ".glb", "usd": ".usdc", "obj": ""}
#: options naming files (relative to the jobs file, hashed as inputs)
_PATH_KEYS = {"scan", "skeleton", "control", "texture"}


class BatchError(ValueError):
    """A jobs file that cannot be run: the message names the file and the table."""


@dataclass
class Task:
    """One unit of work: ``kind`` build or animate, its key (unique, stable across
    runs), the command-line arguments it runs, the files it reads and writes, and
    the keys of the tasks it depends on."""

    key: str
    kind: str
    argv: list[str]
    inputs: list[str]
    outputs: list[str]
    depends: list[str] = field(default_factory=list)
    options: dict[str, Any] = field(default_factory=dict)
    #: environment the task runs with on its worker: the driver's SOURCE_DATE_EPOCH,
    #: so a reproducible batch stays reproducible on any worker
    env: dict[str, str] = field(default_factory=dict)
    #: where the worker records the task once done (``OUT/batch.tasks/…``): a task
    #: Dask runs again (its result was lost with a worker) finds it and does nothing
    record: str = ""


def _hash_path(p: Path) -> str:
    """SHA-256 of a file, or of a folder's files (relative names and bytes, sorted)."""
    h = hashlib.sha256()
    if p.is_dir():
        for f in sorted(q for q in p.rglob("*") if q.is_file()):
            h.update(str(f.relative_to(p)).encode() + b"\0")
            with f.open("rb") as fh:
                for chunk in iter(lambda fh=fh: fh.read(1 << 20), b""):
                    h.update(chunk)
        return h.hexdigest()
    with p.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _expand(base: Path, pattern: str, where: str) -> list[Path]:
    full = pattern if os.path.isabs(pattern) else str(base / pattern)
    if glob.has_magic(full):
        found = sorted(Path(p) for p in glob.glob(full, recursive=True))
        if not found:
            raise BatchError(f"{where}: {pattern!r} matches no file")
        return found
    p = Path(full)
    if not p.exists():
        raise BatchError(f"{where}: {pattern!r}: no such file ({p})")
    return [p]


def load_jobs(path: str | os.PathLike[str], out: str | os.PathLike[str]) -> list[Task]:
    """Read a jobs file and expand it into tasks writing under ``out``."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise BatchError(f"{path}: {e}") from None
    except UnicodeDecodeError as e:
        raise BatchError(f"{path}: not UTF-8 text (byte {e.start})") from None
    unknown = set(doc) - {"build", "animate"}
    if unknown:
        raise BatchError(f"{path}: unknown tables {sorted(unknown)}; known: [[build]], [[animate]]")
    base = path.parent
    out = Path(out)
    tasks: list[Task] = []
    built: dict[str, Task] = {}
    for i, b in enumerate(doc.get("build", [])):
        where = f"{path}: [[build]] #{i + 1}"
        if not isinstance(b, dict):
            raise BatchError(f"{where}: expected a table")
        bad = set(b) - set(BUILD_KEYS)
        if bad:
            raise BatchError(f"{where}: unknown keys {sorted(bad)}; known: {sorted(BUILD_KEYS)}")
        for k in ("name", "scan"):
            if not isinstance(b.get(k), str) or not b[k]:
                raise BatchError(f"{where}: '{k}' must be a non-empty string")
        name = b["name"]
        if name in built or "/" in name or name.startswith("."):
            raise BatchError(f"{where}: name {name!r} is repeated or not a plain file name")
        target = out / "models" / f"{name}.lam"
        argv = ["build"]
        inputs = []
        options: dict[str, Any] = {}
        for k, flag in BUILD_KEYS.items():
            if k not in b or k == "name":
                continue
            v = b[k]
            if k in _PATH_KEYS:
                (p,) = _expand(base, str(v), where)
                inputs.append(str(p))
                if k == "scan":
                    argv.insert(1, str(p))
                else:
                    argv += [flag, str(p)]
            else:
                if not isinstance(v, str | int | float) or isinstance(v, bool):
                    raise BatchError(f"{where}: '{k}' must be a string or number")
                options[k] = v
                argv += [flag, str(v)]
        argv += ["-o", str(target)]
        t = Task(f"build/{name}", "build", argv, inputs, [str(target)], options=options)
        built[name] = t
        tasks.append(t)
    seen: set[str] = set()
    for i, a in enumerate(doc.get("animate", [])):
        where = f"{path}: [[animate]] #{i + 1}"
        if not isinstance(a, dict):
            raise BatchError(f"{where}: expected a table")
        bad = set(a) - ANIMATE_KEYS
        if bad:
            raise BatchError(f"{where}: unknown keys {sorted(bad)}; known: {sorted(ANIMATE_KEYS)}")
        for k in ("bundles", "motions", "formats"):
            if (
                not isinstance(a.get(k), list)
                or not a[k]
                or not all(isinstance(x, str) for x in a[k])
            ):
                raise BatchError(f"{where}: '{k}' must be a non-empty list of strings")
        fmts = a["formats"]
        for f in fmts:
            if f not in FORMATS:
                raise BatchError(f"{where}: unknown format {f!r}; known: {sorted(FORMATS)}")
        bundles: list[tuple[str, str, str | None]] = []  # (stem, path, build key)
        for ref in a["bundles"]:
            if ref in built:
                bundles.append((ref, built[ref].outputs[0], built[ref].key))
            else:
                bundles += [(p.stem, str(p), None) for p in _expand(base, ref, where)]
        motions = [p for ref in a["motions"] for p in _expand(base, ref, where)]
        extra: list[str] = []
        options = {k: a[k] for k in ("fps", "scale", "frames") if k in a}
        for k, flag in (("fps", "--fps"), ("scale", "--scale"), ("frames", "--frames")):
            if k in a:
                extra += [flag, str(a[k])]
        for stem, bundle, dep in bundles:
            for m in motions:
                for f in fmts:
                    key = f"animate/{stem}/{m.stem}.{f}"
                    if key in seen:
                        raise BatchError(f"{where}: {key} is asked for twice")
                    seen.add(key)
                    target = out / "animations" / stem / (m.stem + FORMATS[f])
                    outputs = [str(target)]
                    if f == "pc2":
                        outputs.append(str(target.with_suffix(".obj")))
                    if f == "obj":
                        target = out / "animations" / stem / m.stem
                        outputs = [str(target)]
                    argv = ["animate", bundle, str(m), "-o", str(target), "--format", f, *extra]
                    tasks.append(
                        Task(
                            key,
                            "animate",
                            argv,
                            [bundle, str(m)],
                            outputs,
                            [dep] if dep else [],
                            dict(options, format=f),
                        )
                    )
    if not tasks:
        raise BatchError(f"{path}: no [[build]] or [[animate]] tables")
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    for t in tasks:
        if epoch is not None:
            t.env["SOURCE_DATE_EPOCH"] = epoch
        t.record = str(out / TASK_RECORDS / (t.key.replace("/", "__") + ".json"))
    return tasks


def _fingerprint(task: Task) -> dict[str, Any]:
    """What a task's result depends on: its arguments and the bytes of its inputs."""
    return {
        "argv": task.argv,
        "inputs": {p: _hash_path(Path(p)) for p in task.inputs if Path(p).exists()},
    }


def _outputs_hash(task: Task) -> dict[str, str] | None:
    hashes = {}
    for p in task.outputs:
        q = Path(p)
        if not q.exists():
            return None
        hashes[p] = _hash_path(q)
    return hashes


def _up_to_date(task: Task, record: dict[str, Any] | None) -> bool:
    if not record or record.get("status") != "done":
        return False
    if record.get("fingerprint") != _fingerprint(task):
        return False
    return record.get("outputs") == _outputs_hash(task)


def execute(
    task: Task, record: dict[str, Any] | None = None, force: bool = False
) -> dict[str, Any]:
    """Run one task here (a Dask worker calls this): the command line's own code, its
    output captured. Returns the task's manifest record; raises on failure."""
    if not force and _up_to_date(task, record):
        assert record is not None
        return dict(record, skipped=True)
    mine = Path(task.record) if task.record else None
    if mine is not None and mine.is_file():
        # done in this run already (Dask runs a task again when the worker holding its
        # result died): the outputs stand as recorded, so nothing is redone
        with contextlib.suppress(json.JSONDecodeError, UnicodeDecodeError, OSError):
            again = json.loads(mine.read_text())
            if again.get("fingerprint") == _fingerprint(task) and again.get(
                "outputs"
            ) == _outputs_hash(task):
                return again
    from layeranim_rs.cli import main

    for p in task.outputs:
        Path(p).parent.mkdir(parents=True, exist_ok=True)
    fingerprint = _fingerprint(task)
    buf = io.StringIO()
    t0 = time.perf_counter()
    saved = {k: os.environ.get(k) for k in task.env}
    os.environ.update(task.env)
    try:
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            code = main(task.argv)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    seconds = time.perf_counter() - t0
    if code != 0:
        last = [line for line in buf.getvalue().splitlines() if line.strip()]
        raise RuntimeError(last[-1] if last else f"exit status {code}")
    rec = {
        "kind": task.kind,
        "status": "done",
        "fingerprint": fingerprint,
        "outputs": _outputs_hash(task),
        "seconds": round(seconds, 3),
        "log": buf.getvalue().splitlines()[-3:],
    }
    if mine is not None:
        mine.parent.mkdir(parents=True, exist_ok=True)
        write_bytes(mine, json.dumps(rec, sort_keys=True).encode())
    return rec


def _sweep(out: Path, tasks: list[Task]) -> None:
    """After a run: the per-task records (merged into the manifest) and the
    temporaries of writes a killed worker left (``.NAME.*.tmp`` beside an output)."""
    shutil.rmtree(out / TASK_RECORDS, ignore_errors=True)
    for t in tasks:
        for p in map(Path, t.outputs):
            if p.parent.is_dir():
                for tmp in p.parent.glob(f".{glob.escape(p.name)}.*.tmp"):
                    tmp.unlink(missing_ok=True)


def _save_manifest(out: Path, manifest: dict[str, Any]) -> None:
    write_bytes(out / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True).encode())


def run(
    jobs: str | os.PathLike[str],
    out: str | os.PathLike[str],
    client: Any = None,
    *,
    workers: int | None = None,
    force: bool = False,
    retries: int = 2,
    dry_run: bool = False,
    progress: bool | None = None,
    log: Any = None,
) -> list[dict[str, Any]]:
    """Run a jobs file into ``out`` and return the results table (one row per task:
    key, kind, status ``done``/``skipped``/``failed``/``blocked``, seconds, error).
    ``client``: a ``distributed.Client``; None starts a ``LocalCluster`` of
    ``workers`` processes (default the core count)."""
    out = Path(out)
    tasks = load_jobs(jobs, out)
    say = log or (lambda s: print(s, file=sys.stderr))
    old: dict[str, Any] = {}
    if (out / MANIFEST).is_file():
        try:
            old = json.loads((out / MANIFEST).read_text()).get("tasks", {})
        except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
            say(f"{out / MANIFEST}: unreadable; every task runs again")
    if dry_run:
        rows = []
        for t in tasks:
            state = "up to date" if not force and _up_to_date(t, old.get(t.key)) else "to run"
            rows.append({"key": t.key, "kind": t.kind, "status": state, "argv": t.argv})
        return rows
    out.mkdir(parents=True, exist_ok=True)
    # the per-task records belong to one run: the manifest carries them over
    shutil.rmtree(out / TASK_RECORDS, ignore_errors=True)
    manifest: dict[str, Any] = {
        "jobs": str(Path(jobs).resolve()),
        "expansion": {t.key: {"inputs": t.inputs, "outputs": t.outputs} for t in tasks},
        "tasks": dict(old),
    }
    own = None
    if client is None:
        from distributed import Client, LocalCluster

        n = workers or os.cpu_count() or 1
        # task errors are recorded in the manifest and reported once each, so the
        # workers' own logging of them is silenced
        own = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=logging.CRITICAL,
        )
        client = Client(own)
        client.run(_quiet_workers)
    try:
        dash = getattr(client, "dashboard_link", None)
        if dash:
            say(f"dask dashboard: {dash}")
        return _run_graph(client, tasks, old, manifest, out, force, retries, progress, say)
    finally:
        _sweep(out, tasks)
        if own is not None:
            client.close()
            own.close()


def _run_graph(
    client: Any,
    tasks: list[Task],
    old: dict[str, Any],
    manifest: dict[str, Any],
    out: Path,
    force: bool,
    retries: int,
    progress: bool | None,
    say: Any,
) -> list[dict[str, Any]]:
    from distributed import as_completed
    from tqdm import tqdm

    futures: dict[str, Any] = {}
    by_future: dict[Any, Task] = {}
    for t in tasks:
        deps = [futures[d] for d in t.depends if d in futures]
        fut = client.submit(
            _execute_after, t, old.get(t.key), force, deps, key=f"{t.key}-{uuid.uuid4().hex}",
            retries=retries, pure=False,
        )  # fmt: skip
        futures[t.key] = fut
        by_future[fut] = t
    rows: dict[str, dict[str, Any]] = {}
    show = sys.stderr.isatty() if progress is None else progress
    bar = tqdm(total=len(tasks), disable=not show, unit="task", desc="batch")
    failed = 0
    try:
        for fut in as_completed(list(by_future)):
            t = by_future[fut]
            try:
                rec = fut.result()
                status = "skipped" if rec.pop("skipped", False) else "done"
                rec["status"] = "done"
                manifest["tasks"][t.key] = rec
                rows[t.key] = {"key": t.key, "kind": t.kind, "status": status,
                               "seconds": rec.get("seconds", 0.0), "error": None}  # fmt: skip
            except Exception as e:  # a task's failure is recorded, not raised
                failed += 1
                msg = str(e) or type(e).__name__
                # a task whose build failed did not run: Dask hands it the build's error
                blocked = any(
                    rows.get(d, {}).get("status") in ("failed", "blocked") for d in t.depends
                )
                if blocked:
                    msg = f"not run: {', '.join(t.depends)} failed"
                manifest["tasks"][t.key] = {"kind": t.kind, "status": "failed", "error": msg}
                rows[t.key] = {"key": t.key, "kind": t.kind,
                               "status": "blocked" if blocked else "failed",
                               "seconds": 0.0, "error": msg}  # fmt: skip
            _save_manifest(out, manifest)
            bar.update()
            bar.set_postfix(failed=failed, running=len(tasks) - len(rows))
    except KeyboardInterrupt:
        for fut in by_future:
            fut.cancel()
        _save_manifest(out, manifest)
        raise
    finally:
        bar.close()
    return [rows[t.key] for t in tasks]


def _quiet_workers() -> None:
    """On our own LocalCluster's workers: a task's error is recorded in the manifest
    and reported once by the driver, so the worker does not log it again."""
    logging.getLogger("distributed.worker").setLevel(logging.CRITICAL)


def _execute_after(task: Task, record: Any, force: bool, deps: list[Any]) -> dict[str, Any]:
    """:func:`execute` once the tasks it depends on are done (their results arrive as
    ``deps``; Dask runs this only after them)."""
    return execute(task, record, force)
