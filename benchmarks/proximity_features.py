"""Benchmark of the 40-feature proximity pipeline on the simulated PPA vs the conventional
OpenCV/NumPy version of the same features.

Run: ``python benchmarks/proximity_features.py [--source loop | --source route [--frames N]] [--repeat R]``.
Frames are rendered once by the world simulator (256 x 256): by default (``loop``) the frames of
the closed loop that ``benchmarks/proximity_loop.py`` times (RC car, ``proximity-test-room-v1``,
networks mode, seed 0; ~68 frames until the untrained networks' car collides), ``route`` the
first ``N`` frames of a training-room route from rest (what this script timed until issue 20's
third session: those frames barely move, ~1 erosion step per window where the loop's need ~15,
so the features cost ~30 % less there than in the loop); then, on one core (OpenCV threads 1),
every contestant runs over all frames once per repeat, the contestants interleaved within each
repeat, and the best time per frame is kept (the machine is shared). Times are the process's CPU
time by default (``--clock cpu``: on a busy machine wall time also counts waiting for a core;
``--clock wall`` for wall time):

- the simulated pipeline at error level 0 and 3, B = 1, and at level 0 for a batch of B chips
  (time per frame and chip);
- the baseline (``focalnav.systems.proximity.baseline.baseline_features``) with its corner
  detector, the exact ``fast16_reference``;
- the same baseline with OpenCV's FAST-9/16 (no non-maximum suppression, the equivalent
  threshold, corners written into the same boolean plane) as the corner detector: the fastest
  honest peer computing these features. Its corners are not bit-equal to the chip's (another
  sampling pattern and arc, see ``focalnav.ppa.kernels.fast.opencv_fast_agreement``); the
  script prints how many of its feature values equal the exact baseline's.

Targets, each with a verdict computed from the measured numbers:
- issue 20: level 0, B = 1 <= 0.7x the OpenCV-FAST baseline per frame;
- issue 4: level 0, B = 1 <= 3 ms per frame.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from unittest import mock

import cv2
import numpy as np

from focalnav.ppa.chip import ChipConfig
from focalnav.ppa.kernels.fast import FAST_MARGIN, FastConfig, opencv_threshold
from focalnav.systems.proximity import baseline
from focalnav.systems.proximity.features import ProximityFeatures, scenario_frames

CLOCK = [time.process_time]  # --clock: process CPU time (default) or wall time
TARGET_VS_OPENCV = 0.7
TARGET_MS = 3.0
DEFAULT_FAST = FastConfig()


def opencv_fast_plane(image: np.ndarray, config: FastConfig = DEFAULT_FAST) -> np.ndarray:
    """Corners of ``image`` (0..127 LSB, float) by OpenCV's FAST-9/16 at the equivalent
    threshold, as the (H, W) bool plane ``fast16_reference`` returns (border cleared alike)."""
    grey = np.clip(np.rint(image * np.float32(255.0 / 127.0)), 0, 255).astype(np.uint8)
    detector = cv2.FastFeatureDetector_create(threshold=opencv_threshold(config),
                                              nonmaxSuppression=False,
                                              type=cv2.FastFeatureDetector_TYPE_9_16)
    plane = np.zeros(image.shape, bool)
    points = detector.detect(grey)
    if points:
        cols, rows = np.array([kp.pt for kp in points], np.float32).T
        plane[rows.astype(np.intp), cols.astype(np.intp)] = True
    if config.clear_border:
        m = FAST_MARGIN
        plane[:m] = plane[-m:] = False
        plane[:, :m] = plane[:, -m:] = False
    return plane


def opencv_baseline(frames) -> tuple[np.ndarray, np.ndarray]:
    """``baseline_features`` with OpenCV's FAST in place of the exact reference detector."""
    with mock.patch.object(baseline, "fast16_reference", opencv_fast_plane):
        return baseline.baseline_features(frames)


