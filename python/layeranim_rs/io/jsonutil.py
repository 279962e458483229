"""Helpers for the project's JSON formats: parse with line numbers in errors."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from layeranim_rs._core import FormatError


def load_json(path: Path) -> tuple[Any, str]:
    """Parse a JSON file; syntax errors become FormatError naming line, column, token."""
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise FormatError(f"{path}: byte {e.start}: not UTF-8 text") from None
    try:
        return json.loads(text, parse_constant=_no_constant), text
    except json.JSONDecodeError as e:
        tok = text[e.pos : e.pos + 12].split("\n")[0] or "end of file"
        raise FormatError(f"{path}:{e.lineno}:{e.colno}: {e.msg} at {tok!r}") from None
    except RecursionError:
        # the C scanner recurses per nesting level and stops at the interpreter's
        # limit: no project format nests more than a few levels
        raise FormatError(f"{path}: JSON nested too deeply (arrays or objects)") from None
    except _Constant as e:
        raise FormatError(
            f"{path}:{line_of(text, e.args[0])}: {e.args[0]} is not a number JSON allows"
        ) from None
    except ValueError as e:
        # e.g. an integer of more than 4300 digits (Python's int conversion limit)
        raise FormatError(f"{path}: {e}") from None


class _Constant(ValueError):
    pass


def _no_constant(name: str) -> Any:
    # NaN, Infinity and -Infinity are not JSON; Python accepts them by default
    raise _Constant(name)


def line_of(text: str, token: str) -> int:
    """1-based line of the first occurrence of ``token`` (0 when absent)."""
    i = text.find(token)
    return 0 if i < 0 else text.count("\n", 0, i) + 1


def fail(path: Path, text: str, token: Any, message: str) -> FormatError:
    """A FormatError at the line where ``token`` (a JSON value) first appears."""
    needle = json.dumps(token) if not isinstance(token, str) or not token.startswith('"') else token
    line = line_of(text, needle) or line_of(text, str(token))
    where = f"{path}:{line}" if line else str(path)
    return FormatError(f"{where}: {message} (token {needle})")


def numbers(
    path: Path, text: str, value: Any, k: int, what: str, key: str | None = None
) -> list[list[float]]:
    """A list of rows of ``k`` finite numbers, or a FormatError naming the bad token."""
    if not isinstance(value, list):
        raise fail(path, text, key or what, f"{what} must be a list of [{k} numbers] rows")
    out: list[list[float]] = []
    for i, row in enumerate(value):
        if not isinstance(row, list) or len(row) != k:
            raise fail(path, text, row, f"{what}[{i}] must be {k} numbers, got {row!r}")
        vals = []
        for v in row:
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise fail(path, text, v, f"{what}[{i}] holds a non-number {v!r}")
            try:
                f = float(v)
            except OverflowError:  # a 400-digit integer
                f = math.inf
            if not math.isfinite(f):
                raise fail(path, text, v, f"{what}[{i}] holds {v!r}, out of the float range")
            vals.append(f)
        out.append(vals)
    return out


def finite_number(x: Any) -> float | None:
    """``x`` as a finite float, or None when it is not a finite number (bools,
    strings, NaN, ±inf, integers beyond the float range)."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return None
    try:
        f = float(x)
    except OverflowError:
        return None
    return f if math.isfinite(f) else None
