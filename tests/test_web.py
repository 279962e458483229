"""The local web server and pages: the server refuses requests without the token,
from other host names, or outside the served data; the pages, driven in a real
headless Chromium (Debian's chromium + chromium-driver, through Selenium), move a
dragged joint by the dragged amount in the view's plane, save it, and play frames,
with no console errors."""

from __future__ import annotations

import http.client
import io
import json
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import layeranim_rs as la
from layeranim_rs.web.adapter import read_skeleton, validate_motion
from layeranim_rs.web.server import Session, initial_skeleton, start


def box_mesh(lo: float = -1.0, hi: float = 1.0) -> la.TriMesh:
    c = np.array([[x, y, z] for x in (lo, hi) for y in (lo, hi) for z in (lo, hi)], np.float32)
    f = [
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
        [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
    ]  # fmt: skip
    return la.TriMesh(c, np.array(f, np.uint32))


SKELETON = {
    "names": ["hips", "spine", "head", "arm"],
    "parents": [-1, 0, 1, 1],
    "positions": [[0.0, -0.5, 0.0], [0.0, 0.1, 0.1], [0.0, 0.7, 0.0], [0.6, 0.3, -0.2]],
}


def motion(n: int = 40, fps: float = 20.0) -> dict[str, Any]:
    frames = []
    for i in range(n):
        a = i / n * 2 * np.pi
        p = [list(map(float, q)) for q in SKELETON["positions"]]
        p[3] = [0.6 * np.cos(a), 0.3 + 0.4 * np.sin(a), -0.2]
        frames.append(p)
    return validate_motion(
        {"fps": fps, **{k: SKELETON[k] for k in ("names", "parents")}, "frames": frames}
    )


@pytest.fixture
def fit_server(tmp_path: Path) -> Iterator[Any]:
    s = Session(
        mode="fit",
        layers={"high-res": box_mesh(), "control": box_mesh(-1.1, 1.1)},
        skeleton=SKELETON,
        save_to=tmp_path / "out.json",
        size=(320, 320),
    )
    with start(s) as r:
        yield r


def raw(r: Any, path: str, method: str = "GET", body: bytes | None = None, host: str | None = None):
    c = http.client.HTTPConnection("127.0.0.1", r.port, timeout=10)
    c.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
    c.putheader("Host", host or f"127.0.0.1:{r.port}")
    if body is not None:
        c.putheader("Content-Type", "application/json")
        c.putheader("Content-Length", str(len(body)))
    c.endheaders()
    if body is not None:
        c.send(body)
    resp = c.getresponse()
    data = resp.read()
    c.close()
    return resp.status, data


# ------------------------------------------------------------- server, no browser


def test_server_binds_loopback_and_serves_with_token(fit_server):
    assert fit_server.url.startswith("http://127.0.0.1:")
    t = fit_server.token
    assert len(t) >= 20
    status, page = raw(fit_server, f"/t/{t}/fit.html")
    assert status == 200 and b"layeranim fit" in page
    status, scene = raw(fit_server, f"/t/{t}/api/scene")
    sc = json.loads(scene)
    assert status == 200 and sc["mode"] == "fit" and set(sc["views"]) == {"front", "side"}
    status, png = raw(fit_server, f"/t/{t}/api/image/control/side.png")
    assert status == 200 and png[:8] == b"\x89PNG\r\n\x1a\n"
    status, mesh = raw(fit_server, f"/t/{t}/api/mesh/high-res")
    assert status == 200 and len(json.loads(mesh)["faces"]) == 36


@pytest.mark.parametrize(
    "path",
    [
        "/",
        "/fit.html",
        "/t/",
        "/t/wrong/fit.html",
        "/t/{t}x/api/scene",
        "/t//api/scene",
        "/static/fit.js",
        "/api/scene",
    ],
)
def test_requests_without_the_token_are_refused(fit_server, path):
    status, _ = raw(fit_server, path.format(t=fit_server.token))
    assert status == 403


@pytest.mark.parametrize(
    "rest",
    [
        "../fit.html",
        "static/../server.py",
        "static/../../io/atomic.py",
        "static/%2e%2e/server.py",
        "static/..%2fserver.py",
        "static/server.py",
        "static/adapter.py",
        "static//etc/passwd",
        "static/",
        "api/mesh/../../../etc/passwd",
        "api/mesh/%2e%2e",
        "api/image/high-res/../../x.png",
        "api/image/high-res/top.png",
        "api/image/nope/front.png",
        "api/layer/high-res/../../x",
        "api/layer/nope/faces.bin",
        "api/layer/high-res/faces.bin/..",
        "api/layer/high-res/colors/../../../etc/passwd",
        "api/layer/high-res/colors/fig9.bin",
        "api/layer/..%2f..%2fserver.py/faces.bin",
        "api/texture.png",
        "api/frames",
        "api/frames/../scene",
        "view.html",
        "etc/passwd",
        "//etc/passwd",
    ],
)
def test_requests_outside_the_served_data_are_refused(fit_server, rest):
    status, body = raw(fit_server, f"/t/{fit_server.token}/{rest}")
    assert status == 404, body
    assert b"root:" not in body and b"import" not in body


def test_other_host_names_are_refused(fit_server):
    status, _ = raw(fit_server, f"/t/{fit_server.token}/api/scene", host="evil.example:80")
    assert status == 403


def send(r: Any, head: str, headers: list[tuple[str, str]], body: bytes = b"") -> tuple[int, bytes]:
    """A request written byte for byte (repeated and malformed headers as given)."""
    import socket

    with socket.create_connection(("127.0.0.1", r.port), timeout=10) as c:
        lines = [head, *(f"{k}: {v}" for k, v in headers)]
        c.sendall(("\r\n".join(lines) + "\r\n\r\n").encode() + body)
        c.shutdown(socket.SHUT_WR)
        data = b""
        while chunk := c.recv(65536):
            data += chunk
    assert data, "the connection was dropped without a response"
    status = int(data.split(b" ", 2)[1])
    return status, data.split(b"\r\n\r\n", 1)[1]


def host(r: Any) -> tuple[str, str]:
    return ("Host", f"127.0.0.1:{r.port}")


def test_two_host_headers_or_another_port_are_refused(fit_server):
    r, path = fit_server, f"GET /t/{fit_server.token}/api/scene HTTP/1.1"
    assert send(r, path, [host(r), ("Connection", "close")])[0] == 200
    assert send(r, path, [host(r), ("Host", "evil.example")])[0] == 400
    assert send(r, path, [("Host", "evil.example"), host(r)])[0] == 400
    assert send(r, path, [("Connection", "close")])[0] == 400  # none
    assert send(r, path, [("Host", "localhost:1")])[0] == 403  # another port
    assert send(r, path, [("Host", "localhost"), ("Connection", "close")])[0] == 200


def test_other_sites_cannot_read_or_write(fit_server):
    r, t = fit_server, fit_server.token
    get = f"GET /t/{t}/api/skeleton HTTP/1.1"
    for site in ("cross-site", "same-site"):
        assert send(r, get, [host(r), ("Sec-Fetch-Site", site)])[0] == 403
    assert send(r, get, [host(r), ("Sec-Fetch-Site", "same-origin")])[0] == 200
    # the page itself may be opened from anywhere (the token guards it)
    page = f"GET /t/{t}/fit.html HTTP/1.1"
    assert send(r, page, [host(r), ("Sec-Fetch-Site", "cross-site")])[0] == 200
    body = json.dumps(SKELETON).encode()
    post = f"POST /t/{t}/api/skeleton HTTP/1.1"
    length = ("Content-Length", str(len(body)))
    out = fit_server.session.save_to
    for extra in (
        [("Origin", "http://evil.example")],
        [("Origin", "null")],
        [("Origin", f"http://127.0.0.1:{r.port + 1}")],
        [("Origin", f"http://127.0.0.1:{r.port}"), ("Origin", "http://evil.example")],
        [("Sec-Fetch-Site", "cross-site")],
        [("Sec-Fetch-Site", "none")],
        [("Origin", f"http://127.0.0.1:{r.port}"), ("Sec-Fetch-Site", "same-site")],
    ):
        assert send(r, post, [host(r), length, *extra], body)[0] == 403, extra
        assert not out.exists()
    ok = [("Origin", f"http://localhost:{r.port}"), ("Sec-Fetch-Site", "same-origin")]
    assert send(r, post, [host(r), length, *ok], body)[0] == 200
    assert out.exists()


@pytest.mark.parametrize(
    "headers, body, code",
    [
        ([("Content-Length", "abc")], b"{}", 400),
        ([("Content-Length", "-5")], b"{}", 400),
        ([("Content-Length", "2"), ("Content-Length", "2")], b"{}", 400),
        ([("Content-Length", "1e3")], b"{}", 400),
        ([("Content-Length", "9" * 30)], b"{}", 400),
        ([], b"", 400),
        ([("Content-Length", "0")], b"", 400),
        ([("Content-Length", str(64 << 20))], b"{}", 413),
        ([("Transfer-Encoding", "chunked")], b"2\r\n{}\r\n0\r\n\r\n", 411),
        ([("Content-Length", "100")], b"{}", 400),  # the body ends early
        ([("Content-Length", "100001")], b"[" * 100_000 + b"1", 400),  # nested too deeply
        ([("Content-Length", "4")], b"\xff\xfe{}", 400),  # not UTF-8
        ([("Content-Length", "5000")], b"9" * 5000, 400),  # an over-long integer
    ],
)
def test_malformed_bodies_are_answered_400(fit_server, headers, body, code, capfd):
    r = fit_server
    status, msg = send(r, f"POST /t/{r.token}/api/skeleton HTTP/1.1", [host(r), *headers], body)
    assert status == code, msg
    assert not r.session.save_to.exists()
    err = capfd.readouterr().err
    assert "Traceback" not in err and err == "", err


def test_closed_connections_are_silent_and_faults_one_line(capfd):
    import socket

    s = view_session(40)
    with start(s) as r:
        for _ in range(5):  # ask for frames, then hang up before reading them
            c = socket.create_connection(("127.0.0.1", r.port))
            c.sendall(
                f"GET /t/{r.token}/api/frames?from=0&count=40 HTTP/1.1\r\n"
                f"Host: 127.0.0.1:{r.port}\r\n\r\n".encode()
            )
            c.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
            c.close()  # reset
        c = socket.create_connection(("127.0.0.1", r.port))
        c.sendall(b"GET /t/")  # and mid-request
        c.close()
        time.sleep(0.5)
        assert capfd.readouterr().err == ""

        def broken(f: int) -> np.ndarray:
            raise RuntimeError("the deformer broke\nbadly")

        s.player.moving[0] = type(s.player.moving[0])("high-res", 8, lambda f, out, d: broken(f))
        status, msg = raw(r, f"/t/{r.token}/api/frames?from=0")
        assert status == 500 and b"RuntimeError" in msg
        assert raw(r, f"/t/{r.token}/api/scene")[0] == 200  # still serving
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and "RuntimeError: the deformer broke badly" in err, err
    assert r.token not in err and "Traceback" not in err


def test_post_saves_a_valid_skeleton_only(fit_server):
    t = fit_server.token
    out = fit_server.session.save_to
    bad = dict(SKELETON, parents=[-1, 0, 5, 1])
    status, msg = raw(fit_server, f"/t/{t}/api/skeleton", "POST", json.dumps(bad).encode())
    assert status == 400 and b"parents[2]" in msg and not out.exists()
    status, _ = raw(fit_server, f"/t/{t}/api/skeleton", "POST", b"{not json")
    assert status == 400 and not out.exists()
    status, _ = raw(fit_server, f"/t/{t}/api/elsewhere", "POST", b"{}")
    assert status == 404
    status, _ = raw(fit_server, "/t/bad/api/skeleton", "POST", json.dumps(SKELETON).encode())
    assert status == 403 and not out.exists()
    good = dict(SKELETON, positions=[[0.0, 0.0, 0.0]] * 4)
    status, msg = raw(fit_server, f"/t/{t}/api/skeleton", "POST", json.dumps(good).encode())
    assert status == 200 and json.loads(msg)["saved"] == str(out)
    assert read_skeleton(out)[0]["positions"] == good["positions"]


def view_session(n: int = 40, **kw: Any) -> Session:
    m = box_mesh()
    return Session(
        mode="view",
        layers={"high-res": m, "control": box_mesh(-1.2, 1.2)},
        motion=motion(n),
        animate={"high-res": lambda i: m.vertices + np.float32([0.5 * i, 0, 0])},
        **kw,
    )


def test_frames_are_binary_records_computed_on_demand():
    s = view_session(10)
    with start(s) as r:
        sc = json.loads(raw(r, f"/t/{r.token}/api/scene")[1])["clip"]
        assert sc["frames"] == 10 and sc["fps"] == 20.0 and sc["names"] == SKELETON["names"]
        lay = sc["layout"]
        assert lay["moving"] == [{"name": "high-res", "vertices": 8}]
        assert lay["floats_per_frame"] == 3 * (4 + 8) and sc["frame_bytes"] == 4 * 3 * 12
        status, data = raw(r, f"/t/{r.token}/api/frames?from=2&count=3&step=3")
        assert status == 200
        rec = np.frombuffer(data, "<f4").reshape(3, 12, 3)  # frames 2, 5, 8
        mo = motion(10)
        for k, f in enumerate((2, 5, 8)):
            np.testing.assert_allclose(rec[k, :4], mo["frames"][f], atol=1e-6)
            np.testing.assert_allclose(
                rec[k, 4:], box_mesh().vertices + np.float32([0.5 * f, 0, 0])
            )
        # the count is cut at the clip's end; out-of-range and malformed numbers are 400
        assert len(raw(r, f"/t/{r.token}/api/frames?from=8&count=50")[1]) == 2 * 144
        for q in ("from=10", "from=-1", "from=abc", "from=1e3", "from=1&count=0",
                  "from=1&step=0", "count=3", "from=1&from=2", "from=" + "9" * 400):  # fmt: skip
            status, msg = raw(r, f"/t/{r.token}/api/frames?{q}")
            assert status == 400, (q, msg)
        # static layers come as binary arrays too
        faces = np.frombuffer(raw(r, f"/t/{r.token}/api/layer/control/faces.bin")[1], "<u4")
        np.testing.assert_array_equal(faces.reshape(-1, 3), box_mesh().faces)
        rest = np.frombuffer(raw(r, f"/t/{r.token}/api/layer/control/rest.bin")[1], "<f4")
        np.testing.assert_array_equal(rest.reshape(-1, 3), box_mesh(-1.2, 1.2).vertices)
        assert raw(r, f"/t/{r.token}/api/layer/control/uv.bin")[0] == 404  # no UVs
        assert raw(r, f"/t/{r.token}/api/texture.png")[0] == 404
        assert raw(r, f"/t/{r.token}/api/motion")[0] == 404  # no JSON of the whole clip


def test_frame_memory_is_bounded_whatever_the_clip_length():
    from layeranim_rs.web import player

    p = player.from_positions(["a", "b"], [-1, 0], 30.0, np.zeros((1_000_000, 2, 3)))
    assert p.memory_bound == player.CONCURRENT_CHUNKS * player.CHUNK_BYTES
    buf, n = p.chunk(0, 10**9)
    p.release()
    assert n == p.max_chunk_frames and buf.nbytes <= player.CHUNK_BYTES
    # a frame larger than a chunk still goes, alone
    n_big = player.CHUNK_BYTES // 12 + 5
    big = player.from_positions(
        ["a"], [-1], 30.0, np.zeros((3, 1, 3)), {"x": (n_big, lambda f: np.zeros((n_big, 3)))}
    )
    buf, n = big.chunk(0, 3)
    big.release()
    assert n == 1 and big.memory_bound == 2 * big.bytes_per_frame


def test_paper_colourings_come_from_the_core():
    from layeranim_rs.render import segment_colors
    from layeranim_rs.web.player import FALLBACK_RGB, paper_colorings

    tri = la.TriMesh(np.float32([[0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.uint32([[0, 1, 2]]))

    class Model:  # high-res vertices 3 and 4 lie beyond tri's normal volumes
        highres = la.TriMesh(
            np.float32(
                [[0.2, 0.2, 0.1], [0.3, 0.2, 0.1], [0.2, 0.3, 0.1], [3, 3, 0.1], [3.1, 3, 0.1]]
            ),
            np.uint32([[0, 1, 2], [1, 3, 4], [0, 1, 2]]),
        )
        surface_binding = la.SurfaceBinding.bind(highres, tri)
        control = box_mesh()  # (the segments need a closed control)
        skeleton_binding = la.SkeletonBinding.bind(
            control, la.Skeleton(["a", "b"], [-1, 0], np.array([[0, -0.8, 0.0], [0, 1.4, 0]]))
        )

    c = paper_colorings(Model)
    np.testing.assert_array_equal(
        c["high-res"]["fig9"], Model.surface_binding.face_colours(Model.highres)
    )
    np.testing.assert_array_equal(
        c["control"]["segments"],
        segment_colors(Model.control, Model.skeleton_binding.segments),
    )
    fb = set(Model.surface_binding.fallback_vertices.tolist())
    assert fb, "the open control leaves fallbacks"
    want = [any(int(v) in fb for v in f) for f in Model.highres.faces]
    got = [tuple(x) == FALLBACK_RGB for x in c["high-res"]["fallback"]]
    assert got == want


def test_initial_skeleton_runs_along_the_longest_axis():
    m = la.TriMesh(
        np.array([[0, 0, 0], [4, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32),
        np.array([[0, 1, 2], [0, 1, 3]], np.uint32),
    )
    sk = initial_skeleton(m, joints=3)
    xs = [p[0] for p in sk["positions"]]
    assert xs == sorted(xs) and xs[0] > 0 and xs[-1] < 4
    assert sk["parents"] == [-1, 0, 1]


# ------------------------------------------------------------- in a real browser


def _chromium() -> tuple[str, str]:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not browser or not driver:
        pytest.skip(
            "browser tests need Debian's chromium and chromium-driver "
            "(apt-get install chromium chromium-driver; `make ci-deps`)"
        )
    try:
        import selenium  # noqa: F401
    except ImportError:
        pytest.skip("browser tests need selenium (pip install selenium; `make ci-deps`)")
    return browser, driver


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    binary, driver_path = _chromium()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1400,900"):
        opts.add_argument(a)
    opts.add_argument("--disable-dev-shm-usage")
    opts.binary_location = binary
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(options=opts, service=Service(driver_path))
    try:
        yield d
    finally:
        d.quit()


def wait_for(d: Any, script: str, timeout: float = 20.0) -> Any:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = d.execute_script(script)
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for: {script}")


def console_errors(d: Any) -> list[dict[str, Any]]:
    return [e for e in d.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]


def joint_pixel(cam: dict[str, Any], p: list[float]) -> tuple[float, float]:
    q = np.asarray(p) - np.asarray(cam["eye"])
    return (
        cam["width"] / 2 + cam["focal"] * float(q @ np.asarray(cam["right"])),
        cam["height"] / 2 - cam["focal"] * float(q @ np.asarray(cam["up"])),
    )


def drag(d: Any, canvas_id: str, start: tuple[float, float], by: tuple[int, int]) -> None:
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    el = d.find_element(By.ID, canvas_id)
    w, h = el.size["width"], el.size["height"]
    # offsets are from the element's centre (W3C actions)
    ox, oy = round(start[0] - w / 2), round(start[1] - h / 2)
    (
        ActionChains(d, duration=50)
        .move_to_element_with_offset(el, ox, oy)
        .click_and_hold()
        .move_by_offset(by[0] // 2, by[1] // 2)
        .move_by_offset(by[0] - by[0] // 2, by[1] - by[1] // 2)
        .release()
        .perform()
    )


def test_fit_page_drag_in_front_view_moves_joint_in_its_plane(browser, fit_server):
    d = browser
    d.get(fit_server.url)
    wait_for(d, "return window.LA_STATE && window.LA_STATE.ready")
    scene = d.execute_script("return window.LA_STATE.scene")
    front = scene["views"]["front"]
    j = 3  # "arm": not hidden under another joint in the front view
    dx, dy = 37, -23
    drag(d, "view-front", joint_pixel(front, SKELETON["positions"][j]), (dx, dy))
    wait_for(d, "return window.LA_STATE.dirty")
    d.find_element("id", "save").click()
    wait_for(d, "return window.LA_STATE.saves === 1")
    saved = read_skeleton(fit_server.session.save_to)[0]
    moved = np.asarray(saved["positions"][j]) - np.asarray(SKELETON["positions"][j])
    f = front["focal"]
    # front view: right = +x, up = +y, depth (z) unchanged
    np.testing.assert_allclose(moved, [dx / f, -dy / f, 0.0], atol=1e-9)
    others = [i for i in range(4) if i != j]
    for i in others:  # unchanged (up to the offsets' round trip in the saved file)
        np.testing.assert_allclose(saved["positions"][i], SKELETON["positions"][i], atol=1e-12)
    assert saved["names"] == SKELETON["names"] and saved["parents"] == SKELETON["parents"]
    # hierarchy-ordered list, indented by depth
    items = d.execute_script(
        "return [...document.querySelectorAll('#joint-list li')].map(li => li.textContent)"
    )
    assert [s.split()[0] for s in items] == SKELETON["names"]
    assert items[2].startswith("    head")
    assert console_errors(d) == []


def test_fit_page_drag_in_side_view_keeps_x(browser, fit_server):
    d = browser
    d.get(fit_server.url)
    wait_for(d, "return window.LA_STATE && window.LA_STATE.ready")
    side = d.execute_script("return window.LA_STATE.scene.views.side")
    drag(d, "view-side", joint_pixel(side, SKELETON["positions"][2]), (-30, 18))
    wait_for(d, "return window.LA_STATE.dirty")
    sk = d.execute_script("return window.LA_STATE.skeleton")
    moved = np.asarray(sk["positions"][2]) - np.asarray(SKELETON["positions"][2])
    f = side["focal"]
    # side view: right = −z, up = +y
    np.testing.assert_allclose(moved, [0.0, -18 / f, 30 / f], atol=1e-9)
    assert console_errors(d) == []


BACKGROUND = np.array([233, 235, 239])  # the viewer's clear colour


def canvas_rgb(d: Any) -> np.ndarray:
    """The viewer's WebGL canvas as an RGB array (it keeps its drawing buffer)."""
    import base64

    from PIL import Image

    url = d.execute_script("return document.getElementById('view').toDataURL('image/png')")
    with Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))) as im:
        return np.asarray(im.convert("RGB"), dtype=np.int16)


def drawn(img: np.ndarray) -> np.ndarray:
    return np.abs(img - BACKGROUND).max(axis=-1) > 12


def grey_mesh(img: np.ndarray) -> int:
    """Pixels of the shaded grey high-res mesh: drawn, unsaturated, not dark (the
    skeleton is orange joints on near-black bones, the control blue)."""
    sat = img.max(axis=-1) - img.min(axis=-1)
    return int((drawn(img) & (sat < 30) & (img.mean(axis=-1) > 70)).sum())


def saturated(img: np.ndarray) -> int:
    return int((drawn(img) & (img.max(axis=-1) - img.min(axis=-1) > 70)).sum())


def test_viewer_plays_scrubs_and_toggles(browser):
    d = browser
    with start(view_session()) as r:
        d.get(r.url)
        wait_for(d, "return window.LA_STATE && window.LA_STATE.ready && window.LA_STATE.shown >= 0")
        assert d.execute_script("return window.LA_STATE.clip.fps") == 20.0
        wait_for(d, "return window.LA_STATE.shown >= 3")  # playing advances frames
        assert d.find_element("id", "frame-label").text.startswith("frame ")
        # pause, then scrub with the slider
        d.find_element("id", "play").click()
        assert d.execute_script("return window.LA_STATE.playing") is False
        d.execute_script(
            "const s = document.getElementById('slider'); s.value = '17';"
            "s.dispatchEvent(new Event('input'));"
        )
        wait_for(d, "return window.LA_STATE.shown === 17")
        assert "frame 17 / 39" in d.find_element("id", "frame-label").text
        # hiding every layer leaves the background alone
        for name in ("skeleton", "control", "high-res"):
            d.find_element("id", f"show-{name}").click()
        time.sleep(0.3)
        assert not drawn(canvas_rgb(d)).any()
        d.find_element("id", "show-skeleton").click()
        wait_for(d, "return true")
        time.sleep(0.3)
        assert drawn(canvas_rgb(d)).sum() > 20
        # play again: the frame moves on from 17
        d.find_element("id", "play").click()
        wait_for(d, "return window.LA_STATE.shown !== 17")
        assert console_errors(d) == []


def test_viewer_draws_the_texture(browser):
    d = browser
    b = box_mesh()
    uv = np.ascontiguousarray((b.vertices[:, :2] + 1) / 2, dtype=np.float32)
    textured = la.TriMesh(b.vertices, b.faces, uvs=uv, uv_faces=b.faces)
    tex = np.zeros((8, 8, 4), np.uint8)
    tex[..., 3] = 255
    tex[:, :4, 0] = 230  # left half red
    tex[:, 4:, 2] = 230  # right half blue
    s = Session(mode="view", layers={"high-res": textured}, motion=motion(4), texture=tex)
    with start(s) as r:
        d.get(r.url)
        wait_for(d, "return window.LA_STATE && window.LA_STATE.shown >= 0")
        d.find_element("id", "play").click()
        d.find_element("id", "show-skeleton").click()
        time.sleep(0.3)
        img = canvas_rgb(d)
        red = ((img[..., 0] > 120) & (img[..., 1] < 60) & (img[..., 2] < 60)).sum()
        blue = ((img[..., 2] > 120) & (img[..., 0] < 60) & (img[..., 1] < 60)).sum()
        assert red > 500 and blue > 500, (red, blue)
        d.find_element("id", "show-texture").click()
        time.sleep(0.3)
        assert saturated(canvas_rgb(d)) == 0  # plain grey without it
        assert console_errors(d) == []


def test_viewer_fallback_toggle_pan_and_zoom(browser):
    d = browser
    b = box_mesh()
    fallback = np.tile(np.uint8([200, 202, 210]), (12, 1))
    fallback[:6] = (225, 40, 40)  # as if half the faces had fallback vertices
    s = Session(
        mode="view", layers={"high-res": b}, motion=motion(4),
        colorings={"high-res": {"fallback": fallback}},
    )  # fmt: skip
    with start(s) as r:
        d.get(r.url)
        wait_for(d, "return window.LA_STATE && window.LA_STATE.shown >= 0")
        d.find_element("id", "play").click()
        d.find_element("id", "show-skeleton").click()
        # only the colourings the session has are offered
        shown = d.execute_script(
            "return ['fig-fig9', 'fig-segments', 'fig-fallback'].map("
            "(i) => document.getElementById(i).offsetParent !== null)"
        )
        assert shown == [False, False, True]
        time.sleep(0.3)
        plain = canvas_rgb(d)
        red = lambda im: int(((im[..., 0] > 150) & (im[..., 1] < 80) & (im[..., 2] < 80)).sum())  # noqa: E731
        assert red(plain) == 0
        d.find_element("id", "fig-fallback").click()
        wait_for(d, "return window.LA_STATE.colorings['high-res'] === 'fallback'")
        time.sleep(0.3)
        assert red(canvas_rgb(d)) > 500
        # the wheel zooms in: the box covers more of the canvas
        before = drawn(canvas_rgb(d)).sum()
        d.execute_script(
            "document.getElementById('view').dispatchEvent("
            "new WheelEvent('wheel', {deltaY: -300, bubbles: true, cancelable: true}))"
        )
        time.sleep(0.3)
        assert drawn(canvas_rgb(d)).sum() > 1.3 * before
        # shift-drag pans: the picture's centre of mass moves right with the drag
        img = drawn(canvas_rgb(d))
        x0 = np.nonzero(img)[1].mean()
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.keys import Keys

        el = d.find_element("id", "view")
        (
            ActionChains(d, duration=50)
            .move_to_element(el)
            .key_down(Keys.SHIFT)
            .click_and_hold()
            .move_by_offset(120, 0)
            .release()
            .key_up(Keys.SHIFT)
            .perform()
        )
        time.sleep(0.3)
        x1 = np.nonzero(drawn(canvas_rgb(d)))[1].mean()
        assert x1 > x0 + 60, (x0, x1)
        assert console_errors(d) == []


# ------------------------------------------------------------- the demo model


@pytest.fixture(scope="module")
def demo_files(tmp_path_factory: Any) -> dict[str, Any]:
    """The demo subject at a small size (20k faces) as a layered bundle, and a
    generated 5,000-frame clip as BVH."""
    from layeranim_rs.benchmarks.viewer import demo_model, generated_clip
    from layeranim_rs.motion import save_motion
    from layeranim_rs.pipeline.bundle import save_bundle
    from layeranim_rs.pipeline.layered import to_bundle

    d = tmp_path_factory.mktemp("demo")
    model = demo_model(20_000)
    save_bundle(to_bundle(model), d / "model.lam")
    save_motion(generated_clip(model.skeleton, 5000), d / "clip.bvh")
    return {
        "dir": d,
        "model": d / "model.lam",
        "clip": d / "clip.bvh",
        "faces": model.highres.n_faces,
    }


def test_view_command_on_a_bundle_deforms_every_layer(demo_files):
    from layeranim_rs.cli import build_parser
    from layeranim_rs.commands.view import build_session
    from layeranim_rs.motion import load_motion
    from layeranim_rs.pipeline.bundle import load_bundle
    from layeranim_rs.pipeline.layered import from_bundle

    args = build_parser().parse_args(
        ["view", str(demo_files["model"]), "--motion", str(demo_files["clip"])]
    )
    s = build_session(args)
    p = s.player
    assert p is not None and p.n_frames == 5000 and round(p.fps) == 120
    assert [m.name for m in p.moving] == ["control", "high-res"]
    assert set(s.colorings) == {"high-res", "control"}
    assert set(s.colorings["high-res"]) == {"fig9", "fallback"}
    # the streamed frame is the layered model's own deformation of that frame
    model = from_bundle(load_bundle(demo_files["model"]), "m")
    motion = load_motion(demo_files["clip"])
    buf, _n = p.chunk(4321, 1)
    p.release()
    (_f, control, highres) = next(model.animate(motion, range(4321, 4322)))
    j3, c3 = 3 * p.n_joints, 3 * model.control.n_vertices
    np.testing.assert_array_equal(buf[j3 : j3 + c3], control.reshape(-1))
    np.testing.assert_array_equal(buf[j3 + c3 :], highres.reshape(-1))
    joints = model.skeleton.fk(motion.pose(4321))[0]
    np.testing.assert_allclose(buf[:j3].reshape(-1, 3), joints, atol=1e-5)


def test_view_command_refuses_bad_motions_in_one_line(demo_files, tmp_path):
    import subprocess
    import sys

    (tmp_path / "deep.json").write_text("[" * 100_000)
    (tmp_path / "pos.json").write_text(json.dumps(motion(3)))
    (tmp_path / "cut.json").write_text('{"fps": 30, "frames": [[[0, 0')
    for name, says in (
        ("deep.json", "nested too deeply"),
        ("pos.json", "joint positions alone cannot drive a layered model"),
        ("cut.json", "cut.json:1:"),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "layeranim_rs", "view", str(demo_files["model"]),
             "--motion", str(tmp_path / name), "--no-browser"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
        assert says in r.stderr and "Traceback" not in r.stderr


def test_a_clip_on_a_still_mesh_moves_the_skeleton_only():
    from layeranim_rs.benchmarks.viewer import generated_clip
    from layeranim_rs.web.player import from_motion

    sk = la.Skeleton(["a", "b", "c"], [-1, 0, 1], np.array([[0, 0, 0], [0, 1.0, 0], [0, 1, 0]]))
    mo = generated_clip(sk, 50)
    p = from_motion(mo)
    buf, _n = p.chunk(3, 4, step=10)  # frames 3, 13, 23, 33
    p.release()
    np.testing.assert_allclose(buf.reshape(4, 3, 3), mo.joint_positions()[3:34:10], atol=1e-5)
    s = Session(mode="view", layers={"high-res": box_mesh()}, player=p)
    assert s.scene()["layers"][0]["animated"] is False


def rss(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS")


def test_viewer_plays_the_demo_model(browser, demo_files):
    import os
    import signal
    import subprocess
    import sys
    import threading

    from selenium.webdriver.common.action_chains import ActionChains

    shots = demo_files["dir"]
    d = browser
    p = subprocess.Popen(
        [sys.executable, "-m", "layeranim_rs", "view", str(demo_files["model"]),
         "--motion", str(demo_files["clip"]), "--no-browser"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )  # fmt: skip
    try:
        assert p.stdout is not None
        lines = [p.stdout.readline() for _ in range(3)]
        url = lines[0].split("open ", 1)[1].strip()
        assert "5,000 frames at 120 fps" in lines[1], lines
        d.get(url)
        # mesh pixels, not only the skeleton, within 2 s of opening (page clock)
        wait_for(d, "return window.LA_STATE && window.LA_STATE.firstMeshAt !== null", 10)
        first = d.execute_script("return window.LA_STATE.firstMeshAt")
        img = canvas_rgb(d)
        assert grey_mesh(img) > 3000, grey_mesh(img)
        assert first < 2000, f"first mesh frame drawn {first:.0f} ms after opening"
        scene = d.execute_script("return window.LA_STATE.scene")
        bound = scene["clip"]["server_frame_memory"]
        assert scene["clip"]["frames"] == 5000
        assert d.find_element("id", "status").text.startswith("5000 frames at 120 fps")
        # playback: frames advance, while the server's memory stays within the bound
        base = rss(p.pid)
        peak = [base]
        stop = threading.Event()

        def sample() -> None:
            while not stop.wait(0.02):
                peak[0] = max(peak[0], rss(p.pid))

        t = threading.Thread(target=sample, daemon=True)
        t.start()
        seen = set()
        t0, f0 = time.monotonic(), d.execute_script("return window.LA_STATE.frame")
        while time.monotonic() < t0 + 4:
            seen.add(d.execute_script("return window.LA_STATE.shown"))
            time.sleep(0.1)
        f1, dt = d.execute_script("return window.LA_STATE.frame"), time.monotonic() - t0
        stop.set()
        t.join()
        # new frames are drawn, and the playhead keeps the clip's time (120 fps):
        # when drawing is slow (software WebGL on a busy machine) frames are skipped
        assert len(seen) >= 4, sorted(seen)
        assert f1 - f0 > 0.5 * 120 * dt, (f0, f1, dt)
        assert peak[0] - base <= bound, (peak[0] - base, bound)
        d.save_screenshot(str(shots / "playing.png"))
        # orbiting changes the picture
        d.find_element("id", "play").click()
        time.sleep(0.5)
        before = canvas_rgb(d)
        el = d.find_element("id", "view")
        ActionChains(d, duration=50).move_to_element(el).click_and_hold().move_by_offset(
            160, 40
        ).release().perform()
        time.sleep(0.5)
        after = canvas_rgb(d)
        changed = (np.abs(after - before).max(axis=-1) > 30).mean()
        assert changed > 0.01, changed
        d.save_screenshot(str(shots / "orbited.png"))
        # fig. 9 colours the high-res mesh by control triangle
        grey_before, sat_before = grey_mesh(after), saturated(after)
        d.find_element("id", "fig-fig9").click()
        wait_for(d, "return window.LA_STATE.colorings['high-res'] === 'fig9'")
        time.sleep(0.5)
        fig9 = canvas_rgb(d)
        assert saturated(fig9) > sat_before + 3000, (saturated(fig9), sat_before)
        assert grey_mesh(fig9) < grey_before / 3
        d.save_screenshot(str(shots / "fig9.png"))
        d.find_element("id", "fig-segments").click()
        wait_for(d, "return window.LA_STATE.colorings.control === 'segments'")
        d.find_element("id", "show-high-res").click()
        time.sleep(0.5)
        d.save_screenshot(str(shots / "segments.png"))
        assert console_errors(d) == []
        d.get("about:blank")  # close the page: its connections go away
        time.sleep(0.5)
    finally:
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
    assert p.returncode == 0 and "stopped" in out
    assert err == "", err  # a clean terminal: no tracebacks from closed connections
    print(f"screenshots in {shots}; first mesh frame at {first:.0f} ms")


# ------------------------------------------------------------- the commands


def _serve_cli(argv: list[str]) -> Iterator[tuple[str, Any]]:
    import os
    import signal
    import subprocess
    import sys

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(
        [sys.executable, "-m", "layeranim_rs", *argv, "--no-browser"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        url = None
        assert p.stdout is not None
        for line in p.stdout:
            if "open http://" in line:
                url = line.split("open ", 1)[1].strip()
                break
        assert url, p.stderr.read() if p.stderr else "no URL printed"
        yield url, p
        p.send_signal(signal.SIGINT)  # Ctrl-C
        out, _ = p.communicate(timeout=20)
        assert p.returncode == 0
        assert "stopped" in out
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def _get(url: str) -> tuple[int, bytes]:
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def test_fit_command_serves_prints_url_and_stops_on_ctrl_c(tmp_path):
    la.save_mesh(box_mesh(), tmp_path / "box.ply")
    (tmp_path / "s.json").write_text(json.dumps(SKELETON))
    argv = ["fit", str(tmp_path / "box.ply"), "--skeleton", str(tmp_path / "s.json")]
    for url, _ in _serve_cli([*argv, "-o", str(tmp_path / "out.json")]):
        assert url.startswith("http://127.0.0.1:") and url.endswith("/fit.html")
        status, page = _get(url)
        assert status == 200 and b"layeranim fit" in page
        base = url.rsplit("/", 1)[0]
        assert json.loads(_get(base + "/api/skeleton")[1]) == SKELETON
        assert _get(url.replace("/t/", "/x/"))[0] == 403


def test_fit_command_starts_from_the_automatic_fit(tmp_path):
    from layeranim_rs.cli import build_parser
    from layeranim_rs.commands.fit import build_session

    # a capsule-like rod along y, radius 0.2, from y = -1 to 1
    th, y = np.meshgrid(np.linspace(0, 2 * np.pi, 24, endpoint=False), np.linspace(-1, 1, 30))
    v = np.stack([0.2 * np.cos(th), y, 0.2 * np.sin(th)], -1).reshape(-1, 3).astype(np.float32)
    f = [
        t
        for i in range(29)
        for j in range(24)
        for t in (
            [i * 24 + j, (i + 1) * 24 + j, i * 24 + (j + 1) % 24],
            [i * 24 + (j + 1) % 24, (i + 1) * 24 + j, (i + 1) * 24 + (j + 1) % 24],
        )
    ]
    la.save_mesh(la.TriMesh(v, np.array(f, np.uint32)), tmp_path / "rod.ply")
    args = build_parser().parse_args(["fit", str(tmp_path / "rod.ply"), "--template", "chain"])
    s = build_session(args)
    assert s.save_to == tmp_path / "rod.skeleton.json"
    pos = np.asarray(s.skeleton["positions"])
    assert len(pos) >= 3
    assert (np.abs(pos[:, [0, 2]]) < 0.2).all(), "the chain runs inside the rod"
    assert np.ptp(pos[:, 1]) > 1.0, "along its length"


def test_view_command_serves_the_motion(tmp_path):
    la.save_mesh(box_mesh(), tmp_path / "box.ply")
    (tmp_path / "m.json").write_text(json.dumps(motion(5)))
    for url, _ in _serve_cli(
        ["view", str(tmp_path / "box.ply"), "--motion", str(tmp_path / "m.json")]
    ):
        assert url.endswith("/view.html")
        base = url.rsplit("/", 1)[0]
        clip = json.loads(_get(base + "/api/scene")[1])["clip"]
        assert clip["fps"] == 20.0 and clip["frames"] == 5
        assert len(_get(base + "/api/frames?from=0&count=5")[1]) == 5 * 4 * 3 * 4


# ------------------------------------------------------------- the project's skeleton


def rotated_skeleton() -> la.Skeleton:
    """Three joints whose rest rotations are not the identity (offsets in the
    parents' rotated frames)."""
    s, c = np.sin(np.pi / 8), np.cos(np.pi / 8)
    rots = np.array([[0, 0, s, c], [s, 0, 0, c], [0, 0, 0, 1]], np.float64)
    off = np.array([[0.1, 0.2, 0.3], [0.0, 0.5, 0.0], [0.0, 0.4, 0.1]], np.float64)
    return la.Skeleton(["root", "mid", "tip"], [-1, 0, 1], off, rots)


def test_simple_form_round_trips_through_the_project_skeleton(tmp_path):
    from layeranim_rs.io import load_skeleton
    from layeranim_rs.web.adapter import simple_to_skeleton, skeleton_to_simple, write_skeleton

    sk = rotated_skeleton()
    simple = skeleton_to_simple(sk)
    np.testing.assert_allclose(simple["positions"], sk.rest_positions())
    moved = dict(
        simple, positions=[[x + 0.25 * i, y, z] for i, (x, y, z) in enumerate(simple["positions"])]
    )
    back = simple_to_skeleton(moved, like=sk)
    np.testing.assert_allclose(back.rest_positions(), moved["positions"], atol=1e-12)
    np.testing.assert_allclose(back.rest_rotations, sk.rest_rotations)
    write_skeleton(moved, tmp_path / "s.json", like=sk)
    again = load_skeleton(tmp_path / "s.json")
    np.testing.assert_allclose(again.rest_positions(), moved["positions"], atol=1e-9)
    assert read_skeleton(tmp_path / "s.json")[1] is not None  # the project's format
    with pytest.raises(ValueError, match="differ"):
        simple_to_skeleton(dict(moved, names=["a", "b", "c"]), like=sk)


def test_fit_session_with_a_project_skeleton_saves_its_format(tmp_path):
    from layeranim_rs.io import load_skeleton

    sk = rotated_skeleton()
    s = Session(
        mode="fit", layers={"high-res": box_mesh()}, skeleton=sk, save_to=tmp_path / "o.json"
    )
    with start(s) as r:
        body = dict(s.skeleton, positions=[[0.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.9, 0.0]])
        status, _ = raw(r, f"/t/{r.token}/api/skeleton", "POST", json.dumps(body).encode())
    assert status == 200
    saved = load_skeleton(tmp_path / "o.json")
    np.testing.assert_allclose(saved.rest_positions(), body["positions"], atol=1e-9)
    np.testing.assert_allclose(saved.rest_rotations, sk.rest_rotations)


def test_viewer_reads_a_bvh_clip(shared_data):
    from tests.conftest import need

    from layeranim_rs.web.adapter import read_motion

    path = need(shared_data / "mocap_bvh" / "cmu" / "02_01.bvh")
    head = path.read_text().split("MOTION", 1)[1].split("\n")[:4]
    n = int(next(x for x in head if x.startswith("Frames:")).split()[1])
    dt = float(next(x for x in head if x.startswith("Frame Time:")).split()[2])
    m = read_motion(path, scale="cmu")
    assert m["fps"] == pytest.approx(1 / dt)
    frames = np.asarray(m["frames"])
    assert frames.shape[0] == n and frames.shape[2] == 3
    assert len(m["names"]) == frames.shape[1] and m["parents"][0] == -1
    assert 1.2 < np.ptp(frames[0, :, 1]) < 2.2, "a person, in metres"
