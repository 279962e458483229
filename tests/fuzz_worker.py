"""Run readers over a list of inputs in a memory-limited process (for test_fuzz.py).

``python tests/fuzz_worker.py CASES.json LIMIT_BYTES`` reads ``[[reader, path], …]``,
sets RLIMIT_AS, and prints one line per input as it goes: ``start I`` before, then
``ok I``, ``err I TYPE`` (the package's own error) or ``bad I TYPE MESSAGE`` (any
other exception). A signal or hang shows as a missing line after ``start I``.
"""

from __future__ import annotations

import contextlib
import io
import json
import resource
import sys
import warnings
from pathlib import Path
from typing import Any


def readers() -> dict[str, Any]:
    import numpy as np

    import layeranim_rs as la
    from layeranim_rs import cli
    from layeranim_rs.io import gltf, keyframes, mhskel, pc2
    from layeranim_rs.motion import load_motion
    from layeranim_rs.pipeline.bundle import load_bundle
    from layeranim_rs.sensor.link import Recording
    from layeranim_rs.sensor.protocol import decode

    def run_cli(*args: str) -> Any:
        def go(p: str) -> None:
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                code = cli.main([*args, p])
            text = err.getvalue()
            if code == cli.INTERNAL_ERROR or "Traceback" in text:
                raise AssertionError(f"CLI internal error: {text.strip()[:300]}")
            if code != 0 and len(text.strip().splitlines()) != 1:
                raise AssertionError(f"CLI error is not one line: {text[:300]!r}")
            if code != 0:
                raise la.FormatError("cli refused it")  # a clean refusal

        return go

    def recording(p: str) -> None:
        folder = Path(p + ".rec")
        folder.mkdir(exist_ok=True)
        (folder / "stream.bin").write_bytes(Path(p).read_bytes())
        Recording(folder)

    return {
        "mesh": la.load_mesh,
        "skeleton": la.load_skeleton,
        "motion": load_motion,
        "keyframes": keyframes.load,
        "gltf_mesh": gltf.load_skinned_mesh,
        "mhskel": lambda p: mhskel.load(p, vertices=np.zeros((20000, 3))),
        "bundle": load_bundle,
        "pc2": pc2.read_pc2,
        "sensor": lambda p: decode(Path(p).read_bytes()),
        "recording": recording,
        "meta": lambda p: _meta(p, Recording),
        "cli_info": run_cli("info"),
        "cli_skeleton": run_cli("skeleton", "info"),
    }


def _meta(p: str, recording: Any) -> None:
    folder = Path(p + ".rec")
    folder.mkdir(exist_ok=True)
    (folder / "stream.bin").write_bytes(b"")
    (folder / "meta.json").write_bytes(Path(p).read_bytes())
    recording(folder)


def main() -> None:
    cases = json.loads(Path(sys.argv[1]).read_text())
    limit = int(sys.argv[2])
    import layeranim_rs as la

    table = readers()
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    warnings.simplefilter("ignore")
    sys.setrecursionlimit(3000)
    for i, (reader, path) in enumerate(cases):
        print(f"start {i}", flush=True)
        try:
            table[reader](path)
        except la.LayeranimError as e:
            print(f"err {i} {type(e).__name__}", flush=True)
        except (FileNotFoundError, NotADirectoryError) as e:
            # a mutated reference to a side file that is not there: an OSError the
            # CLI reports in one line; accepted for the library too
            print(f"err {i} {type(e).__name__}", flush=True)
        except BaseException as e:
            msg = " ".join(str(e).split())[:300]
            print(f"bad {i} {type(e).__name__} {msg}", flush=True)
        else:
            print(f"ok {i}", flush=True)


if __name__ == "__main__":
    main()
