"""The ``layeranim`` command line: a thin layer over the package's functions.

Each sub-command lives in ``layeranim_rs.commands.<name>`` and provides
``register(subparsers)`` (its arguments and help) and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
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
    "skeleton",
    "motion",
    "bundle",
    "convert",
    "fuse",
    "decimate",
    "fill-holes",
    "map",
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
    except (LayeranimError, OSError, ValueError) as e:
        print(f"layeranim {args.command}: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
