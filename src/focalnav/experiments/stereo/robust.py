"""``stereo-robust-v5``: the CLI's default score (match-norm, thresholds from
``calibrate-threshold``) and its fusions with v-disparity and with the road-plane disparity cue
on held-out roads with varied obstacles, camera pairs that differ and a rig that pitches and
rolls (issue 22), with the misses broken down by obstacle kind.

Road: ``stereo-road-v2`` (:mod:`focalnav.world.road`): v1's road, camera (320 x 240, 0.3 m
baseline) and route, with six seeded obstacle events per seed (boxes of varied size crossing
the lane, boxes standing beside it, cars ahead that the ego car closes on, oncoming cars, low
kerbs), all gone by 15.5 s.

Seeds: :data:`HELD_OUT_SEEDS_V5` (600-604) were fixed and committed before any run of a v5
detector; the obstacle generator was designed on 100-101, v1 reported 200-204, v2 300-304, v3
400-404 and v4 500-504, so all are tuning seeds now (:data:`TUNING_SEEDS_V5`): the match-norm
margin :data:`NORM_MARGIN` was fixed before v2's held-out run, the half-size v-disparity
(:data:`~focalnav.systems.stereo.fused.HALF_VDISP`) was set on 200-201 and 300-303, the
road-plane cue (:data:`~focalnav.systems.stereo.plane_cue.PLANE_CUE`) on 400-402, its filled
variant (:data:`~focalnav.systems.stereo.plane_cue.PLANE_FILL`) on 500-503.

v4 -> v5: held-out seeds :data:`HELD_OUT_SEEDS_V5` (600-604; 500-504 were looked at by v4's
full profile); ``plane-fill`` (the road-plane cue with flat faces filled along the rows between
their edges, :data:`~focalnav.systems.stereo.plane_cue.PLANE_FILL`) and ``match-norm-or-plane-fill``
added; per method the frames with an obstacle on >= 15 % of a sub-region and those missed, per
obstacle kind (the kind of the obstacle covering most of the sub-region: ``crossing``,
``standing``, ``lead-car``, ``oncoming-car``, ``kerb`` of :mod:`focalnav.world.road`, or
``roadside`` for the static roadside blocks), metrics ``METHOD/kind-KIND/big`` and
``.../big_missed``. The match-norm step is faster (bit-identical scores), so every other row
is v4's method unchanged.

v3 -> v4: ``plane`` (the road-plane cue alone: OpenCV block matching on the pair reduced to
~160 px wide over the ROI's rows, pixels whose disparity exceeds the learned mapping's road
disparity, with match-norm's online correction, by a margin) and ``match-norm-or-plane`` (its
OR with match-norm; ``stereo detect --fuse plane``) added; held-out seeds 500-504.

v2 -> v3: ``vdisp-half`` (SGBM v-disparity on the halved pair, the ROI's rows only) and
``match-norm-or-vdisp-half`` (its fusion with match-norm) added; held-out seeds 400-404.

v1 -> v2: match-norm's T per sub-region now comes from obstacle-free pairs as calibrated (the
``calibrate-threshold`` workflow, each pair scored on its own, lowest less :data:`NORM_MARGIN`)
instead of the fixed 0.97 (kept as ``match-norm-0.97``); the OR of match-norm and v-disparity
(``match-norm-or-vdisp``) added; the miss rate on frames with an obstacle on >= 15 % of a
sub-region (the acceptance's case) reported per sub-region and pooled; one trial per seed and
condition runs every method on the same rendered frames.

Per seed and condition (:data:`CONDITIONS`): the rig "as calibrated" has the condition's
photometric difference of the right camera (gain, offset, vignetting: a property of the pair)
and the nominal pose; while driving, the whole rig is also pitched and rolled by the
condition's angles (suspension, road camber). The 2-4-2 mapping is fitted (CLI defaults: plane
check on) on six obstacle-free pairs as calibrated (t = 16.1-19.1 s); thresholds come from five
others (t = 16.0-19.2 s); the evaluated frames are t = 0 .. 15.4 s (quick: every 0.8 s, one seed
and one condition; full: every ``FULL_STEP`` s).

Methods (:data:`METHODS`):

- ``match-norm``: the CLI default score (tone curve per sub-region + online road-disparity
  correction, sequence mode: one :class:`StereoDetector`, the median of its last 5
  corrections), T per sub-region from the calibration pairs, lowest less :data:`NORM_MARGIN`;
- ``match-norm-0.97``: the same score at v1's fixed T = 0.97 (the CLI's T without calibration);
- ``nprod``: the paper's NProd, T = 0.95 (the paper's);
- ``match``: the plain match score, T per sub-region from the calibration pairs, lowest less
  :data:`MATCH_MARGIN`;
- ``always-go``: the do-nothing baseline (never flags);
- ``vdisp-sgbm``: v-disparity with OpenCV SGBM (no mapping, no calibration of its own);
- ``match-norm-or-vdisp``: flagged where either ``match-norm`` or ``vdisp-sgbm`` flags
  (:class:`~focalnav.systems.stereo.fused.FusedDetector`);
- ``vdisp-half``: v-disparity with :data:`~focalnav.systems.stereo.fused.HALF_VDISP`;
- ``match-norm-or-vdisp-half``: flagged where ``match-norm`` or ``vdisp-half`` flags;
- ``plane``: the road-plane cue (:class:`~focalnav.systems.stereo.plane_cue.RoadPlaneCue`,
  :data:`~focalnav.systems.stereo.plane_cue.PLANE_CUE`) on ``match-norm``'s remap table and
  road correction;
- ``match-norm-or-plane``: flagged where ``match-norm`` or ``plane`` flags;
- ``plane-fill``: the cue with :data:`~focalnav.systems.stereo.plane_cue.PLANE_FILL` (row gaps
  between agreeing disparities filled, pixels 1 px + 12 % above the road marked, a sub-region
  flagged at 8 % marked pixels);
- ``match-norm-or-plane-fill``: flagged where ``match-norm`` or ``plane-fill`` flags.

Truth (right view): a sub-region holds an obstacle when obstacle pixels cover >= 10 % of it,
is clear when none are in it, not scored in between. Per method and sub-region: F1,
false-alarm rate (flagged clear frames / clear frames), miss rate (missed obstacle frames /
obstacle frames), the miss rate on frames with >= 15 % coverage (``miss15``) and the counts;
pooled over the sub-regions (``all/...``) as well.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import numpy as np

from focalnav.core.errors import FocalnavError, InputError
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.stereo import (
    SUBREGIONS,
    FusedDetector,
    StereoConfig,
    StereoDetector,
    build_remap_table,
    fit_from_pairs,
)
from focalnav.systems.stereo.baselines import VDisparityConfig, VDisparityDetector
from focalnav.systems.stereo.detector import calibrate_pairs
from focalnav.systems.stereo.files import DEFAULT_CONFIG
from focalnav.systems.stereo.fused import HALF_VDISP
from focalnav.systems.stereo.plane_cue import PLANE_CUE, PLANE_FILL
from focalnav.systems.stereo.sim import (
    OBSTACLE_ID,
    SequenceRun,
    road_sequence,
    run_on_sequence,
    score_regions,
)
from focalnav.world.road import KINDS, LAST_OBSTACLE_S, road_obstacles

SCENARIO = "stereo-road-v2"
#: seeds the obstacle generator and stereo-robust-v1 were designed on (looked at)
TUNING_SEEDS = (100, 101)
#: stereo-robust-v1's held-out seeds (its full profile reported them: looked at, tuning seeds now)
HELD_OUT_SEEDS = (200, 201, 202, 203, 204)
#: stereo-robust-v2's held-out seeds, fixed (and committed) before any run of the v2 score; 100-101
#: and 200-204 (looked at in v1's full profile) are tuning seeds from v2 on
HELD_OUT_SEEDS_V2 = (300, 301, 302, 303, 304)
#: held-out seeds of a v3 (a change to the detectors after v2's full profile looked at 300-304),
#: fixed (and committed) before any run of it; 300-304 are tuning seeds from v3 on
HELD_OUT_SEEDS_V3 = (400, 401, 402, 403, 404)
#: held-out seeds of a v4 (a cheap disparity cue fused with match-norm, designed after v3's full
#: profile looked at 400-404), fixed (and committed) before any run of it; 400-404 are tuning seeds
#: from v4 on
HELD_OUT_SEEDS_V4 = (500, 501, 502, 503, 504)
#: held-out seeds of a v5 (a faster default path and a reworked road-plane cue, designed after v4's
#: full profile looked at 500-504), fixed (and committed) before any run of it; 500-504 are tuning
#: seeds from v5 on
HELD_OUT_SEEDS_V5 = (600, 601, 602, 603, 604)
#: what v2's constants (NORM_MARGIN) were set on
TUNING_SEEDS_V2 = TUNING_SEEDS + HELD_OUT_SEEDS
#: what v3's constants (HALF_VDISP) were set on
TUNING_SEEDS_V3 = TUNING_SEEDS_V2 + HELD_OUT_SEEDS_V2
#: what v4's constants (its disparity cue) may be set on
TUNING_SEEDS_V4 = TUNING_SEEDS_V3 + HELD_OUT_SEEDS_V3
#: what v5's constants may be set on
TUNING_SEEDS_V5 = TUNING_SEEDS_V4 + HELD_OUT_SEEDS_V4
#: the right camera's photometric difference (as calibrated) and the rig's pose while driving
CONDITIONS = {
    "identical": {},
    "photometric": {"right_gain": 1.1, "right_offset": -10.0, "right_vignetting": 0.2},
    "pose": {"pitch_deg": 1.0, "roll_deg": 1.0},
    "both": {"right_gain": 0.9, "right_offset": 10.0, "right_vignetting": 0.2, "pitch_deg": -1.0, "roll_deg": -1.0},
}
_POSE_KEYS = ("pitch_deg", "roll_deg")
METHODS = ("match-norm", "match-norm-0.97", "nprod", "match", "always-go", "vdisp-sgbm", "match-norm-or-vdisp",
           "vdisp-half", "match-norm-or-vdisp-half", "plane", "match-norm-or-plane", "plane-fill",
           "match-norm-or-plane-fill")
#: the per-kind breakdown's kinds: the road's obstacle events and the static roadside blocks
OBSTACLE_KINDS = (*KINDS, "roadside")
#: full-profile frame step (s): 0.4 s (39 frames per seed and condition) keeps the 20 renders of
#: 50 frames inside this 2-core machine's time under load; v1 sampled every 0.2 s
FULL_STEP = 0.4
PROFILES = {"quick": {"seeds": HELD_OUT_SEEDS_V5[:1], "conditions": ("both",), "step": 0.8},
            "full": {"seeds": HELD_OUT_SEEDS_V5, "conditions": tuple(CONDITIONS), "step": FULL_STEP}}
TRAIN_TIMES = (16.1, 16.7, 17.3, 17.9, 18.5, 19.1)
CALIB_TIMES = (16.0, 16.8, 17.6, 18.4, 19.2)
MATCH_MARGIN = 0.01
#: match-norm's calibrate-threshold margin (set on TUNING_SEEDS_V2 only)
NORM_MARGIN = 0.01
MIN_FRACTION = 0.10
#: the acceptance's obstacle size: on >= 15 % of a sub-region
BIG_FRACTION = 0.15


def frame_times(step: float) -> tuple[float, ...]:
    """Evaluated frame times (s): 0 .. :data:`LAST_OBSTACLE_S` (exclusive) every ``step`` s."""
    return tuple(round(step * k, 6) for k in range(int(np.ceil(LAST_OBSTACLE_S / step - 1e-9))))


def _trials(profile: str) -> Sequence[Trial]:
    prof = PROFILES["quick" if profile == "quick" else "full"]
    return [Trial(f"{c}/seed{s}", {"condition": c, "step": prof["step"]}, seed=s)
            for s in prof["seeds"] for c in prof["conditions"]]


def _photometric(condition: str) -> dict:
    return {k: v for k, v in CONDITIONS[condition].items() if k not in _POSE_KEYS}


@functools.lru_cache(maxsize=8)
def _calibrated(seed: int, condition: str):
    """(mapping, matches fitted on, clear calibration pairs) of the rig as calibrated
    (photometric part only)."""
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


def calibrated_thresholds(table, calib, config: StereoConfig, margin: float) -> tuple[float, float, float]:
    """T per sub-region as ``focalnav stereo calibrate-threshold`` sets it: each clear pair of
    ``calib`` scored on its own (:func:`detect`, no memory), each sub-region's lowest less
    ``margin``."""
    return calibrate_pairs(list(zip(calib.left, calib.right, strict=True)), table, config, margin=margin)[0]


def _runs(seed: int, condition: str, step: float) -> tuple[dict[str, SequenceRun], dict]:
    """Every method's run over the sequence of ``seed`` / ``condition``, and the thresholds set."""
    seq = _sequence(seed, condition, step)
    shape = seq.left.shape[1:]
    n = len(seq)
    mapping, n_matches, calib = _calibrated(seed, condition)
    info: dict = {"matches": n_matches, "thresholds": {}}
    runs: dict[str, SequenceRun] = {
        "always-go": SequenceRun(np.ones((n, 3)), np.zeros((n, 3), bool), ("go",) * n, np.zeros(n)),
        "vdisp-sgbm": run_on_sequence(VDisparityDetector(seq.roi, shape, VDisparityConfig(matcher="sgbm")),
                                      seq.left, seq.right),
    }
    table = build_remap_table(mapping.net, seq.roi, shape)  # one table for every detector below
    t_norm = calibrated_thresholds(table, calib, DEFAULT_CONFIG, NORM_MARGIN)
    t_match = calibrated_thresholds(table, calib, StereoConfig(score="match"), MATCH_MARGIN)
    info["thresholds"] = {"match-norm": t_norm, "match": t_match}
    configs = {"match-norm": dataclasses.replace(DEFAULT_CONFIG, region_thresholds=t_norm),
               "match-norm-0.97": DEFAULT_CONFIG,
               "nprod": StereoConfig(),
               "match": StereoConfig(score="match", region_thresholds=t_match)}
    def detector(config: StereoConfig) -> StereoDetector:
        return StereoDetector(mapping, seq.roi, shape, config, table=table)

    for name, config in configs.items():
        runs[name] = run_on_sequence(detector(config), seq.left, seq.right)
    runs["match-norm-or-vdisp"] = run_on_sequence(
        FusedDetector.around(detector(configs["match-norm"]), VDisparityConfig(matcher="sgbm")),
        seq.left, seq.right)
    runs["vdisp-half"] = run_on_sequence(VDisparityDetector(seq.roi, shape, HALF_VDISP), seq.left, seq.right)
    runs["match-norm-or-vdisp-half"] = run_on_sequence(
        FusedDetector.around(detector(configs["match-norm"]), HALF_VDISP), seq.left, seq.right)
    for cue, suffix in ((PLANE_CUE, ""), (PLANE_FILL, "-fill")):
        plane = FusedDetector.around(detector(configs["match-norm"]), cue)
        both = [plane.step_both(a, b) for a, b in zip(seq.left, seq.right, strict=True)]
        for name, part in ((f"plane{suffix}", "vdisp"), (f"match-norm-or-plane{suffix}", "detection")):
            dets = [getattr(x, part) for x in both]
            runs[name] = SequenceRun(np.array([d.r for d in dets]), np.array([d.obstacle for d in dets]),
                                     tuple(d.decision for d in dets), np.array([d.time_s for d in dets]))
    return runs, info


