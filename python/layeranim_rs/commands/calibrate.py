"""``layeranim calibrate REC --radius R``: σ of the sensor from a scanned sphere."""

from __future__ import annotations

import argparse
import json
from typing import Any

from layeranim_rs.io.atomic import write_bytes
from layeranim_rs.sensor import calibration, link


def register(sub: Any) -> None:
    p = sub.add_parser(
        "calibrate",
        help="estimate the sensor's σ from a scan of a sphere of known radius",
        description=(
            "Fit a sphere of the known --radius to every valid point of the recording REC "
            "(outliers beyond --trim × rms dropped), and report σ (the rms residual) with "
            "the fusion parameters it implies: d_max = max(3σ, 4 × voxel) and weight 1/σ²."
        ),
    )
    p.add_argument("recording", metavar="REC", help="recording folder of a sphere scan")
    p.add_argument("--radius", type=float, required=True, help="the sphere's radius")
    p.add_argument("--voxel", type=float, help="fusion voxel size, for d_max")
    p.add_argument("--trim", type=float, default=4.0, help="outlier cut, × rms (default 4)")
    p.add_argument("-o", "--output", metavar="JSON", help="also write the result here")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    rec = link.Recording(args.recording)
    cal = calibration.calibrate(rec.frames, args.radius, args.trim)
    d = cal.as_dict()
    d["fusion"] = cal.fusion_parameters(args.voxel)
    d["recording"] = str(args.recording)
    if args.output:
        write_bytes(args.output, json.dumps(d, indent=1).encode())
    if args.json:
        print(json.dumps(d))
        return 0
    f = d["fusion"]
    print(f"{args.recording}: {cal.points:,} points ({cal.rejected:,} outliers dropped)")
    print(f"  sigma (rms residual)  {cal.sigma:.6g}")
    print(f"  fitted radius         {cal.fitted_radius:.6g}  (known {cal.radius:.6g})")
    print(f"  centre                ({', '.join(f'{x:.6g}' for x in cal.center)})")
    print(f"  fusion d_max          {f['d_max']:.6g}")
    print(f"  fusion weight         {f['weight']:.6g}  (1/σ²)")
    return 0
