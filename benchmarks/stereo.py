"""Benchmark of the stereo obstacle detectors' per-frame work at 640 x 480 on one core.

Run: ``python benchmarks/stereo.py [--frames N] [--repeat N]``. Renders a few 640 x 480 pairs
of the ``stereo-road-v1`` road with obstacles in the ROI (spread over the timing frames of
``stereo-detection-v2``), fits the 2-4-2 mapping once on that experiment's six obstacle-free
pairs, then times, per frame and in the same run:

- NN-LUT: the paper's method, remap through the precomputed table (``cv2.remap``) + NProd per
  sub-region + decision (the baseline);
- the same with the exact NumPy bilinear gather instead of ``cv2.remap``;
- NN-LUT with focalnav's match score (``score="match"``) instead of NProd;
- NN-LUT with focalnav's disparity-checked score (``score="match-lr"``), on these frames with
  obstacles (the check runs on the flagged pixels) and on the obstacle-free training pairs;
- the network evaluated on every ROI pixel each frame (no table; forward pass only, the part
  REFERENCE.md puts at ~93 ms for the whole image), to show why the table exists;
- stereo IPM with the true calibration (two ``warpPerspective`` + NProd);
- v-disparity with OpenCV StereoSGBM (3-way) and with StereoBM (disparity, road line, flags);

and prints each time with its ratio to the baseline. The one-off table build is printed
too. Timings are the best of several repeats (machines are shared); OpenCV runs on one
thread.
"""

from __future__ import annotations

import argparse
import sys
import time
import timeit

import cv2
import numpy as np

from focalnav.experiments.stereo.detection import TIMING_TIMES, TRAIN_TIMES
from focalnav.systems.stereo import StereoConfig, StereoDetector, build_remap_table, fit_from_pairs
from focalnav.systems.stereo.baselines import IpmDetector, VDisparityConfig, VDisparityDetector
from focalnav.systems.stereo.sim import road_sequence

W, H = 640, 480


def per_frame(step, lefts, rights, repeat: int) -> float:
    step(lefts[0], rights[0])  # warm-up
    best = min(timeit.repeat(lambda: [step(a, b) for a, b in zip(lefts, rights, strict=True)],
                             number=1, repeat=repeat))
    return best / len(lefts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    pick = np.linspace(0, len(TIMING_TIMES) - 1, max(1, args.frames)).round().astype(int)
    seq = road_sequence(np.array(TIMING_TIMES)[pick], seed=0, width=W, height=H, truth=False)
    train = road_sequence(np.array(TRAIN_TIMES), seed=0, width=W, height=H, truth=False)
    start = time.perf_counter()
    mapping, matches = fit_from_pairs(list(zip(train.left, train.right, strict=True)), train.roi,
                                      StereoConfig(), rng=0, cross_validation=False)
    fit_s = time.perf_counter() - start
    start = time.perf_counter()
    build_remap_table(mapping, seq.roi, (H, W))
    lut_s = time.perf_counter() - start
    shape = (H, W)
    nn = StereoDetector(mapping, seq.roi, shape, StereoConfig())
    nn_np = StereoDetector(mapping, seq.roi, shape, StereoConfig(remap_backend="numpy"))
    nn_match = StereoDetector(mapping, seq.roi, shape, StereoConfig(score="match"))
    nn_lr = StereoDetector(mapping, seq.roi, shape, StereoConfig(score="match-lr"))
    ipm = IpmDetector(seq.calibration, seq.roi, shape)
    sgbm = VDisparityDetector(seq.roi, shape, VDisparityConfig(matcher="sgbm"))
    bm = VDisparityDetector(seq.roi, shape, VDisparityConfig(matcher="bm"))
    x0, y0, x1, y1 = seq.roi
    vv, uu = np.mgrid[y0:y1, x0:x1]
    pix = np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float64)

    def per_pixel_net(left, right):  # the forward pass alone, no resampling or scoring
        return mapping.net(pix)

    lefts, rights = list(seq.left), list(seq.right)
    base = per_frame(nn.step, lefts, rights, args.repeat)
    rows = [("NN-LUT, cv2.remap + NProd (the paper's method)", base),
            ("NN-LUT, NumPy bilinear gather + NProd", per_frame(nn_np.step, lefts, rights, args.repeat)),
            ("NN-LUT, cv2.remap + match score (focalnav)", per_frame(nn_match.step, lefts, rights, args.repeat)),
            ("NN-LUT, match-lr: + disparity check (focalnav)", per_frame(nn_lr.step, lefts, rights, args.repeat)),
            ("  the same on obstacle-free pairs (nothing to check)", per_frame(nn_lr.step, list(train.left),
                                                                              list(train.right), args.repeat)),
            ("2-4-2 net forward pass on every ROI pixel (no LUT)", per_frame(per_pixel_net, lefts[:1], rights[:1],
                                                                          max(1, args.repeat // 2))),
            ("IPM, true calibration (2 x warpPerspective + NProd)", per_frame(ipm.step, lefts, rights, args.repeat)),
            ("v-disparity, StereoSGBM 3-way", per_frame(sgbm.step, lefts, rights, max(1, args.repeat // 2))),
            ("v-disparity, StereoBM", per_frame(bm.step, lefts, rights, max(1, args.repeat // 2)))]
    print(f"stereo obstacle detection, {W} x {H}, ROI {x1 - x0} x {y1 - y0} px, {len(lefts)} frames,"
          f" one core (per frame, best of {args.repeat})\n")
    for i, (name, t) in enumerate(rows):
        ratio = "(baseline)" if i == 0 else f"x{t / base:8.2f}"
        print(f"  {name:<54s} {t * 1e3:9.2f} ms   {ratio}")
    print(f"\n  once: fit on {len(matches)} SSD matches {fit_s:.2f} s; LUT build (network inverted per ROI"
          f" pixel) {lut_s * 1e3:.0f} ms = {lut_s / base:.0f} NN-LUT frames")
    print(f"  at 15 fps (the rig's rate) a frame has 66.7 ms: NN-LUT uses {100 * base / (1 / 15):.1f} %,"
          f" match-lr {100 * rows[3][1] / (1 / 15):.1f} %, SGBM v-disparity {100 * rows[7][1] / (1 / 15):.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