def obstacle_kinds(seed: int, obstacle_id: np.ndarray) -> np.ndarray:
    """The kind (:data:`OBSTACLE_KINDS`, ``""`` where none) of each dominant obstacle id of a
    ``stereo-road-v2`` sequence of ``seed`` (``StereoSequence.obstacle_id``, any shape)."""
    events = road_obstacles(seed)
    ids = np.asarray(obstacle_id, np.int64)
    out = np.full(ids.shape, "", dtype=object)
    out[ids >= OBSTACLE_ID] = "roadside"  # every obstacle id that is not one of the road's events
    for ev in events:
        out[ids == ev.object_id] = ev.kind
    return out


def _counts(flagged: np.ndarray, fraction: np.ndarray) -> dict[str, int]:
    """Counts of one sub-region's frames (F,): :func:`score_regions`' tp/fp/fn/tn (>= MIN_FRACTION
    an obstacle frame, 0 clear) and the frames with >= BIG_FRACTION coverage and those missed."""
    flagged, fraction = np.asarray(flagged, bool).ravel(), np.asarray(fraction, np.float64).ravel()
    (s,) = score_regions(flagged[:, None], fraction[:, None], np.zeros((len(fraction), 1)), min_fraction=MIN_FRACTION)
    big = fraction >= BIG_FRACTION
    return {"tp": s.tp, "fp": s.fp, "fn": s.fn, "tn": s.tn, "big": int(big.sum()), "big_missed": int((~flagged & big).sum())}


