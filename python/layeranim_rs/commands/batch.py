"""``layeranim batch``: a jobs file of builds and animations, run on Dask."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser(
        "batch",
        help="build many scans and export bundles × clips on a Dask cluster (or locally)",
        description=(
            "Run a jobs file (TOML: [[build]] tables turn scans into layered models, "
            "[[animate]] tables export bundles × clips) as a Dask task graph: each build "
            "before the animations that need it, each task the same code as 'layeranim "
            "build' / 'layeranim animate'. Without --scheduler an embedded LocalCluster of "
            "--workers processes runs. OUT/batch.json records every task's inputs, outputs, "
            "SHA-256 hashes, status and error; a re-run skips what is done and unchanged."
        ),
        epilog=(
            "jobs file:\n"
            "  [[build]]\n"
            '  name = "subject-a"\n'
            '  scan = "scans/a.ply"        # a mesh, .conf, recording or patch folder\n'
            "  voxel_size = 0.002          # when the scan must be fused first\n"
            '  library = "biped"           # or skeleton = "...", control = "..."\n\n'
            "  [[animate]]\n"
            '  bundles = ["subject-a", "models/*.lam"]\n'
            '  motions = ["clips/**/*.bvh"]\n'
            '  formats = ["pc2", "glb"]     # pc2, glb, usd, obj\n'
            '  scale = "cmu"               # clip units; fps = 30 resamples\n\n'
            "Paths are relative to the jobs file. Bundles travel by path: the workers must "
            "see OUT and the inputs. Install with: pip install 'layeranim[batch]'.\n"
            "exit status: 0 when every task succeeded, 1 otherwise, 130 on Ctrl-C "
            "(a re-run resumes)."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("jobs", metavar="JOBS.toml", help="the jobs file")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output folder")
    p.add_argument("--workers", type=int, metavar="N", help="local worker processes (cores)")
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (tcp://host:8786)"
    )
    p.add_argument("--force", action="store_true", help="redo tasks that are up to date")
    p.add_argument("--retries", type=int, default=2, metavar="N", help="retries per task (2)")
    p.add_argument("--dry-run", action="store_true", help="list the tasks and what would run")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from layeranim_rs import batch

    if args.workers is not None and args.workers < 1:
        raise ValueError("--workers must be ≥ 1")
    if args.retries < 0:
        raise ValueError("--retries must be ≥ 0")
    try:
        import distributed
    except ImportError:
        raise ValueError(
            "batch runs on Dask: pip install 'layeranim[batch]' (dask[distributed])"
        ) from None
    if args.dry_run:
        rows = batch.run(args.jobs, args.output, force=args.force, dry_run=True)
        for r in rows:
            print(f"{r['status']:<11s} {r['key']}")
        print(f"{sum(r['status'] == 'to run' for r in rows)} of {len(rows)} tasks to run")
        return 0
    client = distributed.Client(args.scheduler) if args.scheduler else None
    try:
        rows = batch.run(
            args.jobs, args.output, client, workers=args.workers, force=args.force,
            retries=args.retries,
        )  # fmt: skip
    finally:
        if client is not None:
            client.close()
    counts = {
        s: sum(r["status"] == s for r in rows) for s in ("done", "skipped", "failed", "blocked")
    }
    for r in rows:
        if r["status"] in ("failed", "blocked"):
            print(f"{r['status']}: {r['key']}: {r['error']}")
    if counts["done"] == 0 and counts["failed"] == counts["blocked"] == 0:
        print(f"nothing to do: all {len(rows)} tasks are up to date (--force redoes them)")
    else:
        print(
            f"{counts['done']} done, {counts['skipped']} up to date, {counts['failed']} failed, "
            f"{counts['blocked']} not run (a build they need failed) → {args.output}/batch.json"
        )
    return 0 if counts["failed"] == counts["blocked"] == 0 else 1
