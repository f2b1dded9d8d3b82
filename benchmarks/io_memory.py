"""Memory of the reader layer: max RSS while reading 1 000 vs 10 000 frames (flat = lazy).

Run: ``python benchmarks/io_memory.py [--frames 10000] [--size 64x48]``. Writes a video
(MJPG .avi, OpenCV) and a ROS 2 bag (sqlite3, ``sensor_msgs/msg/Image`` mono8, rosbags) of
``--frames`` frames into a temporary folder, then, each in a fresh process (interleaved, so
both sources see the same machine load), reads

- nothing (the baseline: Python + focalnav.io + the source opened),
- the first 1 000 frames through :func:`focalnav.io.iter_images` (summing them, holding none),
- all ``--frames`` frames the same way,
- all frames kept in a list (the peer a non-lazy reader would be: memory grows with frames),

and prints each max RSS (``resource.getrusage``), the growth from 1 000 to all frames, its ratio
to what holding the frames would cost, and a verdict: flat when reading 10x the frames adds
less than 10 % of the baseline RSS (or 5 MiB, whichever is larger).
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def _child(spec: str, n: int, keep: bool) -> None:
    from focalnav.io import TimeWindow, iter_images, open_source

    open_source(spec).streams()
    total, count, kept = 0.0, 0, []
    if n > 0:
        for frame in iter_images(spec, window=TimeWindow(max_count=n)):
            total += float(frame.image.sum())
            count += 1
            if keep:
                kept.append(frame.image)
    rss_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    print(f"{rss_kib} {count} {total}")


def _measure(spec: str, n: int, keep: bool = False) -> float:
    out = subprocess.run([sys.executable, __file__, "--child", spec, str(n), str(int(keep))],
                         check=True, capture_output=True, text=True).stdout.split()
    if int(out[1]) != n:
        raise SystemExit(f"{spec}: read {out[1]} frames, expected {n}")
    return int(out[0]) / 1024.0  # MiB


def _write_video(path: Path, n: int, w: int, h: int) -> None:
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (w, h), isColor=False)
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, (h, w), dtype=np.uint8)
    for k in range(n):
        writer.write(np.roll(base, k, axis=1))
    writer.release()


def _write_bag(path: Path, n: int, w: int, h: int) -> None:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, (h, w), dtype=np.uint8)
    with Writer(path, version=9) as writer:
        conn = writer.add_connection("/camera/image_raw", "sensor_msgs/msg/Image", typestore=store)
        for k in range(n):
            ns = 10**9 + k * 33_333_333
            header = types["std_msgs/msg/Header"](
                stamp=types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id="cam")
            msg = types["sensor_msgs/msg/Image"](header=header, height=h, width=w, encoding="mono8",
                                                 is_bigendian=0, step=w, data=np.roll(base, k, axis=1).ravel())
            writer.write(conn, ns, store.serialize_cdr(msg, msg.__msgtype__))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=10_000)
    ap.add_argument("--size", default="64x48", help="frame width x height (default 64x48)")
    ap.add_argument("--child", nargs=3, metavar=("SPEC", "N", "KEEP"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        _child(args.child[0], int(args.child[1]), bool(int(args.child[2])))
        return 0
    w, h = (int(v) for v in args.size.lower().split("x"))
    small = min(1000, args.frames)
    with tempfile.TemporaryDirectory(prefix="focalnav-io-memory-") as tmp:
        video, bag = Path(tmp) / "clip.avi", Path(tmp) / "bag"
        _write_video(video, args.frames, w, h)
        _write_bag(bag, args.frames, w, h)
        specs = {"video": f"video:{video}", "ros2 bag": f"bag:{bag}:/camera/image_raw"}
        rows: dict[str, dict[str, float]] = {name: {} for name in specs}
        for label, n, keep in (("baseline (0 frames)", 0, False), (f"{small} frames", small, False),
                               (f"{args.frames} frames", args.frames, False),
                               (f"{args.frames} frames kept in a list", args.frames, True)):
            for name, spec in specs.items():  # interleaved
                rows[name][label] = _measure(spec, n, keep)
    frame_mib = w * h * 4 / 2**20  # one decoded float32 frame
    print(f"max RSS (MiB), frames {w} x {h}, decoded as float32 ({frame_mib * 1024:.1f} KiB each)")
    labels = list(next(iter(rows.values())))
    print(f"{'':<10}" + "".join(f"{lab:>34}" for lab in labels))
    verdicts = []
    for name, vals in rows.items():
        print(f"{name:<10}" + "".join(f"{vals[lab]:>34.1f}" for lab in labels))
        base = vals[labels[0]]
        growth = vals[labels[2]] - vals[labels[1]]
        held = (args.frames - small) * frame_mib
        limit = max(0.10 * base, 5.0)
        ok = growth < limit
        verdicts.append(ok)
        print(f"  {name}: {small} -> {args.frames} frames adds {growth:+.1f} MiB"
              f" ({growth / held:.3f} of the {held:.0f} MiB the extra frames would take if held;"
              f" the list peer adds {vals[labels[3]] - vals[labels[1]]:+.1f} MiB);"
              f" limit {limit:.1f} MiB -> {'FLAT' if ok else 'NOT FLAT'}")
    print("verdict:", "memory flat for every source" if all(verdicts) else "memory grows with frames")
    return 0 if all(verdicts) else 1


if __name__ == "__main__":
    sys.exit(main())