#: The report's headline for the stereo system (issue 22's acceptance: large obstacles flagged by
#: the default score under differing cameras and rig pose); no paper value (the paper has no such
#: test). The report shows its mean over the trials (seeds x conditions).
HEADLINE = ("default score (match-norm, calibrated T): share of frames with an obstacle on >= 15 % of a"
            " sub-region missed, mean over trials (full profile: held-out seeds x camera conditions)")


def _region_metrics(prefix: str, c: dict[str, int]) -> list[Metric]:
    pos, neg = c["tp"] + c["fn"], c["fp"] + c["tn"]
    f1d = 2 * c["tp"] + c["fp"] + c["fn"]
    return [Metric(f"{prefix}/f1", 2 * c["tp"] / f1d if f1d else float("nan"), "",
                   note=f"{pos} obstacle frames, {neg} clear frames scored"),
            Metric(f"{prefix}/false_alarm", c["fp"] / neg if neg else float("nan"), "",
                   note=f"{c['fp']} of {neg} clear frames flagged"),
            Metric(f"{prefix}/miss", c["fn"] / pos if pos else float("nan"), "",
                   note=f"{c['fn']} of {pos} obstacle frames (>= {MIN_FRACTION:.0%}) missed"),
            Metric(f"{prefix}/miss15", c["big_missed"] / c["big"] if c["big"] else float("nan"), "",
                   note=f"{c['big_missed']} of {c['big']} frames with an obstacle on >= {BIG_FRACTION:.0%} missed",
                   headline=HEADLINE if prefix == "match-norm/all" else ""),
            *(Metric(f"{prefix}/{k}", float(c[k]), "frames") for k in ("tp", "fp", "fn", "tn", "big", "big_missed"))]


