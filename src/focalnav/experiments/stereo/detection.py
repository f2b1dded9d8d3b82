"""``stereo-detection-v2``: obstacle detection on the simulated stereo road (paper Fig. 10 analogue).

The sequence (quick profile): 80 stereo pairs of ``stereo-road-v1`` (320 x 240, t = 0, 0.2, ..., 15.8 s: the
car at 5 m/s, three boxes crossing into the left-front, front and right-front sub-regions,
roadside blocks casting shadows across the road), with sensor noise (2 grey levels); the full
profile samples the same 16 s every 0.1 s (160 pairs, twice the scored obstacle frames) for
seeds 0-4. The ROI is
the road about 3 to 14 m ahead (:func:`~focalnav.systems.stereo.sim.default_roi`), split into
column thirds.

Methods (one trial each per seed):

- ``nn``: the paper's system: the 2-4-2 net trained on SSD-matched corners of six
  obstacle-free pairs driven later on the same road (t = 16.1, 16.7, ..., 19.1 s), the remap
  LUT, NProd per sub-region, T = 0.95.
- ``nn-auto``: the same with T set from ten obstacle-free pairs (t = 16.0 ... 19.6 s): their
  lowest R less 0.005 (:func:`~focalnav.systems.stereo.detector.calibrate_threshold`).
- ``nn-learn``: ``nn`` that keeps learning on frames it judges obstacle-free.
- ``nn-match``: focalnav's improved variant (not the paper's): the same net and LUT, but the
  score per sub-region is the fraction of pixels on which the smoothed remapped-left and right
  views agree up to a 1 px misplacement (:func:`~focalnav.systems.stereo.scores.match_scores`,
  sigma 1 px, 4 grey levels), with a T per sub-region set on the ten held-out obstacle-free
  pairs (lowest score less 0.02). Those constants were chosen on the 80-frame sequences of
  seeds 1-4 (a sweep of 4/6/8 grey levels and margins 0.005/0.01/0.02), not on seed 0.
- ``nn-lr``: focalnav's second variant (not the paper's): ``nn-match`` counting only the flagged
  pixels that a disparity check confirms as above the road
  (:func:`~focalnav.systems.stereo.scores.disparity_check`: SAD 7 x 7 over disparities up to twice the
  road's beyond the road's own, left-right consistency within 1 px, at least 2 px beyond the
  road), with a T per sub-region from the same ten pairs (lowest score less 0.015). It drops
  the "ghosts" of the remap: road beside an obstacle that the left camera cannot see, which
  the remap paints with the obstacle. The margin 0.015 was chosen on seeds 5-9 (not reported);
  seeds 0-4 were not used to choose any of its constants.
- ``ipm`` / ``ipm-auto``: stereo IPM with the true calibration, NProd of the two bird's-eye
  images per sub-region, T = 0.95 / T from the same obstacle-free pairs.
- ``vdisp-sgbm`` / ``vdisp-bm``: v-disparity with OpenCV StereoSGBM (3-way) / StereoBM.

Truth (right view): a sub-region holds an obstacle in a frame when obstacle pixels cover at
least 10 % of it, is clear when none are in it, and is not scored in between. Metrics per
sub-region: precision, recall, F1, detections in shadow-only frames (shadow on >= 5 % of a
clear sub-region), frames flagged; per method: the decision agreement with the truth's
decision, time per frame. A ``timing`` trial times every method per frame at 640 x 480 on
frames with obstacles in the ROI (t = 7.8-8.6 and 12.6-13.6 s; the first 3 in the quick profile).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.figures import new_figure, save_png
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.stereo import (
    DECISIONS,
    SUBREGIONS,
    StereoConfig,
    StereoDetector,
    build_remap_table,
    calibrate_region_thresholds,
    calibrate_threshold,
    decide,
    fit_from_pairs,
)
from focalnav.systems.stereo.baselines import (
    IpmConfig,
    IpmDetector,
    VDisparityConfig,
    VDisparityDetector,
)
from focalnav.systems.stereo.sim import cached_sequence, run_on_sequence, score_regions

METHODS = ("nn", "nn-auto", "nn-learn", "nn-match", "nn-lr", "ipm", "ipm-auto", "vdisp-sgbm", "vdisp-bm")
FRAME_TIMES = tuple(round(0.2 * k, 6) for k in range(80))
#: frame spacing (s) per profile: quick 0.2 s (80 frames, as the paper), full 0.1 s (160 frames)
STEPS = {"quick": 0.2, "full": 0.1}
#: nn-match: T per sub-region = lowest score of the obstacle-free calibration pairs less this
MATCH_MARGIN = 0.02
#: nn-lr: the same for the disparity-checked score (chosen on seeds 5-9: the middle of the gap
#: between the highest score of an obstacle frame, 0.977, and the lowest of a clear one, 0.993)
LR_MARGIN = 0.015
#: obstacle-free training pairs (s): six, at times none of the calibration pairs uses
TRAIN_TIMES = tuple(round(16.1 + 0.6 * k, 6) for k in range(6))
CALIB_TIMES = tuple(round(16.0 + 0.4 * k, 6) for k in range(10))
MIN_FRACTION = 0.10
#: frames of the timing trial (s): obstacles in the ROI in every one (v1 timed 6.0-9.8 s, mostly clear road)
TIMING_TIMES = tuple(round(7.8 + 0.1 * k, 6) for k in range(9)) + tuple(round(12.6 + 0.1 * k, 6) for k in range(11))
#: Paper Fig. 10 (its own 80-frame Auckland sequence): frames with R < T per sub-region.
PAPER_FRAMES = {"left-front": 26, "front": 6, "right-front": 6}
PROFILES = {"quick": {"seeds": (0,), "step": 0.2}, "full": {"seeds": (0, 1, 2, 3, 4), "step": 0.1}}


def frame_times(step: float = 0.2) -> tuple[float, ...]:
    """Frame times (s) of the evaluated sequence: 0 to 16 s (exclusive) every ``step`` s."""
    return tuple(round(step * k, 6) for k in range(round(16.0 / step)))


def _trials(profile: str) -> Sequence[Trial]:
    prof = PROFILES["quick" if profile == "quick" else "full"]
    out = [Trial(f"{m}/seed{s}", {"method": m, "step": prof["step"]}, seed=s)
           for s in prof["seeds"] for m in METHODS]
    out.append(Trial("timing/640x480", {"method": "timing", "width": 640, "height": 480,
                                        "frames": 3 if profile == "quick" else 20}, seed=0))
    return out


@functools.lru_cache(maxsize=8)
def _mapping(seed: int, width: int | None = None, height: int | None = None, cv: bool = True):
    train = cached_sequence(TRAIN_TIMES, seed, 2.0, width, height)
    if (train.obstacle_fraction > 0).any():  # pragma: no cover - a scenario change would show here
        raise RuntimeError("the training pairs are not obstacle-free")
    return fit_from_pairs(list(zip(train.left, train.right, strict=True)), train.roi, StereoConfig(), rng=seed,
                          cross_validation=cv)


def _detector(method: str, seed: int, seq):
    shape = seq.left.shape[1:]
    if method.startswith("vdisp"):
        return VDisparityDetector(seq.roi, shape, VDisparityConfig(matcher=method.split("-")[1]))
    def calib():
        return cached_sequence(CALIB_TIMES, seed, 2.0, shape[1], shape[0])

    if method.startswith("ipm"):
        det = IpmDetector(seq.calibration, seq.roi, shape)
        if method == "ipm-auto":
            t = calibrate_threshold(run_on_sequence(det, calib().left, calib().right).r)
            det = IpmDetector(seq.calibration, seq.roi, shape, IpmConfig(threshold=t))
        return det
    mapping, _ = _mapping(seed, shape[1], shape[0], tuple(shape) == (240, 320))
    config = StereoConfig(keep_learning=method == "nn-learn")
    if method in ("nn-match", "nn-lr"):
        score = "match" if method == "nn-match" else "match-lr"
        probe = StereoDetector(mapping, seq.roi, shape, StereoConfig(score=score))
        t = calibrate_region_thresholds(run_on_sequence(probe, calib().left, calib().right).r,
                                        margin=MATCH_MARGIN if method == "nn-match" else LR_MARGIN)
        return StereoDetector(mapping, seq.roi, shape, StereoConfig(score=score, region_thresholds=t))
    if method == "nn-auto":
        probe = StereoDetector(mapping, seq.roi, shape, StereoConfig())
        config = StereoConfig(threshold=calibrate_threshold(run_on_sequence(probe, calib().left, calib().right).r))
    return StereoDetector(mapping, seq.roi, shape, config)


@functools.lru_cache(maxsize=64)
def _run(method: str, seed: int, step: float = 0.2):
    seq = cached_sequence(frame_times(step), seed, 2.0, 320, 240)
    det = _detector(method, seed, seq)
    return seq, det, run_on_sequence(det, seq.left, seq.right)


def _truth_decisions(obstacle_fraction: np.ndarray) -> list[str | None]:
    out: list[str | None] = []
    for f in obstacle_fraction:
        if ((f > 0) & (f < MIN_FRACTION)).any():
            out.append(None)
        else:
            out.append(decide(f >= MIN_FRACTION))
    return out


def _timing(trial: Trial) -> list[Metric]:
    w, h, n = int(trial.params["width"]), int(trial.params["height"]), int(trial.params["frames"])
    times = TIMING_TIMES[:n]
    seq = cached_sequence(times, trial.seed, 2.0, w, h)
    refs = {"nn": "REFERENCE.md: remap ~0.7 ms; per-pixel net ~93 ms", "ipm": "two warpPerspective",
            "nn-match": "remap + smoothing + 3 x 3 min/max",
            "nn-lr": "match score + disparity check of the flagged pixels (frames with obstacles)",
            "vdisp-sgbm": "REFERENCE.md: SGBM 3-way ~30 ms at 640 x 480", "vdisp-bm": "REFERENCE.md: StereoBM ~10 ms"}
    import cv2

    out = []
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # one core, as the note says (and as REFERENCE.md's figures)
    try:
        for method in ("nn", "nn-match", "nn-lr", "ipm", "vdisp-sgbm", "vdisp-bm"):
            det = _detector(method, trial.seed, seq)
            det.step(seq.left[0], seq.right[0])  # warm-up
            run = run_on_sequence(det, seq.left, seq.right)
            out.append(Metric(f"{method}/time", float(np.median(run.times_s)) * 1e3, "ms",
                              note=f"median per frame, {w} x {h}, one core; {refs[method]}"))
    finally:
        cv2.setNumThreads(threads)
    mapping, _ = _mapping(trial.seed, w, h, False)
    start = time.perf_counter()
    build_remap_table(mapping, seq.roi, (h, w))
    out.append(Metric("nn/lut_build", (time.perf_counter() - start) * 1e3, "ms",
                      note="network inverted once per ROI pixel (done once, not per frame)"))
    return out


def _run_trial(trial: Trial) -> list[Metric]:
    method = str(trial.params["method"])
    if method == "timing":
        return _timing(trial)
    step = float(trial.params.get("step", 0.2))
    seq, det, run = _run(method, trial.seed, step)
    scores = score_regions(run.flagged, seq.obstacle_fraction, seq.shadow_fraction, min_fraction=MIN_FRACTION)
    out = []
    for name, s in zip(SUBREGIONS, scores, strict=True):
        out += [Metric(f"{name}/precision", s.precision, "", note=f"tp {s.tp}, fp {s.fp}"),
                Metric(f"{name}/recall", s.recall, "", note=f"fn {s.fn}; {s.excluded} partial frames not scored"),
                Metric(f"{name}/f1", s.f1, "", note=f"issue target >= 0.9 for the NN method; {s.tp + s.fn} scored"
                                                  f" obstacle frames, {s.tp + s.fn + s.fp + s.tn} scored in all"),
                Metric(f"{name}/shadow_fp", float(s.shadow_fp), "frames",
                       note=f"flagged of {s.shadow_frames} shadow-only frames"),
                Metric(f"{name}/frames_flagged", float(run.flagged[:, SUBREGIONS.index(name)].sum()), "frames",
                       note=f"of {len(seq)}; paper Fig. 10 (80 frames, its own sequence): {PAPER_FRAMES[name]}")]
    truth = _truth_decisions(seq.obstacle_fraction)
    scored = [(d, t) for d, t in zip(run.decisions, truth, strict=True) if t is not None]
    out.append(Metric("decision_agreement", float(np.mean([d == t for d, t in scored])), "",
                      note=f"decision = truth's decision, {len(scored)} fully scored frames"))
    out.append(Metric("time", float(np.median(run.times_s)) * 1e3, "ms", note="median per frame, 320 x 240"))
    thr = getattr(det.config, "threshold", None)
    if getattr(det.config, "region_thresholds", ()):
        margin = MATCH_MARGIN if method == "nn-match" else LR_MARGIN
        for name, t in zip(SUBREGIONS, det.config.region_thresholds, strict=True):
            out.append(Metric(f"{name}/threshold", float(t), "",
                              note=f"T from 10 held-out obstacle-free pairs: lowest score less {margin}"))
    elif thr is not None:
        out.append(Metric("threshold", float(thr), "", paper=0.95, note="T"))
    if method.startswith("nn"):
        mapping, matches = _mapping(trial.seed, 320, 240, True)
        out += [Metric("fit_rms", mapping.rms_px, "px",
                       note=f"{len(matches)} SSD matches, {len(TRAIN_TIMES)} obstacle-free pairs"),
                Metric("fit_loo", mapping.loo_px, "px", note="10-fold cross-validation")]
        if method == "nn-learn":
            out.append(Metric("updates", float(det.updates), "", note="network refinements during the run"))
    return out


def _figures(rows, out_dir: Path) -> list[Path]:
    seeds = sorted({r.seed for r in rows if r.metric == "decision_agreement"})
    if not seeds:
        return []
    seed = seeds[0]
    step = next((float(r.params.get("step", 0.2)) for r in rows if r.metric == "decision_agreement"), 0.2)
    panels = [("nn", "NN remap, NProd (T = 0.95, the paper)"),
              ("nn-match", "NN remap, match score (focalnav), own T per sub-region"),
              ("nn-lr", "NN remap, match + disparity check (focalnav), own T"),
              ("ipm", "IPM, true calibration, NProd"),
              ("vdisp-sgbm", "v-disparity (SGBM): 1 - obstacle fraction")]
    fig = new_figure(8.0, 14.5)
    colors = ("tab:blue", "tab:green", "tab:red")
    grid = fig.add_gridspec(len(panels) + 1, 1, height_ratios=[3] * len(panels) + [1.2])
    for i, (method, title) in enumerate(panels):
        ax = fig.add_subplot(grid[i])
        seq, det, run = _run(method, seed, step)
        frames = np.arange(1, len(run.r) + 1)
        regional = getattr(det.config, "region_thresholds", ())
        for k, (name, c) in enumerate(zip(SUBREGIONS, colors, strict=True)):
            ax.plot(frames, run.r[:, k], color=c, lw=1.2, label=name)
            pos = seq.obstacle_fraction[:, k] >= MIN_FRACTION
            ax.fill_between(frames, 0, 1, where=pos, color=c, alpha=0.12, step="mid", transform=ax.get_xaxis_transform())
            if regional:
                ax.axhline(regional[k], color=c, ls="--", lw=0.8, label=f"T {name} = {regional[k]:.3f}")
        thr = getattr(det.config, "threshold", None)
        if regional:
            pass
        elif thr is not None:
            ax.axhline(thr, color="k", ls="--", lw=0.8, label=f"T = {thr:.3f}")
        else:
            ax.axhline(1 - det.config.min_fraction, color="k", ls="--", lw=0.8, label="flag line")
        ax.set_xlim(1, len(frames))
        lo = np.nanmin(run.r)
        bottom = 0.8 if regional else max(0.0, min(lo, 0.9) - 0.02)  # the match score dips far; show T
        ax.set_ylim(bottom, 1.005)
        ax.set_xlabel("frame")
        ax.set_ylabel("1 - obstacle fraction" if method.startswith("vdisp") else "R (1 = road as mapped)")
        clip = f" (axis cut at {bottom:g}; dips to {lo:.2f})" if lo < bottom else ""
        ax.set_title(f"{title}; shaded: obstacle on >= 10 % (truth), seed {seed}{clip}", fontsize=7)
        ax.legend(fontsize=6, loc="lower left", ncol=4)
    ax = fig.add_subplot(grid[len(panels)])
    seq, _, run = _run("nn", seed, step)
    frames = np.arange(1, len(run.r) + 1)
    truth = _truth_decisions(seq.obstacle_fraction)
    level = {d: i for i, d in enumerate(DECISIONS)}
    ax.plot(frames, [level[d] for d in run.decisions], "o", ms=3, color="tab:blue", label="NN (T = 0.95)")
    _, _, run_m = _run("nn-lr", seed, step)
    ax.plot(frames, [level[d] + 0.15 for d in run_m.decisions], "s", ms=2, color="tab:orange",
            label="NN match + disparity check (offset +0.15)")
    tf = [(f, level[t]) for f, t in zip(frames, truth, strict=True) if t is not None]
    ax.plot([f for f, _ in tf], [v for _, v in tf], "x", ms=3, color="k", label="truth (partial frames left out)")
    ax.set_yticks(range(len(DECISIONS)), DECISIONS, fontsize=6)
    ax.set_xlim(1, len(frames))
    ax.set_title("decisions per frame", fontsize=8)
    ax.legend(fontsize=6, loc="upper left", ncol=2)
    ax.set_xlabel("frame")
    ax.set_ylabel("decision")
    return [save_png(fig, out_dir / "stereo-detection-fig10.png", caption=(
        "One drive along the stereo road (cf. paper Fig. 10). Each upper panel is one detector: the "
        "correlation R of each sub-region (left-front, front, right-front) per frame, with its "
        "threshold dashed; R falling below the threshold flags an obstacle there. Shading marks the "
        "frames where an obstacle truly covers at least 10 % of that sub-region, so a good detector "
        "dips inside the shading and stays up outside it. Bottom: the turn decision per frame of "
        "two NN detectors against the truth (x)."))]


EXPERIMENT = register(Experiment(
    id="stereo-detection-v2",
    title="Stereo: NN remap + NProd obstacle detection vs IPM and v-disparity (paper Fig. 10 analogue)",
    summary=("80 simulated stereo pairs of a flat road with boxes crossing the left-front, front "
             "and right-front sub-regions and block shadows across the road. The paper's method "
             "(2-4-2 net learned on obstacle-free frames, remap LUT, NProd per sub-region, "
             "T = 0.95), focalnav's improved variants of it (misplacement-tolerant agreement "
             "score, T per sub-region from held-out obstacle-free frames; the same with a "
             "disparity check that drops the remap's ghosts) against stereo IPM with the true "
             "calibration and v-disparity "
             "(OpenCV SGBM/BM): R per sub-region over frames (Fig. 10), precision/recall/F1 per "
             "sub-region, shadow-only false alarms, decisions, time per frame. The paper reports "
             "Fig. 10 on its own Auckland sequence (obstacles left-front in frames 34-54 and "
             "70-74, front 35-40, right-front 32-37) and no accuracy figures."),
    paper="nn-stereo-obstacle-detection",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "A simulated road (stereo-road-v1, 320 x 240, rectified rig) stands in for the "
        "Auckland stereo sequences; the frame counts of Fig. 10 are for another sequence.",
        "The ROI (road ~3-14 m ahead) and the truth rule (obstacle on >= 10 % of a sub-region; "
        "0-10 % not scored) are ours; the paper gives neither.",
        "The remapped left image is sampled on the right image's grid: the network is "
        "inverted by Newton's method once per ROI pixel into the LUT (the paper does not say "
        "how it resamples).",
        "Mismatched corners are dropped (neighbour-consistency, then 3 px off a first fit) "
        "before the final fit; the paper mentions no outlier handling.",
        "nn-auto / ipm-auto set T from 10 obstacle-free frames of the same road; the paper "
        "quotes T = 0.95 as an example value.",
        "Frames are taken along the scripted route kinematically (a straight road), not from "
        "the car model.",
        "nn-match is ours, not the paper's: NProd on raw grey levels barely moves when an "
        "obstacle covers 10-20 % of a sub-region (clear road 0.985-0.997), so nn-match scores "
        "the fraction of pixels on which the smoothed remapped-left and right views agree up "
        "to a 1 px misplacement (Birchfield-Tomasi-style, 4 grey levels), with a T per "
        "sub-region from the 10 held-out obstacle-free pairs (lowest score less 0.02). Its "
        "constants were picked on seeds 1-4 of the 80-frame sequence, never on the frames it "
        "is scored on for seed 0; the thresholds never see an evaluated frame. The paper's "
        "method (nn, T = 0.95) is reported unchanged beside it.",
        "The full profile samples the same 16 s every 0.1 s (160 frames) so that F1 rests on "
        "5 / 16 / 6 scored obstacle frames per sub-region instead of 3 / 8 / 3.",
        "v2 (changed from stereo-detection-v1): the mapping is trained on six obstacle-free pairs "
        "(t = 16.1-19.1 s, not three) with a corner quality level of 0.001 (not 0.01): with "
        "three pairs at 0.01 the far road (its texture is fainter) got 4 of ~225 matches in "
        "the ROI's upper 40 rows, the net extrapolated there by up to 20 px and nn-match's "
        "thresholds and false alarms came from that; now ~750 matches cover the ROI and the "
        "mapping is within 0.2-0.5 px of the true road mapping on average. All NN methods "
        "(the paper's nn included) use this mapping; the paper trains on one pair.",
        "v2: the timing trial uses frames with obstacles in the ROI (t = 7.8-8.6, 12.6-13.6 s; "
        "v1 timed t = 6.0-9.8 s, mostly clear road), since nn-lr's check runs on flagged pixels.",
        "v2: nn-lr is ours, not the paper's: nn-match's flagged pixels are kept only when a "
        "disparity search (SAD 7 x 7 over 0..2x the road's largest disparity beyond the road's, "
        "left-right consistency within 1 px) matches them at least 2 px beyond the road's "
        "disparity; pixels explained as occluded road (ghosts) are dropped, and unexplained "
        "pixels whose search leaves the left image count. It assumes a roughly rectified rig "
        "(the SSD matching does too) and uses no calibration. T per sub-region = lowest score of "
        "the 10 obstacle-free pairs less 0.015 (chosen on seeds 5-9, which are not reported).",
    ),
))
