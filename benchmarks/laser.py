"""Benchmark of the laser system's per-frame work on one core: dot detection + ranging.

Run: ``python benchmarks/laser.py [--frames N] [--repeat N]``. Renders 640 x 480 webcam frames
of a wall with the two laser dots (the simulated webcam of ``focalnav.systems.laser.sim``),
normal and over-exposed (a bright wall at 2.5x gain: a sixth of the picture saturated), then
times per frame, interleaved in one loop,

- the baseline: an OpenCV colour threshold (``cv2.inRange`` on red, connected components, the
  two largest blobs' centroids),
- the robust detector + each pointer's line + PCHIP ranging (the target: <= 15 ms per frame),
- the faithful detector (Algorithms 1-2, vectorised) + the global Lagrange polynomial,

and prints each time, its ratio to the baseline and a verdict against the 15 ms target.
Timings are the best of the repeats: machines are shared.
"""

from __future__ import annotations

import argparse
import sys
import time

import cv2
import numpy as np

from focalnav.core.geometry import FORWARD_CAM2BODY, Pose
from focalnav.systems.laser.calibration import Calibration, RigCalibration, paper_table
from focalnav.systems.laser.ranging import range_frame
from focalnav.systems.laser.sim import WebcamConfig, render_laser_frame, rig, wall_scene
from focalnav.world.scenarios import CameraMount

TARGET_MS = 15.0


def frames(n: int, *, over: bool) -> list[np.ndarray]:
    _, pointers = rig()
    mount = CameraMount("webcam", 640, 480, 60.0, Pose(FORWARD_CAM2BODY, [0.08, 0.0, 0.15]), 15.0)
    rng = np.random.default_rng(0)
    kw = {"albedo": 0.95, "texture": "noise"} if over else {}
    return [render_laser_frame(wall_scene(float(d), **kw), mount, pointers, Pose(), webcam=WebcamConfig(),
                               rng=rng, gain=2.5 if over else 1.0).rgb
            for d in np.linspace(0.1, 1.3, n)]


def opencv_threshold(rgb: np.ndarray) -> tuple[float, float]:
    """The baseline: red pixels by a colour range, the two largest blobs' centroid columns."""
    mask = cv2.inRange(rgb, (200, 0, 0), (255, 230, 230))
    n, _, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    order = np.argsort(stats[1:, cv2.CC_STAT_AREA])[::-1][:2] + 1
    cols = sorted(float(cents[k, 0]) for k in order) if n > 1 else []
    return (cols[0] if cols else np.nan), (cols[1] if len(cols) > 1 else np.nan)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    pos, dist = paper_table()
    lagr = RigCalibration.mirrored(Calibration.fit(pos, dist, "lagrange"))
    pchip = RigCalibration.mirrored(Calibration.fit(pos, dist, "pchip"))
    methods = {"opencv colour threshold (baseline)": opencv_threshold,
               "robust detector + PCHIP": lambda f: range_frame(f, pchip, detector="robust"),
               "faithful (Algorithms 1-2) + Lagrange": lambda f: range_frame(f, lagr, detector="faithful")}
    worst = 0.0
    print(f"laser detection + ranging, 640 x 480, {args.frames} frames per scene, one core (per frame)\n")
    for scene in ("normal", "over-exposed"):
        imgs = frames(args.frames, over=scene == "over-exposed")
        best = dict.fromkeys(methods, np.inf)
        for _ in range(args.repeat):  # interleaved: each repeat times every method once
            for name, fn in methods.items():
                t0 = time.perf_counter()
                for f in imgs:
                    fn(f)
                best[name] = min(best[name], (time.perf_counter() - t0) / len(imgs))
        base = best["opencv colour threshold (baseline)"]
        print(f"  {scene}")
        for name, t in best.items():
            print(f"    {name:<38s} {t * 1e3:7.2f} ms   x{t / base:6.2f}")
        worst = max(worst, best["robust detector + PCHIP"] * 1e3)
    verdict = "PASS" if worst <= TARGET_MS else "FAIL"
    print(f"\n  robust detector, slowest scene: {worst:.2f} ms per frame; target <= {TARGET_MS:g} ms: {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
