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
from collections.abc import Sequence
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
    """The robust detector's thresholds (8-bit values, pixels; see :func:`detect_robust`)."""

    start_frac: float = param(0.4, "first row scanned, fraction of the height", ge=0, lt=1)
    white_min: int = param(235, "saturated core: min(r, g, b) at least this", ge=0, le=255)
    r_min: int = param(200, "a red pixel's red is at least this (lenient cores)", ge=0, le=255)
    halo_r_min: int = param(245, "laser red in the halo: red at least this (the laser saturates red)", ge=0, le=255)
    side_r_min: int = param(200, "red fringe on each side of the core: red at least this (a far dot's "
                            "halo is one pixel thin and may fall below halo_r_min on a side)", ge=0, le=255)
    red_dominance: int = param(35, "red pixels: r - max(g, b) at least this", ge=1, le=255)
    min_area: int = param(1, "smallest core (px)", ge=1)
    max_area: int = param(2500, "largest core (px)", ge=1)
    min_fill: float = param(0.3, "core area / bounding-box area at least this", ge=0, le=1)
    max_aspect: float = param(3.0, "core bounding-box aspect ratio at most this", ge=1)
    min_fringe: int = param(4, "laser-red halo pixels a dot needs", ge=0)
    max_outer_red: float = param(0.25, "fraction of the outer ring that is laser red, at most (a red surface)", ge=0, le=1)
    max_outer_white: float = param(0.25, "fraction of the outer ring that is saturated, at most (glare)", ge=0, le=1)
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


def _box_sums(integral: np.ndarray, x0: np.ndarray, y0: np.ndarray, x1: np.ndarray,
              y1: np.ndarray) -> np.ndarray:
    """Sums over boxes ``[y0, y1) x [x0, x1)`` from an OpenCV integral image (vectorised)."""
    return (integral[y1, x1] - integral[y0, x1] - integral[y1, x0] + integral[y0, x0]).astype(np.float64)


def _refine(bright: np.ndarray, mask: np.ndarray, box: tuple[int, int, int, int],
            outer: tuple[int, int, int, int]) -> tuple[float, float]:
    """Centroid (col, row) of the masked pixels of ``box`` weighted by their brightness above
    the median of the outer ring (``outer`` minus ``box``)."""
    x0, y0, x1, y1 = box
    ox0, oy0, ox1, oy1 = outer
    win = bright[oy0:oy1, ox0:ox1].astype(np.float64)
    ring = np.ones(win.shape, bool)
    ring[y0 - oy0:y1 - oy0, x0 - ox0:x1 - ox0] = False
    background = float(np.median(win[ring])) if ring.any() else 0.0
    inner = win[y0 - oy0:y1 - oy0, x0 - ox0:x1 - ox0]
    w = np.where(mask[y0:y1, x0:x1], np.maximum(inner - background, 0.0), 0.0)
    total = float(w.sum())
    if not total > 0:
        return (x0 + x1 - 1) / 2, (y0 + y1 - 1) / 2
    rr, cc = np.mgrid[y0:y1, x0:x1]
    return float((w * cc).sum() / total), float((w * rr).sum() / total)


