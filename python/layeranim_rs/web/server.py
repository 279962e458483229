"""The local web server behind ``layeranim fit`` and ``layeranim view``.

Safety: it listens on 127.0.0.1 only; every URL must start with ``/t/<token>/``
where the token is random per run (``secrets.token_urlsafe``); exactly one Host
header, naming the loopback address (and this port, when it names one), so a DNS
rebinding page is refused; the data routes (``api/``) refuse requests a browser
marks as coming from another site (``Sec-Fetch-Site``), and the one write,
``POST api/skeleton``, also needs the page's own ``Origin`` when one is sent; only a
fixed set of routes is served — the pages in ``static/`` by exact name, and the
session's own data through ``api/`` — so no request reaches any other file (no path
joins with request text, hence no traversal). ``POST api/skeleton`` writes to the
output path fixed when the session was made. Malformed requests (a bad or repeated
``Content-Length``, chunked bodies, JSON nested past the parser's depth) are answered
400; a closed connection is normal and silent; any other fault is one line on
stderr and a 500.

Routes under ``/t/<token>/``::

    ""  fit.html  view.html          the page (the session's mode)
    static/<name>                    page scripts and styles
    api/scene                        mode, layers, cameras, bounds, the clip's layout
    api/mesh/<layer>                 {"vertices": [...], "faces": [...]} (flat lists)
    api/image/<layer>/<view>.png     the layer's rest shape rendered from the view
    api/skeleton          GET|POST   the simple skeleton JSON (see adapter.py)
    api/layer/<layer>/faces.bin      uint32 (faces, 3)
    api/layer/<layer>/rest.bin       float32 (vertices, 3): the rest shape
    api/layer/<layer>/uv.bin         float32 (faces, 3, 2): texture coordinates per corner
    api/layer/<layer>/colors/<kind>.bin   uint8 (faces, 3): a diagnostic colouring
    api/texture.png                  the high-res texture
    api/frames?from=a&count=k&step=s float32 frame records (see player.py)

Binary arrays are little-endian, C order, with no header: their shapes are in
``api/scene``.
"""

from __future__ import annotations

import hmac
import io
import json
import re
import secrets
import sys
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
import numpy.typing as npt

from layeranim_rs._core import TriMesh
from layeranim_rs.render import fit_camera, render_image
from layeranim_rs.web.adapter import (
    SimpleMotion,
    SimpleSkeleton,
    skeleton_to_simple,
    validate_skeleton,
    write_skeleton,
)
from layeranim_rs.web.player import Player, from_positions

STATIC = Path(__file__).parent / "static"
VIEWS = ("front", "side")
MAX_BODY = 8 << 20
LOOPBACK_NAMES = ("127.0.0.1", "localhost")
_CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
}
_BINARY = "application/octet-stream"
# layer name → (base colour, alpha of the layer's picture)
_LAYER_STYLE = {"high-res": ((200, 202, 210), 255), "control": ((110, 150, 225), 255)}
# what a browser's fetch from the page itself says (a typed or opened URL says "none")
_OWN_SITE = ("same-origin", "none")
_DIGITS = re.compile(r"[0-9]{1,12}")


def _static_files() -> dict[str, Path]:
    """The page files, by exact name (nothing else under static/ is reachable)."""
    return {p.name: p for p in STATIC.iterdir() if p.is_file() and p.suffix in _CONTENT_TYPES}


def _le(a: npt.ArrayLike, dtype: str) -> bytes:
    """The array as little-endian bytes of ``dtype`` (C order)."""
    return np.ascontiguousarray(np.asarray(a).astype(np.dtype(dtype).newbyteorder("<"))).tobytes()


class BadRequest(ValueError):
    """A request the server answers 400 (message for the client)."""


