"""A cheap disparity cue for the fusion: pixels standing above the learned road plane (issue 22).

match-norm misses weakly textured faces (a flat car's back disagrees with the remapped left
image only along its edges); their disparity is larger than the road's at the same pixel.
:class:`RoadPlaneCue` measures that directly, without v-disparity's per-frame road-line fit:

- the pair is reduced (``cv2.pyrDown``, only a band around the ROI's rows) until it is about
  ``reduced_width`` px wide (320 x 240 -> halved once, 640 x 480 -> twice), and OpenCV block
  matching (or SGBM) gives the disparity of the right image over the ROI's rows
  (:meth:`VDisparityDetector.reduced_disparity`);
- the road's disparity at every reduced ROI pixel comes from the remap table (the learned
  mapping: a right pixel's left source column minus its own column), plus match-norm's online
  road correction (``coef``: the column shift per ROI row it applied to the remap, which follows
  a rig pitch);
- a pixel stands above the road where its disparity exceeds the road's by more than
  ``margin_px`` (full-size px) plus ``margin_rel`` of the road's; a sub-region is flagged when such pixels are at least
  ``min_fraction`` of its pixels with a disparity (and a road prediction). ``r`` = 1 - that
  fraction.

Like v-disparity it needs a rectified pair (rows of the two images aligned); unlike it, no road
line is fitted per frame (the fit is most of v-disparity's time, and an obstacle filling the
ROI can capture it). Used by :class:`~focalnav.systems.stereo.fused.FusedDetector` with
:data:`PLANE_CUE` (``stereo detect --fuse plane``) or :data:`PLANE_FILL` (``--fuse plane-fill``:
row gaps between a flat face's edges filled first, :func:`fill_row_gaps`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError
from focalnav.systems.stereo.baselines import VDisparityConfig, VDisparityDetector
from focalnav.systems.stereo.config import check_pair, subregions
from focalnav.systems.stereo.detector import StereoDetection, decide
from focalnav.systems.stereo.remap_table import RemapTable


@dataclass(frozen=True)
class PlaneCueConfig:
    """:class:`RoadPlaneCue` settings (module docstring)."""

    matcher: str = param("bm", "OpenCV matcher on the reduced pair: bm or sgbm (3-way)", choices=("bm", "sgbm"))
    reduced_width: int = param(160, "halve the pair (up to twice) while it stays at least this wide (px)", ge=16)
    num_disparities: int = param(32, "disparity search range on the reduced pair (multiple of 16)", ge=16, le=256)
    block_size: int = param(9, "matching block (odd; BM: at least 5)", ge=3, le=51)
    speckle_window: int = param(100, "the matcher's speckle filter: blobs of fewer pixels with their own disparity"
                                " are dropped (0: off)", ge=0)
    texture: int = param(10, "BM's texture threshold (lower: more pixels of weak texture get a disparity)", ge=0)
    margin_px: float = param(1.0, "disparity above the road's that marks a pixel (full-size px), besides margin_rel", ge=0)
    margin_rel: float = param(0.05, "and this fraction of the road's disparity there (a low kerb's top is only"
                              " ~10 % above it)", ge=0)
    min_fraction: float = param(0.12, "marked pixels (of those with a disparity) that flag a sub-region", gt=0, le=1)
    fill_gap: int = param(0, "row gaps of at most this many reduced px without a disparity, between two pixels whose"
                          " disparities agree within fill_tol, take their mean (a flat face between its edges; 0: off)",
                          ge=0)
    fill_tol: float = param(1.0, "how far the disparities at a gap's two ends may differ for fill_gap (reduced px)", ge=0)
    front_action: str = param("stop", "decision for an obstacle in front", choices=("stop", "turn"))

    def __post_init__(self) -> None:
        for name in ("reduced_width", "num_disparities", "block_size", "speckle_window", "texture", "fill_gap"):
            v = getattr(self, name)  # OpenCV's setters take ints; validate() checks only the bounds
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ConfigError(f"{name} must be an integer, got {v!r}")
        validate(self)
        if self.matcher == "bm" and self.block_size < 5:  # was silently raised to 5
            raise ConfigError(f"block_size must be at least 5 with matcher bm (OpenCV StereoBM), got {self.block_size}")
        if self.num_disparities % 16:
            raise ConfigError(f"num_disparities must be a multiple of 16, got {self.num_disparities}")
        if self.block_size % 2 == 0:
            raise ConfigError(f"block_size must be odd, got {self.block_size}")

    def factor(self, width: int) -> int:
        """The reduction (1, 2 or 4) for images ``width`` px wide."""
        f = 1
        while f < 4 and width // (2 * f) >= self.reduced_width:
            f *= 2
        return f


#: the cue as ``stereo detect --fuse plane`` and stereo-robust-v4's and v5's ``match-norm-or-plane`` use it.
#: Set on stereo-robust-v4's tuning seeds 400-402 (v3's held-out seeds, 11 seed x condition
#: sequences; v4's held-out 500-504 never run before): of margins 0.5-1.5 px, 4-13 % of the road's
#: disparity and 4-20 % marked pixels, blocks 7/9, speckle windows 25/100, textures 5/10, this
#: one's OR with match-norm had 1.1 % false alarms and missed 13 % of the frames with an
#: obstacle on >= 15 % of a sub-region (match-norm alone 44 %; match-norm OR full-frame SGBM
#: v-disparity 19 % at 1.1 % on 9 of the 11); most of its misses are low kerbs (their top is only ~10 % above
#: the road's disparity). SGBM instead of BM: fewer hits at the same false alarms.
PLANE_CUE = PlaneCueConfig(margin_px=1.0, margin_rel=0.08, min_fraction=0.06)
#: the cue with flat faces filled (:func:`fill_row_gaps`: row gaps of up to 48 reduced px between
#: disparities within 1 px), a pixel marked 1 px + 12 % above the road's disparity and a
#: sub-region flagged at 8 % marked pixels: stereo-robust-v5's ``plane-fill``. Set on v5's tuning
#: seeds 500-503 (v4's held-out seeds, looked at; 16 seed x condition sequences of the 39
#: full-profile frames; v5's held-out 600-604 never run before), of gaps 0/16/24/32/48/64/96 px,
#: tolerances 0.5/1 px, margins 3-12 % and 0.5/1 px and thresholds 3-15 % (fixed, or per sub-region
#: from clear pairs: no better): there match-norm alone missed 41 % of the frames with an obstacle
#: on >= 15 % of a sub-region (0.17 % false alarms), OR PLANE_CUE 22 % (1.4 %), OR this one 22 %
#: (0.25 %). It finds lead cars (5 of 48 frames missed; PLANE_CUE 13, match-norm 32): block
#: matching gives a flat car's back a disparity along its two edges only. Still missed: oncoming
#: cars (19 of 19) and low kerbs (18 of 20).
PLANE_FILL = PlaneCueConfig(margin_px=1.0, margin_rel=0.12, min_fraction=0.08, fill_gap=48, fill_tol=1.0)


def fill_row_gaps(d: np.ndarray, max_gap: int, tol: float) -> np.ndarray:
    """``d`` (h, w) disparities (NaN: none) with each row gap of at most ``max_gap`` NaN pixels
    between two finite ones that differ by at most ``tol`` set to their mean (a new array;
    ``d`` itself when nothing is filled: ``max_gap`` 0 or no such gap). Why: block matching
    gives a uniform face (a flat car's back) a disparity only along its edges; the face between
    them lies at the edges' disparity."""
    if not isinstance(d, np.ndarray) or d.ndim != 2 or d.dtype.kind != "f":  # NaN marks "none": floats only
        raise InputError(f"fill_row_gaps needs an (h, w) float array of disparities, got "
                         f"{getattr(d, 'shape', type(d).__name__)} {getattr(d, 'dtype', '')}".rstrip())
    if max_gap <= 0:
        return d
    w = d.shape[1]
    have = np.isfinite(d)
    cols = np.arange(w)
    left = np.maximum.accumulate(np.where(have, cols, -1), axis=1)  # nearest finite column at or before
    right = np.minimum.accumulate(np.where(have, cols, w)[:, ::-1], axis=1)[:, ::-1]  # at or after
    r, c = np.nonzero(~have & (left >= 0) & (right < w) & (right - left <= max_gap + 1))
    if r.size == 0:
        return d
    flat, base = d.ravel(), r * w
    dl, dr = flat[base + left[r, c]], flat[base + right[r, c]]
    ok = np.abs(dl - dr) <= tol
    out = d.copy()
    out[r[ok], c[ok]] = 0.5 * (dl[ok] + dr[ok])
    return out


class RoadPlaneCue:
    """Pixels above the learned road plane, per sub-region of ``table``'s ROI (module docstring).
    ``step(left, right, coef)``: ``coef`` (2,) is the road correction match-norm applied
    (``StereoDetection.road_coef``; None: none)."""

    def __init__(self, table: RemapTable, config: PlaneCueConfig = PLANE_CUE) -> None:
        self.config = config
        self.table = table
        self.roi = table.roi
        self.image_shape = tuple(table.image_shape)
        f = self.factor = config.factor(self.image_shape[1])
        self._vd = VDisparityDetector(self.roi, self.image_shape,
                                      VDisparityConfig(matcher=config.matcher, num_disparities=config.num_disparities,
                                                       block_size=config.block_size, downsample=f, roi_rows=True))
        m = self._vd.matcher
        m.setSpeckleWindowSize(config.speckle_window)
        if config.matcher == "bm":  # the cue's own block and texture settings
            m.setBlockSize(config.block_size)  # PlaneCueConfig refuses BM blocks under 5
            m.setTextureThreshold(config.texture)
        X0, Y0, X1, Y1 = self.roi
        x0, y0, x1, y1 = self.reduced_roi = self._vd.reduced_roi()[0]
        # reduced pixel (i, j) sits on full-size pixel (f i, f j) (cv2.pyrDown's kernel is centred
        # on the even pixels); the nearest ROI pixel of the table gives the road's disparity there
        ti = np.clip(f * np.arange(y0, y1) - Y0, 0, Y1 - Y0 - 1)
        tj = np.clip(f * np.arange(x0, x1) - X0, 0, X1 - X0 - 1)
        src = table.source[ti[:, None], tj[None, :], 0].astype(np.float64)
        self._road = ((src - (X0 + tj)[None, :]) / f).astype(np.float32)  # reduced px
        self._road_ok = table.valid[ti[:, None], tj[None, :]]
        self._rows = ti.astype(np.float64)  # ROI rows of the reduced rows (the correction's variable)

    def step(self, left: np.ndarray, right: np.ndarray, coef: np.ndarray | None = None, *,
             images: bool = False, checked: bool = False) -> StereoDetection:
        """One pair; ``checked``: the caller has already checked it (:func:`check_pair`: the
        fusion, after match-norm's step accepted the same pair), so the finite-value pass over
        both images is skipped."""
        left, right = (np.asarray(left), np.asarray(right)) if checked else check_pair(left, right)
        if left.shape != self.image_shape or right.shape != self.image_shape:
            raise InputError(f"images are {left.shape}, the cue was set up for {self.image_shape}")
        start = time.perf_counter()
        f, cfg = self.factor, self.config
        d, (x0, y0, x1, y1), r0 = self._vd.reduced_disparity(left, right)
        band = fill_row_gaps(d[y0 - r0:y1 - r0, x0:x1], cfg.fill_gap, cfg.fill_tol)
        road = self._road
        if coef is not None:
            road = road + ((coef[0] + coef[1] * self._rows) / f).astype(np.float32)[:, None]
        limit = road * np.float32(1.0 + cfg.margin_rel) + np.float32(cfg.margin_px / f)
        ok = np.isfinite(band) & self._road_ok
        above = ok & (np.where(ok, band, 0.0) > limit)
        frac = []
        for a, _, b, _ in subregions(self.reduced_roi):
            n = ok[:, a - x0:b - x0].sum()
            frac.append(above[:, a - x0:b - x0].sum() / max(n, 1))
        frac_a = np.asarray(frac, np.float64)
        obstacle = frac_a >= cfg.min_fraction
        decision = decide(obstacle, 1.0 - frac_a, cfg.front_action)
        return StereoDetection(1.0 - frac_a, obstacle, decision, time.perf_counter() - start,
                               band if images else None, above.astype(np.float32) if images else None)


__all__ = ["PLANE_CUE", "PLANE_FILL", "PlaneCueConfig", "RoadPlaneCue", "fill_row_gaps"]