def detect_robust(rgb: Any, *, config: RobustDetectorConfig | None = None,
                  split_col: float | None = None, lines: Sequence[Any] | None = None) -> DotDetection:
    """Laser dots by their colour and intensity profile, optionally on each pointer's line.

    In rows from ``start_frac * H`` down: every 8-connected blob of saturated pixels
    (``min(r, g, b) >= white_min``; with ``require_core`` off, of red ones too) is a core
    candidate; it is a laser dot when it has the laser's profile --

    - a compact core: ``min_area`` .. ``max_area`` px, fill and aspect limits;
    - a halo of laser red around it: in the ring of width ``m = max(2, core size / 2)`` around
      the core's box at least ``min_fringe`` pixels with red ``>= halo_r_min`` and
      ``r - max(g, b) >= red_dominance`` (the laser saturates red; a highlight on red paint
      does not), and a red fringe (red ``>= side_r_min``, the same dominance) on each of its
      four sides (a white edge beside a red object has it on one; the side test is the
      lenient one because a far dot's halo is one pixel thin and its dimmer side can fall
      just below ``halo_r_min``: dots at 1.3 m were lost that way);
    - an ordinary surface beyond: in the next ring (out to ``2 m``) at most ``max_outer_red``
      laser red (a saturated red surface, a red lamp's glow) and ``max_outer_white``
      saturated (glare, an over-exposed area).

    Counts come from integral images, so a frame costs the same whatever it holds. A dot's
    position is the centroid of its core and halo weighted by brightness above the outer ring
    (sub-pixel). With ``lines`` (left, right :class:`~focalnav.systems.laser.calibration.ImageLine`,
    fitted at calibration) a candidate farther than a line's tolerance from it is not that
    pointer's dot; each pointer takes its best candidate (most halo, then brightest). Without
    lines the two best candidates are the dots, left and right by column; a lone one is
    assigned by ``split_col`` (default: the image centre).

    Parameters
    ----------
    rgb : ndarray (H, W, 3), uint8
    config : RobustDetectorConfig
    split_col : float, column separating a lone left dot from a lone right one (no lines)
    lines : (left, right) ImageLine or None each

    Returns
    -------
    DotDetection with sub-pixel ``left_col``, ``right_col`` (NaN where missing) and
    ``n_candidates`` the blobs with the laser's profile
    """
    import cv2

    img = _check_rgb(rgb)
    cfg = config or RobustDetectorConfig()
    H, W = img.shape[:2]
    y0 = _start_row(H, cfg.start_frac)
    nan = math.nan
    empty = DotDetection("robust", W, H, nan, nan)
    if y0 >= H:
        return empty
    sub = np.ascontiguousarray(img[y0:])
    r, g, b = cv2.split(sub)
    gb = cv2.max(g, b)
    dom = cv2.subtract(r, gb)  # saturating: 0 where green or blue exceed red
    white = cv2.min(r, cv2.min(g, b)) >= cfg.white_min
    laser_red = (r >= cfg.halo_r_min) & (dom >= cfg.red_dominance)
    reddish = (r >= min(cfg.side_r_min, cfg.halo_r_min)) & (dom >= cfg.red_dominance)
    cores = white if cfg.require_core else white | ((r >= cfg.r_min) & (dom >= cfg.red_dominance))
    if not cores.any():
        return empty
    _, _, stats, _ = cv2.connectedComponentsWithStats(cores.view(np.uint8), connectivity=8)
    st = stats[1:]
    x, y, w, h, area = (st[:, k].astype(np.int64) for k in range(5))
    ok = (area >= cfg.min_area) & (area <= cfg.max_area) & (area >= cfg.min_fill * w * h) \
        & (np.maximum(w, h) <= cfg.max_aspect * np.minimum(w, h))
    ids = np.nonzero(ok)[0]
    if ids.size == 0:
        return empty
    x, y, w, h, area = x[ids], y[ids], w[ids], h[ids], area[ids]
    hs, ws = sub.shape[:2]
    m = np.maximum(2, (np.maximum(w, h) + 1) // 2)
    hx0, hy0 = np.maximum(x - m, 0), np.maximum(y - m, 0)
    hx1, hy1 = np.minimum(x + w + m, ws), np.minimum(y + h + m, hs)
    ox0, oy0 = np.maximum(x - 2 * m, 0), np.maximum(y - 2 * m, 0)
    ox1, oy1 = np.minimum(x + w + 2 * m, ws), np.minimum(y + h + 2 * m, hs)
    red_int = cv2.integral(laser_red.view(np.uint8))
    white_int = cv2.integral(white.view(np.uint8))
    core_red = _box_sums(red_int, x, y, x + w, y + h)
    halo_red = _box_sums(red_int, hx0, hy0, hx1, hy1) - core_red
    outer_area = (ox1 - ox0) * (oy1 - oy0) - (hx1 - hx0) * (hy1 - hy0)
    outer_red = _box_sums(red_int, ox0, oy0, ox1, oy1) - _box_sums(red_int, hx0, hy0, hx1, hy1)
    outer_white = _box_sums(white_int, ox0, oy0, ox1, oy1) - _box_sums(white_int, hx0, hy0, hx1, hy1)
    fringe = halo_red + (0.0 if cfg.require_core else core_red)
    # the halo surrounds the core: laser red on each side (a side clipped by the frame passes)
    sides = [(hx0, y, x, y + h, x - hx0), (x + w, y, hx1, y + h, hx1 - x - w),
             (x, hy0, x + w, y, y - hy0), (x, y + h, x + w, hy1, hy1 - y - h)]
    side_int = cv2.integral(reddish.view(np.uint8))
    surrounded = np.ones(x.shape, bool)
    for sx0, sy0, sx1, sy1, width in sides:
        surrounded &= (_box_sums(side_int, sx0, sy0, sx1, sy1) >= 1) | (width < m)
    if not cfg.require_core:  # a lenient core may be all red: its own pixels count
        surrounded |= core_red > 0
    outer_n = np.maximum(outer_area, 1)
    dot = ((fringe >= cfg.min_fringe) & surrounded & (outer_red <= cfg.max_outer_red * outer_n)
           & (outer_white <= cfg.max_outer_white * outer_n))
    keep = np.nonzero(dot)[0]
    if keep.size == 0:
        return empty
    # candidates: (halo, core area, rough col, rough row, index)
    rough_c = x[keep] + (w[keep] - 1) / 2.0
    rough_r = y[keep] + (h[keep] - 1) / 2.0 + y0
    order = np.lexsort((rough_c, -area[keep], -fringe[keep]))  # most halo, then biggest core
    bright = None
    mask = None

    def centre(j: int) -> tuple[float, float]:
        nonlocal bright, mask
        if bright is None:
            bright = cv2.add(cv2.add(r.astype(np.uint16), g.astype(np.uint16)), b.astype(np.uint16))
            mask = cores | laser_red | ((r >= cfg.r_min) & (dom >= cfg.red_dominance))
        k = keep[j]
        c, rr = _refine(bright, mask, (int(hx0[k]), int(hy0[k]), int(hx1[k]), int(hy1[k])),
                        (int(ox0[k]), int(oy0[k]), int(ox1[k]), int(oy1[k])))
        return c, rr + y0

    n_cand = int(keep.size)
    if lines is not None:
        if len(lines) != 2:
            raise InputError(f"lines: expected (left, right), got {len(lines)}")
        picks: list[tuple[float, float] | None] = [None, None]
        offs = [np.full(keep.size, np.inf) if ln is None else ln.offset(rough_c, rough_r) for ln in lines]
        for side in (0, 1):
            other = 1 - side
            for j in order:
                if lines[side] is None or offs[side][j] > lines[side].tolerance_px + 1.0:
                    continue
                if lines[other] is not None and offs[other][j] < offs[side][j]:
                    continue  # nearer the other pointer's line
                c, rr = centre(int(j))
                if lines[side].offset(c, rr) <= lines[side].tolerance_px:
                    picks[side] = (c, rr)
                    break
        (lc, lr), (rc, rrow) = ((p if p is not None else (nan, nan)) for p in picks)
        return DotDetection("robust", W, H, lc, rc, lr, rrow, n_cand)
    best = [centre(int(j)) for j in order[:2]]
    if len(best) == 2:
        left, right = sorted(best)
        return DotDetection("robust", W, H, left[0], right[0], left[1], right[1], n_cand)
    only = best[0]
    split = (W - 1) / 2 if split_col is None else float(split_col)
    if only[0] < split:
        return DotDetection("robust", W, H, only[0], nan, only[1], nan, n_cand)
    return DotDetection("robust", W, H, nan, only[0], nan, only[1], n_cand)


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
