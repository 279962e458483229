"""The ``layeranim`` command line: a thin layer over the package's functions.

Each sub-command lives in ``layeranim_rs.commands.<name>`` and provides
``register(subparsers)`` (its arguments and help) and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from layeranim_rs import LayeranimError, __version__

# Sub-command modules, in the order `layeranim --help` lists them.
_COMMANDS = [
    "demo",
    "info",
    "render",
    "fit",
    "view",
    "scan",
    "calibrate",
    "build",
    "animate",
    "skin",
    "skeleton",
    "motion",
    "bundle",
    "convert",
    "fuse",
    "decimate",
    "fill-holes",
    "map",
    "batch",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="layeranim",
        description=(
            "Turn a 3D scan into an animatable layered model (skeleton, control model, "
            "high-res mesh) and animate it. Run 'layeranim COMMAND --help' for details."
        ),
    )
    parser.add_argument("--version", action="version", version=f"layeranim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMANDS:
        importlib.import_module(f"layeranim_rs.commands.{name.replace('-', '_')}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        code: int = args.run(args)
        return code
    except KeyboardInterrupt:
        print("layeranim: interrupted", file=sys.stderr)
        return 130
    except (LayeranimError, OSError, ValueError, ImportError, MemoryError) as e:
        # bad input, a missing file or optional dependency (usd-core), a full disk:
        # one line, never a traceback
        print(f"layeranim {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 1
    except Exception as e:
        # a bug, not bad input: still one line (and a distinct exit code); the
        # traceback only when asked for
        if os.environ.get("LAYERANIM_TRACEBACK"):
            raise
        print(
            f"layeranim {args.command}: internal error ({type(e).__name__}): {_one_line(e)}"
            " (set LAYERANIM_TRACEBACK=1 to see where)",
            file=sys.stderr,
        )
        return INTERNAL_ERROR


INTERNAL_ERROR = 70  # EX_SOFTWARE: an exception that is not the package's own


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    return text if len(text) <= 2000 else text[:2000] + " …"


if __name__ == "__main__":
    raise SystemExit(main())