def _run_trial(trial: Trial) -> list[Metric]:
    condition, step = str(trial.params["condition"]), float(trial.params["step"])
    seq = _sequence(trial.seed, condition, step)
    runs, info = _runs(trial.seed, condition, step)
    kinds = obstacle_kinds(trial.seed, seq.obstacle_id)
    out: list[Metric] = []
    for method in METHODS:
        flagged = np.asarray(runs[method].flagged, bool)
        total = dict.fromkeys(("tp", "fp", "fn", "tn", "big", "big_missed"), 0)
        for k, name in enumerate(SUBREGIONS):
            c = _counts(flagged[:, k], seq.obstacle_fraction[:, k])
            out += _region_metrics(f"{method}/{name}", c)
            total = {key: total[key] + c[key] for key in total}
        out += _region_metrics(f"{method}/all", total)
        big = seq.obstacle_fraction >= BIG_FRACTION
        for kind in OBSTACLE_KINDS:  # frames with a large obstacle of this kind, and those missed
            sel = big & (kinds == kind)
            out += [Metric(f"{method}/kind-{kind}/big", float(sel.sum()), "frames",
                           note=f"sub-region frames with a {kind} obstacle on >= {BIG_FRACTION:.0%}"),
                    Metric(f"{method}/kind-{kind}/big_missed", float((sel & ~flagged).sum()), "frames",
                           note="of those, missed")]
    for method, ts in info["thresholds"].items():
        margin = NORM_MARGIN if method == "match-norm" else MATCH_MARGIN
        for name, t in zip(SUBREGIONS, ts, strict=True):
            out.append(Metric(f"{method}/{name}/threshold", float(t), "",
                              note=f"from {len(CALIB_TIMES)} obstacle-free pairs as calibrated, lowest less {margin}"))
    out.append(Metric("fit_matches", float(info["matches"]), "", note="matches the mapping was fitted on"))
    return out


