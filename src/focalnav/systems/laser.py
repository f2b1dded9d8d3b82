"""Laser system: two red laser dots seen by one camera -> pixel positions -> distances.

The laser paper (``laser-pointer-monocular-navigation``) finds the two dots in each colour
frame and turns each dot's pixel position into a distance by interpolation over a 12-point
calibration table (its Table 1). This module holds the frame-level pipeline:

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

Ranging (:class:`Calibration`)
------------------------------
A table of (position px, distance m) pairs, strictly unique positions, fitted by one method:

- ``"lagrange"`` -- the paper's global Lagrange polynomial through every node (Algorithm 3,
  equation 1), faithful; it oscillates between unevenly spaced nodes;
- ``"local"`` -- piecewise cubic Lagrange: on each interval, the polynomial through the two
  nodes bracketing it and one more on each side (fewer at the table's ends);
- ``"pchip"`` -- monotone piecewise cubic Hermite (Fritsch-Carlson slopes, as SciPy's
  PchipInterpolator);
- ``"triangulation"`` -- a least-squares fit of the physical model
  ``D = h / tan(pfc * rpc + ro)`` with ``pfc = c - position`` pixels from the image centre
  (written ``D = h / tan(a * position + b)``, ``a = -rpc``, ``b = rpc * c + ro``).

Positions outside the table's span are not extrapolated: the estimate has no distance and is
flagged ``"near"`` (closer than the nearest calibrated distance) or ``"far"``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError

#: Ranging methods of :class:`Calibration`.
METHODS = ("lagrange", "local", "pchip", "triangulation")
#: Detectors of :func:`detect_dots`.
DETECTORS = ("faithful", "robust")
#: Status of a :class:`RangeEstimate`.
STATUSES = ("ok", "near", "far", "missing")
#: Format tag of calibration JSON files.
CALIBRATION_FORMAT = "focalnav-laser-calibration"


# =============================================================================== detection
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


# =============================================================================== estimators
def lagrange_eval(nodes_x: np.ndarray, nodes_y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Equation (1) / Algorithm 3: ``f(x) = sum_k y_k prod_{i != k} (x - x_i) / (x_k - x_i)``.

    Evaluated literally (no barycentric rewrite), so at a node the result is the node's value
    exactly. ``x`` any shape; returns float64 of the same shape."""
    xs = np.asarray(nodes_x, np.float64)
    ys = np.asarray(nodes_y, np.float64)
    xq = np.asarray(x, np.float64)
    out = np.zeros(xq.shape)
    for k in range(len(xs)):
        term = np.full(xq.shape, ys[k])
        for i in range(len(xs)):
            if i != k:
                term = term * ((xq - xs[i]) / (xs[k] - xs[i]))
        out = out + term
    return out


