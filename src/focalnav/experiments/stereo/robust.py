"""``stereo-robust-v1``: the CLI's default score (match-norm) on held-out roads with varied
obstacles, camera pairs that differ and a rig that pitches and rolls (issue 22).

Road: ``stereo-road-v2`` (:mod:`focalnav.world.road`): v1's road, camera (320 x 240, 0.3 m
baseline) and route, with six seeded obstacle events per seed (boxes of varied size crossing
the lane, boxes standing beside it, cars ahead that the ego car closes on, oncoming cars, low
kerbs), all gone by 15.5 s. Seeds: the obstacle generator and this experiment were designed on
:data:`TUNING_SEEDS` only; :data:`HELD_OUT_SEEDS` were fixed here before any was run, and their
obstacles were not looked at while designing (no constant of any score was set on them; the
match-norm threshold 0.97 comes from v1's tuning seed 11).

Per seed and condition (:data:`CONDITIONS`): the rig "as calibrated" has the condition's
photometric difference of the right camera (gain, offset, vignetting: a property of the pair)
and the nominal pose; while driving, the whole rig is also pitched and rolled by the
condition's angles (suspension, road camber). The 2-4-2 mapping is fitted (CLI defaults: plane
check on) on six obstacle-free pairs as calibrated (t = 16.1-19.1 s); the evaluated frames are
t = 0 .. 15.4 s (quick: every 0.8 s, one seed and one condition; full: every 0.2 s).

Methods (one trial per seed x condition x method):

- ``match-norm``: the CLI default (tone curve per sub-region + online road-disparity
  correction, sequence mode: one :class:`StereoDetector`, the median of its last 5
  corrections), T = 0.97 fixed;
- ``nprod``: the paper's NProd, T = 0.95 (the paper's);
- ``match``: the plain match score with a T per sub-region from five obstacle-free pairs as
  calibrated (t = 16.0-19.2 s), lowest less 0.01 (the ``calibrate-threshold`` workflow);
- ``always-go``: the do-nothing baseline (never flags);
- ``vdisp-sgbm``: v-disparity with OpenCV SGBM (no mapping, no calibration of its own).

Truth (right view): a sub-region holds an obstacle when obstacle pixels cover >= 10 % of it,
is clear when none are in it, not scored in between. Per trial and sub-region: F1, false-alarm
rate (flagged clear frames / clear frames), miss rate (missed obstacle frames / obstacle
frames) and the counts behind them.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.stereo import (
    SUBREGIONS,
    StereoConfig,
    StereoDetector,
    calibrate_region_thresholds,
    fit_from_pairs,
)
from focalnav.systems.stereo.baselines import VDisparityConfig, VDisparityDetector
from focalnav.systems.stereo.files import DEFAULT_CONFIG
from focalnav.systems.stereo.sim import SequenceRun, road_sequence, run_on_sequence, score_regions
from focalnav.world.road import LAST_OBSTACLE_S

SCENARIO = "stereo-road-v2"
#: seeds the obstacle generator and this experiment were designed on (looked at)
TUNING_SEEDS = (100, 101)
#: held-out seeds, fixed before any was run; their obstacles were not looked at while designing
HELD_OUT_SEEDS = (200, 201, 202, 203, 204)
#: stereo-robust-v2's held-out seeds, fixed (and committed) before any run of the v2 score; 100-101
#: and 200-204 (looked at in v1's full profile) are tuning seeds from v2 on
HELD_OUT_SEEDS_V2 = (300, 301, 302, 303, 304)
#: the right camera's photometric difference (as calibrated) and the rig's pose while driving
CONDITIONS = {
    "identical": {},
    "photometric": {"right_gain": 1.1, "right_offset": -10.0, "right_vignetting": 0.2},
    "pose": {"pitch_deg": 1.0, "roll_deg": 1.0},
    "both": {"right_gain": 0.9, "right_offset": 10.0, "right_vignetting": 0.2, "pitch_deg": -1.0, "roll_deg": -1.0},
}
_POSE_KEYS = ("pitch_deg", "roll_deg")
METHODS = ("match-norm", "nprod", "match", "always-go", "vdisp-sgbm")
PROFILES = {"quick": {"seeds": HELD_OUT_SEEDS[:1], "conditions": ("both",), "step": 0.8},
            "full": {"seeds": HELD_OUT_SEEDS, "conditions": tuple(CONDITIONS), "step": 0.2}}
TRAIN_TIMES = (16.1, 16.7, 17.3, 17.9, 18.5, 19.1)
CALIB_TIMES = (16.0, 16.8, 17.6, 18.4, 19.2)
MATCH_MARGIN = 0.01
MIN_FRACTION = 0.10


def frame_times(step: float) -> tuple[float, ...]:
    """Evaluated frame times (s): 0 .. :data:`LAST_OBSTACLE_S` (exclusive) every ``step`` s."""
    return tuple(round(step * k, 6) for k in range(int(np.ceil(LAST_OBSTACLE_S / step - 1e-9))))


def _trials(profile: str) -> Sequence[Trial]:
    prof = PROFILES["quick" if profile == "quick" else "full"]
    return [Trial(f"{m}/{c}/seed{s}", {"method": m, "condition": c, "step": prof["step"]}, seed=s)
            for s in prof["seeds"] for c in prof["conditions"] for m in METHODS]


def _photometric(condition: str) -> dict:
    return {k: v for k, v in CONDITIONS[condition].items() if k not in _POSE_KEYS}


@functools.lru_cache(maxsize=8)
def _calibrated(seed: int, condition: str):
    """(mapping, clear calibration pairs) of the rig as calibrated (photometric part only)."""
    phot = _photometric(condition)
    train = road_sequence(np.array(TRAIN_TIMES), seed=seed, scenario=SCENARIO, shadow_truth=False, **phot)
    calib = road_sequence(np.array(CALIB_TIMES), seed=seed, scenario=SCENARIO, shadow_truth=False, **phot)
    if (train.obstacle_fraction > 0).any() or (calib.obstacle_fraction > 0).any():  # pragma: no cover
        raise RuntimeError("the calibration pairs are not obstacle-free")
    mapping, matches = fit_from_pairs(list(zip(train.left, train.right, strict=True)), train.roi, DEFAULT_CONFIG,
                                      rng=seed, cross_validation=False)
    return mapping, len(matches), calib


@functools.lru_cache(maxsize=4)
def _sequence(seed: int, condition: str, step: float):
    return road_sequence(np.array(frame_times(step)), seed=seed, scenario=SCENARIO, shadow_truth=False,
                         **CONDITIONS[condition])


def _run(method: str, seed: int, condition: str, step: float) -> tuple[SequenceRun, dict]:
    seq = _sequence(seed, condition, step)
    shape = seq.left.shape[1:]
    info: dict = {}
    if method == "always-go":
        n = len(seq)
        return SequenceRun(np.ones((n, 3)), np.zeros((n, 3), bool), ("go",) * n, np.zeros(n)), info
    if method == "vdisp-sgbm":
        det = VDisparityDetector(seq.roi, shape, VDisparityConfig(matcher="sgbm"))
        return run_on_sequence(det, seq.left, seq.right), info
    mapping, n_matches, calib = _calibrated(seed, condition)
    info["matches"] = n_matches
    if method == "match-norm":
        config = DEFAULT_CONFIG
    elif method == "nprod":
        config = StereoConfig()
    else:
        probe = StereoDetector(mapping, seq.roi, shape, StereoConfig(score="match"))
        t = calibrate_region_thresholds(run_on_sequence(probe, calib.left, calib.right).r, margin=MATCH_MARGIN)
        config = StereoConfig(score="match", region_thresholds=t)
        info["thresholds"] = t
    det = StereoDetector(mapping, seq.roi, shape, config)
    return run_on_sequence(det, seq.left, seq.right), info


def _run_trial(trial: Trial) -> list[Metric]:
    method, condition = str(trial.params["method"]), str(trial.params["condition"])
    step = float(trial.params["step"])
    seq = _sequence(trial.seed, condition, step)
    run, info = _run(method, trial.seed, condition, step)
    scores = score_regions(run.flagged, seq.obstacle_fraction, np.zeros_like(seq.obstacle_fraction),
                           min_fraction=MIN_FRACTION)
    out = []
    for name, s in zip(SUBREGIONS, scores, strict=True):
        pos, neg = s.tp + s.fn, s.fp + s.tn
        out += [Metric(f"{name}/f1", s.f1, "", note=f"{pos} obstacle frames, {neg} clear frames scored"),
                Metric(f"{name}/false_alarm", s.fp / neg if neg else float("nan"), "",
                       note=f"{s.fp} of {neg} clear frames flagged"),
                Metric(f"{name}/miss", s.fn / pos if pos else float("nan"), "",
                       note=f"{s.fn} of {pos} obstacle frames missed"),
                Metric(f"{name}/tp", float(s.tp), "frames"), Metric(f"{name}/fp", float(s.fp), "frames"),
                Metric(f"{name}/fn", float(s.fn), "frames"), Metric(f"{name}/tn", float(s.tn), "frames")]
    if "thresholds" in info:
        for name, t in zip(SUBREGIONS, info["thresholds"], strict=True):
            out.append(Metric(f"{name}/threshold", float(t), "",
                              note=f"from {len(CALIB_TIMES)} obstacle-free pairs as calibrated, lowest less"
                                   f" {MATCH_MARGIN}"))
    if "matches" in info:
        out.append(Metric("fit_matches", float(info["matches"]), "", note="matches the mapping was fitted on"))
    return out


EXPERIMENT = register(Experiment(
    id="stereo-robust-v1",
    title="Stereo: the default score (match-norm) on held-out roads with varied obstacles, differing cameras, "
          "pitch and roll",
    summary=("The CLI's default score, match-norm (per-sub-region tone curve and an online road-disparity "
             "correction, T = 0.97), on stereo-road-v2: v1's simulated road with seeded obstacle events "
             "(crossing boxes of varied size, boxes beside the lane, cars ahead and oncoming, low kerbs) "
             "on held-out seeds 200-204, with the right camera's gain/offset/vignetting changed and the "
             "rig pitched and rolled by 1 deg, beside the paper's NProd (T = 0.95), the plain match "
             "score with thresholds from clear pairs, v-disparity (SGBM) and the do-nothing baseline "
             "(always go). F1, false-alarm and miss rates per sub-region. The paper reports no such "
             "figures."),
    paper="nn-stereo-obstacle-detection",
    trials=_trials,
    run_trial=_run_trial,
    departures=(
        "Simulated road (stereo-road-v2, 320 x 240); the paper's Auckland sequences are not available.",
        "match-norm and match are focalnav's scores, not the paper's; the paper's NProd is reported "
        "beside them unchanged.",
        "Obstacles appear and vanish inside their time windows (the route is scripted, nothing "
        "collides); frames with an obstacle on 0-10 % of a sub-region are not scored.",
        "Quick profile: one seed, one condition, a frame every 0.8 s: a smoke test, not a result.",
    ),
))
