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

and prints each time with its ratio to the baseline and a verdict on issue 20's target for the
disparity-check variant (match-lr <= 5 ms per frame). The one-off table build is printed
too. Timings are the best of several repeats (machines are shared); OpenCV runs on one
thread.

``--part sequence`` (issue 22): sequence mode as ``focalnav stereo detect --left-dir`` runs it,
one :class:`StereoDetector` with the CLI's default score (``match-norm``) over ``--seq-frames``
(100) consecutive 640 x 480 pairs with obstacles (t = 6.0, 6.1, ... s), each frame timed on its
own, interleaved on the same frame with OpenCV StereoSGBM (3-way, 64 disparities, block 5) on
the same rows (the ROI's rows plus the block's half-height); prints median and 99th
percentile of both and a verdict against the 5 ms target; then the thread CPU time of a
:class:`~focalnav.systems.stereo.fused.FusedDetector` step (match-norm OR whole-frame SGBM
v-disparity, with ``HALF_VDISP``: the halved pair over the ROI's rows, and with ``PLANE_CUE``:
the road-plane cue, and with ``PLANE_FILL``: the cue with flat faces filled) on the same
frames, as a ratio to the match-norm step, with the fused
median's verdict against the 5 ms target. ``--part fit``: ``stereo fit``'s
library call on 3 obstacle-free 640 x 480 pairs, with and without cross-validation, against
the 30 s target.
"""

from __future__ import annotations

import argparse
import sys
import time
import timeit

import cv2
import numpy as np

from focalnav.experiments.stereo.detection import TIMING_TIMES, TRAIN_TIMES
from focalnav.systems.stereo import (
    FusedDetector,
    StereoConfig,
    StereoDetector,
    build_remap_table,
    fit_from_pairs,
)
from focalnav.systems.stereo.baselines import IpmDetector, VDisparityConfig, VDisparityDetector
from focalnav.systems.stereo.fused import HALF_VDISP
from focalnav.systems.stereo.plane_cue import PLANE_CUE, PLANE_FILL
from focalnav.systems.stereo.sim import road_sequence

W, H = 640, 480


def per_frame(step, lefts, rights, repeat: int) -> float:
    step(lefts[0], rights[0])  # warm-up
    best = min(timeit.repeat(lambda: [step(a, b) for a, b in zip(lefts, rights, strict=True)],
                             number=1, repeat=repeat))
    return best / len(lefts)


def sequence_part(n_frames: int) -> None:
    """Sequence mode vs SGBM on the same rows, per frame (module docstring)."""
    from focalnav.systems.stereo.files import DEFAULT_CONFIG

    times = np.round(6.0 + 0.1 * np.arange(n_frames), 6)
    seq = road_sequence(times, seed=0, width=W, height=H, truth=False)
    train = road_sequence(np.array(TRAIN_TIMES), seed=0, width=W, height=H, truth=False)
    mapping, _ = fit_from_pairs(list(zip(train.left, train.right, strict=True)), train.roi, DEFAULT_CONFIG,
                                rng=0, cross_validation=False)
    x0, y0, x1, y1 = seq.roi
    start = time.perf_counter()
    det = StereoDetector(mapping, seq.roi, (H, W), DEFAULT_CONFIG)
    build_s = time.perf_counter() - start
    sgbm = cv2.StereoSGBM.create(minDisparity=0, numDisparities=64, blockSize=5, P1=8 * 25, P2=32 * 25,
                                 disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
                                 mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    r0, r1 = max(0, y0 - 2), min(H, y1 + 2)
    ours, base, ours_cpu, base_cpu, flagged = [], [], [], [], 0
    det.step(seq.left[0], seq.right[0])  # warm-up, then reset the memory
    det.reset()
    for a, b in zip(seq.left, seq.right, strict=True):
        c0, t0 = time.thread_time(), time.perf_counter()
        res = det.step(a, b)
        c1, t1 = time.thread_time(), time.perf_counter()
        sgbm.compute(np.clip(a[r0:r1], 0, 255).astype(np.uint8), np.clip(b[r0:r1], 0, 255).astype(np.uint8))
        c2, t2 = time.thread_time(), time.perf_counter()
        ours.append(t1 - t0)
        base.append(t2 - t1)
        ours_cpu.append(c1 - c0)
        base_cpu.append(c2 - c1)
        flagged += bool(res.obstacle.any())
    ours_ms, base_ms = 1e3 * np.array(ours), 1e3 * np.array(base)
    oc, bc = 1e3 * np.array(ours_cpu), 1e3 * np.array(base_cpu)
    med, p99 = np.median(ours_ms), np.percentile(ours_ms, 99)
    print(f"sequence mode, {W} x {H}, ROI {x1 - x0} x {y1 - y0} px, {n_frames} frames (t = {times[0]:.1f}-"
          f"{times[-1]:.1f} s, {flagged} with an obstacle flagged), one core, each frame timed\n")
    print(f"  {'':<48s} {'median':>9s} {'p99':>9s} {'max':>9s}")
    print(f"  {'StereoDetector step, match-norm (the CLI default)':<48s} {med:7.2f} ms {p99:7.2f} ms"
          f" {ours_ms.max():7.2f} ms")
    print(f"  {f'OpenCV StereoSGBM 3-way on rows {r0}-{r1} (the same rows)':<48s} {np.median(base_ms):7.2f} ms"
          f" {np.percentile(base_ms, 99):7.2f} ms {base_ms.max():7.2f} ms")
    print(f"  {'the same, thread CPU time: StereoDetector step':<48s} {np.median(oc):7.2f} ms {np.percentile(oc, 99):7.2f} ms"
          f" {oc.max():7.2f} ms")
    print(f"  {'the same, thread CPU time: StereoSGBM':<48s} {np.median(bc):7.2f} ms {np.percentile(bc, 99):7.2f} ms"
          f" {bc.max():7.2f} ms")
    print(f"\n  ratio of medians SGBM / ours: x{np.median(base_ms) / med:.1f}; remap table built once in"
          f" {build_s * 1e3:.0f} ms")
    print(f"  verdict: median {med:.2f} ms per frame {'meets' if med <= 5.0 else 'MISSES'} the 5 ms target"
          f" (99th percentile {p99:.2f} ms); thread CPU time median {np.median(oc):.2f} ms"
          f" {'meets' if np.median(oc) <= 5.0 else 'MISSES'} it (wall time counts the waits of a loaded machine)")
    # FusedDetector (match-norm OR SGBM v-disparity), after the loop above: whole frame, and the
    # halved pair over the ROI's rows (HALF_VDISP)
    for label, vcfg in (("SGBM v-disparity, whole frame", VDisparityConfig()),
                        ("SGBM v-disparity, HALF_VDISP: halved, ROI rows", HALF_VDISP),
                        ("the road-plane cue, PLANE_CUE: BM at ~160 px wide", PLANE_CUE),
                        ("the filled road-plane cue, PLANE_FILL", PLANE_FILL)):
        fused = FusedDetector(mapping, seq.roi, (H, W), DEFAULT_CONFIG, vcfg)
        fused.step(seq.left[0], seq.right[0])
        fused.reset()
        fc = []
        for a, b in zip(seq.left, seq.right, strict=True):
            c0 = time.thread_time()
            fused.step(a, b)
            fc.append(time.thread_time() - c0)
        fc_ms = 1e3 * np.array(fc)
        print(f"  FusedDetector step (match-norm OR {label}), thread CPU time: median"
              f" {np.median(fc_ms):.2f} ms, p99 {np.percentile(fc_ms, 99):.2f} ms:"
              f" x{np.median(fc_ms) / np.median(oc):.2f} the match-norm step's;"
              f" {'meets' if np.median(fc_ms) <= 5.0 else 'MISSES'} the 5 ms target")


def fit_part() -> None:
    """``stereo fit`` on 3 pairs at 640 x 480 (module docstring)."""
    from focalnav.systems.stereo.files import DEFAULT_CONFIG

    train = road_sequence(np.array(TRAIN_TIMES[:3]), seed=0, width=W, height=H, truth=False)
    pairs = list(zip(train.left, train.right, strict=True))
    rows = []
    for cv in (False, True):
        start = time.perf_counter()
        cpu = time.process_time()
        mapping, matches = fit_from_pairs(pairs, train.roi, DEFAULT_CONFIG, rng=0, cross_validation=cv)
        rows.append((cv, time.perf_counter() - start, time.process_time() - cpu, mapping, len(matches)))
    print(f"stereo fit, 3 obstacle-free pairs at {W} x {H}, ROI {train.roi}, plane check on\n")
    for cv, wall, cpu, m, n in rows:
        held = f"10-fold {m.loo_px:.3f} px ({m.verdict})" if cv else "no cross-validation"
        print(f"  cross-validation {'on ' if cv else 'off'}: {wall:6.2f} s wall, {cpu:6.2f} s CPU; {n} points,"
              f" fit {m.rms_px:.3f} px, {held}; verdict {'meets' if wall <= 30 else 'MISSES'} the 30 s target")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--part", choices=("frame", "sequence", "fit", "all"), default="frame")
    parser.add_argument("--seq-frames", type=int, default=100)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    if args.part in ("sequence", "all"):
        sequence_part(args.seq_frames)
    if args.part in ("fit", "all"):
        fit_part()
    if args.part not in ("frame", "all"):
        return 0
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
    lr_ms = rows[3][1] * 1e3
    print(f"  target (issue 20): the disparity-check variant (match-lr, frames with obstacles) <= 5 ms per"
          f" 640 x 480 frame: {lr_ms:.2f} ms -> {'met' if lr_ms <= 5.0 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