@dataclass
class Session:
    """What one run serves.

    ``layers``: name → mesh ("high-res", "control"); ``skeleton``: anything
    :func:`skeleton_to_simple` accepts (a :class:`layeranim_rs.Skeleton` is kept as
    ``like``, so a save keeps its rest rotations); ``save_to``: where POST
    api/skeleton writes (the project's skeleton format by suffix, .json or .bvh).

    The viewer's clip is ``player`` (:class:`layeranim_rs.web.player.Player`); or,
    for small cases, ``motion`` (simple motion dict) with ``animate``: layer name →
    function(frame) → ``(n, 3)`` positions, made into a player. ``texture``: RGBA
    ``(h, w, 4)`` uint8 of the high-res mesh (with its UVs); ``colorings``: layer →
    kind → per-face RGB ``(faces, 3)`` uint8 (the paper's diagnostic figures).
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
    player: Player | None = None
    texture: npt.NDArray[np.uint8] | None = None
    colorings: dict[str, dict[str, npt.NDArray[np.uint8]]] = field(default_factory=dict)
    up: str = "y"
    _cache: dict[tuple[str, str], bytes] = field(default_factory=dict)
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
        if self.player is None and self.motion is not None:
            mo = self.motion
            self.player = from_positions(
                mo["names"],
                mo["parents"],
                mo["fps"],
                mo["frames"],
                {k: (self.layers[k].n_vertices, fn) for k, fn in self.animate.items()},
            )
        if self.mode == "view" and self.player is None:
            raise ValueError("a view session needs a clip (player, or motion)")
        if self.player is not None:
            for m in self.player.moving:
                if m.name not in self.layers or self.layers[m.name].n_vertices != m.n_vertices:
                    raise ValueError(f"the clip moves layer {m.name!r}, which is not served")
        for layer, kinds in self.colorings.items():
            for kind, c in kinds.items():
                if layer not in self.layers or np.shape(c) != (self.layers[layer].n_faces, 3):
                    raise ValueError(f"colouring {kind!r} of {layer!r} needs one RGB per face")
        hr = self.layers.get("high-res")
        if self.texture is not None and (hr is None or hr.uvs is None):
            self.texture = None  # nothing to put it on
        self._bounds = self._compute_bounds()

    def _compute_bounds(self) -> tuple[list[float], list[float]]:
        pts = [np.asarray(m.vertices, dtype=np.float64) for m in self.layers.values()]
        if self.skeleton is not None:
            pts.append(np.asarray(self.skeleton["positions"], dtype=np.float64).reshape(-1, 3))
        if self.player is not None:
            pts.extend(np.asarray(b)[None] for b in self.player.bounds())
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
        p = self.player
        moving = {m.name for m in p.moving} if p else set()
        rest: dict[str, Any] = {}
        for name, m in self.layers.items():
            lo, hi = m.bounds()
            rest[name] = [np.asarray(lo).tolist(), np.asarray(hi).tolist()]
        clip = None
        if p is not None:
            clip = {
                "fps": p.fps,
                "frames": p.n_frames,
                "names": p.names,
                "parents": p.parents,
                "layout": p.layout(),
                "frame_bytes": p.bytes_per_frame,
                "rest_root": p.rest_root,
                "server_frame_memory": p.memory_bound,
            }
        return {
            "mode": self.mode,
            "size": list(self.size),
            "views": self.cameras(),
            "bounds": self._bounds,
            "layers": [
                {
                    "name": name,
                    "vertices": m.n_vertices,
                    "faces": m.n_faces,
                    "animated": name in moving,
                    "textured": name == "high-res" and self.texture is not None,
                    "colorings": sorted(self.colorings.get(name, {})),
                    "rest_bounds": rest[name],
                }
                for name, m in self.layers.items()
            ],
            "has_skeleton": self.skeleton is not None,
            "up": self.up,
            "clip": clip,
            "fps": p.fps if p else None,
            "frames": p.n_frames if p else 0,
            "save_to": str(self.save_to) if self.save_to else None,
        }

    def image(self, layer: str, view: str) -> bytes:
        from PIL import Image

        key = (layer, view)
        with self._lock:
            hit = self._cache.get(key)
        if hit is not None:
            return hit
        mesh = self.layers[layer]
        colour, _ = _LAYER_STYLE.get(layer, ((200, 202, 210), 255))
        lo, hi = self._bounds
        img = render_image(
            mesh,
            view=view,
            size=self.size,
            bounds=(lo, hi),
            margin=0.08,
            background=(0, 0, 0, 0),
            base_color=colour,
            shading="flat" if layer == "control" else "smooth",
        )
        buf = io.BytesIO()
        Image.fromarray(img, "RGBA").save(buf, format="PNG", compress_level=1)
        data = buf.getvalue()
        with self._lock:  # one picture per (layer, view): bounded
            self._cache[key] = data
        return data

    def layer_array(self, layer: str, what: str) -> bytes:
        """The static arrays of a layer for the viewer (see the module docs)."""
        m = self.layers[layer]
        if what == "faces.bin":
            return _le(m.faces, "u4")
        if what == "rest.bin":
            return _le(m.vertices, "f4")
        if what == "uv.bin" and m.uvs is not None:
            uvf = m.uv_faces if m.uv_faces is not None else m.faces
            return _le(np.asarray(m.uvs)[np.asarray(uvf)], "f4")
        raise KeyError(what)

    def coloring(self, layer: str, kind: str) -> bytes:
        return _le(self.colorings[layer][kind], "u1")

    def texture_png(self) -> bytes:
        from PIL import Image

        if self.texture is None:
            raise KeyError("texture")
        with self._lock:
            hit = self._cache.get(("texture", ""))
        if hit is None:
            buf = io.BytesIO()
            Image.fromarray(np.ascontiguousarray(self.texture), "RGBA").save(buf, format="PNG")
            hit = buf.getvalue()
            with self._lock:
                self._cache[("texture", "")] = hit
        return hit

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


def _quiet(exc: BaseException) -> bool:
    """A client that went away (closed tab, aborted fetch, idle keep-alive): normal."""
    return isinstance(exc, ConnectionError | TimeoutError)


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, addr: tuple[str, int], session: Session, token: str) -> None:
        super().__init__(addr, _Handler)
        self.session = session
        self.token = token
        self.static = _static_files()
        self.errors = 0

    def handle_error(self, request: Any, client_address: Any) -> None:
        """Faults outside a response (socketserver prints a traceback by default):
        silent for a closed connection, one line otherwise."""
        exc = sys.exc_info()[1]
        if exc is None or _quiet(exc):
            return
        self.errors += 1
        _say(f"layeranim {self.session.mode}: {type(exc).__name__}: {exc}")


def _say(line: str) -> None:
    print(line.replace("\n", " "), file=sys.stderr, flush=True)


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    protocol_version = "HTTP/1.1"
    # a client that stops sending mid-request frees its thread after this long
    timeout = 30

    def log_message(self, format: str, *args: Any) -> None:  # quiet
        return

    # -- plumbing
    def _send(self, code: int, body: Any, ctype: str = "text/plain; charset=utf-8") -> None:
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(memoryview(body).nbytes))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        self.send_header("Cross-Origin-Resource-Policy", "same-origin")
        self.send_header(
            "Content-Security-Policy",
            "default-src 'self'; img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'; "
            "frame-ancestors 'none'",
        )
        if code >= 400:
            # the request may have left unread bytes (a body we refused): start afresh
            self.send_header("Connection", "close")
            self.close_connection = True
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj: Any, code: int = 200) -> None:
        self._send(code, json.dumps(obj).encode(), "application/json")

    def _error(self, code: HTTPStatus, msg: str) -> None:
        self._send(int(code), f"{int(code)} {code.phrase}: {msg}\n".encode())

    def _host_ok(self) -> bool:
        hosts = self.headers.get_all("Host") or []
        if len(hosts) != 1:
            self._error(HTTPStatus.BAD_REQUEST, "exactly one Host header is required")
            return False
        name, _, port = hosts[0].strip().rpartition(":")
        if not name:  # no port given
            name, port = port, ""
        if name not in LOOPBACK_NAMES or port not in ("", str(self.server.server_address[1])):
            self._error(HTTPStatus.FORBIDDEN, "only this loopback address is served")
            return False
        return True

    def _origin_ok(self, write: bool) -> bool:
        """Refuse what another site's page sends: ``Sec-Fetch-Site`` (browsers send it
        on every request) must say the page itself; for writes, also ``Origin``,
        when sent, must be this server's."""
        sites = self.headers.get_all("Sec-Fetch-Site") or []
        allowed = ("same-origin",) if write else _OWN_SITE
        if len(sites) > 1 or (sites and sites[0].strip().lower() not in allowed):
            self._error(HTTPStatus.FORBIDDEN, "requests from other sites are refused")
            return False
        if write:
            port = self.server.server_address[1]
            own = {f"http://{h}:{port}" for h in LOOPBACK_NAMES}
            origins = self.headers.get_all("Origin") or []
            if len(origins) > 1 or (origins and origins[0].strip() not in own):
                self._error(HTTPStatus.FORBIDDEN, "writes from other origins are refused")
                return False
        return True

    def _route(self) -> tuple[list[str], dict[str, list[str]]] | None:
        """Check host and token; return the path segments after the token."""
        if not self._host_ok():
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
        return parts[3:], parse_qs(url.query, max_num_fields=16)

    def _guard(self, fn: Callable[[], None]) -> None:
        """Run a verb: a bad request is a 400, a closed connection is silent, any
        other fault is one line on stderr and a 500."""
        try:
            fn()
        except BadRequest as e:
            self._error(HTTPStatus.BAD_REQUEST, str(e))
        except Exception as e:
            if _quiet(e):
                self.close_connection = True
                return
            self.server.errors += 1
            where = "/".join(urlsplit(self.path).path.split("/")[3:])  # no token in logs
            _say(
                f"layeranim {self.server.session.mode}: {self.command} {where}: "
                f"{type(e).__name__}: {e}"
            )
            try:
                self._error(HTTPStatus.INTERNAL_SERVER_ERROR, f"{type(e).__name__}: {e}")
            except Exception:
                self.close_connection = True

    # -- verbs
    def do_GET(self) -> None:
        self._guard(self._do_get)

    do_HEAD = do_GET

    def _do_get(self) -> None:
        r = self._route()
        if r is None:
            return
        rest, query = r
        if rest[:1] == ["api"] and not self._origin_ok(write=False):
            return
        try:
            self._get(rest, query, self.server.session)
        except (ValueError, KeyError) as e:
            raise BadRequest(str(e)) from None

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
        elif rest == ["api", "frames"] and s.player is not None:
            self._frames(s.player, query)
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
            and rest[:2] == ["api", "layer"]
            and rest[2] in s.layers
            and rest[3] in ("faces.bin", "rest.bin", "uv.bin")
            and (rest[3] != "uv.bin" or s.layers[rest[2]].uvs is not None)
        ):
            self._send(200, s.layer_array(rest[2], rest[3]), _BINARY)
        elif (
            len(rest) == 5
            and rest[:2] == ["api", "layer"]
            and rest[3] == "colors"
            and rest[4].removesuffix(".bin") in s.colorings.get(rest[2], {})
            and rest[4].endswith(".bin")
        ):
            self._send(200, s.coloring(rest[2], rest[4][:-4]), _BINARY)
        elif rest == ["api", "texture.png"] and s.texture is not None:
            self._send(200, s.texture_png(), "image/png")
        elif (
            len(rest) == 4
            and rest[:2] == ["api", "image"]
            and rest[2] in s.layers
            and rest[3].removesuffix(".png") in VIEWS
            and rest[3].endswith(".png")
        ):
            self._send(200, s.image(rest[2], rest[3][:-4]), "image/png")
        else:
            self._error(HTTPStatus.NOT_FOUND, "not served")

    def _frames(self, p: Player, query: dict[str, list[str]]) -> None:
        def number(key: str, default: str | None) -> int:
            v = query.get(key, [default] if default is not None else [])
            if len(v) != 1 or not _DIGITS.fullmatch(v[0] or ""):
                raise BadRequest(f"{key} must be one whole number ≥ 0")
            return int(v[0])

        start, count, step = number("from", None), number("count", "1"), number("step", "1")
        buf, n = p.chunk(start, count, step)
        try:
            self.send_response(200)
            self.send_header("Content-Type", _BINARY)
            self.send_header("Content-Length", str(buf.nbytes))
            self.send_header("X-Frames", str(n))
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.send_header("Cross-Origin-Resource-Policy", "same-origin")
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(buf.data.cast("B"))
        finally:
            p.release()

    def do_POST(self) -> None:
        self._guard(self._do_post)

    def _do_post(self) -> None:
        r = self._route()
        if r is None:
            return
        rest, _ = r
        if not self._origin_ok(write=True):
            return
        if rest != ["api", "skeleton"]:
            self._error(HTTPStatus.NOT_FOUND, "not served")
            return
        if self.headers.get_all("Transfer-Encoding"):
            self._error(HTTPStatus.LENGTH_REQUIRED, "send the body with a Content-Length")
            return
        lengths = self.headers.get_all("Content-Length") or []
        if len(lengths) != 1 or not _DIGITS.fullmatch(lengths[0].strip()):
            raise BadRequest("one Content-Length header with the body's size in bytes is required")
        n = int(lengths[0])
        if n > MAX_BODY:
            self._error(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"the body may have {MAX_BODY} bytes")
            return
        if n == 0:
            raise BadRequest("the body is empty; send the skeleton as JSON")
        data = self.rfile.read(n)
        if len(data) != n:
            raise BadRequest(f"the body ended after {len(data)} of {n} bytes")
        try:
            body = json.loads(data)
        except RecursionError:
            raise BadRequest("the JSON body is nested too deeply") from None
        except ValueError as e:  # includes bad UTF-8 and over-long integers
            raise BadRequest(f"the body is not JSON: {e}") from None
        try:
            self._json(self.server.session.save(body))
        except (ValueError, OSError) as e:
            raise BadRequest(str(e)) from None


class Running:
    """A server running in a background thread: ``url``, ``stop()``."""

    def __init__(self, server: _Server, thread: threading.Thread | None) -> None:
        self._server = server
        self._thread = thread
        host, port = server.server_address[:2]
        if isinstance(host, bytes):
            host = host.decode()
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
    if session.player is not None:
        p = session.player
        print(
            f"layeranim {session.mode}: {p.n_frames:,} frames at {round(p.fps, 2):g} fps, "
            f"{p.bytes_per_frame / 1024:,.0f} KiB a frame; frames in server memory "
            f"≤ {p.memory_bound / 2**20:.0f} MiB",
            flush=True,
        )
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
