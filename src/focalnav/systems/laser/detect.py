"""Laser system, dot detection: the two red laser dots in one colour frame.

The laser paper (``laser-pointer-monocular-navigation``) finds the two dots in each colour
frame; :mod:`focalnav.systems.laser.calibration` turns each dot's pixel position into a distance.

Detection
---------
- :func:`detect_faithful` -- Algorithms 1 and 2 as published: rows from 40 % of the image
  height down, the colour range test ``r > 240, 120 < g < 230, 120 < b < 230`` and the
  neighbour conditions (three in-range pixels in the column to the right for ``lo_x``, to the
  left for ``hi_x``). It returns the integer column of the left edge of the leftmost dot
  (``lo_x``) and of the right edge of the rightmost one (``hi_x``). :func:`detect_faithful_loop`
  is the literal pixel loop (slow; the reference the vectorised version is tested against).
- :func:`detect_robust` -- bright-red-or-saturated mask, connected components, rejection of
  blobs that are not dots (too big or small, not compact, no red fringe, no contrast with their
  surroundings), and a sub-pixel intensity-weighted centroid.

Pixel position convention
-------------------------
A dot's *position* is its column measured from the image edge on its own side: the left dot's
column, and ``width - 1 - column`` for the right dot, so one table serves a symmetric rig (the
paper's positions 0..150 likewise grow as the obstacle recedes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError

#: Detectors of :func:`detect_dots`.
DETECTORS = ("faithful", "robust")


def _check_rgb(rgb: Any, what: str = "rgb") -> np.ndarray:
    arr = np.asarray(rgb)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise InputError(f"{what}: expected an (H, W, 3) colour image, got shape {arr.shape}")
    if arr.dtype != np.uint8:
        if not np.issubdtype(arr.dtype, np.integer):
            raise InputError(f"{what}: expected uint8 colour values 0..255, got dtype {arr.dtype}")
        if arr.min(initial=0) < 0 or arr.max(initial=0) > 255:
            raise InputError(f"{what}: colour values must lie in 0..255")
    if arr.shape[0] < 3 or arr.shape[1] < 3:
        raise InputError(f"{what}: image of shape {arr.shape[:2]} is too small (need >= 3 x 3)")
    return arr[..., :3]


@dataclass(frozen=True)
class ColorRange:
    """Algorithm 2's colour test: ``r > r_min`` and ``g_min < g < g_max`` and ``b_min < b < b_max``
    (8-bit values, strict inequalities as published)."""

    r_min: int = param(240, "red must exceed this", ge=0, le=255)
    g_min: int = param(120, "green must exceed this", ge=0, le=255)
    g_max: int = param(230, "green must be below this", ge=0, le=255)
    b_min: int = param(120, "blue must exceed this", ge=0, le=255)
    b_max: int = param(230, "blue must be below this", ge=0, le=255)

    def __post_init__(self) -> None:
        validate(self)

    def mask(self, rgb: np.ndarray) -> np.ndarray:
        """(H, W) bool: the pixels of ``rgb`` (H, W, 3) that pass the test."""
        r = rgb[..., 0].astype(np.int16)
        g = rgb[..., 1].astype(np.int16)
        b = rgb[..., 2].astype(np.int16)
        return ((r > self.r_min) & (g > self.g_min) & (g < self.g_max)
                & (b > self.b_min) & (b < self.b_max))


@dataclass(frozen=True)
class RobustDetectorConfig:
    """The robust detector's thresholds (8-bit values, pixels)."""

    start_frac: float = param(0.4, "first row scanned, fraction of the height", ge=0, lt=1)
    r_min: int = param(200, "a dot pixel's red is at least this", ge=0, le=255)
    red_dominance: int = param(35, "red fringe: r - max(g, b) at least this", ge=1, le=255)
    white_min: int = param(235, "saturated core: min(r, g, b) at least this", ge=0, le=255)
    min_area: int = param(2, "smallest dot (px)", ge=1)
    max_area: int = param(2500, "largest dot (px)", ge=1)
    min_fringe: int = param(1, "red fringe pixels a dot needs", ge=0)
    min_fill: float = param(0.3, "area / bounding-box area at least this", ge=0, le=1)
    max_aspect: float = param(3.0, "bounding-box aspect ratio at most this", ge=1)
    min_contrast: float = param(40.0, "mean brightness above the surrounding ring (0..765 scale)", ge=0)
    require_core: bool = param(True, "a dot must have a saturated core (laser dots over-expose)")

    def __post_init__(self) -> None:
        validate(self)
        if self.min_area > self.max_area:
            raise ConfigError("RobustDetectorConfig: min_area must not exceed max_area")


