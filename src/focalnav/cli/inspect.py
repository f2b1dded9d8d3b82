"""``focalnav inspect SOURCE``: what a recording holds (streams or topics, their kind, count,
rate and time span), for any source spec of :mod:`focalnav.io` (``bag:run.bag``,
``kitti:DIR``, ``ulog:log.ulg``, ``video:run.mp4``, a plain path, ...).

The library function is :func:`focalnav.io.inspect_source`; this module only prints.
"""

from __future__ import annotations

import argparse
import json
import math


def _num(v: float) -> float | None:
    return None if math.isnan(v) else v


def _cmd_inspect(args: argparse.Namespace) -> int:
    from focalnav.io import inspect_source

    contents = inspect_source(args.source)
    if args.json:
        print(json.dumps({"kind": contents.kind, "path": str(contents.path), "streams": [
            {"name": s.name, "kind": s.kind, "count": s.count, "start_s": _num(s.start_s),
             "end_s": _num(s.end_s), "duration_s": _num(s.duration_s), "rate_hz": _num(s.rate_hz),
             "detail": s.detail} for s in contents.streams]}, sort_keys=True))
        return 0
    print(f"{contents.kind} source {contents.path}: {len(contents.streams)} streams")
    if not contents.streams:
        return 0
    width = max(len(s.name) for s in contents.streams)
    print(f"{'stream':<{width}}  {'kind':<8} {'count':>7} {'rate Hz':>8} {'span s':>9}  {'start s':>20}  detail")
    for s in contents.streams:
        rate = "-" if math.isnan(s.rate_hz) else f"{s.rate_hz:.2f}"
        span = "-" if math.isnan(s.duration_s) else f"{s.duration_s:.3f}"
        start = "-" if math.isnan(s.start_s) else f"{s.start_s:.6f}"
        print(f"{s.name:<{width}}  {s.kind:<8} {s.count:>7} {rate:>8} {span:>9}  {start:>20}  {s.detail}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``inspect`` to the top-level subparsers."""
    p = sub.add_parser(
        "inspect", help="list the streams of a recording (bag, KITTI/EuRoC/TUM folder, PX4 log, video)",
        description="Show what a recording holds: streams or topics, their kind, count, mean rate"
                    " and time span. SOURCE is a source spec (docs/data.md): kitti:PATH[:NN],"
                    " kitti-raw:PATH, euroc:PATH, tum:PATH, bag:PATH, ulog:PATH, video:PATH,"
                    " images:PATH, traj:PATH[:FMT], or a plain path.")
    p.add_argument("source", metavar="SOURCE")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_cmd_inspect)
