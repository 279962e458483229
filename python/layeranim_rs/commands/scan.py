"""``layeranim scan simulate|record|replay|patches``: the hand-held sensor (SPEC §4)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from layeranim_rs.io import load_mesh, save_mesh
from layeranim_rs.sensor import link, patches, simulator


def register(sub: Any) -> None:
    p = sub.add_parser(
        "scan",
        help="the hand-held stripe sensor: simulate, record, replay, make patches",
        description=(
            "The hand-held laser-stripe sensor on a 6-DOF tracker (SPEC §4). A recording "
            "REC is a folder (stream.bin, index.bin, meta.json; docs/sensor-protocol.md). "
            "Ports are pyserial URLs: /dev/ttyUSB0, loop://, socket://HOST:PORT, "
            "rfc2217://HOST:PORT."
        ),
    )
    s = p.add_subparsers(dest="scan_command", metavar="STEP", required=True)

    sim = s.add_parser(
        "simulate",
        help="scan a mesh with the simulated sensor",
        description=(
            "Sweep a virtual stripe sensor over MESH from many sides and write the frames "
            "to a recording (-o) and/or a serial port (--port) at the real line rate. "
            "Noise defaults scale with the mesh: range 2e-4 and tracker position 5e-4 of "
            "the bounding-box diagonal, tracker orientation 5e-4 rad."
        ),
    )
    sim.add_argument("mesh", metavar="MESH", help="mesh file to scan")
    sim.add_argument("-o", "--output", metavar="REC", help="recording folder to write")
    sim.add_argument("--port", metavar="URL", help="also send the stream to this port")
    sim.add_argument("--baud", type=int, default=link.DEFAULT_BAUD, help="line rate for --port")
    sim.add_argument("--fast", action="store_true", help="with --port: do not pace at line rate")
    sim.add_argument("--sweeps", type=int, default=24, help="number of sweeps (default 24)")
    sim.add_argument("--stripes", type=int, default=120, help="stripes per sweep (default 120)")
    sim.add_argument("--points", type=int, default=256, help="points per stripe (default 256)")
    sim.add_argument("--range-noise", type=float, help="σ of range, mesh units")
    sim.add_argument("--position-noise", type=float, help="σ of tracker position, mesh units")
    sim.add_argument("--orientation-noise", type=float, help="σ of tracker angle, radians")
    sim.add_argument("--dropout", type=float, default=0.0, help="random dropout probability")
    sim.add_argument(
        "--max-incidence", type=float, default=80.0, help="grazing cut-off, degrees (80)"
    )
    sim.add_argument("--standoff", type=float, help="sensor distance from the object")
    sim.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sim.set_defaults(run=run_simulate)

    rec = s.add_parser(
        "record",
        help="record a sensor stream from a port",
        description=(
            "Read frames from --port and write every byte and frame to REC as they "
            "arrive. Stops after --duration or --idle seconds, or on Ctrl-C. A device "
            "that disappears is reported and re-opened (unless --no-reconnect)."
        ),
    )
    rec.add_argument("--port", metavar="URL", required=True, help="pyserial URL or device")
    rec.add_argument("-o", "--output", metavar="REC", required=True, help="recording folder")
    rec.add_argument("--baud", type=int, default=link.DEFAULT_BAUD, help="baud rate")
    rec.add_argument("--duration", type=float, help="stop after this many seconds")
    rec.add_argument("--idle", type=float, help="stop after this many seconds without data")
    rec.add_argument("--no-reconnect", action="store_true", help="stop when the device is lost")
    rec.set_defaults(run=run_record)

    rep = s.add_parser(
        "replay",
        help="send a recording to a port, byte for byte",
        description="Send REC's raw stream to --port at the line rate of --baud.",
    )
    rep.add_argument("recording", metavar="REC")
    rep.add_argument("--port", metavar="URL", required=True)
    rep.add_argument("--baud", type=int, default=link.DEFAULT_BAUD)
    rep.add_argument("--fast", action="store_true", help="do not pace at line rate")
    rep.set_defaults(run=run_replay)

    pat = s.add_parser(
        "patches",
        help="stitch each sweep of a recording into a patch",
        description=(
            "Stitch the stripes of every sweep of REC into a triangle patch (never joining "
            "points farther apart than --max-edge-factor × the sampling resolution) with a "
            "per-vertex 'confidence', and write DIR/sweep_NNNN.ply (or --format obj)."
        ),
    )
    pat.add_argument("recording", metavar="REC")
    pat.add_argument("-o", "--output", metavar="DIR", required=True)
    pat.add_argument("--max-edge-factor", type=float, default=3.0)
    pat.add_argument("--resolution", type=float, help="sampling resolution (default: estimated)")
    pat.add_argument("--format", choices=["ply", "obj"], default="ply")
    pat.set_defaults(run=run_patches)


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_simulate(args: argparse.Namespace) -> int:
    if not args.output and not args.port:
        raise ValueError("give -o REC and/or --port URL")
    if args.output and Path(args.output).exists():
        raise FileExistsError(f"{args.output}: already exists")
    mesh = load_mesh(args.mesh)
    t0 = time.perf_counter()
    scan = simulator.simulate(
        mesh,
        sweeps=args.sweeps,
        stripes_per_sweep=args.stripes,
        points_per_stripe=args.points,
        range_noise=args.range_noise,
        position_noise=args.position_noise,
        orientation_noise=args.orientation_noise,
        dropout=args.dropout,
        max_incidence_deg=args.max_incidence,
        standoff=args.standoff,
        seed=args.seed,
    )
    c = scan.counts
    _say(
        f"simulated {len(scan.frames):,} stripes in {time.perf_counter() - t0:.2f} s: "
        f"{c['valid']:,} points (missed {c['missed']:,}, grazing {c['grazing']:,}, "
        f"occluded {c['occluded']:,}, dropped {c['dropped']:,}); true σ = {scan.sigma:.4g}"
    )
    if args.output:
        simulator.write_recording(scan, args.output)
        _say(f"wrote {args.output}")
    if args.port:
        secs = simulator.stream_seconds(scan, args.baud)
        _say(f"sending to {args.port} at {args.baud} baud ({secs:.1f} s)")
        simulator.stream_to_port(scan, args.port, args.baud, realtime=not args.fast)
    return 0


def run_record(args: argparse.Namespace) -> int:
    def on_event(ev: link.LinkEvent) -> None:
        _say(f"{ev.kind}: {ev.detail} (after {ev.byte:,} bytes)")

    rec = link.RecordingWriter(args.output, {"port": args.port, "baudrate": args.baud})
    lk = link.Link(
        args.port, args.baud, recording=rec, reconnect=not args.no_reconnect, on_event=on_event
    )
    try:
        lk.open()
        t0 = time.monotonic()
        while True:
            lk.run(duration=1.0)
            st = lk.stats.decoder
            _say(
                f"{len(lk.frames):,} frames, {st.bytes_in:,} bytes, {st.frames_missing:,} "
                f"lost, {st.crc_errors + st.header_errors:,} corrupt"
            )
            now = time.monotonic()
            if args.duration is not None and now - t0 >= args.duration:
                break
            if args.idle is not None and now - (lk.last_data or t0) >= args.idle:
                break
            if args.no_reconnect and not lk.connected:
                break
    except KeyboardInterrupt:
        _say("stopped")
    finally:
        lk.close()
    out = {"recording": args.output, **lk.stats.decoder.as_dict()}
    out["disconnects"] = lk.stats.disconnects
    print(json.dumps(out))
    return 0


def run_replay(args: argparse.Namespace) -> int:
    n = link.replay(args.recording, args.port, args.baud, realtime=not args.fast)
    _say(f"sent {n:,} bytes to {args.port}")
    return 0


def run_patches(args: argparse.Namespace) -> int:
    rec = link.Recording(args.recording)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    ps = patches.sweep_patches(rec.frames, args.max_edge_factor, args.resolution)
    for p in ps:
        path = out / f"sweep_{p.sweep:04d}.{args.format}"
        save_mesh(p.mesh, path)
        print(
            f"{path}: {p.mesh.n_vertices:,} vertices, {p.mesh.n_faces:,} faces, "
            f"resolution {p.resolution:.4g}"
        )
    _say(f"{len(ps)} patches from {len(rec.frames):,} frames in {len(rec.sweeps())} sweeps")
    return 0
