"""The viewer's server: frames per second streamed to a client, the time to the
first frame, and the server's memory, on the demo subject decimated to 60k faces
with a generated clip; the peer is the earlier design (a software-rendered PNG per
layer and frame).

``python -m layeranim_rs.benchmarks.viewer`` prints a Markdown table. The client
runs in its own process and fetches what the page fetches (``api/scene``, the
layers' faces, then ``api/frames`` chunks), over keep-alive connections.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np

CLIENT = r"""
import http.client, json, sys, threading, time
port, token = sys.argv[1], sys.argv[2]
frames, conns, chunk = (int(x) for x in sys.argv[3:6])
base = "/t/%s/" % token
def get(c, path):
    c.request("GET", base + path, headers={"Host": "127.0.0.1:" + port})
    r = c.getresponse(); data = r.read()
    assert r.status == 200, (path, r.status, data[:200])
    return data
t0 = time.perf_counter()
c = http.client.HTTPConnection("127.0.0.1", int(port))
scene = json.loads(get(c, "api/scene"))
for l in scene["layers"]:
    get(c, "api/layer/%s/faces.bin" % l["name"])
get(c, "api/frames?from=0&count=2")
first = time.perf_counter() - t0
got = [0]
def run(k):
    cc = http.client.HTTPConnection("127.0.0.1", int(port))
    f = k * chunk
    while f < frames:
        data = get(cc, "api/frames?from=%d&count=%d" % (f, chunk))
        got[0] += len(data) // scene["clip"]["frame_bytes"]
        f += conns * chunk
t1 = time.perf_counter()
ts = [threading.Thread(target=run, args=(k,)) for k in range(conns)]
[t.start() for t in ts]; [t.join() for t in ts]
print(json.dumps({"first": first, "fps": got[0] / (time.perf_counter() - t1), "frames": got[0]}))
"""


def demo_model(faces: int = 60_000) -> Any:
    """The demo subject (procedural humanoid) decimated to ``faces``, with the biped
    fitted and both bindings (what ``layeranim demo`` builds, without the scan)."""
    from layeranim_rs.fusion import decimate
    from layeranim_rs.pipeline.layered import build
    from layeranim_rs.pipeline.library import demo_subject

    subject, _ = demo_subject()
    model, _ = build(decimate(subject, target_faces=faces), library="biped")
    return model


def generated_clip(skeleton: Any, frames: int, fps: float = 120.0) -> Any:
    """A clip of any length on ``skeleton``: every joint swings on its own phase and
    the root walks a wide circle (no two frames alike)."""
    import layeranim_rs as la
    from layeranim_rs.motion import Motion

    n, j = frames, skeleton.n_joints
    t = np.arange(n) / fps
    ang = np.zeros((n, j, 3))
    k = np.arange(1, j)
    ang[:, 1:, 0] = 30 * np.sin(2 * np.pi * 0.8 * t[:, None] + k)
    ang[:, 1:, 2] = 15 * np.sin(2 * np.pi * 0.5 * t[:, None] + 2 * k)
    rot = la.euler_to_quat(ang.reshape(-1, 3), "XYZ").reshape(n, j, 4)
    rest = skeleton.rest_positions()[skeleton.root]
    walk = np.stack([0.6 * np.sin(0.3 * t), 0.03 * np.sin(4 * t), 0.6 * np.cos(0.3 * t) - 0.6], 1)
    return Motion(skeleton, rot, rest + walk, 1.0 / fps)


def _rss() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


def main() -> None:
    from layeranim_rs.render import render_image
    from layeranim_rs.web.player import from_model, paper_colorings
    from layeranim_rs.web.server import Session, start

    model = demo_model()
    n = 1200
    clip = from_model(model, generated_clip(model.skeleton, n))
    s = Session(
        mode="view",
        layers={"high-res": model.highres, "control": model.control},
        player=clip,
        colorings=paper_colorings(model),
    )
    rows = []
    rss0 = _rss()
    peak = [rss0]
    done = threading.Event()

    def sample() -> None:  # the server's resident memory while it streams
        while not done.wait(0.02):
            peak[0] = max(peak[0], _rss())

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    with start(s) as r:
        for conns, chunk in ((1, 1), (1, 8), (2, 8)):
            out = subprocess.run(
                [
                    sys.executable,
                    "-c",
                    CLIENT,
                    str(r.port),
                    r.token,
                    str(n),
                    str(conns),
                    str(chunk),
                ],
                capture_output=True,
                text=True,
                check=True,
            )
            res = json.loads(out.stdout)
            rows.append(
                (
                    f"WebGL page's server: {conns} connection(s), chunks of {chunk}",
                    res["fps"],
                    res["first"] * 1000,
                )
            )
    done.set()
    sampler.join()
    # the earlier design: one software-rendered PNG per layer and frame
    from PIL import Image

    t = time.perf_counter()
    k = 6
    for f in range(k):
        buf, _ = clip.chunk(f, 1)
        clip.release()
        c3 = model.control.n_vertices * 3
        j3 = clip.n_joints * 3
        for mesh, verts in (
            (model.control, buf[j3 : j3 + c3].reshape(-1, 3)),
            (model.highres, buf[j3 + c3 :].reshape(-1, 3)),
        ):
            img = render_image(mesh, vertices=verts, size=(640, 480), background=(0, 0, 0, 0))
            Image.fromarray(img, "RGBA").save(io.BytesIO(), format="PNG", compress_level=1)
    png = k / (time.perf_counter() - t)
    rows.append(("peer: a server-rendered 640×480 PNG per layer and frame", png, float("nan")))
    load = os.getloadavg()[0]
    print(
        f"{model.highres.n_faces:,}-face high-res, {model.control.n_faces:,}-face control, "
        f"{clip.n_joints} joints, {n} frames, {clip.bytes_per_frame / 1024:.0f} KiB a frame; "
        f"{os.cpu_count()} cores, load average {load:.1f}\n"
    )
    print("| server | frames/s | first frame (ms) |")
    print("|---|---:|---:|")
    for name, fps, first in rows:
        print(f"| {name} | {fps:.1f} | {'—' if first != first else f'{first:.0f}'} |")
    print(
        f"\nserver RSS {rss0 / 2**20:.0f} MiB before streaming, {peak[0] / 2**20:.0f} MiB at "
        f"most while streaming (stated bound on frame memory: "
        f"{clip.memory_bound / 2**20:.0f} MiB)"
    )


if __name__ == "__main__":
    main()
