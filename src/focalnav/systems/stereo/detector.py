"""Detection and decisions: scores per sub-region -> obstacles -> turn or stop.

:func:`detect` scores each sub-region (left-front, front, right-front: the ROI's column thirds)
of one pair (:mod:`~focalnav.systems.stereo.scores`: NProd, the match score or the disparity
check); ``R < T`` (T = 0.95, or a T per sub-region set on obstacle-free frames with
:func:`calibrate_region_thresholds`) means an obstacle. Decisions (:func:`decide`): left-front
-> turn right, right-front -> turn left, front -> stop (or turn to the clearer side).

:class:`StereoDetector` is the stateful ``reset``/``step`` form; with ``keep_learning`` it adds
the matches of frames it judged obstacle-free to its training set and refines the network
(the paper's "keep learning the appearance of the ground during operation").
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any
from weakref import WeakKeyDictionary

import numpy as np

from focalnav.core.errors import InputError
from focalnav.learn.mlp import MLP, train_mlp
from focalnav.systems.stereo.config import Roi, StereoConfig, check_pair, check_roi, subregions
from focalnav.systems.stereo.mapping import StereoMapping
from focalnav.systems.stereo.matching import match_corners
from focalnav.systems.stereo.remap_table import RemapTable, build_remap_table, remap
from focalnav.systems.stereo.scores import (
    DisparityCheck,
    RoadShift,
    Workspace,
    apply_luts,
    counted_mask,
    disparity_check,
    match_scores,
    normalised_match_scores,
    nprod,
    road_shift,
    shifted_maps,
    tone_luts,
    tone_sample_index,
)


def decide(obstacles: Sequence[bool], r: Sequence[float] | None = None, front_action: str = "stop") -> str:
    """The paper's avoidance rule for obstacles in (left-front, front, right-front).

    Left-front only -> ``turn-right``; right-front only -> ``turn-left``; none, or both sides
    with the front clear -> ``go``; front -> ``stop`` (``front_action="turn"``: turn to the
    side whose sub-region is clear, the higher ``r`` if both are; ``stop`` if neither is)."""
    left, front, right = (bool(o) for o in obstacles)
    if not front:
        if left and not right:
            return "turn-right"
        if right and not left:
            return "turn-left"
        return "go"
    if front_action == "turn" and not (left and right):
        if left:
            return "turn-left"
        if right:
            return "turn-right"
        if r is not None and r[0] > r[2]:
            return "turn-left"
        return "turn-right"
    return "stop"


@dataclass(frozen=True, eq=False)
class StereoDetection:
    """One frame's result.

    Attributes
    ----------
    r : ndarray (3,), float64, score per sub-region (left-front, front, right-front): NProd, or the match score
    obstacle : ndarray (3,), bool, r < T (the sub-region's T)
    decision : one of :data:`DECISIONS`
    time_s : float, wall time of remap + NProd + decision (s)
    remapped : ndarray (h, w) float32 over the ROI, or None
    difference : ndarray (h, w) float32, |remapped - right| over the ROI (0 where not valid), or None
    check : DisparityCheck or None, the per-pixel disparity check (``score="match-lr"`` with images)
    shift : RoadShift or None, this pair's road-disparity estimate (``score="match-norm"``)
    road_coef : ndarray (2,) or None, the correction applied (``score="match-norm"``; a
        :class:`StereoDetector` applies the median over its recent frames)
    """

    r: np.ndarray
    obstacle: np.ndarray
    decision: str
    time_s: float
    remapped: np.ndarray | None = None
    difference: np.ndarray | None = None
    check: DisparityCheck | None = None
    shift: RoadShift | None = None
    road_coef: np.ndarray | None = None


def _region_scores(x: np.ndarray, y: np.ndarray, valid: np.ndarray, roi: Roi) -> np.ndarray:
    x0 = roi[0]
    return np.array([nprod(x[:, a - x0:b - x0], y[:, a - x0:b - x0], valid[:, a - x0:b - x0])
                     for a, _, b, _ in subregions(roi)])


@dataclass(frozen=True, eq=False)
class _NormPlan:
    """What the match-norm path precomputes once per remap table: the partial remap's rows
    (every third ROI row), their fixed-point maps and valid mask, and the tone curves' samples."""

    rows: np.ndarray
    map1: np.ndarray
    map2: np.ndarray
    valid: np.ndarray
    tone_index: tuple[np.ndarray, ...]
    invalid: np.ndarray             # ~table.valid
    local: threading.local          # .ws: this thread's Workspace; .ok: {sigma: counted_mask(table.valid)}
    cache: dict = field(default_factory=dict)  # road_shift's masks of `valid` (read-only once set)

    def workspace(self) -> Workspace:
        ws = getattr(self.local, "ws", None)
        if ws is None:
            ws = self.local.ws = Workspace()
        return ws

    def ok(self, valid: np.ndarray, sigma: float) -> np.ndarray:
        cache = getattr(self.local, "ok", None)
        if cache is None:
            cache = self.local.ok = {}
        if sigma not in cache:
            cache[sigma] = counted_mask(valid, sigma)
        return cache[sigma]


_PLANS: WeakKeyDictionary = WeakKeyDictionary()


def _norm_plan(table: RemapTable) -> _NormPlan:
    plan = _PLANS.get(table)
    if plan is None:
        rows = np.arange(0, table.roi[3] - table.roi[1], 3)
        m1, m2 = table.cv_maps
        pv = np.ascontiguousarray(table.valid[rows])
        plan = _NormPlan(rows, np.ascontiguousarray(m1[rows]), np.ascontiguousarray(m2[rows]), pv,
                         tone_sample_index(pv, table.roi), ~table.valid, threading.local())
        _PLANS[table] = plan
    return plan


def _match_norm(left: np.ndarray, y: np.ndarray, table: RemapTable, config: StereoConfig, images: bool,
                road_filter: Callable[[RoadShift], np.ndarray] | None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, RoadShift, np.ndarray]:
    """The match-norm score of one pair: (r, remapped left, its valid mask, shift, coef applied).

    Tone curves from every third row, the road correction from every sixth (a small shift does
    not change a region's grey-level distribution). When the previous frame needed no road
    correction the full remap comes first and its rows serve as the partial remap (the same
    maps, so the same values); else a partial remap, then the corrected one."""
    import cv2

    plan = _norm_plan(table)
    ws = plan.workspace()
    rows, pv, roi = plan.rows, plan.valid, table.roi
    h = roi[3] - roi[1]
    m1, m2 = table.cv_maps
    full = xl = None
    if config.remap_backend == "opencv" and not getattr(plan.local, "shifted", False):
        # the table's maps send invalid pixels far outside, so BORDER_CONSTANT already zeroes
        # them: remap(backend="opencv") without its np.where (tested equal)
        full = cv2.remap(left, m1, m2, cv2.INTER_LINEAR, dst=None if images else ws.get("x", table.valid.shape),
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        part = full[rows]
    else:
        part = cv2.remap(left, plan.map1, plan.map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=0.0)
    py = y[rows]
    luts = tone_luts(part, py, pv, roi, checked=True, index=plan.tone_index)
    if full is not None:
        xl = apply_luts(full, luts, roi, table.valid, ws=ws, invalid=plan.invalid)
        part_l = xl[rows]
    else:
        part_l = apply_luts(part, luts, roi, pv)
    shift = road_shift(part_l, py, pv, max_shift=config.norm_shift_px, bands=config.norm_bands, sigma=0.0,
                       normalise=False, row_step=2, rows=rows, height=h, checked=True, cache=plan.cache)
    coef = shift.coef if road_filter is None else np.asarray(road_filter(shift), np.float64)
    shifted = abs(coef[0]) >= 0.25 or abs(coef[0] + coef[1] * (h - 1)) >= 0.25  # less: the 3 x 3 test absorbs it
    plan.local.shifted = shifted
    sigma, grey = config.match_sigma, config.match_grey
    if shifted:
        n1, n2, valid = shifted_maps(table, coef, ws)
        # pixels the shift moves outside the left image: apply_luts zeroes them (not valid)
        x = cv2.remap(left, n1, n2, cv2.INTER_LINEAR, dst=None if images else ws.get("x", valid.shape),
                      borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        r = normalised_match_scores(x, y, valid, roi, sigma=sigma, grey=grey, luts=luts, checked=True, ws=ws)
        if images:
            x, valid = np.where(valid, x, np.float32(0.0)), valid.copy()  # the mask lives in the workspace
        return r, x, valid, shift, coef
    valid, ok = table.valid, plan.ok(table.valid, sigma)
    if xl is not None:
        return match_scores(xl, y, valid, roi, sigma=sigma, grey=grey, checked=True, ws=ws, ok=ok), full, \
            valid, shift, coef
    x = remap(left, table, backend=config.remap_backend) if full is None else full
    r = normalised_match_scores(x, y, valid, roi, sigma=sigma, grey=grey, luts=luts, checked=True, ws=ws, ok=ok,
                                invalid=plan.invalid)
    return r, x, valid, shift, coef


def detect(left: Any, right: Any, table: RemapTable, config: StereoConfig = StereoConfig(), *,  # noqa: B008
           images: bool = False, road_filter: Callable[[RoadShift], np.ndarray] | None = None) -> StereoDetection:
    """R per sub-region, obstacles (R < T) and the decision for one pair (module docstring).

    With ``score="match-norm"`` the pair's road-disparity correction (:func:`road_shift`) is
    estimated, passed through ``road_filter`` (default: used as is; :class:`StereoDetector`
    pools recent frames), the left image remapped again with it when it moves any row by
    0.25 px or more, and the normalised match score taken (:func:`normalised_match_scores`)."""
    left, right = check_pair(left, right)
    if left.shape != tuple(table.image_shape):  # else an IndexError deep in the remap
        raise InputError(f"images are {left.shape[1]} x {left.shape[0]}, the remap table was built for"
                         f" {table.image_shape[1]} x {table.image_shape[0]}")
    start = time.perf_counter()
    x0, y0, x1, y1 = table.roi
    x = None if config.score == "match-norm" else remap(left, table, backend=config.remap_backend)
    y = right[y0:y1, x0:x1]
    check = shift = coef = None
    valid = table.valid
    if config.score == "match-norm":
        r, x, valid, shift, coef = _match_norm(left, y, table, config, images, road_filter)
    elif config.score == "match":
        r = match_scores(x, y, table.valid, table.roi, sigma=config.match_sigma, grey=config.match_grey)
    elif config.score == "match-lr":
        check, r = disparity_check(left, right, table, sigma=config.match_sigma, grey=config.match_grey,
                                   window=config.lr_window, min_disparity=config.lr_min_disparity,
                                   tolerance=config.lr_tolerance, max_disparity=config.lr_range, remapped=x)
    else:
        r = _region_scores(x, y, table.valid, table.roi)
    obstacle = ~(r >= config.thresholds)  # NaN (no valid pixel) counts as an obstacle
    decision = decide(obstacle, r, config.front_action)
    elapsed = time.perf_counter() - start
    diff = np.where(valid, np.abs(x - y), 0.0).astype(np.float32) if images else None
    return StereoDetection(r, obstacle, decision, elapsed, x if images else None, diff,
                           check if images else None, shift, coef)


@dataclass
class StereoDetector:
    """Stateful detector: ``reset(seed=...)`` then ``step(left, right) -> StereoDetection``.

    With ``config.keep_learning`` the matches of every frame judged obstacle-free that lie
    within ``learn_tol_px`` of the current mapping are pooled (at most ``learn_pool``, oldest
    dropped) and every ``learn_every`` such frames the network
    is refined for ``learn_epochs`` from its current weights and the table rebuilt.

    ``table``: the remap table of ``mapping`` over ``roi`` if the caller already built it
    (:func:`build_remap_table`; read-only arrays, so detectors of one mapping can share it), else
    built here."""

    mapping: StereoMapping
    roi: Roi
    image_shape: tuple[int, int]
    config: StereoConfig = field(default_factory=StereoConfig)
    table: RemapTable | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.roi = check_roi(self.roi, self.image_shape)
        if self.table is None:
            self.table = build_remap_table(self.mapping.net, self.roi, self.image_shape)
        elif tuple(self.table.roi) != tuple(self.roi) or tuple(self.table.image_shape) != tuple(self.image_shape):
            raise InputError(f"the remap table is for ROI {self.table.roi} of {self.table.image_shape} images,"
                             f" not ROI {self.roi} of {tuple(self.image_shape)}")
        self._mapping_table = self.table
        self.reset()

    def reset(self, *, seed: int = 0) -> None:
        self._net = self.mapping.net
        self.table = self._mapping_table  # the mapping's own table (learning may have replaced it)
        self._pool_l = np.zeros((0, 2))
        self._pool_r = np.zeros((0, 2))
        self._clear = 0
        self._coefs: list[np.ndarray] = []
        self.updates = 0
        self._seed = seed

    @property
    def net(self) -> MLP:
        return self._net

    def _recent_road(self, shift: RoadShift) -> np.ndarray:
        """The road correction to apply: the median (per coefficient) over the last
        ``norm_memory`` frames' estimates, this one included (one frame's obstacle or glare
        moves it little; a lasting pitch change is followed within half the memory)."""
        self._coefs = [*self._coefs, shift.coef][-self.config.norm_memory:]
        return np.median(np.array(self._coefs), axis=0)

    def step(self, left: Any, right: Any, *, images: bool = False) -> StereoDetection:
        det = detect(left, right, self.table, self.config, images=images, road_filter=self._recent_road)
        if self.config.keep_learning and not det.obstacle.any():
            m = match_corners(left, right, self.roi, self.config)
            # only matches that follow the current mapping: an obstacle the frame missed must
            # not teach the network to map it as road
            ok = np.linalg.norm(self._net(m.left) - m.right, axis=1) <= self.config.learn_tol_px \
                if len(m) else np.zeros(0, bool)
            cap = self.config.learn_pool
            self._pool_l = np.concatenate([self._pool_l, m.left[ok]])[-cap:]
            self._pool_r = np.concatenate([self._pool_r, m.right[ok]])[-cap:]
            self._clear += 1
            if self._clear % self.config.learn_every == 0 and len(self._pool_l) >= self.config.min_matches:
                res = train_mlp(self._net, self._pool_l, self._pool_r, method=self.config.method,
                                epochs=self.config.learn_epochs, configure=False)
                self._net = res.net
                self.table = build_remap_table(self._net, self.roi, self.image_shape)
                self.updates += 1
        return det


def calibrate_threshold(scores: Any, *, margin: float = 0.005) -> float:
    """A threshold T from the scores (any shape) of obstacle-free frames: their minimum less
    ``margin`` (so every obstacle-free frame it was set on passes), clipped to (0, 1]."""
    if not np.isfinite(margin):  # NaN would pass every comparison below and give T = NaN
        raise InputError(f"the threshold margin must be a finite number, got {margin}")
    s = np.asarray(scores, dtype=np.float64).ravel()
    s = s[np.isfinite(s)]
    if s.size == 0:
        raise InputError("need the scores of at least one obstacle-free frame to set the threshold")
    return float(np.clip(s.min() - margin, 1e-6, 1.0))


def calibrate_region_thresholds(scores: Any, *, margin: float = 0.02) -> tuple[float, float, float]:
    """T per sub-region from the scores (F, 3) of obstacle-free frames: each column's minimum
    less ``margin`` (:func:`calibrate_threshold` per sub-region)."""
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 3:
        raise InputError(f"need scores of shape (frames, 3), got {s.shape}")
    return tuple(calibrate_threshold(s[:, k], margin=margin) for k in range(3))  # type: ignore[return-value]


def calibrate_pairs(pairs: Sequence[tuple[Any, Any]], table: RemapTable, config: StereoConfig, *,
                    margin: float) -> tuple[tuple[float, float, float], np.ndarray]:
    """T per sub-region from obstacle-free ``pairs`` [(left, right), ...] through ``table``: each
    pair scored on its own (:func:`detect`, no memory between pairs), each sub-region's lowest
    score less ``margin`` (:func:`calibrate_region_thresholds`). Returns the thresholds and the
    scores (pairs, 3); what ``focalnav stereo calibrate-threshold`` does."""
    r = np.array([detect(a, b, table, config).r for a, b in pairs]).reshape(-1, 3)
    return calibrate_region_thresholds(r, margin=margin), r
