"""Scores per sub-region of the remapped left image ``X`` against the right image ``Y``.

- :func:`nprod` (``score="nprod"``, the paper's): the normalised product correlation
  ``R = sum(X Y) / sqrt(sum(X^2) sum(Y^2))`` of raw grey levels.
- :func:`match_scores` (``score="match"``, focalnav's variant): the fraction of pixels the two
  views agree on up to a 1 px misplacement.
- :func:`disparity_check` (``score="match-lr"``, also ours): counts only the flagged pixels that
  a disparity search confirms as lying above the road; it drops "ghosts", road the left camera
  cannot see behind an obstacle, which the remap paints with the obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any
from weakref import WeakKeyDictionary

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import InputError
from focalnav.systems.stereo.config import Roi, check_pair, subregions
from focalnav.systems.stereo.remap_table import RemapTable, remap


def _as_f32(a: Any, what: str, checked: bool) -> np.ndarray:
    """``a`` as a contiguous float32 array; validated (:func:`check_real_array`) unless
    ``checked`` (arrays the detector made itself from checked images: the per-frame path skips
    the repeated NaN scans)."""
    return np.ascontiguousarray(a if checked else check_real_array(a, what), np.float32)


class Workspace:
    """Reusable per-frame buffers by name (one per thread: a detector's per-frame path).

    Why: at 640 x 480 each intermediate (h, w) float32 array is ~0.5 MB, above glibc's mmap
    threshold, so a fresh NumPy/OpenCV result costs page faults that outweigh the arithmetic
    (7 element-wise operations: 0.74 ms allocated, 0.19 ms into reused buffers)."""

    def __init__(self) -> None:
        self._buffers: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype: Any = np.float32) -> np.ndarray:
        a = self._buffers.get(name)
        if a is None or a.shape != tuple(shape) or a.dtype != np.dtype(dtype):
            a = self._buffers[name] = np.empty(shape, dtype)
        return a


class _Fresh:
    """The no-workspace stand-in: every buffer freshly allocated."""

    @staticmethod
    def get(name: str, shape: tuple[int, ...], dtype: Any = np.float32) -> np.ndarray:
        return np.empty(shape, dtype)


_FRESH = _Fresh()


def nprod(x: Any, y: Any, mask: np.ndarray | None = None) -> float:
    """Normalised product correlation ``sum(X Y) / sqrt(sum(X^2) sum(Y^2))`` over ``mask``.

    Two all-zero regions give 1.0 (identical); one all-zero region gives 0.0; an empty mask NaN."""
    x = check_real_array(x, "X").astype(np.float64)
    y = check_real_array(y, "Y").astype(np.float64)
    if x.shape != y.shape:
        raise InputError(f"NProd needs images of one shape, got {x.shape} and {y.shape}")
    if mask is not None:
        if np.shape(mask) != x.shape:
            raise InputError(f"NProd mask shape {np.shape(mask)} differs from image shape {x.shape}")
        x, y = x[mask], y[mask]
    if x.size == 0:
        return float("nan")
    sxx, syy = float((x * x).sum()), float((y * y).sum())
    if sxx == 0 and syy == 0:
        return 1.0
    if sxx == 0 or syy == 0:
        return 0.0
    return float((x * y).sum() / np.sqrt(sxx * syy))


def _disagreement(x: Any, y: Any, valid: np.ndarray, *, sigma: float, grey: float,
                  checked: bool = False, ws: Workspace | None = None,
                  ok: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(disagreeing (h, w) bool, counted (h, w) bool) of the match score (:func:`match_scores`).
    ``ws``: buffers to reuse (the results then live in it until its next use); ``ok``: the
    counted mask of ``valid``, precomputed (:func:`counted_mask`)."""
    import cv2

    xf, yf = _as_f32(x, "X", checked), _as_f32(y, "Y", checked)
    valid = np.asarray(valid, bool)
    if xf.shape != yf.shape or valid.shape != xf.shape:
        raise InputError(f"match score needs X, Y and the mask of one shape, got {xf.shape}, {yf.shape},"
                         f" {valid.shape}")
    b = _FRESH if ws is None else ws
    shape = xf.shape
    if sigma > 0:
        xf = cv2.GaussianBlur(xf, (0, 0), sigma, dst=b.get("xs", shape), borderType=cv2.BORDER_REPLICATE)
        yf = cv2.GaussianBlur(yf, (0, 0), sigma, dst=b.get("ys", shape), borderType=cv2.BORDER_REPLICATE)
    k3 = np.ones((3, 3), np.uint8)
    t1, t2, t3 = b.get("t1", shape), b.get("t2", shape), b.get("t3", shape)
    # d_xy = max(x - dilate(y), erode(y) - x), d_yx likewise; a pixel disagrees when min(d_xy, d_yx) > grey
    np.subtract(xf, cv2.dilate(yf, k3, dst=t3), out=t1)
    np.subtract(cv2.erode(yf, k3, dst=t3), xf, out=t2)
    np.maximum(t1, t2, out=t1)
    np.subtract(yf, cv2.dilate(xf, k3, dst=t3), out=t2)
    np.subtract(cv2.erode(xf, k3, dst=t3), yf, out=t3)
    np.maximum(t2, t3, out=t2)
    np.minimum(t1, t2, out=t1)
    if ok is None:
        ok = counted_mask(valid, sigma)
    bad = np.greater(t1, grey, out=b.get("bad", shape, bool))
    bad &= ok
    return bad, ok


def counted_mask(valid: np.ndarray, sigma: float) -> np.ndarray:
    """The pixels the match score counts: ``valid`` on the whole smoothing + 3 x 3 support."""
    import cv2

    rad = 1 + (int(np.ceil(3 * sigma)) if sigma > 0 else 0)
    return cv2.erode(np.asarray(valid, np.uint8), np.ones((2 * rad + 1, 2 * rad + 1), np.uint8),
                     borderType=cv2.BORDER_CONSTANT, borderValue=1).astype(bool)


def _fractions(mask: np.ndarray, ok: np.ndarray, roi: Roi, *, within: bool = False) -> np.ndarray:
    """1 - the fraction of ``ok`` pixels set in ``mask`` per sub-region (NaN without ok pixels);
    ``within``: ``mask`` is known to lie within ``ok``."""
    x0 = roi[0]
    if not within:
        mask = mask & ok
    out = []
    for a, _, b, _ in subregions(roi):
        n = int(np.count_nonzero(ok[:, a - x0:b - x0]))
        k = int(np.count_nonzero(mask[:, a - x0:b - x0]))
        out.append(float("nan") if n == 0 else 1.0 - float(k) / n)
    return np.array(out)


def match_scores(x: Any, y: Any, valid: np.ndarray, roi: Roi, *, sigma: float = 1.0,
                 grey: float = 4.0, checked: bool = False, ws: Workspace | None = None,
                 ok: np.ndarray | None = None) -> np.ndarray:
    """focalnav's robust score per sub-region (``score="match"``): 1 - the fraction of pixels
    where the remapped left ``x`` and the right ``y`` (both (h, w) over ``roi``) disagree.

    Both views are smoothed (Gaussian, ``sigma`` px; OpenCV), then a pixel disagrees when
    ``min(d(x, y), d(y, x)) > grey``, with ``d(a, b)(p)`` the distance of ``a(p)`` to the range
    ``[min, max]`` of ``b`` over the 3 x 3 neighbourhood of ``p`` (Birchfield-Tomasi's
    sampling-insensitive dissimilarity, in 2-D): road texture and shadow edges that the learned
    mapping misplaces by up to a pixel still agree, while an obstacle (which does not follow
    the road mapping) disagrees over its area. Pixels count where the table is valid on the
    whole smoothing + 3 x 3 support. A sub-region without such pixels scores NaN."""
    bad, ok = _disagreement(x, y, valid, sigma=sigma, grey=grey, checked=checked, ws=ws, ok=ok)
    return _fractions(bad, ok, roi, within=True)


# ----------------------------------------------------------------------------- disparity check
@dataclass(frozen=True, eq=False)
class _SearchBand:
    """What :func:`disparity_check` precomputes once per table and search range: the road
    mapping over a band of right-image rows of the ROI and columns ``bx0:bx1`` (the ROI
    widened by the range on both sides), stored *mirrored* when the road's disparity is
    negative so that the search always runs towards larger columns."""

    sign: float                 # +1: the left view sees the road to the right (u_left > u_right)
    max_disparity: int          # D, disparities searched beyond the road's: 0..D
    bx0: int
    bx1: int
    su: np.ndarray              # (h, bw) float32, left u of the road at each band pixel (far outside: invalid)
    sv: np.ndarray              # (h, bw) float32, left v
    invalid: np.ndarray         # (h, bw) bool, a SAD window centred here leaves the valid remap
    trunc_right: np.ndarray     # (h, w) bool, ROI (unmirrored): the right pixel's search leaves the left image
    trunc_left: np.ndarray      # (h, w) bool, ROI (unmirrored): the left pixel's search leaves the right image


def _search_band(table: RemapTable, max_disparity: int, window: int) -> _SearchBand:
    import cv2

    H, W = table.image_shape
    x0, y0, x1, y1 = table.roi
    u = np.arange(x0, x1, dtype=np.float64)[None, :]
    disp = table.source[..., 0].astype(np.float64) - u
    if not table.valid.any():
        raise InputError("the remap table has no valid pixel: the mapping sends the ROI outside the left image")
    sign = 1.0 if np.median(disp[table.valid]) >= 0 else -1.0
    D = int(max_disparity) if max_disparity > 0 else \
        int(np.ceil(2.0 * np.percentile(np.abs(disp[table.valid]), 99)))
    D = max(D, 1)
    bx0, bx1 = max(0, x0 - D), min(W, x1 + D)
    cols = np.arange(bx0, bx1)
    ci = np.clip(cols - x0, 0, x1 - x0 - 1)
    # outside the ROI's columns the road's disparity is carried along the row (row-constant)
    su = table.source[:, ci, 0].astype(np.float64) + (cols - (ci + x0))[None, :]
    sv = table.source[:, ci, 1].astype(np.float64)
    ok = table.valid[:, ci] & (su >= 0) & (su <= W - 1) & (sv >= 0) & (sv <= H - 1)
    su = np.where(ok, su, -1e6)
    sv = np.where(ok, sv, -1e6)
    # a window is valid where every pixel of it is; above and below the band the SAD (like the
    # match score) reflects the band's rows, beside it lies no valid remap
    vert = cv2.erode(ok.astype(np.uint8), np.ones((window, 1), np.uint8), borderType=cv2.BORDER_REPLICATE)
    invalid = cv2.erode(vert, np.ones((1, window), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0) == 0
    if sign < 0:
        su, sv, invalid = su[:, ::-1], sv[:, ::-1], invalid[:, ::-1]
    # cut: some disparity 0..D of the search from a pixel lands where the remap is not valid
    pad = np.concatenate([invalid, np.ones((invalid.shape[0], D + 1), bool)], axis=1)
    cs = np.concatenate([np.zeros((invalid.shape[0], 1), np.int64), np.cumsum(pad, axis=1)], axis=1)
    cut = (cs[:, D + 1:D + 1 + invalid.shape[1]] - cs[:, :invalid.shape[1]]) > 0
    if sign < 0:
        cut = cut[:, ::-1]
    off, w, half = x0 - bx0, x1 - x0, window // 2
    trunc_right = cut[:, off:off + w]
    ur = np.arange(x0, x1) - sign * D
    trunc_left = np.broadcast_to((ur - half < 0) | (ur + half > W - 1), (y1 - y0, w)).copy()
    arrays = [np.ascontiguousarray(su, np.float32), np.ascontiguousarray(sv, np.float32),
              np.ascontiguousarray(invalid), np.ascontiguousarray(trunc_right), trunc_left]
    for a in arrays:
        a.setflags(write=False)
    return _SearchBand(sign, D, bx0, bx1, *arrays)


_BANDS: WeakKeyDictionary = WeakKeyDictionary()


def search_band(table: RemapTable, max_disparity: int = 0, window: int = 7) -> _SearchBand:
    """The disparity search set-up of ``table`` for :func:`disparity_check` (cached per table,
    range and window; ``.max_disparity`` is the range D it searches, ``max_disparity=0``:
    automatic)."""
    per_table = _BANDS.setdefault(table, {})
    key = (int(max_disparity), int(window))
    if key not in per_table:
        per_table[key] = _search_band(table, *key)
    return per_table[key]


@dataclass(frozen=True, eq=False)
class DisparityCheck:
    """The disparity check of one pair (:func:`disparity_check`); masks are (h, w) bool over the ROI.

    Attributes
    ----------
    disagree : pixels the match score flags (remapped left and right disagree under the road mapping)
    obstacle : flagged pixels whose right-view content matches the left image at a disparity at
        least ``min_disparity`` beyond the road's, left-right consistently: something above the road
    occluded : flagged pixels explained as road hidden from the left camera: the left pixel the
        road mapping points to matches (consistently) a right pixel at a larger disparity ("ghosts")
    beyond : flagged pixels neither confirmed nor explained whose search ran out of the left image
        (their match may lie beyond it) while the left pixel's did not run out of the right one
    disparity : (h, w) int, best disparity beyond the road's of each flagged pixel (-1 elsewhere)
    max_disparity : int, D: disparities 0..D beyond the road's were searched
    """

    disagree: np.ndarray
    obstacle: np.ndarray
    occluded: np.ndarray
    beyond: np.ndarray
    disparity: np.ndarray
    max_disparity: int

    @property
    def counted(self) -> np.ndarray:
        """Pixels counted as obstacle: ``obstacle | beyond``."""
        return self.obstacle | self.beyond


def disparity_check(left: Any, right: Any, table: RemapTable, *, sigma: float = 1.0, grey: float = 4.0,
                    window: int = 7, min_disparity: int = 2, tolerance: int = 1,
                    max_disparity: int = 0, max_cost: float | None = None,
                    remapped: np.ndarray | None = None) -> tuple[DisparityCheck, np.ndarray]:
    """focalnav's disparity check of the pixels the match score flags (``score="match-lr"``).

    Calibration-free: it uses the images and the learned road mapping only, plus the
    assumption the SSD matching already makes, that the rig is roughly rectified (a point above
    the road shifts along the image row). For a right pixel ``p`` whose road point is
    ``s(p)`` in the left image, the cost of disparity ``d`` beyond the road's is
    ``C(p, d)`` = mean over a ``window`` x ``window`` square of ``|R(p') - X(p' + d e)|``,
    with ``X(p) = L(s(p))`` the left image remapped along the road (road-rectified; beyond the
    ROI's columns the road's disparity carried along the row), both images Gaussian-smoothed
    by ``sigma``, ``e`` the row direction in which the road's disparity grows and ``d = 0..D``
    (``max_disparity``; 0: twice the 99th percentile of the table's road disparity).
    Winner-take-all gives ``dR(p)`` (the right pixel's match) and ``dL(q) = argmin_d C(q - d e,
    d)`` (the match of the left pixel at ``s(q)``); a match needs
    a cost of at most ``max_cost`` (default ``grey``: the windows differ by no more, on
    average, than two pixels may under the match score). A flagged pixel

    - is an **obstacle** when ``dR(p) >= min_disparity`` and ``|dL(p + dR(p) e) - dR(p)| <=
      tolerance`` (left-right consistent);
    - else is **occluded** (a ghost: road the left camera cannot see) when ``dL(p) >=
      min_disparity`` and ``|dR(p - dL(p) e) - dL(p)| <= tolerance``;
    - else counts as an obstacle (**beyond**) only when its own search was cut by the left
      image's border and the left pixel's search was not cut by the right image's: near the
      image edge the left camera sees least of what the right one sees.

    Returns the check and the scores per sub-region: 1 - the fraction of counted pixels
    (``obstacle | beyond``) among the pixels the match score counts."""
    import cv2

    left, right = check_pair(left, right)
    if left.shape != table.image_shape:
        raise InputError(f"images are {left.shape}, the remap table was built for {table.image_shape}")
    if window < 1 or window % 2 == 0:
        raise InputError(f"the disparity window must be an odd number of pixels, got {window}")
    max_cost = grey if max_cost is None else float(max_cost)
    x0, y0, x1, y1 = table.roi
    h, w = y1 - y0, x1 - x0
    x = remap(left, table, backend="opencv") if remapped is None else remapped
    bad, ok = _disagreement(x, right[y0:y1, x0:x1], table.valid, sigma=sigma, grey=grey)
    band = search_band(table, max_disparity, window)
    D, sgn = band.max_disparity, int(band.sign)
    none = np.zeros((h, w), bool)
    disparity = np.full((h, w), -1, np.int64)
    if not bad.any():
        return DisparityCheck(bad, none, none, none, disparity, D), _fractions(none, ok, table.roi)
    half = window // 2
    bw = band.bx1 - band.bx0
    rows, cols = np.nonzero(bad)
    off = x0 - band.bx0
    bcols = cols + off if sgn > 0 else bw - 1 - (cols + off)  # band columns, mirrored when sgn < 0
    r0, r1 = max(0, rows.min() - half), min(h, rows.max() + half + 1)
    c0 = max(0, bcols.min() - D - half)
    c1 = min(bw, bcols.max() + D + half + 1)
    ls = cv2.GaussianBlur(left, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE) if sigma > 0 else left
    rs = cv2.GaussianBlur(right, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE) if sigma > 0 else right
    yb = rs[y0 + r0:y0 + r1, band.bx0:band.bx1]
    yc = np.ascontiguousarray((yb if sgn > 0 else yb[:, ::-1])[:, c0:c1])
    # the left image remapped along the road (road-rectified): an obstacle d px beyond the road's
    # disparity sits d columns further on
    xc = cv2.remap(ls, np.ascontiguousarray(band.su[r0:r1, c0:c1]), np.ascontiguousarray(band.sv[r0:r1, c0:c1]),
                   cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    invalid = band.invalid[r0:r1, c0:c1]
    shape = yc.shape
    best_r = np.full(shape, np.inf, np.float32)
    best_l = np.full(shape, np.inf, np.float32)
    d_r = np.zeros(shape, np.int32)
    d_l = np.zeros(shape, np.int32)
    for d in range(min(D, shape[1] - 1) + 1):
        n = shape[1] - d
        # C(p, d) = SAD of the right window at p and the road-rectified left one at p + d
        c = cv2.blur(cv2.absdiff(yc[:, :n], xc[:, d:]), (window, window), borderType=cv2.BORDER_REFLECT)
        np.putmask(c, invalid[:, d:], np.inf)
        better = c < best_r[:, :n]
        np.minimum(best_r[:, :n], c, out=best_r[:, :n])
        np.putmask(d_r[:, :n], better, d)
        # the left pixel at column q = p + d meets the right pixel p
        better = c < best_l[:, d:]
        np.minimum(best_l[:, d:], c, out=best_l[:, d:])
        np.putmask(d_l[:, d:], better, d)
    ri, ci = rows - r0, bcols - c0
    dr, dl = d_r[ri, ci].astype(np.int64), d_l[ri, ci].astype(np.int64)
    q = ci + dr
    inside = q < shape[1]
    cons_r = inside & (np.abs(d_l[ri, np.minimum(q, shape[1] - 1)] - dr) <= tolerance)
    is_obstacle = (best_r[ri, ci] <= max_cost) & (dr >= min_disparity) & cons_r
    p = ci - dl
    inside = p >= 0
    cons_l = inside & (np.abs(d_r[ri, np.maximum(p, 0)] - dl) <= tolerance)
    is_ghost = ~is_obstacle & (best_l[ri, ci] <= max_cost) & (dl >= min_disparity) & cons_l
    is_beyond = ~is_obstacle & ~is_ghost & band.trunc_right[rows, cols] & ~band.trunc_left[rows, cols]
    obstacle, occluded, beyond = none.copy(), none.copy(), none.copy()
    obstacle[rows, cols] = is_obstacle
    occluded[rows, cols] = is_ghost
    beyond[rows, cols] = is_beyond
    disparity[rows, cols] = np.where(np.isfinite(best_r[ri, ci]), dr, -1)
    check = DisparityCheck(bad, obstacle, occluded, beyond, disparity, D)
    return check, _fractions(check.counted, ok, table.roi)


# ----------------------------------------------------------------------------- normalised score
@dataclass(frozen=True, eq=False)
class RoadShift:
    """The road-disparity correction of one pair (:func:`road_shift`).

    Attributes
    ----------
    rows : ndarray (B,), float64, band centres (ROI rows, px from the ROI's top)
    shift_px : ndarray (B,), float64, per band: columns the remapped left image must move to
        meet the right one (NaN: no valid pixels or no clear minimum)
    coef : ndarray (2,), float64, ``shift(row) = coef[0] + coef[1] * row`` fitted to the bands
        (px, px per row): the linear change a rig pitch makes to a rectified road's disparity
    """

    rows: np.ndarray
    shift_px: np.ndarray
    coef: np.ndarray

    def at(self, rows: np.ndarray) -> np.ndarray:
        """The fitted correction (px) at ROI rows ``rows``."""
        return self.coef[0] + self.coef[1] * np.asarray(rows, np.float64)


def grey_quantiles(values: np.ndarray, percents: Any) -> np.ndarray:
    """Percentiles (%) of grey levels ``values`` (1-D, nominally 0..255) from a histogram of
    1/4-grey-level bins, linearly interpolated within a bin: within 0.25 grey levels of
    ``np.percentile`` and a fraction of its cost (a sort). Values outside -64..320 are clipped."""
    return grouped_grey_quantiles([values], percents)[0]


def grouped_grey_quantiles(groups: Any, percents: Any) -> np.ndarray:
    """:func:`grey_quantiles` of each 1-D array in ``groups`` (one histogram pass for all):
    (len(groups), len(percents))."""
    q = np.asarray(percents, np.float64) / 100.0
    sizes = [np.size(g) for g in groups]
    if min(sizes, default=0) == 0:
        raise InputError("grey_quantiles needs at least one value per group")
    # all groups in one pass (the same float32 operations per value as group by group)
    flat = np.concatenate([np.asarray(g, np.float32).ravel() for g in groups])
    flat += np.float32(64.0)
    flat *= np.float32(4.0)
    idx = flat.astype(np.int32)
    np.clip(idx, 0, 1535, out=idx)
    idx += np.repeat(np.arange(0, 1536 * len(groups), 1536, dtype=np.int32), sizes)
    counts = np.bincount(idx, minlength=1536 * len(groups)).reshape(len(groups), 1536)
    cdf = np.cumsum(counts, axis=1) / np.asarray(sizes, np.float64)[:, None]
    # searchsorted per group in one call: group g's cdf (in [0, 1]) and q lifted by 2 g
    g = np.arange(len(groups))[:, None]
    k = np.searchsorted((cdf + 2.0 * g).ravel(), (q[None, :] + 2.0 * g).ravel()).reshape(len(groups), len(q))
    k = np.minimum(k - 1536 * g, 1535)
    before = np.where(k > 0, cdf[g, np.maximum(k - 1, 0)], 0.0)
    width = np.maximum(cdf[g, k] - before, 1e-12)
    return (k + np.clip((q - before) / width, 0.0, 1.0)) / 4.0 - 64.0


def _gain_offset(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """``g``, ``o`` with ``g x + o`` matching ``y`` in median and interquartile range (robust to
    an obstacle on a minority of the pixels); (1, 0) without enough spread."""
    if x.size < 8:
        return 1.0, 0.0
    qx = grey_quantiles(x, (25, 50, 75))
    qy = grey_quantiles(y, (25, 50, 75))
    sx, sy = qx[2] - qx[0], qy[2] - qy[0]
    g = float(np.clip(sy / sx, 0.5, 2.0)) if sx > 1e-3 and sy > 1e-3 else 1.0
    return g, float(qy[1] - g * qx[1])


def _line(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares ``(c0, c1)`` of ``y = c0 + c1 x`` (closed form; ``np.polyfit``'s answer
    without its cost); a single distinct x gives a constant."""
    xm, ym = x.mean(), y.mean()
    sxx = float(((x - xm) ** 2).sum())
    c1 = float(((x - xm) * (y - ym)).sum()) / sxx if sxx > 0 else 0.0
    return np.array([ym - c1 * xm, c1])


def road_shift(x: Any, y: Any, valid: np.ndarray, *, max_shift: int = 4, bands: int = 6,
               sigma: float = 1.0, cap: float = 12.0, normalise: bool = True,
               row_step: int = 3, rows: np.ndarray | None = None, height: int | None = None,
               checked: bool = False, cache: dict | None = None) -> RoadShift:
    """How far the remapped left ``x`` must move along the rows to meet the right ``y`` (both
    (h, w) over the ROI), per band of rows and as a line over the rows.

    A rig that pitches (suspension, a slope) changes a rectified road's disparity by an amount
    linear in the image row; the learned mapping does not know. Per band of ``h / bands`` rows
    (every third row), after a gain/offset fit (:func:`_gain_offset`) of ``x`` to ``y``
    (``normalise``; off when ``x`` is already mapped onto ``y``'s grey levels),
    the mean truncated absolute difference ``min(|x(u + s) - y(u)|, cap)`` of the smoothed
    views is computed for ``s = -max_shift..max_shift`` over the valid pixels and the minimum
    refined by a parabola; truncation keeps an obstacle on part of a band from moving it.
    ``rows``, ``height``: ``x``, ``y`` are given rows ``rows`` (ROI rows) of an ROI ``height``
    rows high (a subsampled remap; use ``row_step=1`` then). A
    band whose minimum lies at the search's edge is dropped (NaN). The line is a least-squares
    fit to the bands left, refitted once without bands more than 1 px off it; with fewer than
    two bands it is constant (one band) or zero. ``cache``: a dict the caller keeps for one
    fixed ``valid`` (a detector's table): the per-shift masks and their row counts are kept
    there (they depend on ``valid`` alone; the same values, computed once) and reused when the
    same ``valid`` object is passed again (not modified in place in between)."""
    import cv2

    xf, yf = _as_f32(x, "X", checked), _as_f32(y, "Y", checked)
    valid = np.asarray(valid, bool)
    if xf.shape != yf.shape or valid.shape != xf.shape:
        raise InputError(f"road_shift needs X, Y and the mask of one shape, got {xf.shape}, {yf.shape},"
                         f" {valid.shape}")
    w = xf.shape[1]
    h = xf.shape[0] if height is None else int(height)
    in_rows = np.arange(xf.shape[0]) if rows is None else np.asarray(rows, np.int64)
    if len(in_rows) != xf.shape[0]:
        raise InputError(f"road_shift: {len(in_rows)} row indices for {xf.shape[0]} rows")
    S = int(max_shift)
    bands = max(1, min(int(bands), h))
    edges = np.linspace(0, h, bands + 1).round().astype(int)
    centres = 0.5 * (edges[:-1] + edges[1:] - 1)
    shifts = np.full(bands, np.nan)
    if S == 0 or w <= 2 * S + 2:
        return RoadShift(centres, np.zeros(bands), np.zeros(2))
    if sigma > 0:
        xf = cv2.GaussianBlur(xf, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
        yf = cv2.GaussianBlur(yf, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    # every third row; per band a gain/offset of x to y, then all bands at once per shift
    pick = np.arange(0, xf.shape[0], max(1, int(row_step)))
    band_of = np.searchsorted(edges, in_rows[pick], side="right") - 1
    xs, ys, vs = xf[pick].copy(), yf[pick], valid[pick]
    for k in range(bands if normalise else 0):
        sel = band_of == k
        m = vs[sel]
        if m.sum() < 16:
            continue
        g, o = _gain_offset(xs[sel][m][::7], ys[sel][m][::7])
        xs[sel] = g * xs[sel] + o
    n = w - 2 * S
    yc, vc = ys[:, S:w - S], vs[:, S:w - S]
    starts = np.r_[0, np.nonzero(np.diff(band_of))[0] + 1]
    present = band_of[starts]
    cost = np.full((2 * S + 1, bands), np.inf)
    # OpenCV on column-offset views (no copies) and row sums in float64: a third of NumPy's time
    rsum = np.empty((len(xs), 2 * S + 1))
    ycc = np.ascontiguousarray(yc)
    key = ("road_shift", S, vs.shape, int(row_step))
    hit = None if cache is None else cache.get(key)
    # reused only for the very same valid array (another mask of the same shape would get stale masks)
    masks = hit[1] if hit is not None and hit[0] is valid else None
    if masks is None:
        # the valid pairs of each shift and their row counts: fixed for a fixed valid mask
        vsf, vcf = vs.astype(np.float32), np.ascontiguousarray(vc, np.float32)
        ms = [cv2.multiply(vsf[:, i:i + n], vcf) for i in range(2 * S + 1)]
        rcnt = np.stack([cv2.reduce(m, 1, cv2.REDUCE_SUM, dtype=cv2.CV_64F)[:, 0] for m in ms], axis=1)
        masks = (ms, rcnt)
        if cache is not None:
            cache[key] = (valid, masks)
    ms, rcnt = masks
    for i in range(2 * S + 1):  # shift s = i - S
        d = cv2.multiply(cv2.min(cv2.absdiff(xs[:, i:i + n], ycc), float(cap)), ms[i])
        rsum[:, i] = cv2.reduce(d, 1, cv2.REDUCE_SUM, dtype=cv2.CV_64F)[:, 0]
    num = np.add.reduceat(rsum, starts, axis=0)
    den = np.add.reduceat(rcnt, starts, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        cost[:, present] = np.where(den >= 16, num / np.maximum(den, 1), np.inf).T
    for k in range(bands):
        c = cost[:, k]
        j = int(np.argmin(c))
        if 0 < j < 2 * S and np.isfinite(c[j - 1:j + 2]).all():
            den = c[j - 1] - 2 * c[j] + c[j + 1]
            frac = 0.0 if den <= 0 else float(np.clip(0.5 * (c[j - 1] - c[j + 1]) / den, -0.5, 0.5))
            shifts[k] = j - S + frac
    ok = np.isfinite(shifts)
    if ok.sum() >= 2:
        coef = _line(centres[ok], shifts[ok])
        near = ok & (np.abs(shifts - (coef[0] + coef[1] * centres)) <= 1.0)
        if near.sum() >= 2:
            coef = _line(centres[near], shifts[near])
    elif ok.sum() == 1:
        coef = np.array([float(shifts[ok][0]), 0.0])
    else:
        coef = np.zeros(2)
    return RoadShift(centres, shifts, np.asarray(coef, np.float64))


@dataclass(frozen=True, eq=False)
class _ShiftBase:
    """Table constants of :func:`shifted_remap`: the fixed-point source column in 1/32 px
    (int32), map2's row-fraction bits, and the float source column."""

    u32: np.ndarray
    m2_hi: np.ndarray
    su: np.ndarray


_SHIFT_BASES: WeakKeyDictionary = WeakKeyDictionary()


def _shift_base(table: RemapTable) -> _ShiftBase:
    base = _SHIFT_BASES.get(table)
    if base is None:
        m1, m2 = table.cv_maps
        # map1 holds the integer (u, v), map2 the fractions as v_frac * 32 + u_frac (INTER_BITS = 5)
        base = _ShiftBase(m1[..., 0].astype(np.int32) * 32 + (m2 & 31).astype(np.int32),
                          (m2 & ~np.uint16(31)).astype(np.uint16), np.ascontiguousarray(table.source[..., 0]))
        _SHIFT_BASES[table] = base
    return base


def shifted_maps(table: RemapTable, coef: np.ndarray, ws: Workspace | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The table's OpenCV fixed-point maps with the road correction ``coef`` added to every
    source column, and the valid mask (the shifted source inside the left image): (map1,
    map2, valid (h, w) bool). ``ws``: buffers to reuse."""
    b = _FRESH if ws is None else ws
    W = table.image_shape[1]
    base = _shift_base(table)
    h, w = base.u32.shape
    add = coef[0] + coef[1] * np.arange(h, dtype=np.float64)
    total = np.add(base.u32, np.rint(add * 32).astype(np.int32)[:, None], out=b.get("total", (h, w), np.int32))
    n1 = b.get("map1", (h, w, 2), np.int16)
    n1[..., 1] = table.cv_maps[0][..., 1]
    np.right_shift(total, 5, out=n1[..., 0], casting="unsafe")
    n2 = b.get("map2", (h, w), np.uint16)
    np.bitwise_and(total, 31, out=n2, casting="unsafe")
    n2 |= base.m2_hi
    su = np.add(base.su, add.astype(np.float32)[:, None], out=b.get("su", (h, w)))
    valid = np.greater_equal(su, 0, out=b.get("valid", (h, w), bool))
    valid &= table.valid
    valid &= su <= W - 1
    return n1, n2, valid


def shifted_remap(left: np.ndarray, table: RemapTable, coef: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The left image remapped through ``table`` with the road correction ``coef`` (see
    :class:`RoadShift`) added to every source column: ((h, w) float32, valid (h, w) bool).

    The correction is added to the table's OpenCV fixed-point maps (1/32 px steps, as
    ``remap(backend="opencv")``): integer arithmetic on the maps (:func:`shifted_maps`), then
    one ``cv2.remap``."""
    import cv2

    n1, n2, valid = shifted_maps(table, coef)
    out = cv2.remap(np.ascontiguousarray(left, np.float32), n1, n2, cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    return np.where(valid, out, np.float32(0.0)), valid


#: quantiles (%) of the tone curve :func:`normalised_match_scores` fits per sub-region
TONE_QUANTILES = (2, 10, 25, 50, 75, 90, 98)


def tone_curve(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A monotone grey-level map from ``x`` to ``y`` (1-D samples of one region): the quantiles
    :data:`TONE_QUANTILES` of both, ``(qx, qy)`` for ``np.interp`` (straight lines beyond the
    ends). Matching quantiles copes with a gain, an offset and a non-linear response (a bright
    patch near saturation) and, being order statistics, hardly moves for an obstacle on a
    minority of the pixels. Too few samples: the identity."""
    if x.size < 16:
        return np.array([0.0, 255.0]), np.array([0.0, 255.0])
    qx = grey_quantiles(x, TONE_QUANTILES)
    qy = grey_quantiles(y, TONE_QUANTILES)
    qx = np.maximum.accumulate(qx + 1e-3 * np.arange(len(qx)))  # strictly increasing for interp
    return qx, np.maximum.accumulate(qy)


def apply_tone_curve(x: np.ndarray, qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
    """``x`` through the tone curve ``(qx, qy)`` of :func:`tone_curve` (the end segments continued)."""
    out = np.interp(x, qx, qy)
    lo, hi = x < qx[0], x > qx[-1]  # linear continuation of the end segments
    if lo.any():
        out[lo] = qy[0] + (x[lo] - qx[0]) * (qy[1] - qy[0]) / max(qx[1] - qx[0], 1e-6)
    if hi.any():
        out[hi] = qy[-1] + (x[hi] - qx[-1]) * (qy[-1] - qy[-2]) / max(qx[-1] - qx[-2], 1e-6)
    return out


def tone_sample_index(valid: np.ndarray, roi: Roi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat indices into (h, w) arrays over ``roi`` of the pixels :func:`tone_luts` samples:
    per sub-region every 5th valid pixel (row-major within the sub-region)."""
    valid = np.asarray(valid, bool)
    h, w = valid.shape
    x0 = roi[0]
    flat = np.arange(h * w).reshape(h, w)
    out = []
    for a, _, b, _ in subregions(roi):
        cols = slice(a - x0, b - x0)
        out.append(np.ascontiguousarray(flat[:, cols][valid[:, cols]][::5]))
    return tuple(out)  # type: ignore[return-value]


def tone_luts(x: Any, y: Any, valid: np.ndarray, roi: Roi, *, checked: bool = False,
              index: tuple[np.ndarray, ...] | None = None) -> np.ndarray:
    """Per sub-region tone curve (:func:`tone_curve`, from every 5th valid pixel) of ``x`` onto
    ``y`` (both (h, w) over ``roi``) as lookup tables (3, 1536) float32 over the grey levels
    -64..320 in 1/4 steps (:func:`apply_luts`). ``index``: :func:`tone_sample_index` of
    ``valid``, precomputed (a detector's fixed table)."""
    xf, yf = _as_f32(x, "X", checked), _as_f32(y, "Y", checked)
    valid = np.asarray(valid, bool)
    if xf.shape != yf.shape or valid.shape != xf.shape:
        raise InputError(f"tone curves need X, Y and the mask of one shape, got {xf.shape}, {yf.shape},"
                         f" {valid.shape}")
    grid = np.arange(1536, dtype=np.float64) / 4.0 - 64.0
    luts = np.empty((3, 1536), np.float32)
    samples = []
    xr, yr = xf.ravel(), yf.ravel()
    for i in tone_sample_index(valid, roi) if index is None else index:
        samples += [xr[i], yr[i]]
    enough = [s.size >= 16 for s in samples[::2]]
    q = grouped_grey_quantiles([s if s.size else np.zeros(1) for s in samples], TONE_QUANTILES)
    for k in range(3):
        if not enough[k]:  # too few pixels: the identity (as tone_curve)
            luts[k] = grid
            continue
        qx = np.maximum.accumulate(q[2 * k] + 1e-3 * np.arange(q.shape[1]))
        luts[k] = apply_tone_curve(grid, qx, np.maximum.accumulate(q[2 * k + 1]))
    return luts


@lru_cache(maxsize=16)
def _lut_offsets(roi: Roi) -> np.ndarray:
    """(w,) int32: the offset of each ROI column's sub-region table in the flattened LUTs."""
    x0 = roi[0]
    which = np.empty(roi[2] - x0, np.int32)
    for k, (a, _, b, _) in enumerate(subregions(roi)):
        which[a - x0:b - x0] = 1536 * k
    which.setflags(write=False)
    return which


def apply_luts(x: np.ndarray, luts: np.ndarray, roi: Roi, valid: np.ndarray, *,
               ws: Workspace | None = None, invalid: np.ndarray | None = None) -> np.ndarray:
    """``x`` (h, w) over ``roi`` through its sub-regions' tables (:func:`tone_luts`; grey
    levels rounded to 1/4), 0 where not ``valid``: (h, w) float32. ``ws``: buffers to reuse
    (the result is its ``"lut"`` buffer); ``invalid``: ``~valid``, precomputed."""
    b = _FRESH if ws is None else ws
    x = np.asarray(x, np.float32)
    # in place: the same float32 operations as (x + 64) * 4 + 0.5
    scaled = np.add(x, np.float32(64.0), out=b.get("scaled", x.shape))
    scaled *= np.float32(4.0)
    scaled += np.float32(0.5)
    np.clip(scaled, 0, 1535, out=scaled)
    idx = b.get("idx", x.shape, np.int32)
    np.copyto(idx, scaled, casting="unsafe")  # truncation, as astype(int32)
    idx += _lut_offsets(tuple(roi))[None, :]
    # mode="clip": the indices are in range already, and "raise" buffers the output (a copy)
    out = np.take(luts.ravel(), idx, out=b.get("lut", x.shape), mode="clip")
    np.copyto(out, np.float32(0.0), where=~np.asarray(valid, bool) if invalid is None else invalid)
    return out


def normalised_match_scores(x: Any, y: Any, valid: np.ndarray, roi: Roi, *, sigma: float = 1.0,
                            grey: float = 4.0, luts: np.ndarray | None = None, checked: bool = False,
                            ws: Workspace | None = None, ok: np.ndarray | None = None,
                            invalid: np.ndarray | None = None) -> np.ndarray:
    """The match score (:func:`match_scores`) after mapping each sub-region's grey levels of
    ``x`` onto ``y``'s by a tone curve (:func:`tone_luts`; ``luts`` given: those): a camera
    pair whose gains, black levels or responses differ scores like an identical pair.
    Returns the scores (3,). ``ws``, ``ok``, ``invalid``: reused buffers, the precomputed
    :func:`counted_mask` and ``~valid`` (a detector's per-frame path)."""
    valid = np.asarray(valid, bool)
    luts = tone_luts(x, y, valid, roi, checked=checked) if luts is None else luts
    return match_scores(apply_luts(x, luts, roi, valid, ws=ws, invalid=invalid), y, valid, roi, sigma=sigma,
                        grey=grey, checked=checked, ws=ws, ok=ok)