def loop_frames() -> list[np.ndarray]:
    """The irradiance frames of ``proximity_loop.py``'s level-0 trial, in order."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import proximity_loop
    from focalnav.systems.proximity import avoid

    frames: list[np.ndarray] = []
    render = avoid.camera_irradiance

    def recorded(*args, **kwargs):
        frames.append(render(*args, **kwargs).copy())
        return frames[-1]

    with mock.patch.object(avoid, "camera_irradiance", recorded):
        avoid.run_avoidance_trial("car", proximity_loop.untrained_nets(), seed=0, duration_s=4.0,
                                  error=0, rate_hz=proximity_loop.RATE_HZ)
    return frames


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=None,
                        help="frames of --source route (default 12); loop: the trial's own")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--source", choices=("loop", "route"), default="loop",
                        help="loop: the closed loop's frames (default); route: --frames frames "
                             "of a training-room route from rest")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                        help="cpu: this process's CPU time (robust to a busy machine; default)")
    args = parser.parse_args(argv)
    if args.frames is not None and args.source == "loop":  # would be silently ignored
        parser.error("--frames applies to --source route (the loop's frames are its trial's)")
    for name in ("frames", "batch", "repeat"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    CLOCK[0] = time.process_time if args.clock == "cpu" else time.perf_counter
    cv2.setNumThreads(1)
    frames = loop_frames() if args.source == "loop" else scenario_frames(
        "proximity-train-room-a-v1", 12 if args.frames is None else args.frames)
    n = len(frames)

    def chip_run(level: int, batch: int | None):
        def run() -> None:
            pipeline = ProximityFeatures(chip=ChipConfig(), error=level, batch=batch)
            start = CLOCK[0]()  # making a chip draws its noise bank: not per frame
            for f in frames:
                pipeline.step(f if batch is None else np.broadcast_to(f, (batch, *f.shape)))
            return CLOCK[0]() - start
        return run

    def timed(fn):
        def run() -> float:
            start = CLOCK[0]()
            fn()
            return CLOCK[0]() - start
        return run

    contestants = {
        "PPA level 0, B = 1": (chip_run(0, None), n),
        "PPA level 3, B = 1": (chip_run(3, None), n),
        f"PPA level 0, B = {args.batch}": (chip_run(0, args.batch), n * args.batch),
        "baseline, exact fast16_reference": (timed(lambda: baseline.baseline_features(frames)), n),
        "baseline, OpenCV FAST": (timed(lambda: opencv_baseline(frames)), n),
    }
    for run, _ in contestants.values():  # warm-up (compilation, caches), untimed
        run()
    best = dict.fromkeys(contestants, np.inf)
    for _ in range(args.repeat):  # interleaved: every contestant once per repeat
        for name, (run, count) in contestants.items():
            best[name] = min(best[name], run() / count)

    exact, _ = baseline.baseline_features(frames)
    with_cv, _ = opencv_baseline(frames)
    same = float(np.mean(exact == with_cv))

    peer = best["baseline, OpenCV FAST"]
    print(f"40-feature pipeline, 256 x 256, {n} rendered frames ({args.source}), one core, best of {args.repeat}"
          f" interleaved repeats ({args.clock} time per frame)\n")
    for name, t in best.items():
        print(f"  {name:34s} {t * 1e3:8.2f} ms   / OpenCV-FAST baseline = {t / peer:5.2f}")
    print(f"\n  the OpenCV-FAST baseline's feature values equal the exact baseline's: {same:.1%}")
    ours = best["PPA level 0, B = 1"]
    ratio = ours / peer
    print(f"\n  target (issue 20): level 0, B = 1 <= {TARGET_VS_OPENCV}x the OpenCV-FAST baseline:"
          f" {ratio:.3f}x -> {'met' if ratio <= TARGET_VS_OPENCV else 'NOT met'}")
    print(f"  target (issue 4): level 0, B = 1 <= {TARGET_MS} ms: {ours * 1e3:.2f} ms ->"
          f" {'met' if ours * 1e3 <= TARGET_MS else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
