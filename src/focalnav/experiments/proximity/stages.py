"""``proximity-stages-v2``: each stage of the proximity feature pipeline against a reference.

v2 (replaces v1): the OpenCV comparison gets the 0..255 grey image. v1 passed the chip's
0..127 register to :func:`~focalnav.ppa.kernels.fast.opencv_fast_agreement`, which expects
0..255 grey and captures it again, so both detectors saw half the contrast (camera: OpenCV 684
vs ours 1021 corners in v1, where the same test on the real contrast gives about 1897 vs 985).

Trials, on real images bundled with scikit-image (camera, astronaut, brick; grey, 256 x 256,
captured on the simulated chip):

- ``fast``: the chip's FAST-16 (5 x 5 perimeter, arc 10) against an independent numpy
  implementation of the same test (must agree exactly at level 0), and against OpenCV's FAST
  (radius-3 circle, FAST-9/16, no non-maximum suppression, equivalent threshold): the share of
  our corners within 2 px of an OpenCV corner and vice versa. Different tests, so they differ.
- ``bars``: Algorithm 1's erosion step count on synthetic bars of known width w (a moving edge
  w px wide) equals w, and equals scipy.ndimage.binary_erosion with the same alternating
  structuring elements on real frame pairs.
- ``bandpass``: per-field fill rate of the chip's uniform mask against a true Gaussian DoG
  (scipy.ndimage.gaussian_filter, sigma matched to three chip blurs); stated tolerance 0.05.
- ``egomotion``: known integer shifts of real textures recovered exactly at level 0 and within
  1 px at level 3.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.ppa.chip import PPA, ChipConfig
from focalnav.ppa.kernels.bandpass import BandpassConfig, uniform_areas, uniform_areas_gaussian
from focalnav.ppa.kernels.egomotion import EgomotionConfig, egomotion
from focalnav.ppa.kernels.erosion import (
    ErosionConfig,
    erosion_steps,
    erosion_steps_reference,
    grid_windows,
)
from focalnav.ppa.kernels.fast import FastConfig, fast16, fast16_reference, opencv_fast_agreement

IMAGES = ("camera", "astronaut", "brick")
SIZE = 256


def _grey(name: str, size: int = SIZE + 16) -> np.ndarray:
    """A scikit-image picture as float32 irradiance 0..1 at ``size`` x ``size``."""
    from skimage import color, data, transform

    img = getattr(data, name)()
    if img.ndim == 3:
        img = color.rgb2gray(img[..., :3])
    img = img.astype(np.float64) / max(float(img.max()), 1.0)
    return transform.resize(img, (size, size), anti_aliasing=True).astype(np.float32)


def _captured(irradiance: np.ndarray, level: int = 0, seed: int = 0) -> PPA:
    ppa = PPA(ChipConfig(height=irradiance.shape[0], width=irradiance.shape[1]), error=level, rng=seed)
    ppa.capture(irradiance)
    ppa.mov("A", "PIX")
    return ppa


def _fast(name: str) -> list[Metric]:
    irr = _grey(name)[8:8 + SIZE, 8:8 + SIZE]
    ppa = _captured(irr)
    config = FastConfig()
    fast16(ppa, config, src="A", dst="R12")
    ours = ppa.peek("R12")
    ref = fast16_reference(ppa.peek("A"), config)
    # opencv_fast_agreement takes 0..255 grey and captures it itself (0..127 on the chip)
    agree = opencv_fast_agreement(irr * np.float32(255.0), config)
    return [
        Metric("reference_agreement", float(np.mean(ours == ref)), "fraction", note="same test in numpy; 1 = exact"),
        Metric("corners", agree["ours_count"], "corners", note="chip FAST-16 on the 0..255 image captured to 0..127"),
        Metric("opencv_corners", agree["opencv_count"], "corners",
               note=f"cv2 FAST-9/16, threshold {agree['opencv_threshold']:.0f}, no NMS"),
        Metric("ours_near_opencv", agree["ours_matched"], "fraction", note="ours within 2 px of an OpenCV corner"),
        Metric("opencv_near_ours", agree["opencv_matched"], "fraction", note="OpenCV's within 2 px of ours"),
    ]


def _bars(widths: Sequence[int]) -> list[Metric]:
    metrics = []
    ok = []
    for w in widths:
        prev = np.zeros((64, 64), np.float32)
        cur = prev.copy()
        cur[8:56, 20:20 + w] = 100.0  # a bright bar w px wide appears: |cur - prev| > t there
        ppa = PPA(ChipConfig(height=64, width=64))
        ppa.load_analog("A", cur)
        ppa.load_analog("B", prev)
        steps = int(erosion_steps(ppa, ErosionConfig(), current="A", previous="B")[0, 0])
        ok.append(steps == w)
    metrics.append(Metric("bar_width_equals_steps", float(np.mean(ok)), "fraction",
                          note=f"bars of width {list(widths)} px"))
    same = []
    for name in IMAGES:
        tex = _grey(name)
        a, b = tex[8:8 + SIZE, 8:8 + SIZE], tex[6:6 + SIZE, 5:5 + SIZE]
        ppa = _captured(a)
        ppa.capture(b)
        ppa.mov("B", "PIX")
        cfg = ErosionConfig(grid_rows=2, grid_cols=5)
        steps = erosion_steps(ppa, cfg, current="A", previous="B")
        same.append(np.array_equal(steps, erosion_steps_reference(ppa.peek("A"), ppa.peek("B"), cfg)))
    metrics.append(Metric("real_pairs_equal_scipy", float(np.mean(same)), "fraction",
                          note="2 x 5 fields, scipy.ndimage.binary_erosion"))
    return metrics


def _bandpass(name: str) -> list[Metric]:
    irr = _grey(name)[8:8 + SIZE, 8:8 + SIZE]
    ppa = _captured(irr)
    config = BandpassConfig()
    uniform_areas(ppa, config, src="A", dst="R10")
    ours = ppa.peek("R10")
    gauss = uniform_areas_gaussian(ppa.peek("A"), config)
    diffs = []
    for r0, c0, r1, c1 in grid_windows(SIZE, SIZE, 2, 5):
        cell = (slice(r0, r1 + 1), slice(c0, c1 + 1))
        diffs.append(abs(float(ours[cell].mean()) - float(gauss[cell].mean())))
    return [Metric("fill_rate_max_diff", max(diffs), "fraction", note="vs Gaussian DoG; stated tolerance 0.05"),
            Metric("fill_rate_mean_diff", float(np.mean(diffs)), "fraction"),
            Metric("uniform_fill", float(ours.mean()), "fraction")]


def _egomotion(name: str, level: int, seed: int) -> list[Metric]:
    tex = _grey(name)
    rng = np.random.default_rng(seed)
    errors = []
    for _ in range(6):
        dx, dy = int(rng.integers(-4, 5)), int(rng.integers(-2, 3))
        prev = tex[8:8 + SIZE, 8:8 + SIZE]
        cur = tex[8 - dy:8 - dy + SIZE, 8 - dx:8 - dx + SIZE]  # cur(r, c) = prev(r - dy, c - dx)
        ppa = PPA(ChipConfig(height=SIZE, width=SIZE), error=level, rng=seed)
        ppa.capture(prev)
        ppa.mov("D", "PIX")
        ppa.capture(cur)
        ppa.mov("A", "PIX")
        got = egomotion(ppa, EgomotionConfig(), current="A", previous="D")
        errors.append(float(np.abs(np.asarray(got) - [dx, dy]).max()))
    return [Metric("exact", float(np.mean(np.array(errors) == 0)), "fraction", note="6 random shifts"),
            Metric("max_error", max(errors), "px", note="target: 0 at level 0, <= 1 at level 3")]


def _trials(profile: str) -> Sequence[Trial]:
    trials = [Trial(f"fast/{n}", {"stage": "fast", "image": n}) for n in IMAGES]
    trials.append(Trial("bars", {"stage": "bars", "widths": [1, 2, 3, 5, 8] if profile == "quick" else list(range(1, 21))}))
    trials += [Trial(f"bandpass/{n}", {"stage": "bandpass", "image": n}) for n in IMAGES]
    levels = (0, 3)
    trials += [Trial(f"egomotion/{n}/noise{lvl}", {"stage": "egomotion", "image": n, "noise_level": lvl}, seed=3)
               for n in (("brick",) if profile == "quick" else IMAGES) for lvl in levels]
    return trials


def _run(trial: Trial) -> list[Metric]:
    stage = trial.params["stage"]
    if stage == "fast":
        return _fast(trial.params["image"])
    if stage == "bars":
        return _bars(trial.params["widths"])
    if stage == "bandpass":
        return _bandpass(trial.params["image"])
    return _egomotion(trial.params["image"], int(trial.params["noise_level"]), trial.seed)


EXPERIMENT = register(Experiment(
    id="proximity-stages-v2",
    title="Proximity features: each on-sensor stage against an independent reference",
    summary=("FAST-16 on the chip vs the same test in numpy and vs OpenCV's FAST on camera, "
             "astronaut and brick; Algorithm 1's erosion step count vs bar widths and scipy; "
             "band-pass fill rates vs a Gaussian DoG; egomotion on known shifts at error levels "
             "0 and 3. The paper gives no numbers for these; they show what each stage computes."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials,
    run_trial=_run,
    departures=(
        "FAST threshold 10 LSB on the 0..127 image (20 grey levels) is a stated choice; "
        "OpenCV's FAST uses a radius-3 circle and arc 9, ours the chip's 5 x 5 perimeter and arc 10.",
        "Band-pass threshold, opening and smoothing (a 1-step closing) are stated choices.",
        "v2 replaces v1, whose OpenCV comparison saw the 0..127 register as 0..255 grey (half "
        "the contrast for both detectors).",
    ),
))
