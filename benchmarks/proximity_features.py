"""Benchmark of the 40-feature proximity pipeline on the simulated PPA vs the OpenCV baseline.

Run: ``python benchmarks/proximity_features.py [--frames N]``. Frames are rendered once by the
world simulator (256 x 256, a proximity room); then, on one core, it times per frame: the
simulated pipeline at error levels 0 and 3, for B = 1 and for a batch of B chips, and the
conventional OpenCV/NumPy version of the same features on the same frames, with the ratios.
Target (issue 4): level 0 <= 3 ms per frame and no slower than the OpenCV baseline.
"""

from __future__ import annotations

import argparse
import sys
import time

import cv2
import numpy as np

from focalnav.ppa.chip import ChipConfig
from focalnav.systems.proximity.baseline import baseline_features
from focalnav.systems.proximity.features import ProximityFeatures, scenario_frames


def per_frame(fn, n_frames: int, repeat: int, setup=None) -> float:
    """Best time per frame of ``fn(state)`` over ``repeat`` runs, ``setup()`` untimed."""
    best = np.inf
    for _ in range(repeat):
        state = setup() if setup else None
        start = time.perf_counter()
        fn(state)
        best = min(best, (time.perf_counter() - start) / n_frames)
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    frames = scenario_frames("proximity-train-room-a-v1", args.frames)
    results = {}

    def run(pipeline: ProximityFeatures) -> None:
        for f in frames:
            pipeline.step(f if pipeline.batch is None else np.broadcast_to(f, (pipeline.batch, *f.shape)))

    for level in (0, 3):
        for batch in (None, args.batch):
            # making a chip draws its noise bank: not part of the per-frame cost
            results[(level, batch or 1)] = per_frame(
                run, len(frames) * (batch or 1), args.repeat,
                setup=lambda lv=level, b=batch: ProximityFeatures(chip=ChipConfig(), error=lv, batch=b))
    base = per_frame(lambda _: baseline_features(frames), len(frames), args.repeat)
    print(f"40-feature pipeline, 256 x 256, {len(frames)} rendered frames, one core (per frame)\n")
    print(f"  OpenCV/NumPy baseline                 {base * 1e3:8.2f} ms")
    for (level, batch), t in results.items():
        print(f"  PPA simulation, level {level}, B = {batch:<3d}       {t * 1e3:8.2f} ms   "
              f"baseline / PPA = {base / t:5.2f}")
    print(f"\n  target: level 0, B = 1 <= 3 ms ({results[(0, 1)] * 1e3:.2f} ms) and no slower than"
          f" the baseline ({'met' if results[(0, 1)] <= base else 'not met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
