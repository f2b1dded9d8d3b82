"""Settings and input checks of the stereo system: :class:`StereoConfig`, images, the ROI.

Conventions: images are (H, W) grey levels (any real dtype, used as float32), pixel (u, v) =
(column, row) with centres at integers; an ROI is ``(x0, y0, x1, y1)`` with ``x1``, ``y1``
exclusive, the same rectangle in both images; its column thirds are the sub-regions
(:data:`SUBREGIONS`: left-front, front, right-front; :func:`subregions`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.config import from_mapping, param, to_mapping, validate
from focalnav.core.errors import ConfigError, InputError

SUBREGIONS = ("left-front", "front", "right-front")
DECISIONS = ("go", "turn-right", "turn-left", "stop")
SCORES = ("nprod", "match", "match-lr", "match-norm")

Roi = tuple[int, int, int, int]


@dataclass(frozen=True)
class StereoConfig:
    """Settings of the stereo pipeline (defaults: the paper's where it gives them)."""

    max_corners: int = param(400, "corners per image (goodFeaturesToTrack)", ge=4, le=20000)
    corner_quality: float = param(0.001, "corner quality level (fraction of the best; 0.01 finds next to no"
                                  " corners on a far, fainter road texture)", gt=0, lt=1)
    corner_distance: float = param(5.0, "minimum distance between corners (px)", ge=1)
    ssd_half: int = param(5, "SSD window half-size (window 2 h + 1 px square)", ge=1, le=30)
    min_disparity: float = param(-8.0, "smallest u_left - u_right searched (px)")
    max_disparity: float = param(96.0, "largest u_left - u_right searched (px)")
    max_dy: float = param(4.0, "largest |v_right - v_left| searched (px)", ge=0)
    uniqueness: float = param(0.8, "best SSD must be below this times the next distinct one", gt=0, le=1)
    refine_px: int = param(2, "dense SSD refinement radius around the matched corner (px)", ge=0, le=8)
    min_matches: int = param(8, "fewest matches a network may be trained on", ge=4)
    hidden: int = param(4, "hidden tanh neurons (paper: 4)", ge=1, le=64)
    method: str = param("lm", "trainer: lm (trainlm), bp (traingdx) or rprop (trainrp)",
                        choices=("lm", "bp", "rprop"))
    epochs: int = param(300, "training epochs", ge=1, le=1_000_000)
    restarts: int = param(3, "trainings from different initial weights; the best fit is kept", ge=1, le=50)
    homography_px: float = param(0.0, "plane check of the fit: matches farther than this from a RANSAC road homography"
                                 " are rejected and the rest re-matched guided by it (px; 0: off, the paper's"
                                 " pipeline)", ge=0, le=50)
    outlier_px: float = param(3.0, "matches off the first fit by more than this are dropped, then refit (px; 0: off)", ge=0)
    loo_max: int = param(40, "leave-one-out up to this many points, 10-fold beyond", ge=2)
    threshold: float = param(0.95, "NProd threshold T: R < T means an obstacle (paper: 0.95)", gt=0, le=1)
    score: str = param("nprod", "per-sub-region score: nprod (the paper: NProd of raw grey levels), match"
                       " (1 - fraction of pixels the other view's 3 x 3 neighbourhood does not explain),"
                       " match-lr (match, counting only flagged pixels a disparity check confirms) or"
                       " match-norm (match after a per-sub-region gain/offset fit and an online"
                       " road-disparity correction: robust to camera gain/offset and rig pitch)",
                       choices=SCORES)
    region_thresholds: tuple[float, ...] = param((), "T per sub-region (left-front, front, right-front);"
                                                 " empty: threshold for all three")
    match_sigma: float = param(1.0, "match score: Gaussian smoothing of both views first (px; 0: none)", ge=0, le=10)
    match_grey: float = param(4.0, "match score: grey levels a pixel may lie outside the other view's 3 x 3 range",
                              gt=0)
    lr_window: int = param(7, "match-lr: SAD window of the disparity check (px, odd)", ge=1, le=31)
    lr_min_disparity: int = param(2, "match-lr: a flagged pixel is an obstacle when it matches this many px or more"
                                  " beyond the road's disparity", ge=1, le=64)
    lr_range: int = param(0, "match-lr: disparities searched beyond the road's (px); 0: twice the table's largest"
                          " road disparity (99th percentile)", ge=0, le=2048)
    lr_tolerance: int = param(1, "match-lr: left-right consistency tolerance (px)", ge=0, le=8)
    norm_shift_px: int = param(4, "match-norm: largest road-disparity correction searched per row band (px;"
                               " covers rig pitch)", ge=0, le=32)
    norm_bands: int = param(6, "match-norm: row bands of the road-disparity correction", ge=1, le=64)
    norm_memory: int = param(5, "match-norm: frames whose corrections the detector's median pools", ge=1, le=1000)
    remap_backend: str = param("opencv", "per-frame remap: opencv (cv2.remap of the LUT) or numpy (exact bilinear)",
                               choices=("opencv", "numpy"))
    front_action: str = param("stop", "decision for an obstacle in front: stop or turn (to the clearer side)",
                              choices=("stop", "turn"))
    keep_learning: bool = param(False, "refine the network on frames judged obstacle-free")
    learn_epochs: int = param(20, "epochs per refinement while keep_learning", ge=1)
    learn_every: int = param(5, "refine every this many obstacle-free frames", ge=1)
    learn_tol_px: float = param(1.0, "keep_learning pools only matches this close to the current mapping (px)", gt=0)
    learn_pool: int = param(2000, "most training points kept while keep_learning", ge=10)

    def __post_init__(self) -> None:
        validate(self)
        if len(self.region_thresholds) not in (0, 3) or not all(0 < t <= 1 for t in self.region_thresholds):
            raise ConfigError(f"region_thresholds must be empty or three values in (0, 1], got"
                              f" {list(self.region_thresholds)}")
        if self.lr_window % 2 == 0:
            raise ConfigError(f"lr_window must be odd, got {self.lr_window}")
        if self.max_disparity < self.min_disparity:
            raise ConfigError(f"max_disparity ({self.max_disparity}) must be >= min_disparity"
                              f" ({self.min_disparity})")

    @classmethod
    def from_dict(cls, data: Any) -> StereoConfig:
        return from_mapping(cls, data)

    @property
    def thresholds(self) -> np.ndarray:
        """T per sub-region (3,): ``region_thresholds`` if given, else ``threshold`` thrice."""
        return np.array(self.region_thresholds if self.region_thresholds else (self.threshold,) * 3, float)


# ----------------------------------------------------------------------------- inputs, ROI
def _all_finite(image: np.ndarray) -> bool:
    """True when the float array holds no NaN or infinity; False may also mean "could not tell
    cheaply" (the caller then checks element by element). A contiguous array: its dot product
    with itself (one BLAS pass; NaN and infinities propagate, and a finite square sum that
    overflows only sends it to the full check); else min and max."""
    if image.flags.c_contiguous:
        v = image.ravel()
        with np.errstate(over="ignore", invalid="ignore"):  # inf * 0 or an overflow: the full check
            return bool(np.isfinite(np.dot(v, v)))
    return bool(np.isfinite(image.min()) and np.isfinite(image.max()))


def as_grey(image: Any, what: str = "image") -> np.ndarray:
    """``image`` as a finite (H, W) float32 array (InputError naming ``what`` otherwise)."""
    if isinstance(image, np.ndarray) and image.dtype in (np.float32, np.float64) and image.ndim == 2 \
            and image.size and _all_finite(image):
        arr = image  # the per-frame path: one NaN-propagating reduction instead of an isfinite mask
    else:
        arr = check_real_array(image, what, ndim=2)
    if arr.shape[0] < 2 or arr.shape[1] < 2:
        raise InputError(f"{what}: image too small, shape {arr.shape}")
    if arr.dtype.kind != "f" or arr.dtype.itemsize <= 4:
        return np.ascontiguousarray(arr, dtype=np.float32)
    with np.errstate(over="ignore"):  # float64 beyond float32's range casts to inf: refused below
        out = np.ascontiguousarray(arr, dtype=np.float32)
    if not _all_finite(out) and not np.isfinite(out).all():
        raise InputError(f"{what}: values beyond float32's range (|x| > 3.4e38)")
    return out


def check_pair(left: Any, right: Any) -> tuple[np.ndarray, np.ndarray]:
    """Both images as float32 (H, W); mismatched sizes raise InputError."""
    left, right = as_grey(left, "left image"), as_grey(right, "right image")
    if left.shape != right.shape:
        raise InputError(f"left and right images differ in size: {left.shape} vs {right.shape}")
    return left, right


def check_roi(roi: Any, shape: tuple[int, int]) -> Roi:
    """``roi`` (x0, y0, x1, y1) as ints, checked to lie inside an image of ``shape`` (H, W)
    and to be at least 6 x 2 px (three sub-regions of two columns)."""
    try:
        vals = [float(v) for v in roi]
    except (TypeError, ValueError):
        raise InputError(f"ROI must be four numbers x0,y0,x1,y1, got {roi!r}") from None
    if len(vals) != 4 or not all(np.isfinite(vals)) or not all(float(v).is_integer() for v in vals):
        raise InputError(f"ROI must be four integers x0,y0,x1,y1, got {roi!r}")
    x0, y0, x1, y1 = (int(v) for v in vals)
    h, w = shape
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise InputError(f"ROI {x0},{y0},{x1},{y1} is outside the {w} x {h} image"
                         f" (need 0 <= x0 < x1 <= {w} and 0 <= y0 < y1 <= {h})")
    if x1 - x0 < 6 or y1 - y0 < 2:
        raise InputError(f"ROI {x0},{y0},{x1},{y1} is too small (at least 6 x 2 px)")
    return x0, y0, x1, y1


def parse_roi(text: str) -> tuple[int, int, int, int]:
    """``"x0,y0,x1,y1"`` -> ints (no image check; see :func:`check_roi`)."""
    parts = str(text).split(",")
    try:
        vals = tuple(int(p.strip()) for p in parts)
    except ValueError:
        raise InputError(f"--roi must be four integers x0,y0,x1,y1, got {text!r}") from None
    if len(vals) != 4:
        raise InputError(f"--roi must be four integers x0,y0,x1,y1, got {text!r}")
    return vals  # type: ignore[return-value]


def subregions(roi: Roi) -> tuple[Roi, Roi, Roi]:
    """The three sub-regions (left-front, front, right-front): the ROI's column thirds."""
    return _subregions(tuple(int(v) for v in roi))  # type: ignore[arg-type]


@lru_cache(maxsize=64)  # called several times per frame; np.linspace costs more than the rest
def _subregions(roi: Roi) -> tuple[Roi, Roi, Roi]:
    x0, y0, x1, y1 = roi
    edges = np.linspace(x0, x1, 4).round().astype(int)
    return tuple((int(edges[i]), y0, int(edges[i + 1]), y1) for i in range(3))  # type: ignore[return-value]


def config_dict(config: StereoConfig) -> dict[str, Any]:
    """Plain dict of a config (for JSON output)."""
    return to_mapping(config)


#: What the CLI uses where neither ``--config`` nor an option says otherwise (the library's
#: StereoConfig() stays the paper's pipeline, which the reproduction runs): the normalised match
#: score (robust to camera gain/offset and rig pitch, where the paper's NProd on raw grey levels
#: scores a box on 15-20 % of a sub-region 0.995 against T = 0.95), its threshold (set on the
#: tuning seed 11 of the simulated road: obstacle frames <= 0.96, clear frames >= 0.984) and the
#: plane check of the fit (1 px: rejects an obstacle's matches).
USER_DEFAULTS = {"score": "match-norm", "threshold": 0.97, "homography_px": 1.0}
DEFAULT_CONFIG = StereoConfig(**USER_DEFAULTS)
