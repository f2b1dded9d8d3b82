"""Benchmark of the odometry system's per-frame work on one core, on the same frames.

Run: ``python benchmarks/odometry.py [--frames N] [--repeat R]``. Flies the multirotor 8 m at
5 m AGL over the simulated field at 200 Hz, renders the downward camera's frames once, then
times, per frame,

- the on-sensor key-frame alignment VO at error level 0 (the baseline of the ratios) and at
  error level 3 (noise needs the micro-op path),
- the PX4FLOW-style flow sensor (64 x 64 binned, 8 x 8 blocks, +-8 px SAD),
- the conventional OpenCV VO (feature tracking + 4-DOF similarity fit),

and prints frames/s and the ratio to the level-0 VO measured in the same run. The issue's target:
the simulated on-sensor VO at level 0 runs >= 200 frames/s on one core (real time for the paper's
200 Hz flights). Timings are the best of ``--repeat`` passes over the frames: machines are shared.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from focalnav.ppa.kernels.alignment import AlignmentVO
from focalnav.systems.odometry import mission
from focalnav.systems.odometry.opencv_vo import OpenCVVO
from focalnav.systems.odometry.px4flow import PX4Flow


def frames(n: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    flight = mission.fly(waypoints=np.array([[8.0, 12.5, 5.0]]), start=(0.0, 12.5, 5.0, 0.0),
                         frame_rate_hz=200, seed=1)
    irr = [mission.render_frame(flight, int(s)) for s in flight.frame_steps[:n]]
    grey = [np.clip(np.round(f * 255), 0, 255).astype(np.uint8) for f in irr]
    return irr, grey


def frames_per_second(make, inputs: list[np.ndarray], repeat: int) -> float:
    """Best frames/s over ``repeat`` passes, each with a fresh pipeline from ``make()``."""
    best = 0.0
    for _ in range(repeat):
        step = make()
        start = time.perf_counter()
        for x in inputs:
            step(x)
        best = max(best, len(inputs) / (time.perf_counter() - start))
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=400, help="frames per pass (default 400: 2 s at 200 Hz)")
    ap.add_argument("--repeat", type=int, default=3, help="passes; the best counts (default 3)")
    args = ap.parse_args(argv)
    irr, grey = frames(args.frames)
    print(f"{len(irr)} frames of {irr[0].shape[1]} x {irr[0].shape[0]}, best of {args.repeat} passes, one core")
    rates = {
        "on-sensor VO, level 0": frames_per_second(lambda: AlignmentVO(noise_level=0).step, irr, args.repeat),
        "on-sensor VO, level 3": frames_per_second(lambda: AlignmentVO(noise_level=3).step, irr, args.repeat),
        "PX4FLOW-style": frames_per_second(lambda: PX4Flow(focal_px=274.5).step, grey, args.repeat),
        "OpenCV VO": frames_per_second(lambda: OpenCVVO().step, grey, args.repeat),
    }
    base = rates["on-sensor VO, level 0"]
    for name, fps in rates.items():
        print(f"{name:24s} {fps:8.0f} frames/s   x{fps / base:5.2f} of on-sensor VO level 0")
    print(f"target >= 200 frames/s for the level-0 VO: {'met' if base >= 200 else 'NOT met'} ({base:.0f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
