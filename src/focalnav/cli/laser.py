"""``focalnav laser``: the laser ranging system on a user's own tables and images.

- ``focalnav laser calibrate TABLE.csv [--right-table R.csv] --out cal.json [--method auto|lagrange|local|pchip|triangulation] [--overwrite]``
- ``focalnav laser calibrate-frames FRAME... --distances D1,D2,... --out DIR`` (or ``--list frames.csv``)
- ``focalnav laser detect IMAGE... [--calibration cal.json] [--json]``
- ``focalnav laser range IMAGE... --calibration cal.json [--detector faithful|robust] [--json]``
- ``focalnav laser distance PIXEL... --calibration cal.json [--pointer left|right] [--json]``

Each command calls library functions of :mod:`focalnav.systems.laser` and prints.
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


def _print_reports(title: str, reports) -> None:
    print(f"  {title}: leave-one-out error per method (each inner row held out)")
    for r in reports:
        loo = "n/a" if math.isnan(r.loo_rms_pct) else f"rms {r.loo_rms_pct:7.2f} %  max {r.loo_max_pct:7.2f} %"
        print(f"    {r.method:<14s} {loo}  {'monotone' if r.monotone else 'NOT monotone'}"
              f", overshoot {r.overshoot_m:.3g} m")
    for r in reports:
        for w in r.warnings:
            print(f"  warning: {w}")


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from focalnav.systems.laser.calibration import calibrate_file

    res = calibrate_file(args.table, args.out, method=args.method, right_table=args.right_table,
                         overwrite=args.overwrite)
    rig = res.calibration
    same = rig.left is rig.right
    for name, cal in (("both pointers", rig.left),) if same else (("left", rig.left), ("right", rig.right)):
        lo, hi = cal.span
        extra = f", fit rms {100 * cal.fit_rms:.2f} %" if cal.method == "triangulation" else ""
        chosen = " (auto: smallest leave-one-out error)" if args.method == "auto" else ""
        print(f"{args.out}: {name}: {cal.method}{chosen} over {len(cal.positions)} points, positions"
              f" {lo:g}..{hi:g} px, distances {cal.distances_m.min():g}..{cal.distances_m.max():g} m{extra}")
    _print_reports("table" if same else "left table", res.reports[0])
    if not same:
        _print_reports("right table", res.reports[1])
    return 0


def _cmd_calibrate_frames(args: argparse.Namespace) -> int:
    from focalnav.systems.laser.ranging import (
        calibrate_frames,
        parse_distances,
        read_frame_list,
        read_rgb,
        write_frames_calibration,
    )

    if args.list is not None:
        if args.frames or args.distances is not None:
            raise InputError("give either --list frames.csv or FRAME... with --distances, not both")
        paths, dists = read_frame_list(args.list)
    else:
        if not args.frames or args.distances is None:
            raise InputError("give FRAME... with --distances D1,D2,... (or --list frames.csv)")
        paths, dists = list(args.frames), parse_distances(args.distances)
        if len(paths) != len(dists):
            raise InputError(f"{len(paths)} frames but {len(dists)} distances; give one distance per frame")
    frames = [read_rgb(p) for p in paths]
    fc = calibrate_frames(frames, dists, method=args.method, names=[str(p) for p in paths])
    written = write_frames_calibration(fc, args.out, overwrite=args.overwrite)
    for side, name in enumerate(("left", "right")):
        cal, line = fc.calibration.pointers[side], fc.calibration.lines[side]
        ln = "" if line is None else f"; image line rms {line.rms_px:.2f} px (tolerance {line.tolerance_px:.1f} px)"
        print(f"{name}: {cal.method} over {len(cal.positions)} distances"
              f" {cal.distances_m.min():g}..{cal.distances_m.max():g} m{ln}")
        _print_reports(f"{name} table", fc.reports[side])
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _cmd_detect(args: argparse.Namespace) -> int:
    from focalnav.systems.laser.calibration import RigCalibration
    from focalnav.systems.laser.detect import detect_robust
    from focalnav.systems.laser.ranging import read_rgb

    lines = None
    if args.calibration is not None:
        rig = RigCalibration.load(args.calibration)
        lines = rig.lines if any(ln is not None for ln in rig.lines) else None
    rows = [(p, detect_robust(read_rgb(p), lines=lines)) for p in args.images]
    if args.json:
        print(json.dumps([{"image": str(p),
                           "left": {"col": _num(d.left_col), "row": _num(d.left_row)},
                           "right": {"col": _num(d.right_col), "row": _num(d.right_row)},
                           "dots": d.n_found, "candidates": d.n_candidates} for p, d in rows], indent=2))
        return 0
    for p, d in rows:
        if d.n_found == 0:
            print(f"{p}: no dot")
            continue
        parts = [f"{side} " + (f"col {c:.2f} row {r:.2f}" if math.isfinite(c) else "no dot")
                 for side, c, r in (("left", d.left_col, d.left_row), ("right", d.right_col, d.right_row))]
        print(f"{p}: " + "; ".join(parts))
    return 0


def _cmd_range(args: argparse.Namespace) -> int:
    from focalnav.io import is_recording, iter_images
    from focalnav.systems.laser.calibration import RigCalibration
    from focalnav.systems.laser.controller import decide
    from focalnav.systems.laser.ranging import range_frame, read_rgb

    rig = RigCalibration.load(args.calibration)
    rows = []
    for path in args.images:
        # a recording (video:clip.mp4, bag:run.bag:/camera, ...) is ranged frame by frame
        frames = (((f.name, f.image) for f in iter_images(path, colour=True)) if is_recording(path)
                  else [(path, read_rgb(path))])
        for name, rgb in frames:
            fr = range_frame(rgb, rig, detector=args.detector)
            dec = decide(*rig.obstacle_distances((fr.left, fr.right)), rng=0)
            rows.append((name, fr, dec))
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
    from focalnav.systems.laser.calibration import RigCalibration

    rig = RigCalibration.load(args.calibration)
    cal = rig.left if args.pointer == "left" else rig.right
    values = []
    for text in args.pixels:
        try:
            v = float(text)
        except ValueError:
            raise InputError(f"pixel position {text!r} is not a number") from None
        if not math.isfinite(v):  # NaN would read as "no dot", a result the user did not ask for
            raise InputError(f"pixel position {text!r} is not a finite number")
        values.append(v)
    ests = [cal.estimate(v) for v in values]
    if args.json:
        print(json.dumps([_estimate(e) for e in ests], indent=2))
        return 0
    for e in ests:
        print(_text(e))
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``laser calibrate|calibrate-frames|detect|range|distance`` to the top-level subparsers."""
    from focalnav.systems.laser.calibration import METHODS
    from focalnav.systems.laser.detect import DETECTORS

    methods = ("auto", *METHODS)
    method_help = ("ranging method (default auto: per pointer, the robust method -- local, pchip or"
                   " triangulation -- with the smallest leave-one-out error; lagrange is the paper's"
                   " global polynomial)")
    laser = sub.add_parser("laser", help="the laser system: calibrate, detect and range dots in your images")
    lsub = laser.add_subparsers(dest="laser_command", metavar="LASER_COMMAND", required=True)
    cal = lsub.add_parser("calibrate", help="fit pixel -> distance tables and save the calibration as JSON",
                          description="Read a two-column table (pixel position, distance in m; CSV or"
                                      " whitespace, optional header), report each method's leave-one-out"
                                      " error with warnings, and save the fitted calibration. One table"
                                      " serves both pointers unless --right-table gives the right one's.")
    cal.add_argument("table", type=Path, metavar="TABLE.csv", help="the left pointer's table (or both pointers'), 2 to 200 points")
    cal.add_argument("--right-table", type=Path, metavar="RIGHT.csv", help="the right pointer's own table")
    cal.add_argument("--out", type=Path, required=True, metavar="cal.json")
    cal.add_argument("--method", choices=methods, default="auto", help=method_help)
    cal.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    cal.set_defaults(handler=_cmd_calibrate)
    frm = lsub.add_parser("calibrate-frames", help="calibrate both pointers from frames of a wall at measured distances",
                          description="Detect both dots in colour frames of a flat surface square ahead at"
                                      " measured distances; write DIR/calibration.json (each pointer's table,"
                                      " fit and image line), DIR/table_left.csv, DIR/table_right.csv and a"
                                      " pixel-vs-distance plot per pointer (DIR/plot_left.png, plot_right.png).")
    frm.add_argument("frames", nargs="*", type=Path, metavar="FRAME")
    frm.add_argument("--distances", metavar="D1,D2,...", help="the surface's distance (m) in each frame, in order")
    frm.add_argument("--list", type=Path, metavar="frames.csv",
                     help="a CSV of frame,distance_m rows instead (paths relative to the CSV)")
    frm.add_argument("--out", type=Path, required=True, metavar="DIR")
    frm.add_argument("--method", choices=methods, default="auto", help=method_help)
    frm.add_argument("--overwrite", action="store_true", help="replace existing files in DIR")
    frm.set_defaults(handler=_cmd_calibrate_frames)
    det = lsub.add_parser("detect", help="find the laser dots in images (no calibration needed)",
                          description="Find the two laser dots (saturated core, laser-red halo on all sides,"
                                      " an ordinary surface beyond) in each colour image; 'no dot' where"
                                      " there is none. With --calibration, each dot must lie on its"
                                      " pointer's image line.")
    det.add_argument("images", nargs="+", type=Path, metavar="IMAGE")
    det.add_argument("--calibration", type=Path, metavar="cal.json", help="keep to each pointer's image line")
    det.add_argument("--json", action="store_true", help="print JSON")
    det.set_defaults(handler=_cmd_detect)
    rng = lsub.add_parser("range", help="the two dots' positions, distances and the decision per image",
                          description="Detect the two laser dots in each colour image (PNG, JPEG or an"
                                      " (H, W, 3) uint8 .npy) and range each with its pointer's calibration."
                                      " A dot nearer than the calibrated range counts as too near (the"
                                      " decision stops and turns); a missing dot sees nothing on its side.")
    rng.add_argument("images", nargs="+", type=Path, metavar="IMAGE",
                     help="colour images, or recordings ranged frame by frame: video:clip.mp4, bag:run.bag:/camera, ... (docs/data.md)")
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
    dist.add_argument("--pointer", choices=("left", "right"), default="left",
                      help="whose calibration (default left; positions in that pointer's convention)")
    dist.add_argument("--json", action="store_true", help="print JSON")
    dist.set_defaults(handler=_cmd_distance)


__all__ = ["add_commands"]