def local_lagrange_eval(nodes_x: np.ndarray, nodes_y: np.ndarray, x: np.ndarray, *,
                        order: int = 3) -> np.ndarray:
    """Piecewise Lagrange interpolation of degree ``order`` (<= n - 1): on interval
    ``[x_j, x_{j+1}]`` the polynomial through ``order + 1`` consecutive nodes that bracket it,
    as centred as the table's ends allow. Continuous; exact at the nodes."""
    xs = np.asarray(nodes_x, np.float64)
    ys = np.asarray(nodes_y, np.float64)
    xq = np.asarray(x, np.float64)
    n = len(xs)
    m = min(order, n - 1) + 1  # nodes per stencil
    j = np.clip(np.searchsorted(xs, xq, side="right") - 1, 0, n - 2)
    start = np.clip(j - (m - 2) // 2, 0, n - m)
    out = np.zeros(xq.shape)
    for k in range(m):
        xk = xs[start + k]
        term = ys[start + k].astype(np.float64)
        for i in range(m):
            if i != k:
                xi = xs[start + i]
                term = term * ((xq - xi) / (xk - xi))
        out = out + term
    return out


def pchip_slopes(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Fritsch-Carlson / Fritsch-Butland slopes of the monotone cubic (SciPy's PCHIP rules:
    weighted harmonic mean inside, zero at extrema, the three-point end formula clipped)."""
    h = np.diff(xs)
    delta = np.diff(ys) / h
    n = len(xs)
    d = np.zeros(n)
    if n == 2:
        d[:] = delta[0]
        return d
    for k in range(1, n - 1):
        if delta[k - 1] * delta[k] <= 0:
            d[k] = 0.0
        else:
            w1, w2 = 2 * h[k] + h[k - 1], h[k] + 2 * h[k - 1]
            d[k] = (w1 + w2) / (w1 / delta[k - 1] + w2 / delta[k])

    def end(h0: float, h1: float, m0: float, m1: float) -> float:
        s = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
        if np.sign(s) != np.sign(m0):
            return 0.0
        if np.sign(m0) != np.sign(m1) and abs(s) > abs(3 * m0):
            return 3 * m0
        return s

    d[0] = end(h[0], h[1], delta[0], delta[1])
    d[-1] = end(h[-1], h[-2], delta[-1], delta[-2])
    return d


def hermite_eval(xs: np.ndarray, ys: np.ndarray, slopes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Piecewise cubic Hermite interpolation with node ``slopes``."""
    xq = np.asarray(x, np.float64)
    j = np.clip(np.searchsorted(xs, xq, side="right") - 1, 0, len(xs) - 2)
    h = xs[j + 1] - xs[j]
    t = (xq - xs[j]) / h
    h00 = (1 + 2 * t) * (1 - t) ** 2
    h10 = t * (1 - t) ** 2
    h01 = t * t * (3 - 2 * t)
    h11 = t * t * (t - 1)
    return h00 * ys[j] + h10 * h * slopes[j] + h01 * ys[j + 1] + h11 * h * slopes[j + 1]


def triangulation_eval(params: tuple[float, float, float], x: np.ndarray) -> np.ndarray:
    """``D = h / tan(a * x + b)`` with ``params = (h, a, b)``; NaN where the angle leaves
    (0, pi/2) (no intersection in front)."""
    h, a, b = params
    ang = a * np.asarray(x, np.float64) + b
    with np.errstate(divide="ignore", invalid="ignore"):
        d = h / np.tan(ang)
    return np.where((ang > 0) & (ang < np.pi / 2), d, np.nan)


def fit_triangulation(xs: np.ndarray, ys: np.ndarray) -> tuple[tuple[float, float, float], float]:
    """Least-squares fit of ``D = h / tan(a x + b)`` to a table (relative residuals).

    The model is linear in ``1/h`` given the angle: ``tan(a x + b) = h / D``, so the fit
    starts from the straight line ``1/D ~ alpha x + beta`` (the small-angle limit) and refines
    all three parameters with ``scipy.optimize.least_squares`` on ``log D``.

    Returns ``((h, a, b), rms_relative_residual)``.
    """
    from scipy.optimize import least_squares

    xs = np.asarray(xs, np.float64)
    ys = np.asarray(ys, np.float64)
    if len(xs) < 3:
        raise InputError(f"the triangulation fit needs at least 3 calibration points, got {len(xs)}")
    if np.any(ys <= 0):
        raise InputError("the triangulation fit needs positive distances")
    alpha, beta = np.polyfit(xs, 1.0 / ys, 1)  # 1/D = (a x + b) / h for small angles
    # choose h so that the largest angle is 0.5 rad
    span = max(abs(alpha * xs.min() + beta), abs(alpha * xs.max() + beta), 1e-12)
    h0 = 0.5 / span
    p0 = np.array([h0, alpha * h0, beta * h0])

    def resid(p: np.ndarray) -> np.ndarray:
        ang = p[1] * xs + p[2]
        bad = (ang <= 1e-9) | (ang >= np.pi / 2 - 1e-9)
        ang = np.clip(ang, 1e-9, np.pi / 2 - 1e-9)
        d = np.abs(p[0]) / np.tan(ang)
        return np.where(bad, 10.0, np.log(d) - np.log(ys))

    best = None
    for scale in (1.0, 0.3, 3.0, 0.1):
        q0 = p0 * np.array([1.0 / scale, 1.0 / scale, 1.0 / scale])
        try:
            sol = least_squares(resid, q0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                                max_nfev=20000)
        except ValueError:  # pragma: no cover - non-finite start
            continue
        cost = float(np.sum(sol.fun ** 2))
        if best is None or cost < best[0]:
            best = (cost, sol.x)
    assert best is not None
    h, a, b = (float(v) for v in best[1])
    h = abs(h)
    rms = float(np.sqrt(np.mean(np.expm1(resid(np.array([h, a, b]))) ** 2)))
    return (h, a, b), rms


# =============================================================================== calibration
@dataclass(frozen=True)
class RangeEstimate:
    """One dot's distance.

    Attributes
    ----------
    position : float, px in the table's convention (NaN if the dot is missing)
    distance_m : float, m; NaN unless ``status == "ok"``
    status : "ok", "near" (position beyond the nearest calibrated one), "far" (beyond the
        farthest) or "missing" (no dot)
    """

    position: float
    distance_m: float
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _check_table(positions: Any, distances: Any) -> tuple[np.ndarray, np.ndarray]:
    p = check_real_array(positions, "calibration positions", ndim=1).astype(np.float64)
    d = check_real_array(distances, "calibration distances", ndim=1).astype(np.float64)
    if p.shape != d.shape:
        raise InputError(f"calibration table: {p.size} positions but {d.size} distances")
    if p.size < 2:
        raise InputError(f"calibration table needs at least 2 points, got {p.size}")
    if np.any(d <= 0):
        raise InputError(f"calibration distances must be > 0 m, got {d[d <= 0][0]:g}")
    order = np.argsort(p, kind="stable")
    p, d = p[order], d[order]
    dup = np.nonzero(np.diff(p) == 0)[0]
    if dup.size:
        raise InputError(f"calibration table has a duplicate pixel position {p[dup[0]]:g}")
    return p, d


def _read_text(path: Path, what: str) -> str:
    """A UTF-8 text file's contents; InputError naming the file when it cannot be read."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such {what} file") from None
    except (UnicodeDecodeError, IsADirectoryError) as exc:
        raise InputError(f"{path}: cannot read {what} ({exc})") from None


@dataclass(frozen=True, eq=False)
class Calibration:
    """A fitted pixel-position -> distance map (see the module docstring).

    Attributes
    ----------
    method : one of :data:`METHODS`
    positions : ndarray (n,), float64, px, strictly increasing
    distances_m : ndarray (n,), float64, m
    params : tuple of float, the fitted model parameters (``(h, a, b)`` for triangulation;
        node slopes for pchip; empty otherwise)
    fit_rms : float, relative rms residual at the nodes (0 for the interpolants)
    """

    method: str
    positions: np.ndarray
    distances_m: np.ndarray
    params: tuple[float, ...] = ()
    fit_rms: float = 0.0
    local_order: int = 3

    @classmethod
    def fit(cls, positions: Any, distances_m: Any, method: str = "lagrange", *,
            local_order: int = 3) -> Calibration:
        """Fit ``method`` to the table; raises InputError for a bad table (fewer than 2 points,
        a duplicate or non-finite position, a non-positive distance) and ConfigError for an
        unknown method."""
        if method not in METHODS:
            raise ConfigError(f"method must be one of {list(METHODS)}, got {method!r}")
        if isinstance(local_order, bool) or not isinstance(local_order, int) or local_order < 1:
            raise ConfigError(f"local_order must be an integer >= 1, got {local_order!r}")
        p, d = _check_table(positions, distances_m)
        params: tuple[float, ...] = ()
        rms = 0.0
        if method == "pchip":
            params = tuple(float(v) for v in pchip_slopes(p, d))
        elif method == "triangulation":
            tri, rms = fit_triangulation(p, d)
            params = tri
        p.flags.writeable = False
        d.flags.writeable = False
        return cls(method, p, d, params, rms, local_order)

    @property
    def span(self) -> tuple[float, float]:
        """(smallest, largest) calibrated position (px)."""
        return float(self.positions[0]), float(self.positions[-1])

    @property
    def near_at_low(self) -> bool:
        """Whether small positions mean near obstacles (distance grows with position)."""
        return bool(self.distances_m[-1] >= self.distances_m[0])

    def distance(self, positions: Any) -> np.ndarray:
        """Distance (m) at ``positions`` (any shape, px); NaN outside the calibrated span and
        where a position is NaN (see :meth:`estimate` for the flags)."""
        x = np.asarray(positions, dtype=np.float64)
        if x.dtype == object or not np.issubdtype(x.dtype, np.floating):
            raise InputError("positions must be numbers")
        lo, hi = self.span
        inside = np.isfinite(x) & (x >= lo) & (x <= hi)
        xq = np.where(inside, x, lo)
        if self.method == "lagrange":
            out = lagrange_eval(self.positions, self.distances_m, xq)
        elif self.method == "local":
            out = local_lagrange_eval(self.positions, self.distances_m, xq, order=self.local_order)
        elif self.method == "pchip":
            out = hermite_eval(self.positions, self.distances_m, np.asarray(self.params), xq)
        else:
            out = triangulation_eval(self.params, xq)  # type: ignore[arg-type]
        return np.where(inside, out, np.nan)

    def estimate(self, position: float) -> RangeEstimate:
        """The flagged distance of one dot at ``position`` (px; NaN = no dot)."""
        x = float(position)
        if math.isnan(x):
            return RangeEstimate(x, math.nan, "missing")
        lo, hi = self.span
        if x < lo or x > hi:
            low_side = x < lo
            near = low_side == self.near_at_low
            return RangeEstimate(x, math.nan, "near" if near else "far")
        d = float(self.distance(np.array([x]))[0])
        if not (math.isfinite(d) and d > 0):  # a global polynomial can swing below zero
            return RangeEstimate(x, math.nan, "near" if d <= 0 else "far")
        return RangeEstimate(x, d, "ok")

    def obstacle_distance(self, estimate: RangeEstimate) -> float:
        """The distance (m) a decision should use for ``estimate``: its distance when ranged,
        the nearest calibrated distance when ``"near"``, and ``inf`` (nothing in range) when
        ``"far"`` or ``"missing"``."""
        if estimate.ok:
            return estimate.distance_m
        if estimate.status == "near":
            return float(self.distances_m.min())
        return math.inf

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "format": CALIBRATION_FORMAT, "version": 1, "method": self.method,
            "positions_px": [float(v) for v in self.positions],
            "distances_m": [float(v) for v in self.distances_m],
            "fit_rms": self.fit_rms}
        if self.method == "local":
            out["local_order"] = self.local_order
        if self.method == "triangulation":
            h, a, b = self.params
            out["triangulation"] = {"h_m": h, "a_rad_per_px": a, "b_rad": b}
        return out

    @classmethod
    def from_dict(cls, data: Any, *, where: str = "calibration") -> Calibration:
        if not isinstance(data, dict):
            raise InputError(f"{where}: expected a JSON object")
        known = {"format", "version", "method", "positions_px", "distances_m", "fit_rms",
                 "local_order", "triangulation"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
        if data.get("format") != CALIBRATION_FORMAT:
            raise InputError(f"{where}: not a laser calibration file (format must be {CALIBRATION_FORMAT!r})")
        if data.get("version") != 1:
            raise InputError(f"{where}: unsupported version {data.get('version')!r}")
        for key in ("method", "positions_px", "distances_m"):
            if key not in data:
                raise InputError(f"{where}: missing key {key!r}")
        pos, dist = data["positions_px"], data["distances_m"]
        if not isinstance(pos, list) or not isinstance(dist, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in pos + dist):
            raise InputError(f"{where}: positions_px and distances_m must be lists of numbers")
        try:
            return cls.fit(pos, dist, data["method"], local_order=int(data.get("local_order", 3)))
        except (InputError, ConfigError) as exc:
            raise InputError(f"{where}: {exc}") from None

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the calibration as JSON (atomically); refuses to overwrite."""
        path = Path(path)
        if path.exists():
            raise InputError(f"{path} exists; choose another --out")
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Calibration:
        path = Path(path)
        text = _read_text(path, "calibration")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: invalid JSON ({exc})") from None
        return cls.from_dict(data, where=str(path))


def parse_table_csv(text: str, *, where: str = "table") -> tuple[np.ndarray, np.ndarray]:
    """Parse a calibration table: two columns ``position, distance_m`` (comma, semicolon, tab
    or spaces), an optional header line and ``#`` comments. Raises InputError naming the line
    of a non-numeric, non-finite or missing value."""
    pos, dist = [], []
    rows = []
    for lineno, raw in enumerate(io.StringIO(text), start=1):
        line = raw.split("#", 1)[0].strip()
        if line:
            rows.append((lineno, line))
    if not rows:
        raise InputError(f"{where}: empty calibration table")
    for k, (lineno, line) in enumerate(rows):
        dialect = "," if "," in line else ";" if ";" in line else None
        cells = next(csv.reader([line], delimiter=dialect)) if dialect else line.split()
        cells = [c.strip() for c in cells if c.strip() != ""]
        if len(cells) != 2:
            raise InputError(f"{where}, line {lineno}: expected 2 columns (position, distance_m), got {len(cells)}")
        try:
            p, d = float(cells[0]), float(cells[1])
        except ValueError:
            if k == 0:  # a header
                continue
            raise InputError(f"{where}, line {lineno}: non-numeric value in {line!r}") from None
        if not (math.isfinite(p) and math.isfinite(d)):
            raise InputError(f"{where}, line {lineno}: non-finite value in {line!r}")
        pos.append(p)
        dist.append(d)
    if not pos:
        raise InputError(f"{where}: no numeric rows")
    return np.array(pos), np.array(dist)


def read_table(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read a calibration table CSV (see :func:`parse_table_csv`)."""
    path = Path(path)
    p, d = parse_table_csv(_read_text(path, "table"), where=str(path))
    _check_table(p, d)  # errors name the problem (duplicates, too few points)
    return p, d


def paper_table() -> tuple[np.ndarray, np.ndarray]:
    """The paper's Table 1 (pixel position, distance m), shipped as package data."""
    text = resources.files("focalnav").joinpath("data/laser_table1.csv").read_text(encoding="utf-8")
    return parse_table_csv(text, where="laser_table1.csv")


def calibrate_file(table: str | os.PathLike[str], out: str | os.PathLike[str], *,
                   method: str = "lagrange") -> Calibration:
    """``focalnav laser calibrate``: fit ``method`` to a table file and save it as JSON."""
    p, d = read_table(table)
    cal = Calibration.fit(p, d, method)
    cal.save(out)
    return cal


# =============================================================================== frames
@dataclass(frozen=True)
class LaserFrame:
    """Detection and ranging of one frame.

    Attributes
    ----------
    detection : DotDetection
    left, right : RangeEstimate
    """

    detection: DotDetection
    left: RangeEstimate
    right: RangeEstimate


def range_frame(rgb: Any, calibration: Calibration, *, detector: str = "faithful",
                robust: RobustDetectorConfig | None = None) -> LaserFrame:
    """Detect the two dots in ``rgb`` (H, W, 3) uint8 and range each with ``calibration``."""
    if detector == "robust":
        det = detect_robust(rgb, config=robust)
    else:
        det = detect_dots(rgb, detector)
    pl, pr = det.positions
    return LaserFrame(det, calibration.estimate(pl), calibration.estimate(pr))


def read_rgb(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a colour image (PNG/JPEG via Pillow, or an (H, W, 3) uint8 .npy) as (H, W, 3)
    uint8; raises InputError naming the file for a missing, corrupt or grey image."""
    from focalnav.core.imageio import IMAGE_SUFFIXES, _load_npy, _load_pillow

    path = Path(path)
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        raise InputError(f"{path}: unsupported image type {path.suffix or '(no suffix)'!r}"
                         f" (supported: {', '.join(IMAGE_SUFFIXES)})")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    arr = _load_npy(path) if path.suffix.lower() == ".npy" else _load_pillow(path)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise InputError(f"{path}: expected a colour image (H, W, 3), got shape {arr.shape}")
    if arr.dtype != np.uint8:
        raise InputError(f"{path}: expected 8-bit colour, got dtype {arr.dtype}")
    return np.ascontiguousarray(arr[..., :3])


__all__ = ["CALIBRATION_FORMAT", "DETECTORS", "METHODS", "STATUSES", "Calibration", "ColorRange",
           "DotDetection", "LaserFrame", "RangeEstimate", "RobustDetectorConfig", "calibrate_file",
           "detect_dots", "detect_faithful", "detect_faithful_loop", "detect_robust",
           "fit_triangulation", "hermite_eval", "lagrange_eval", "local_lagrange_eval",
           "paper_table", "parse_table_csv", "pchip_slopes", "range_frame", "read_rgb",
           "read_table", "triangulation_eval"]
