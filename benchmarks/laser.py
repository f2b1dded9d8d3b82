"""Benchmark of the laser system's per-frame work on one core: dot detection + ranging.

Run: ``python benchmarks/laser.py [--repeat N]``. Renders a few 640 x 480 webcam frames of a
wall with the two laser dots (the simulated webcam of ``focalnav.systems.laser.sim``), then
times, per frame, detection + ranging of both dots with

- the faithful detector (the paper's Algorithms 1-2, vectorised) + the global Lagrange
  polynomial (the baseline),
- the same Algorithm 1 as a literal pixel loop (once: it is slow),
- the robust detector (components, sub-pixel centroids) + PCHIP,

and prints each time and its ratio to the baseline measured in the same run. Timings are the
best of several repeats: machines are shared.
"""

from __future__ import annotations

import argparse
import sys
import timeit

import cv2
import numpy as np

from focalnav.core.geometry import FORWARD_CAM2BODY, Pose
from focalnav.systems.laser.calibration import Calibration, paper_table
from focalnav.systems.laser.detect import detect_faithful_loop
from focalnav.systems.laser.ranging import range_frame
from focalnav.systems.laser.sim import WebcamConfig, render_laser_frame, rig, wall_scene
from focalnav.world.scenarios import CameraMount


def frames(n: int) -> list[np.ndarray]:
    _, pointers = rig()
    mount = CameraMount("webcam", 640, 480, 60.0, Pose(FORWARD_CAM2BODY, [0.08, 0.0, 0.15]), 15.0)
    rng = np.random.default_rng(0)
    return [render_laser_frame(wall_scene(d), mount, pointers, Pose(), webcam=WebcamConfig(), rng=rng).rgb
            for d in np.linspace(0.1, 1.3, n)]


def per_frame(fn, imgs, repeat: int) -> float:
    return min(timeit.repeat(lambda: [fn(f) for f in imgs], number=1, repeat=repeat)) / len(imgs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    imgs = frames(args.frames)
    pos, dist = paper_table()
    lagr, pchip = Calibration.fit(pos, dist, "lagrange"), Calibration.fit(pos, dist, "pchip")
    base = per_frame(lambda f: range_frame(f, lagr, detector="faithful"), imgs, args.repeat)
    loop = per_frame(lambda f: detect_faithful_loop(f), imgs[:1], 1)
    robust = per_frame(lambda f: range_frame(f, pchip, detector="robust"), imgs, args.repeat)
    print(f"laser detection + ranging, 640 x 480, {len(imgs)} frames, one core (per frame)\n")
    print(f"  faithful (Algorithms 1-2, vectorised) + Lagrange  {base * 1e3:8.2f} ms   (baseline)")
    print(f"  faithful, literal pixel loop (Algorithm 1)        {loop * 1e3:8.2f} ms   x{loop / base:7.1f}")
    print(f"  robust detector + PCHIP                           {robust * 1e3:8.2f} ms   x{robust / base:7.2f}")
    print(f"\n  at 30 fps (the paper's video rate) a frame has 33.3 ms: faithful uses"
          f" {100 * base / (1 / 30):.1f} %, robust {100 * robust / (1 / 30):.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