@dataclass(frozen=True)
class DotDetection:
    """The two dots found in one frame.

    Attributes
    ----------
    detector : "faithful" or "robust"
    width, height : int, image size (px)
    left_col, right_col : float, column (px, 0 = left image edge) of the left and right dot;
        NaN where no dot was found. The faithful detector gives the integer columns ``lo_x``
        (left edge of the leftmost dot) and ``hi_x`` (right edge of the rightmost); the robust
        one gives sub-pixel centroids.
    left_row, right_row : float, row (px) where each was found; NaN if none
    n_candidates : int, dot-like blobs (robust) or in-range pixels (faithful) seen
    """

    detector: str
    width: int
    height: int
    left_col: float
    right_col: float
    left_row: float = math.nan
    right_row: float = math.nan
    n_candidates: int = 0

    @property
    def positions(self) -> tuple[float, float]:
        """(left, right) positions in the table's convention: ``left_col`` and
        ``width - 1 - right_col`` (NaN where missing)."""
        return (self.left_col, (self.width - 1) - self.right_col)

    @property
    def n_found(self) -> int:
        return int(math.isfinite(self.left_col)) + int(math.isfinite(self.right_col))


def _start_row(height: int, start_frac: float) -> int:
    return min(height, math.ceil(start_frac * height - 1e-9))


def detect_faithful(rgb: Any, *, color: ColorRange | None = None, start_frac: float = 0.4) -> DotDetection:
    """Algorithms 1 and 2 of the paper, vectorised (same result as :func:`detect_faithful_loop`).

    Parameters
    ----------
    rgb : ndarray (H, W, 3), uint8, indexed (row, col) from the top-left
    color : ColorRange, the colour test (default: the paper's)
    start_frac : the first scanned row is ``ceil(start_frac * H)`` (the paper: 0.4)

    Returns
    -------
    DotDetection
        ``left_col = lo_x``: the smallest x with an in-range pixel (x, y) whose right neighbours
        (x+1, y-1), (x+1, y), (x+1, y+1) are in range too (and ``x + 1 < W``, ``y - 1 > 0``,
        ``y + 1 < H``); ``right_col = hi_x``: the largest x whose left neighbours are (and
        ``x - 1 > 0``). NaN (the paper's +-infinity) where none qualifies. With one dot in view
        both describe it.
    """
    img = _check_rgb(rgb)
    color = color or ColorRange()
    H, W = img.shape[:2]
    y0 = _start_row(H, start_frac)
    m = color.mask(img)
    # rows y with y - 1 > 0 and y + 1 < H, and y >= y0
    ylo = max(y0, 2)
    nan = math.nan
    if ylo > H - 2:
        return DotDetection("faithful", W, H, nan, nan, n_candidates=0)
    c = m[ylo:H - 1]
    up = m[ylo - 1:H - 2]
    dn = m[ylo + 1:H]
    col3 = c & up & dn  # the three pixels of column x at rows y-1, y, y+1 all in range
    left_ok = np.zeros_like(c)
    left_ok[:, :-1] = c[:, :-1] & col3[:, 1:]  # x + 1 < W
    right_ok = np.zeros_like(c)
    right_ok[:, 2:] = c[:, 2:] & col3[:, 1:-1]  # x - 1 > 0
    n_in = int(m[y0:].sum())
    lo_x = hi_x = nan
    lo_y = hi_y = nan
    if left_ok.any():
        cols = np.nonzero(left_ok.any(axis=0))[0]
        lo_x = float(cols[0])
        lo_y = float(ylo + np.nonzero(left_ok[:, cols[0]])[0][0])
    if right_ok.any():
        cols = np.nonzero(right_ok.any(axis=0))[0]
        hi_x = float(cols[-1])
        hi_y = float(ylo + np.nonzero(right_ok[:, cols[-1]])[0][0])
    return DotDetection("faithful", W, H, lo_x, hi_x, lo_y, hi_y, n_in)