_COUNTS = ("tp", "fp", "fn", "tn", "big", "big_missed")


def pooled(rows) -> dict[tuple[str, str, str], dict[str, int]]:
    """Counts pooled over seeds from stored :class:`ResultRow` s of this experiment:
    ``{(condition, method, sub-region or "all"): {"tp", "fp", "fn", "tn", "big", "big_missed"}}``."""
    out: dict[tuple[str, str, str], dict[str, int]] = {}
    for row in rows:
        parts = row.metric.rsplit("/", 2)
        if len(parts) != 3 or parts[2] not in _COUNTS:
            continue
        condition = row.trial_key.split("/")[0]
        c = out.setdefault((condition, parts[0], parts[1]), dict.fromkeys(_COUNTS, 0))
        c[parts[2]] += int(row.value)
    return out


def markdown_table(rows, region: str = "all") -> str:
    """The docs' table: per condition and method, F1 / false alarm / miss / miss on >= 15 %
    (pooled over seeds) for ``region`` (a sub-region or ``"all"``: the three pooled)."""
    if region not in (*SUBREGIONS, "all"):
        raise InputError(f"unknown sub-region {region!r}: give one of {', '.join((*SUBREGIONS, 'all'))}")
    pool = pooled(rows)
    lines = ["| condition | method | F1 | false alarm | miss (>= 10 %) | miss (>= 15 %) |", "|---|---|---|---|---|---|"]
    for condition in CONDITIONS:
        for method in METHODS:
            c = pool.get((condition, method, region))
            if c is None:
                continue
            m = {x.name.rsplit("/", 1)[1]: x for x in _region_metrics("x/y", c)}
            lines.append(f"| {condition} | {method} | {m['f1'].value:.2f} | {m['false_alarm'].value:.3f}"
                         f" ({c['fp']}/{c['fp'] + c['tn']}) | {m['miss'].value:.2f} ({c['fn']}/{c['tp'] + c['fn']})"
                         f" | {m['miss15'].value:.2f} ({c['big_missed']}/{c['big']}) |")
    return "\n".join(lines)


