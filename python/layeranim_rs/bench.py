"""``python -m layeranim_rs.bench [NAME...]``: run benchmark modules, print Markdown.

Each benchmark is a module ``layeranim_rs.benchmarks.<name>`` with a ``main()`` that
prints a Markdown table (peers measured in the same run). Without names, all run.
Options after a single name go to that benchmark, e.g.
``python -m layeranim_rs.bench deform-quality --model demo --clip walk.bvh``.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from collections.abc import Sequence

import layeranim_rs.benchmarks as _benchmarks


def available() -> list[str]:
    """Names of the benchmark modules present."""
    return sorted(m.name for m in pkgutil.iter_modules(_benchmarks.__path__))


def main(argv: Sequence[str] | None = None) -> int:
    # `deform-quality` and `deform_quality` name the same module
    args = list(sys.argv[1:] if argv is None else argv)
    known = available()
    # `NAME ARGS...`: the arguments after the names (from the first one that names no
    # benchmark) go to that single benchmark's main()
    first = next(
        (
            i
            for i, a in enumerate(args)
            if a not in ("-h", "--help") and a.replace("-", "_") not in known
        ),
        None,
    )
    opts: list[str] = []
    if first is not None and first > 0:
        args, opts = args[:first], args[first:]
    names = [n.replace("-", "_") for n in args]
    if opts and len(names) != 1:
        print("arguments go to one benchmark: NAME ARG...")
        return 2
    if any(n in ("-h", "--help") for n in names):
        print(__doc__.strip())
        print("\navailable:", ", ".join(known))
        return 0
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"unknown benchmark(s) {', '.join(unknown)}; available: {', '.join(known)}")
        return 2
    for name in names or known:
        print(f"## {name}\n")
        main = importlib.import_module(f"layeranim_rs.benchmarks.{name}").main
        main(opts) if opts else main()
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
