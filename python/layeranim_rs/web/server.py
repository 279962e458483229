"""The local web server behind ``layeranim fit`` and ``layeranim view``.

Safety: it listens on 127.0.0.1 only; every URL must start with ``/t/<token>/``
where the token is random per run (``secrets.token_urlsafe``); the Host header must
name the loopback address; only a fixed set of routes is served — the pages in
``static/`` by exact name, and the session's own data (meshes, pictures, skeleton,
motion) through ``api/`` — so no request reaches any other file (no path joins with
request text, hence no traversal). The one write, ``POST api/skeleton``, goes to the
output path fixed when the session was made.

Routes under ``/t/<token>/``::

    ""  fit.html  view.html          the page (the session's mode)
    static/<name>                    page scripts and styles
    api/scene                        mode, layers, the two view cameras, sizes, fps
    api/mesh/<layer>                 {"vertices": [...], "faces": [...]} (flat lists)
    api/image/<layer>/<view>.png     the layer rendered from the view (?frame=i)
    api/skeleton          GET|POST   the simple skeleton JSON (see adapter.py)
    api/motion                       the simple motion JSON
"""

from __future__ import annotations

import hmac
import io
import json
import secrets
import threading
import webbrowser
from collections.abc import Callable
from dataclasses import dataclass, field
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import numpy as np

from layeranim_rs._core import TriMesh
from layeranim_rs.render import fit_camera, render_image
from layeranim_rs.web.adapter import (
    SimpleMotion,
    SimpleSkeleton,
    skeleton_to_simple,
    validate_skeleton,
    write_skeleton,
)

STATIC = Path(__file__).parent / "static"
VIEWS = ("front", "side")
MAX_BODY = 8 << 20
_CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
}
# layer name → (base colour, alpha of the layer's picture)
_LAYER_STYLE = {"high-res": ((200, 202, 210), 255), "control": ((110, 150, 225), 255)}


def _static_files() -> dict[str, Path]:
    """The page files, by exact name (nothing else under static/ is reachable)."""
    return {p.name: p for p in STATIC.iterdir() if p.is_file() and p.suffix in _CONTENT_TYPES}


