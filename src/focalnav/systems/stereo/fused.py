"""The learned-mapping score fused with a disparity detector (v-disparity or the road-plane
cue): a sub-region holds an obstacle when either flags it (issue 22).

The remap-and-compare scores (NProd, match, match-norm) see an obstacle where the remapped left
and the right image disagree; a uniform or weakly textured face (a flat car's back, a box in a
road-like texture) disagrees only along its edges, and a low kerb's top lies near the road
plane, so on ``stereo-road-v2`` match-norm misses most such frames. v-disparity (OpenCV SGBM,
:class:`~focalnav.systems.stereo.baselines.VDisparityDetector`) propagates the edges' disparity
over the face and finds them, at ~10 times match-norm's time per frame on the whole frame (~2.3
times with :data:`HALF_VDISP`, both with match-norm included); it needs a rectified
pair (no calibration). The road-plane cue (:mod:`~focalnav.systems.stereo.plane_cue`,
:data:`~focalnav.systems.stereo.plane_cue.PLANE_CUE`) compares block-matching disparities on
the reduced pair with the learned mapping's road disparity instead (~1.2 times match-norm's
time with it included; :data:`~focalnav.systems.stereo.plane_cue.PLANE_FILL`, flat faces
filled, ~1.25 times). :class:`FusedDetector` runs both on every frame: ``obstacle`` = match-norm's
OR v-disparity's flag per sub-region; ``r`` is match-norm's score (its thresholds apply to it);
:meth:`FusedDetector.step_both` also returns each detector's own result. This is
``match-norm-or-vdisp`` (with :data:`HALF_VDISP`, ``match-norm-or-vdisp-half``; with the cue,
``match-norm-or-plane``; with the filled cue, ``match-norm-or-plane-fill``) of
``stereo-robust-v5``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from focalnav.core.errors import ConfigError
from focalnav.systems.stereo.baselines import VDisparityConfig, VDisparityDetector
from focalnav.systems.stereo.config import DEFAULT_CONFIG, Roi, StereoConfig
from focalnav.systems.stereo.detector import StereoDetection, StereoDetector, decide
from focalnav.systems.stereo.mapping import StereoMapping
from focalnav.systems.stereo.plane_cue import PLANE_CUE, PLANE_FILL, PlaneCueConfig, RoadPlaneCue

#: a cheaper v-disparity for the fusion: SGBM on the pair halved (cv2.pyrDown) over the ROI's rows
#: only (~3-4 times faster than the whole full-size frame); margin and inlier distance the same in
#: full-size px (1 reduced px = 2), and a sub-region flagged at 12 % obstacle pixels instead of 5 %
#: (the halved disparity is coarser: at 5 % it raised false alarms). Set on stereo-road-v2's tuning
#: seeds 200-201 and 300-303 (stereo-robust-v3's held-out seeds are 400-404): there false alarms
#: 1.5 % and misses on >= 15 % coverage 14 %, against the full-size SGBM's 0.6 % and 12 %.
HALF_VDISP = VDisparityConfig(matcher="sgbm", downsample=2, num_disparities=32, margin_px=1.0, inlier_px=0.75,
                              min_fraction=0.12, roi_rows=True)


@dataclass(frozen=True)
class FusedDetection:
    """One frame of :class:`FusedDetector`: ``detection`` (``r``: match-norm's score per
    sub-region (3,); ``obstacle``: either detector's flag; the decision from them; ``time_s``:
    both detectors' time, s), ``norm`` and ``vdisp`` (each detector's own result) and
    ``vdisp_fraction`` (3,): the second detector's obstacle pixels / valid pixels per sub-region;
    ``second``: that detector's name in :func:`flagged_by` (``"v-disparity"`` or
    ``"road-plane"``, the cue of ``--fuse plane``)."""

    detection: StereoDetection
    norm: StereoDetection
    vdisp: StereoDetection
    second: str = "v-disparity"

    @property
    def vdisp_fraction(self) -> np.ndarray:
        return 1.0 - self.vdisp.r


@dataclass
class FusedDetector:
    """Sequence-mode match-norm (a :class:`StereoDetector` with ``config``) OR v-disparity
    (``vdisp``, default SGBM) per sub-region of ``roi`` (x0, y0, x1, y1; px, right image) on
    (H, W) pairs of ``image_shape``."""

    mapping: StereoMapping
    roi: Roi
    image_shape: tuple[int, int]
    config: StereoConfig = field(default_factory=lambda: DEFAULT_CONFIG)
    vdisp: VDisparityConfig | PlaneCueConfig = field(default_factory=VDisparityConfig)

    def __post_init__(self) -> None:
        self._norm = StereoDetector(self.mapping, self.roi, self.image_shape, self.config)
        self._vdisp = _cue(self._norm, self.vdisp)
        self.roi = self._norm.roi

    def reset(self, *, seed: int = 0) -> None:
        self._norm.reset(seed=seed)

    def step_both(self, left: Any, right: Any) -> FusedDetection:
        """Both detectors on one pair, and the fused result."""
        a = self._norm.step(left, right)
        if isinstance(self._vdisp, RoadPlaneCue):  # match-norm's road correction moves its plane too
            b = self._vdisp.step(left, right, a.road_coef, checked=True)
        else:
            b = self._vdisp.step(left, right)
        obstacle = a.obstacle | b.obstacle
        # the turn direction from the lower of the two scores (both: 1 = clear)
        decision = decide(obstacle, np.minimum(a.r, b.r), self.config.front_action)
        second = "road-plane" if isinstance(self._vdisp, RoadPlaneCue) else "v-disparity"
        return FusedDetection(StereoDetection(a.r, obstacle, decision, a.time_s + b.time_s), a, b, second)

    def step(self, left: Any, right: Any, *, images: bool = False) -> StereoDetection:
        """The fused detection of one pair (``images`` is accepted for the detectors' common
        interface; no images are returned)."""
        return self.step_both(left, right).detection

    @classmethod
    def around(cls, norm: StereoDetector, vdisp: VDisparityConfig | PlaneCueConfig | None = None) -> FusedDetector:
        """The fusion of an already built match-norm ``norm`` (its remap table reused, not built
        again: the CLI's checks build it) with v-disparity or the road-plane cue ``vdisp``
        (default: SGBM v-disparity, whole frame);
        the same detector as ``FusedDetector(norm.mapping, norm.roi, norm.image_shape,
        norm.config, vdisp)``."""
        self = cls.__new__(cls)
        self.mapping, self.roi, self.image_shape, self.config = norm.mapping, norm.roi, norm.image_shape, norm.config
        self.vdisp = VDisparityConfig() if vdisp is None else vdisp
        self._norm = norm
        self._vdisp = _cue(norm, self.vdisp)
        return self


def _cue(norm: StereoDetector, vdisp: VDisparityConfig | PlaneCueConfig) -> VDisparityDetector | RoadPlaneCue:
    """The second detector of a fusion: v-disparity, or the road-plane cue on ``norm``'s remap
    table (the mapping's own table: a keep_learning refit does not move the cue's plane)."""
    if isinstance(vdisp, PlaneCueConfig):
        if norm.config.score != "match-norm":
            raise ConfigError(f"the road-plane cue follows match-norm's road correction: it needs score"
                              f" match-norm, not {norm.config.score}")
        return RoadPlaneCue(norm.table, vdisp)
    return VDisparityDetector(norm.roi, norm.image_shape, vdisp)


#: The CLI's ``--fuse`` choices (besides ``none``) and the detector each one ORs with
#: match-norm: ``vdisp`` = stereo-robust-v5's ``match-norm-or-vdisp``, ``vdisp-half`` = its
#: ``match-norm-or-vdisp-half``, ``plane`` = its ``match-norm-or-plane``, ``plane-fill`` = its
#: ``match-norm-or-plane-fill``.
FUSE_VDISP = {"vdisp": VDisparityConfig(), "vdisp-half": HALF_VDISP, "plane": PLANE_CUE, "plane-fill": PLANE_FILL}

#: Which detector flagged a sub-region (:func:`flagged_by`); None: neither. The second name is
#: the v-disparity fusions'; with the road-plane cue (``--fuse plane``) it is ``"road-plane"``.
FLAGGED_BY = ("match-norm", "v-disparity", "both")


def flagged_by(result: FusedDetection) -> tuple[str | None, ...]:
    """Per sub-region (3,): ``"match-norm"``, the second detector's name
    (``result.second``: ``"v-disparity"`` or ``"road-plane"``), ``"both"`` or None (not
    flagged), from each detector's own flag."""
    out: list[str | None] = []
    for a, b in zip(result.norm.obstacle, result.vdisp.obstacle, strict=True):
        out.append(FLAGGED_BY[2] if a and b else FLAGGED_BY[0] if a else result.second if b else None)
    return tuple(out)


__all__ = ["FLAGGED_BY", "FUSE_VDISP", "HALF_VDISP", "FusedDetection", "FusedDetector", "flagged_by"]