def detect_faithful_loop(rgb: Any, *, color: ColorRange | None = None,
                         start_frac: float = 0.4) -> tuple[float, float]:
    """Algorithm 1 exactly as printed, pixel by pixel (slow: the reference implementation).

    Returns ``(current_loX, current_hiX)`` with the paper's initial ``+inf`` / ``-inf`` kept
    where nothing was found."""
    img = _check_rgb(rgb)
    color = color or ColorRange()
    H, W = img.shape[:2]
    m = color.mask(img)

    def in_range(x: int, y: int) -> bool:
        return bool(m[y, x])

    lo, hi = math.inf, -math.inf
    for y in range(_start_row(H, start_frac), H):
        x = 0
        while x < W:
            if in_range(x, y):
                if lo > x and (x + 1 < W and y - 1 > 0 and y + 1 < H and in_range(x + 1, y)
                               and in_range(x + 1, y - 1) and in_range(x + 1, y + 1)):
                    lo = x
                    x = x + 1
                if hi < x and (x - 1 > 0 and y - 1 > 0 and y + 1 < H and in_range(x - 1, y)
                               and in_range(x - 1, y - 1) and in_range(x - 1, y + 1)):
                    hi = x
            x += 1
    return float(lo), float(hi)


def _label(mask: np.ndarray) -> tuple[np.ndarray, int]:
    from scipy import ndimage

    labels, n = ndimage.label(mask, structure=np.ones((3, 3), bool))
    return labels, int(n)