@dataclass
class Session:
    """What one run serves.

    ``layers``: name → mesh ("high-res", "control"); ``skeleton``: anything
    :func:`skeleton_to_simple` accepts (a :class:`layeranim_rs.Skeleton` is kept as
    ``like``, so a save keeps its rest rotations); ``save_to``: where POST
    api/skeleton writes (the project's skeleton format by suffix, .json or .bvh);
    ``motion``: simple motion dict; ``animate``: layer name → function(frame) →
    ``(n, 3)`` positions, for layers that move with the motion.
    """

    mode: str
    layers: dict[str, TriMesh]
    skeleton: Any = None
    save_to: Path | None = None
    motion: SimpleMotion | None = None
    animate: dict[str, Callable[[int], np.ndarray]] = field(default_factory=dict)
    size: tuple[int, int] = (480, 480)
    like: Any = None
    saved: int = 0
    _cache: dict[tuple[str, str, int], bytes] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        if self.mode not in ("fit", "view"):
            raise ValueError(f"mode must be 'fit' or 'view'; got {self.mode!r}")
        if not self.layers:
            raise ValueError("a session needs at least one mesh layer")
        if self.skeleton is not None:
            if not isinstance(self.skeleton, dict) and self.like is None:
                self.like = self.skeleton
            self.skeleton = skeleton_to_simple(self.skeleton)
        self._bounds = self._compute_bounds()

    def _compute_bounds(self) -> tuple[list[float], list[float]]:
        pts = [np.asarray(m.vertices, dtype=np.float64) for m in self.layers.values()]
        if self.skeleton is not None:
            pts.append(np.asarray(self.skeleton["positions"], dtype=np.float64).reshape(-1, 3))
        if self.motion is not None:
            pts.append(np.asarray(self.motion["frames"], dtype=np.float64).reshape(-1, 3))
        n = len(self.motion["frames"]) if self.motion else 1
        for f in self.animate.values():
            for i in range(0, n, max(1, n // 8)):
                pts.append(np.asarray(f(i), dtype=np.float64).reshape(-1, 3))
        allp = np.concatenate(pts)
        # equal x and z extents: the front (x, y) and side (z, y) views then share one
        # scale and one height, so a joint sits at the same row in both
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        c, half = (lo + hi) / 2, (hi - lo) / 2
        half[0] = half[2] = max(half[0], half[2])
        return (c - half).tolist(), (c + half).tolist()

    def cameras(self) -> dict[str, dict[str, Any]]:
        lo, hi = self._bounds
        w, h = self.size
        return {v: fit_camera(lo, hi, w, h, view=v, margin=0.08) for v in VIEWS}

    def scene(self) -> dict[str, Any]:
        n_frames = len(self.motion["frames"]) if self.motion else 0
        return {
            "mode": self.mode,
            "size": list(self.size),
            "views": self.cameras(),
            "layers": [
                {
                    "name": name,
                    "vertices": m.n_vertices,
                    "faces": m.n_faces,
                    "animated": name in self.animate,
                }
                for name, m in self.layers.items()
            ],
            "has_skeleton": self.skeleton is not None,
            "fps": self.motion["fps"] if self.motion else None,
            "frames": n_frames,
            "save_to": str(self.save_to) if self.save_to else None,
        }

    def image(self, layer: str, view: str, frame: int) -> bytes:
        from PIL import Image

        if layer not in self.animate:
            frame = -1
        key = (layer, view, frame)
        with self._lock:
            hit = self._cache.get(key)
        if hit is not None:
            return hit
        mesh = self.layers[layer]
        colour, _ = _LAYER_STYLE.get(layer, ((200, 202, 210), 255))
        lo, hi = self._bounds
        verts = self.animate[layer](frame) if frame >= 0 else None
        img = render_image(
            mesh,
            view=view,
            size=self.size,
            vertices=verts,
            bounds=(lo, hi),
            margin=0.08,
            background=(0, 0, 0, 0),
            base_color=colour,
            shading="flat" if layer == "control" else "smooth",
        )
        buf = io.BytesIO()
        Image.fromarray(img, "RGBA").save(buf, format="PNG", compress_level=1)
        data = buf.getvalue()
        with self._lock:
            if len(self._cache) > 512:
                self._cache.clear()
            self._cache[key] = data
        return data

    def save(self, body: Any) -> dict[str, Any]:
        sk = validate_skeleton(body, "posted skeleton")
        if self.skeleton is not None and (
            sk["names"] != self.skeleton["names"] or sk["parents"] != self.skeleton["parents"]
        ):
            raise ValueError("posted skeleton has different joints than the served one")
        if self.save_to is None:
            raise ValueError("this session has no output path to save to")
        write_skeleton(sk, self.save_to, like=self.like)
        self.skeleton = sk
        self.saved += 1
        return {"saved": str(self.save_to), "joints": len(sk["names"])}


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, addr: tuple[str, int], session: Session, token: str) -> None:
        super().__init__(addr, _Handler)
        self.session = session
        self.token = token
        self.static = _static_files()


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:  # quiet
        return

    # -- plumbing
    def _send(self, code: int, body: bytes, ctype: str = "text/plain; charset=utf-8") -> None:
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        self.send_header(
            "Content-Security-Policy",
            "default-src 'self'; img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'",
        )
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj: Any, code: int = 200) -> None:
        self._send(code, json.dumps(obj).encode(), "application/json")

    def _error(self, code: HTTPStatus, msg: str) -> None:
        self._send(int(code), f"{int(code)} {code.phrase}: {msg}\n".encode())

    def _route(self) -> tuple[list[str], dict[str, list[str]]] | None:
        """Check host and token; return the path segments after the token."""
        host = (self.headers.get("Host") or "").rsplit(":", 1)[0]
        if host not in ("127.0.0.1", "localhost"):
            self._error(HTTPStatus.FORBIDDEN, "only loopback host names are served")
            return None
        url = urlsplit(self.path)
        parts = url.path.split("/")
        # "", "t", token, rest...
        if (
            len(parts) < 3
            or parts[1] != "t"
            or not hmac.compare_digest(parts[2].encode(), self.server.token.encode())
        ):
            self._error(HTTPStatus.FORBIDDEN, "missing or wrong token in the URL")
            return None
        return parts[3:], parse_qs(url.query)

    # -- verbs
    def do_GET(self) -> None:
        r = self._route()
        if r is None:
            return
        rest, query = r
        s = self.server.session
        try:
            self._get(rest, query, s)
        except (ValueError, KeyError) as e:
            self._error(HTTPStatus.BAD_REQUEST, str(e))

    do_HEAD = do_GET

    def _get(self, rest: list[str], query: dict[str, list[str]], s: Session) -> None:
        static = self.server.static
        if rest in ([], [""], [f"{s.mode}.html"]):
            page = static[f"{s.mode}.html"]
            self._send(200, page.read_bytes(), _CONTENT_TYPES[".html"])
        elif len(rest) == 2 and rest[0] == "static" and rest[1] in static:
            p = static[rest[1]]
            self._send(200, p.read_bytes(), _CONTENT_TYPES[p.suffix])
        elif rest == ["api", "scene"]:
            self._json(s.scene())
        elif rest == ["api", "skeleton"]:
            if s.skeleton is None:
                self._error(HTTPStatus.NOT_FOUND, "no skeleton in this session")
            else:
                self._json(s.skeleton)
        elif rest == ["api", "motion"]:
            if s.motion is None:
                self._error(HTTPStatus.NOT_FOUND, "no motion in this session")
            else:
                self._json(s.motion)
        elif len(rest) == 3 and rest[:2] == ["api", "mesh"] and rest[2] in s.layers:
            m = s.layers[rest[2]]
            self._json(
                {
                    "vertices": np.asarray(m.vertices).reshape(-1).round(6).tolist(),
                    "faces": np.asarray(m.faces).reshape(-1).tolist(),
                }
            )
        elif (
            len(rest) == 4
            and rest[:2] == ["api", "image"]
            and rest[2] in s.layers
            and rest[3].removesuffix(".png") in VIEWS
            and rest[3].endswith(".png")
        ):
            frame = int(query.get("frame", ["-1"])[0])
            n = len(s.motion["frames"]) if s.motion else 0
            if frame >= n:
                raise ValueError(f"frame {frame} out of range (0..{n - 1})")
            self._send(200, s.image(rest[2], rest[3][:-4], frame), "image/png")
        else:
            self._error(HTTPStatus.NOT_FOUND, "not served")

    def do_POST(self) -> None:
        r = self._route()
        if r is None:
            return
        rest, _ = r
        if rest != ["api", "skeleton"]:
            self._error(HTTPStatus.NOT_FOUND, "not served")
            return
        n = int(self.headers.get("Content-Length") or 0)
        if n <= 0 or n > MAX_BODY:
            self._error(HTTPStatus.BAD_REQUEST, f"body must be 1..{MAX_BODY} bytes of JSON")
            return
        try:
            body = json.loads(self.rfile.read(n))
            self._json(self.server.session.save(body))
        except (ValueError, OSError) as e:
            self._error(HTTPStatus.BAD_REQUEST, str(e))