EXPERIMENT = register(Experiment(
    id="stereo-robust-v5",
    title="Stereo: the default score (match-norm, calibrated T) and its fusions with v-disparity and the "
          "road-plane cue on held-out roads with varied obstacles, differing cameras, pitch and roll",
    summary=("The CLI's default score, match-norm (per-sub-region tone curve and an online road-disparity "
             "correction) with T per sub-region from obstacle-free pairs (calibrate-threshold), on "
             "stereo-road-v2 (seeded crossing and standing boxes, cars ahead and oncoming, low kerbs) on "
             "held-out seeds 600-604, with the right camera's gain/offset/vignetting changed and the rig "
             "pitched and rolled by 1 deg, beside match-norm at the fixed T = 0.97, the paper's NProd "
             "(T = 0.95), the plain match score with thresholds from clear pairs, v-disparity (SGBM), "
             "match-norm OR v-disparity (full size, and SGBM on the halved pair), the road-plane cue "
             "(block matching on the reduced pair against the learned mapping's road disparity; as in v4 and "
             "with flat faces filled between their edges) alone and OR match-norm, and the do-nothing "
             "baseline (always go). F1, false-alarm and miss rates per sub-region, and the miss rate on "
             "obstacles covering >= 15 % of a sub-region, also per obstacle kind. "
             "The paper reports no such figures."),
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


def kinds_table(rows) -> str:
    """The docs' per-kind table: per method, the frames with an obstacle of each kind on >= 15 %
    of a sub-region missed / all such frames, pooled over seeds and conditions."""
    pool = pooled(rows)
    lines = ["| method | " + " | ".join(OBSTACLE_KINDS) + " |", "|---" * (len(OBSTACLE_KINDS) + 1) + "|"]
    for method in METHODS:
        cells = []
        for kind in OBSTACLE_KINDS:
            c = [v for (_, m, region), v in pool.items() if m == method and region == f"kind-{kind}"]
            n, missed = sum(x["big"] for x in c), sum(x["big_missed"] for x in c)
            cells.append(f"{missed}/{n}" if n else "-")
        if any(x != "-" for x in cells):
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m focalnav.experiments.stereo.robust RUN_DIR [REGION]``: the docs' table of a
    stored run (bad input: one ``error:`` line, exit 2)."""
    import argparse

    from focalnav.experiments.store import STORE_NAME, ResultStore

    parser = argparse.ArgumentParser(prog="python -m focalnav.experiments.stereo.robust",
                                     description=markdown_table.__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="a reproduce --out folder holding a stereo-robust-v5 run")
    parser.add_argument("region", nargs="?", default="all", choices=(*SUBREGIONS, "all", "kinds"),
                        help="a sub-region, all three pooled, or kinds: misses per obstacle kind")
    args = parser.parse_args(argv)
    try:
        with ResultStore.open(f"{args.run_dir}/{STORE_NAME}") as store:
            rows = store.rows(EXPERIMENT.id)
        if not rows:
            raise InputError(f"{args.run_dir}: no {EXPERIMENT.id} results stored")
        print(kinds_table(rows) if args.region == "kinds" else markdown_table(rows, args.region))
    except FocalnavError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