def detect_robust(rgb: Any, *, config: RobustDetectorConfig | None = None,
                  split_col: float | None = None) -> DotDetection:
    """A more robust dot detector than Algorithm 1 (see the module docstring).

    Steps: in rows from ``start_frac * H`` down, mark pixels that are bright red
    (``r >= r_min`` and ``r - max(g, b) >= red_dominance``) or saturated white
    (``min(r, g, b) >= white_min``); label 8-connected blobs, split between the saturated
    cores they hold (each pixel to its nearest core; blobs without a core are dropped unless
    ``require_core`` is off); keep blobs of ``min_area`` ..
    ``max_area`` pixels, compact (fill and aspect limits), with at least ``min_fringe`` red
    pixels and brighter than a 2-px ring around them by ``min_contrast`` (sum of channels);
    take the centroid of each blob weighted by its brightness above the ring. The two best
    blobs (most red fringe, then brightest) are the dots, left and right by column; a lone
    dot is assigned by ``split_col`` (default: the image centre).

    Parameters
    ----------
    rgb : ndarray (H, W, 3), uint8
    config : RobustDetectorConfig
    split_col : float, column separating a lone left dot from a lone right one

    Returns
    -------
    DotDetection with sub-pixel ``left_col``, ``right_col`` (NaN where missing)
    """
    img = _check_rgb(rgb)
    cfg = config or RobustDetectorConfig()
    H, W = img.shape[:2]
    y0 = _start_row(H, cfg.start_frac)
    sub = img[y0:].astype(np.int16)
    r, g, b = sub[..., 0], sub[..., 1], sub[..., 2]
    red = (r >= cfg.r_min) & (r - np.maximum(g, b) >= cfg.red_dominance)
    white = np.minimum(np.minimum(r, g), b) >= cfg.white_min
    mask = red | white
    nan = math.nan
    if not mask.any():
        return DotDetection("robust", W, H, nan, nan)
    from scipy import ndimage

    # split each blob between the saturated cores it holds (each pixel to its nearest core),
    # so dots whose halos touch stay apart; blobs without a core are dim dots (or not dots)
    blobs, n_blobs = _label(mask)
    cores, _ = _label(white)
    blob_area = np.bincount(blobs.ravel(), minlength=n_blobs + 1)[1:]
    labels = np.zeros_like(blobs)
    n = 0
    for j, sl in enumerate(ndimage.find_objects(blobs)):
        if sl is None or blob_area[j] < cfg.min_area:
            continue
        in_blob = blobs[sl] == j + 1
        local = cores[sl]
        core_ids = np.unique(local[in_blob & (local > 0)])
        view = labels[sl]
        if core_ids.size == 0 and cfg.require_core:
            continue
        if core_ids.size <= 1:
            n += 1
            view[in_blob] = n
            continue
        seeds = np.where(in_blob & (local > 0), local, 0)
        _, (ir, ic) = ndimage.distance_transform_edt(seeds == 0, return_indices=True)
        nearest = seeds[ir, ic]
        for cid in core_ids:
            n += 1
            view[in_blob & (nearest == cid)] = n
    if n == 0:
        return DotDetection("robust", W, H, nan, nan)
    mask = labels > 0
    objects = ndimage.find_objects(labels, max_label=n)
    flat = labels.ravel()
    area = np.bincount(flat, minlength=n + 1)[1:]
    fringe = np.bincount(flat, weights=red.ravel(), minlength=n + 1)[1:]
    bright = r + g + b
    hs, ws = labels.shape
    cands = []
    for k, sl in enumerate(objects):
        if sl is None:
            continue
        a = int(area[k])
        if not cfg.min_area <= a <= cfg.max_area or fringe[k] < cfg.min_fringe:
            continue
        bh, bw = sl[0].stop - sl[0].start, sl[1].stop - sl[1].start
        if a / (bh * bw) < cfg.min_fill or max(bh, bw) / min(bh, bw) > cfg.max_aspect:
            continue
        r0, r1 = max(0, sl[0].start - 2), min(hs, sl[0].stop + 2)
        c0, c1 = max(0, sl[1].start - 2), min(ws, sl[1].stop + 2)
        win = labels[r0:r1, c0:c1]
        inside = win == k + 1
        ring = ~mask[r0:r1, c0:c1]
        if not ring.any():
            continue
        wb = bright[r0:r1, c0:c1].astype(np.float64)
        background = float(np.median(wb[ring]))
        mean_in = float(wb[inside].mean())
        if mean_in - background < cfg.min_contrast:
            continue
        w = np.where(inside, np.maximum(wb - background, 0.0), 0.0)
        total = w.sum()
        if not total > 0:
            continue
        rr, cc = np.mgrid[r0:r1, c0:c1]
        cands.append((float(fringe[k]), mean_in, float((w * cc).sum() / total),
                      float((w * rr).sum() / total) + y0))
    if not cands:
        return DotDetection("robust", W, H, nan, nan, n_candidates=0)
    best = sorted(cands, key=lambda c: (-c[0], -c[1], c[2]))[:2]
    if len(best) == 2:
        left, right = sorted(best, key=lambda c: c[2])
        return DotDetection("robust", W, H, left[2], right[2], left[3], right[3], len(cands))
    only = best[0]
    split = (W - 1) / 2 if split_col is None else float(split_col)
    if only[2] < split:
        return DotDetection("robust", W, H, only[2], nan, only[3], nan, len(cands))
    return DotDetection("robust", W, H, nan, only[2], nan, only[3], len(cands))


def detect_dots(rgb: Any, detector: str = "faithful", **kw: Any) -> DotDetection:
    """Run detector ``"faithful"`` (:func:`detect_faithful`) or ``"robust"``
    (:func:`detect_robust`) on ``rgb`` (H, W, 3) uint8."""
    if detector == "faithful":
        return detect_faithful(rgb, **kw)
    if detector == "robust":
        return detect_robust(rgb, **kw)
    raise ConfigError(f"detector must be one of {list(DETECTORS)}, got {detector!r}")


__all__ = ["DETECTORS", "ColorRange", "DotDetection", "RobustDetectorConfig", "detect_dots", "detect_faithful",
           "detect_faithful_loop", "detect_robust"]