class Running:
    """A server running in a background thread: ``url``, ``stop()``."""

    def __init__(self, server: _Server, thread: threading.Thread | None) -> None:
        self._server = server
        self._thread = thread
        host, port = server.server_address[:2]
        self.port = int(port)
        self.token = server.token
        self.base = f"http://{host}:{port}/t/{server.token}/"
        self.url = self.base + f"{server.session.mode}.html"
        self.session = server.session

    def stop(self) -> None:
        """Stop serving and close the socket."""
        self._server.shutdown()
        self._server.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> Running:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def make_server(session: Session, port: int = 0) -> _Server:
    """Bind 127.0.0.1:``port`` (0 = a free port) with a fresh random token."""
    if not 0 <= port <= 65535:
        raise ValueError(f"port must be 0..65535; got {port}")
    return _Server(("127.0.0.1", port), session, secrets.token_urlsafe(18))


def start(session: Session, port: int = 0) -> Running:
    """Serve ``session`` in a background thread (for tests and notebooks)."""
    srv = make_server(session, port)
    t = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.1}, daemon=True)
    t.start()
    return Running(srv, t)


def serve(session: Session, port: int = 0, open_browser: bool = True) -> int:
    """Serve in the foreground until Ctrl-C; print the URL (and open the browser)."""
    srv = make_server(session, port)
    run = Running(srv, None)
    print(f"layeranim {session.mode}: open {run.url}", flush=True)
    print("(Ctrl-C to stop)", flush=True)
    if open_browser:
        webbrowser.open(run.url)
    try:
        srv.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        print(f"layeranim {session.mode}: stopped", flush=True)
    finally:
        srv.server_close()
    return 0


def initial_skeleton(mesh: TriMesh, joints: int = 4) -> SimpleSkeleton:
    """A starting skeleton when none is given: a chain of ``joints`` joints along the
    mesh's longest box axis, through the box centre. (The project's automatic fit,
    SPEC §9, replaces this when it is available.)"""
    lo, hi = (np.asarray(x, dtype=np.float64) for x in mesh.bounds())
    axis = int(np.argmax(hi - lo))
    c = (lo + hi) / 2
    pos = []
    for i in range(joints):
        p = c.copy()
        p[axis] = lo[axis] + (hi[axis] - lo[axis]) * (0.1 + 0.8 * i / max(1, joints - 1))
        pos.append(p.tolist())
    return {
        "names": [f"joint{i}" for i in range(joints)],
        "parents": [-1, *list(range(joints - 1))],
        "positions": pos,
    }
