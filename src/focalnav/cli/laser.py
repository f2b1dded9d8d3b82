"""``focalnav laser``: the laser ranging system on a user's own table and images.

- ``focalnav laser calibrate TABLE.csv --out cal.json [--method lagrange|local|pchip|triangulation]``
- ``focalnav laser range IMAGE... --calibration cal.json [--detector faithful|robust] [--json]``
- ``focalnav laser distance PIXEL... --calibration cal.json [--json]``

Each command calls one library function of :mod:`focalnav.systems.laser` and prints.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from focalnav.core.errors import InputError


def _num(v: float) -> float | None:
    return None if math.isnan(v) else round(float(v), 6)


def _estimate(e) -> dict:
    return {"position_px": _num(e.position), "distance_m": _num(e.distance_m), "status": e.status}


def _text(e) -> str:
    if e.status == "missing":
        return "no dot"
    if e.status == "ok":
        return f"pos {e.position:.2f} px -> {e.distance_m:.3f} m"
    return f"pos {e.position:.2f} px -> outside the calibrated range ({e.status})"


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from focalnav.systems.laser.calibration import calibrate_file

    cal = calibrate_file(args.table, args.out, method=args.method)
    lo, hi = cal.span
    extra = f", fit rms {100 * cal.fit_rms:.2f} %" if cal.method == "triangulation" else ""
    print(f"{args.out}: {cal.method} over {len(cal.positions)} points, positions {lo:g}..{hi:g} px,"
          f" distances {cal.distances_m.min():g}..{cal.distances_m.max():g} m{extra}")
    return 0


def _cmd_range(args: argparse.Namespace) -> int:
    from focalnav.systems.laser.calibration import Calibration
    from focalnav.systems.laser.controller import decide
    from focalnav.systems.laser.ranging import range_frame, read_rgb

    cal = Calibration.load(args.calibration)
    rows = []
    for path in args.images:
        fr = range_frame(read_rgb(path), cal, detector=args.detector)
        dec = decide(cal.obstacle_distance(fr.left), cal.obstacle_distance(fr.right), rng=0)
        rows.append((path, fr, dec))
    if args.json:
        print(json.dumps([{"image": str(p), "detector": fr.detection.detector,
                           "left": {**_estimate(fr.left), "col": _num(fr.detection.left_col)},
                           "right": {**_estimate(fr.right), "col": _num(fr.detection.right_col)},
                           "decision": dec.action, "turn_deg": round(math.degrees(dec.turn_rad), 3)}
                          for p, fr, dec in rows], indent=2))
        return 0
    for p, fr, dec in rows:
        turn = f" {math.degrees(dec.turn_rad):+.1f} deg" if dec.action != "forward" else ""
        print(f"{p}: left {_text(fr.left)}; right {_text(fr.right)}; decision {dec.action}{turn}")
    return 0


def _cmd_distance(args: argparse.Namespace) -> int:
    from focalnav.systems.laser.calibration import Calibration

    cal = Calibration.load(args.calibration)
    values = []
    for text in args.pixels:
        try:
            v = float(text)
        except ValueError:
            raise InputError(f"pixel position {text!r} is not a number") from None
        if math.isinf(v):
            raise InputError(f"pixel position {text!r} is not finite")
        values.append(v)
    ests = [cal.estimate(v) for v in values]
    if args.json:
        print(json.dumps([_estimate(e) for e in ests], indent=2))
        return 0
    for e in ests:
        print(_text(e))
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``laser calibrate|range|distance`` to the top-level subparsers."""
    from focalnav.systems.laser.calibration import METHODS
    from focalnav.systems.laser.detect import DETECTORS

    laser = sub.add_parser("laser", help="the laser system: calibrate a table, range dots in your images")
    lsub = laser.add_subparsers(dest="laser_command", metavar="LASER_COMMAND", required=True)
    cal = lsub.add_parser("calibrate", help="fit a pixel -> distance table and save it as JSON",
                          description="Read a two-column table (pixel position, distance in m; CSV or"
                                      " whitespace, optional header) and save the fitted calibration.")
    cal.add_argument("table", type=Path, metavar="TABLE.csv")
    cal.add_argument("--out", type=Path, required=True, metavar="cal.json")
    cal.add_argument("--method", choices=METHODS, default="lagrange",
                     help="ranging method (default: the paper's global Lagrange polynomial)")
    cal.set_defaults(handler=_cmd_calibrate)
    rng = lsub.add_parser("range", help="the two dots' positions, distances and the decision per image",
                          description="Detect the two laser dots in each colour image (PNG, JPEG or an"
                                      " (H, W, 3) uint8 .npy) and range them.")
    rng.add_argument("images", nargs="+", type=Path, metavar="IMAGE")
    rng.add_argument("--calibration", type=Path, required=True, metavar="cal.json")
    rng.add_argument("--detector", choices=DETECTORS, default="robust",
                     help="robust (default) or faithful (the paper's Algorithms 1-2)")
    rng.add_argument("--json", action="store_true", help="print JSON")
    rng.set_defaults(handler=_cmd_range)
    dist = lsub.add_parser("distance", help="distances for given pixel positions",
                           description="Distance for each pixel position; positions outside the"
                                       " calibrated range are flagged, not extrapolated.")
    dist.add_argument("pixels", nargs="+", metavar="PIXEL")
    dist.add_argument("--calibration", type=Path, required=True, metavar="cal.json")
    dist.add_argument("--json", action="store_true", help="print JSON")
    dist.set_defaults(handler=_cmd_distance)


__all__ = ["add_commands"]
